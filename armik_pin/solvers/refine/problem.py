"""The refinement's least-squares problem: residuals, weights, the elbow-height band (CasADi).

Per sample, with the hand pose ``(p, R)`` of the model in the base frame, the
measured pose ``(p_m, R_m)``, the measured elbow height ``h_m`` [m] above the
shoulder along ``arm.up`` and the previous sample's solution ``q_prev``:

    minimise    ½ ‖(p(q) − p_m) / σ_p‖² + ½ ‖log(R_mᵀ R(q)) / σ_R‖² + ½ ‖(q − q_prev) / σ_q‖²
    subject to  lower ≤ q ≤ upper                                   (hard)
                |up · (elbow(q) − shoulder) − h_m| ≤ b              (elbow height band)

``σ_p`` [m] and ``σ_R`` [rad] are the standard deviations of the hand-pose
noise model (:class:`RefineWeights`); ``σ_q`` [rad] is large (1 rad), so the
term toward the previous solution only decides where the hand pose does not
(singular wrist or shoulder at a limit).

The band's half-width is ``b = 3 σ_h`` (:func:`height_band_std`, from the
accelerometer noise model including its calibration errors; ``0`` is the
exact equality of the paper). Its constraint is the equality
``c(q) = max(h − h_m − b, 0) + min(h − h_m + b, 0) = 0`` on its violation
(zero with a zero gradient inside the band). Within the box of the limits
the reachable elbow heights form an interval ``[h_min, h_max]`` (computed
once per model); a band outside it becomes the nearest reachable height,
1e-7 m inside it (:meth:`RefinementProblem.height_target`): the limit of an
infinitely heavy slack weight.

:class:`RefinementProblem` builds the CasADi expressions
(:mod:`armik_pin.solvers.refine.symbolic`) once per arm and options, compiles
them (:mod:`armik_pin.solvers.jit`) and solves batches of samples with the
SQP of :mod:`armik_pin.solvers.refine.sqp`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.optimize import minimize

from ...exceptions import InputError
from ...model.arm import ArmModel
from ...model.noise import ROBOT_ENCODERS, as_pose_noise
from ..closed_form.analytic import height_noise_gain
from ..filters.noise_model import SensorNoise
from ..jit import compile_function
from . import sqp
from .symbolic import SymbolicArm, se3_residual

#: Distance [m] inside the reachable heights at which an unreachable height is targeted.
_SLACK_MARGIN = 1e-7

#: Default tolerance [m] on the elbow height: worse is reported as ``"height_slack"``.
HEIGHT_TOL = 1e-6

#: Smallest standard deviations used as weights [m], [rad] (noise-free presets).
_MIN_STD = 1e-7

#: Half-width of the height band in standard deviations of the measured height.
HEIGHT_BAND_SIGMAS = 3.0

#: Layout of one sample's parameter vector (:data:`N_PAR` values): the measured hand position
#: p_m [m] (3), vec(R_m) (9, column-major), the band's lower and upper height [m] (1 + 1),
#: q_prev [rad] (7) and the measured height [m] (1: the first stage's equality target; unused
#: by the functions).
PAR_POSITION = slice(0, 3)
PAR_ROTATION = slice(3, 12)
PAR_H_LO = 12
PAR_H_HI = 13
PAR_PREVIOUS = slice(14, 21)
PAR_TARGET = 21
N_PAR = 22


def elbow_height_std(arm: ArmModel, sigma: float) -> float:
    """Standard deviation [m] of the elbow height the accelerometers measure, for a reading noise ``sigma``.

    ``σ_h = l_u / |g| · k · σ``: the height is ``l_u`` times the gravity
    term over ``|g|``, whose noise is ``k σ`` with ``σ`` [m/s²] per axis
    (:func:`armik_pin.solvers.closed_form.analytic.height_noise_gain`).
    """
    return float(arm.upper_arm_length / float(np.linalg.norm(arm.gravity)) * height_noise_gain(arm) * sigma)


def height_band_std(arm: ArmModel, accel_noise=None) -> float:
    """Standard deviation σ_h [m] of the elbow height the accelerometers measure.

    ``σ_h = l_u / |g| · k · σ_f``: the height is ``l_u`` times the gravity
    term over ``|g|``, whose noise is ``k σ_f``
    (:func:`armik_pin.solvers.closed_form.analytic.height_noise_gain`), with ``σ_f`` the
    per-axis reading noise of the sensor model including its calibration
    errors (bias, scale, misalignment: :meth:`SensorNoise.from_models`).

    Args:
        arm: The arm model.
        accel_noise: An :class:`armik_pin.model.noise.AccelerometerNoise` or a
            preset name (``None``: :data:`~armik_pin.model.noise.ADXL202`).

    Returns:
        σ_h [m].
    """
    return elbow_height_std(arm, SensorNoise.from_models(accel_noise).accel_std)


def band_half_width(arm: ArmModel, accel_noise, height_band) -> float:
    """The band half-width [m]: ``height_band`` when given, else 3 σ_h of ``accel_noise``."""
    if height_band is None:
        return HEIGHT_BAND_SIGMAS * height_band_std(arm, accel_noise)
    if isinstance(height_band, bool) or not isinstance(height_band, (int, float)) or not (0.0 <= height_band < math.inf):
        raise InputError(f"height_band must be a non-negative height [m] or None (3 sigma of accel_noise), got {height_band!r}")
    return float(height_band)


@dataclass(frozen=True)
class RefineWeights:
    """Standard deviations that weight the refinement residuals.

    Attributes:
        position_std: Hand position noise per axis [m].
        orientation_std: Hand orientation noise per axis [rad].
        prior_std: Spread of the term toward the previous solution [rad]
            (``math.inf`` switches it off).
    """

    position_std: float
    orientation_std: float
    prior_std: float = 1.0

    def __post_init__(self) -> None:
        for name in ("position_std", "orientation_std", "prior_std"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0 and not math.isnan(v)):
                raise InputError(f"{name} must be a positive number, got {v!r}")

    @classmethod
    def from_noise(cls, pose_noise=None, prior_std: float = 1.0) -> RefineWeights:
        """Weights from a hand-pose noise model.

        Args:
            pose_noise: A :class:`armik_pin.model.noise.PoseNoise` (``None``: the
                :data:`~armik_pin.model.noise.ROBOT_ENCODERS` preset). A zero
                standard deviation is raised to 1e-7 (m or rad).
            prior_std: See :attr:`prior_std` [rad].
        """
        if pose_noise is None:
            pose_noise = ROBOT_ENCODERS
        elif isinstance(pose_noise, str):
            pose_noise = as_pose_noise(pose_noise)
        try:
            ps, os_ = float(pose_noise.position_std), float(pose_noise.orientation_std)
        except AttributeError:
            raise InputError(
                f"pose_noise must have position_std [m] and orientation_std [rad] (a PoseNoise), got {pose_noise!r}"
            ) from None
        return cls(max(ps, _MIN_STD), max(os_, _MIN_STD), prior_std)


@dataclass
class RefineResult:
    """Solutions of a batch of refinement problems.

    Attributes:
        q: Refined joint angles [rad], (N, 7), inside the limits.
        hand_residual: Hand position error [m] (base frame) and rotation
            log map [rad] (hand frame) against the measurement, (N, 6).
        height_residual: Elbow height minus the measured height [m], (N,).
        slack: The measured height is outside the heights reachable within
            the limits, (N,) bool.
        iterations: Solver iterations, (N,).
        converged: Whether each solve met its stopping test, (N,) bool.
        multiplier: Multiplier of the height equality [cost/m], (N,).
        warm: Solver state to warm-start a following, similar problem
            (multiplier, merit penalty, damping and its floor), (N, 4).
    """

    q: np.ndarray
    hand_residual: np.ndarray
    height_residual: np.ndarray
    slack: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    multiplier: np.ndarray
    warm: np.ndarray


def _rows(x: npt.ArrayLike, n: int | None, width: int, name: str) -> np.ndarray:
    """``x`` as a float array of shape (n, width) (a single row may be given flat)."""
    arr = np.asarray(x, dtype=float)
    if arr.size == width and (n is None or n == 1):
        return arr.reshape(1, width)
    count = arr.shape[0] if arr.ndim else 0
    if (n is not None and count != n) or arr.size != count * width:
        want = f"({n if n is not None else 'N'}, {width})" if width != 9 else f"({n if n is not None else 'N'}, 3, 3)"
        raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    return arr.reshape(count, width)



class RefinementProblem:
    """The per-sample refinement problem of an arm and its solver.

    Args:
        arm: The arm model.
        weights: Residual weights (default :meth:`RefineWeights.from_noise`).
        height_tol: Height error [m] above which a sample is ``"height_slack"``.
        max_iter: Iteration limit of the solver per sample.
        symbolic: A :class:`SymbolicArm` of ``arm`` to reuse.
        height_band: Half-width ``b`` [m] of the elbow-height band (0: the
            exact equality).
        jit: Compile the solver's CasADi function to machine code with the
            system C compiler (about 0.6 s once; evaluations ~15x faster).
            ``None``: when a compiler (``cc``/``gcc``) is on the PATH.

    Attributes:
        h_min: Lowest elbow height above the shoulder along ``arm.up``
            reachable within the limits [m].
        h_max: Highest one [m].
    """

    def __init__(
        self,
        arm: ArmModel,
        weights: RefineWeights | None = None,
        height_tol: float = HEIGHT_TOL,
        max_iter: int = 50,
        symbolic: SymbolicArm | None = None,
        jit: bool | None = None,
        height_band: float = 0.0,
    ) -> None:
        self.arm = arm
        self.height_band = band_half_width(arm, None, height_band)
        self.weights = weights if weights is not None else RefineWeights.from_noise()
        if not height_tol > 0:
            raise InputError(f"height_tol must be positive [m], got {height_tol!r}")
        if int(max_iter) < 1:
            raise InputError(f"max_iter must be at least 1, got {max_iter!r}")
        self.height_tol = float(height_tol)
        self.max_iter = int(max_iter)
        self.sym = symbolic if symbolic is not None else SymbolicArm(arm)
        self.lower = arm.lower.copy()
        self.upper = arm.upper.copy()
        w = self.weights
        q = self.sym.q
        pm = ca.SX.sym("p_m", 3)
        rm = ca.SX.sym("R_m", 3, 3)
        h_lo = ca.SX.sym("h_lo")
        h_hi = ca.SX.sym("h_hi")
        qp = ca.SX.sym("q_prev", 7)
        rot, pos = self.sym.frame_expr(arm.hand_frame)
        e = se3_residual(rot, pos, rm, pm)
        prior = (q - qp) / w.prior_std if math.isfinite(w.prior_std) else ca.SX.zeros(7)
        res = ca.vertcat(e[:3] / w.position_std, e[3:] / w.orientation_std, prior)
        # Violation of the band [h_lo, h_hi] (h_lo = h_hi: the equality).
        hq = self.sym.elbow_height_expr
        con = ca.fmax(hq - h_hi, 0) + ca.fmin(hq - h_lo, 0)
        par = ca.vertcat(pm, ca.vec(rm), h_lo, h_hi, qp, ca.SX.sym("h_m"))
        lam = ca.SX.sym("lambda")
        f = 0.5 * ca.dot(res, res)
        jac = ca.jacobian(res, q)
        hess_l = ca.hessian(f, q)[0] + lam * ca.hessian(con, q)[0]
        # What one solver iteration needs at its point: cost, gradient,
        # Hessian of the Lagrangian f + λc, diag(JᵀJ) (scale of the damping),
        # height error and its gradient (inlined into the iteration function).
        step = ca.Function(
            "refine_step",
            [q, ca.vertcat(par, lam)],
            [ca.densify(x) for x in (f, ca.gradient(f, q), ca.vec(hess_l), ca.sum1(jac * jac).T, con, ca.gradient(con, q), ca.gradient(hq, q), hq)],
            ["q", "p"],
            ["f", "g", "H", "D", "c", "a", "ah", "h"],
        )
        self._height = ca.Function("height_error", [q, par], [ca.densify(con)], ["q", "p"], ["c"])
        self._fc = ca.Function("cost_height", [q, par], [f, con], ["q", "p"], ["f", "c"])
        one = self._compile(sqp.iteration_function(step, self._height, self._fc, self.lower, self.upper, N_PAR, (PAR_H_LO, PAR_H_HI)), jit)
        # Hand-pose error, height error and cost (without the height) in one function.
        self._err = self._compile(
            ca.Function("hand_error", [q, par], [ca.densify(e), ca.densify(con), ca.densify(f)], ["q", "p"], ["e", "c", "f"]), jit
        )
        self._iterate = sqp.chain(one, sqp.CHAIN)
        self._iterate_first = sqp.chain(one, sqp.CHAIN, self._err)
        self._evaluators: dict[tuple[str, int], sqp.Evaluator] = {}
        self.h_min, self.h_max = self._height_range()

    # ------------------------------------------------------------- helpers
    @staticmethod
    def _compile(fun: ca.Function, jit: bool | None) -> ca.Function:
        """``fun`` compiled by CasADi's JIT (:func:`armik_pin.solvers.jit.compile_function`)."""
        return compile_function(fun, jit, "the refinement function")[0]

    def _evaluator(self, which: str, n: int) -> sqp.Evaluator:
        key = (which, n)
        if key not in self._evaluators:
            if len(self._evaluators) > 24:
                self._evaluators = {k: v for k, v in self._evaluators.items() if k[1] == 1}
            fun = {"err": self._err, "iterate": self._iterate, "first": self._iterate_first}[which]
            self._evaluators[key] = sqp.Evaluator(fun, n)
        return self._evaluators[key]

    def _height_range(self) -> tuple[float, float]:
        """Elbow heights reachable inside the limits: dense grid over the joints moving the elbow, then polish."""
        nshoulder = 3  # the elbow point is fixed in the joint-3 frame
        grid = np.meshgrid(*[np.linspace(self.lower[i], self.upper[i], 21) for i in range(nshoulder)], indexing="ij")
        qs = np.zeros((grid[0].size, 7))
        for i in range(nshoulder):
            qs[:, i] = grid[i].ravel()
        qs[:, nshoulder:] = np.clip(0.0, self.lower[nshoulder:], self.upper[nshoulder:])
        height = ca.Function("h", [self.sym.q], [self.sym.elbow_height_expr])
        grad = ca.Function("dh", [self.sym.q], [ca.gradient(self.sym.elbow_height_expr, self.sym.q)])
        hs = np.asarray(height.map(qs.shape[0])(qs.T)).ravel()
        bounds = list(zip(self.lower[:nshoulder], self.upper[:nshoulder]))
        extremes = []
        for sign in (1.0, -1.0):
            q0 = qs[int(np.argmin(sign * hs))]

            def fun(x, sign=sign, q0=q0):
                full = q0.copy()
                full[:nshoulder] = x
                return sign * float(height(full)), sign * np.asarray(grad(full)).ravel()[:nshoulder]

            sol = minimize(fun, q0[:nshoulder], jac=True, method="L-BFGS-B", bounds=bounds, options={"ftol": 1e-15, "gtol": 1e-12})
            # The polished value, or the grid's when the polish did not improve it.
            extremes.append(sign * min(float(sol.fun), float(np.min(sign * hs))))
        return extremes[0], extremes[1]

    @staticmethod
    def _params(hand_position: np.ndarray, hand_rotation: np.ndarray, height: np.ndarray, q_prev: np.ndarray,
                upper: np.ndarray | None = None, target: np.ndarray | None = None) -> np.ndarray:
        """Parameter rows; ``height`` is the band's lower edge, ``upper`` its
        upper one, ``target`` the equality of the first stage (defaults: ``height``)."""
        n = hand_position.shape[0]
        par = np.empty((n, N_PAR))
        par[:, PAR_POSITION] = hand_position
        # vec() of CasADi is column-major: R[:, 0], R[:, 1], R[:, 2].
        par[:, PAR_ROTATION] = hand_rotation.transpose(0, 2, 1).reshape(n, 9)
        par[:, PAR_H_LO] = height
        par[:, PAR_H_HI] = height if upper is None else upper
        par[:, PAR_PREVIOUS] = q_prev
        par[:, PAR_TARGET] = height if target is None else target
        return par

    def errors(self, q: npt.ArrayLike, hand_position: npt.ArrayLike, hand_rotation: npt.ArrayLike, height: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Hand-pose and height errors of configurations.

        Args:
            q: Joint angles [rad], (N, 7).
            hand_position: Measured hand positions in the base frame [m], (N, 3).
            hand_rotation: Measured hand rotations base←hand, (N, 3, 3).
            height: Measured elbow heights above the shoulder along ``up`` [m], (N,).

        Returns:
            ``(e, c)``: (N, 6) position error [m] and rotation log map [rad];
            (N,) height error [m].
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = q.shape[0]
        par = self._params(
            np.asarray(hand_position, dtype=float).reshape(n, 3),
            np.asarray(hand_rotation, dtype=float).reshape(n, 3, 3),
            np.asarray(height, dtype=float).reshape(n),
            np.zeros((n, 7)),
        )
        e, c, _ = self._evaluator("err", n)(q, par)
        return e.copy(), c[:, 0].copy()

    def cost(
        self,
        q: npt.ArrayLike,
        hand_position: npt.ArrayLike,
        hand_rotation: npt.ArrayLike,
        q_prev: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """Objective without the height term: weighted hand-pose residual plus the prior term.

        Args:
            q: Joint angles [rad], (N, 7).
            hand_position: Measured hand positions [m], (N, 3).
            hand_rotation: Measured rotations base←hand, (N, 3, 3).
            q_prev: Previous solutions [rad], (N, 7); ``None``: no prior term.

        Returns:
            ``½‖r‖²`` per configuration, (N,) [1].
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        e, _ = self.errors(q, hand_position, hand_rotation, np.zeros(q.shape[0]))
        w = self.weights
        val = 0.5 * (np.sum((e[:, :3] / w.position_std) ** 2, axis=1) + np.sum((e[:, 3:] / w.orientation_std) ** 2, axis=1))
        if q_prev is not None and math.isfinite(w.prior_std):
            val += 0.5 * np.sum(((q - np.asarray(q_prev, dtype=float)) / w.prior_std) ** 2, axis=1)
        return val

    # --------------------------------------------------------------- solver
    def solve(
        self,
        seed: npt.ArrayLike,
        hand_position: npt.ArrayLike,
        hand_rotation: npt.ArrayLike,
        height: npt.ArrayLike,
        q_prev: npt.ArrayLike | None = None,
        alternative: npt.ArrayLike | None = None,
        warm: npt.ArrayLike | None = None,
    ) -> RefineResult:
        """Solve N refinement problems together (vectorised).

        Args:
            seed: Starting configurations [rad], (N, 7) (projected into the limits).
            hand_position: Measured hand positions in the base frame [m], (N, 3).
            hand_rotation: Measured rotations base←hand, (N, 3, 3).
            height: Measured elbow heights above the shoulder along ``up`` [m], (N,).
            q_prev: Previous solutions [rad], (N, 7) (``None``: the seeds).
            alternative: Second starting configurations [rad], (N, 7) (e.g.
                the previous solutions); per sample, the start with the
                lower merit is used.
            warm: Solver state of a previous, similar solve
                (``RefineResult.warm``, (N, 4)), e.g. the previous sample's;
                a row :data:`~armik_pin.solvers.refine.sqp.COLD_START` (and the default) starts cold.

        Returns:
            The solutions, inside the limits.

        Raises:
            InputError: Shapes do not match or values are not finite.
            SolverError: The CasADi evaluation failed.
        """
        seed = _rows(seed, None, 7, "seed")
        n = seed.shape[0]
        pos = _rows(hand_position, n, 3, "hand_position")
        rot = _rows(hand_rotation, n, 9, "hand_rotation").reshape(n, 3, 3)
        h_meas = _rows(height, n, 1, "height")[:, 0]
        prev = seed if q_prev is None else _rows(q_prev, n, 7, "q_prev")
        if not math.isfinite(float(seed.sum() + pos.sum() + rot.sum() + h_meas.sum() + prev.sum())):
            for name, arr in (("seed", seed), ("hand_position", pos), ("hand_rotation", rot), ("height", h_meas), ("q_prev", prev)):
                if not np.all(np.isfinite(arr)):
                    raise InputError(f"{name} is not finite; missing samples must be removed before solve()")
        par = self.parameters(pos, rot, h_meas, prev)
        alt = None
        if alternative is not None:
            alt = _rows(alternative, n, 7, "alternative")
            if not np.all(np.isfinite(alt)):
                raise InputError("alternative is not finite")
        q, iters, converged, state = self.solve_parameters(seed, alt, par, None if warm is None else _rows(warm, n, 4, "warm"))
        e, c = self.errors(q, pos, rot, h_meas)
        margin = self._margin()
        b = self.height_band
        slack = (h_meas + b < self.h_min + margin) | (h_meas - b > self.h_max - margin)
        return RefineResult(q=q, hand_residual=e, height_residual=c, slack=slack, iterations=iters, converged=converged, multiplier=state[:, sqp.MULTIPLIER].copy(), warm=state[:, sqp.WARM].copy())

    def _margin(self) -> float:
        return min(_SLACK_MARGIN, 0.25 * self.height_tol)

    def height_target(self, height: npt.ArrayLike) -> np.ndarray:
        """The elbow heights the solver imposes [m]: the measured ones where reachable.

        The reachable height nearest the measurement: the smallest slack,
        i.e. the limit of an infinitely heavy slack weight — a hair
        (1e-7 m) inside the extremes, where the height's gradient vanishes
        and the equality would lose its regularity.
        """
        margin = self._margin()
        return np.clip(np.asarray(height, dtype=float), self.h_min + margin, self.h_max - margin)

    def height_limits(self, height: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The band ``[h_m − b, h_m + b]`` the solver imposes [m], within the reachable heights.

        Both edges are clipped like :meth:`height_target`: a band entirely
        outside the reachable heights becomes the nearest reachable height.
        """
        h = np.asarray(height, dtype=float)
        return self.height_target(h - self.height_band), self.height_target(h + self.height_band)

    def parameters(self, pos: np.ndarray, rot: np.ndarray, h_meas: np.ndarray, prev: np.ndarray) -> np.ndarray:
        """Parameter rows of the solver for validated inputs, (N, :data:`N_PAR`).

        Args:
            pos: Measured hand positions in the base frame [m], (N, 3).
            rot: Measured rotations base←hand, (N, 3, 3).
            h_meas: Measured elbow heights [m], (N,).
            prev: Previous solutions [rad], (N, 7).
        """
        lo, hi = self.height_limits(h_meas)
        return self._params(pos, rot, lo, prev, hi, self.height_target(h_meas))

    def solve_parameters(self, seed: np.ndarray, alternative: np.ndarray | None, par: np.ndarray, warm: np.ndarray | None):
        """Solve from the better (lower merit) of two starts; inputs already validated (:meth:`parameters`).

        With a band (``lo < hi`` in ``par``) the problem is solved in two
        stages: first the exact equality at the measured height (the paper's
        problem, the band's centre), then the band from that solution. The
        second stage starts feasible, and every accepted step lowers the
        exact-penalty merit, so the band's solution costs at most the
        equality's (a band solved from the seed alone can end in a worse
        basin of this non-convex problem).
        """
        start = np.clip(seed, self.lower, self.upper)
        alt = start if alternative is None else np.clip(alternative, self.lower, self.upper)
        lo, hi = par[:, PAR_H_LO], par[:, PAR_H_HI]
        if not np.any(hi > lo):
            return self._iterate_all(start, alt, par, warm)
        fixed = par.copy()
        fixed[:, PAR_H_LO] = fixed[:, PAR_H_HI] = par[:, PAR_TARGET]
        q1, it1, _, state1 = self._iterate_all(start, alt, fixed, warm)
        q2, it2, conv2, state2 = self._iterate_all(q1.copy(), q1.copy(), par, None)  # cold: its multiplier is not the band's
        return q2, it1 + it2, conv2, state2

    def _iterate_all(self, q: np.ndarray, alt: np.ndarray, par: np.ndarray, warm: np.ndarray | None):
        """The SQP on every sample until each has converged (:func:`~armik_pin.solvers.refine.sqp.run_iterations`)."""
        state = sqp.start_state(q.shape[0], self.weights.position_std, warm)
        return sqp.run_iterations(self._evaluator, q, alt, par, state, self.max_iter)


def pose_height_errors(arm: ArmModel, q: np.ndarray, pos: np.ndarray, rot: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand-pose and height errors of configurations by Pinocchio forward kinematics.

    The same quantities as :meth:`RefinementProblem.errors` (which evaluates
    the CasADi expressions): ``[p(q) − p_m; log3(R_mᵀ R(q))]`` (N, 6) [m,
    rad] and ``up · (elbow(q) − shoulder) − h`` (N,) [m].
    """
    n = q.shape[0]
    e = np.empty((n, 6))
    c = np.empty(n)
    model, data = arm.model, arm.model.createData()
    fid, upper = arm.hand_frame_id, arm.joint_ids[2]
    elbow_local, up, shoulder = arm.elbow_in_upper_arm, arm.up, arm.shoulder_position
    for k in range(n):
        pin.forwardKinematics(model, data, q[k])
        m = pin.updateFramePlacement(model, data, fid)
        e[k, :3] = m.translation - pos[k]
        e[k, 3:] = pin.log3(rot[k].T @ m.rotation)
        c[k] = float(up @ (data.oMi[upper].act(elbow_local) - shoulder)) - h[k]
    return e, c

