"""Method ``refined``: the closed-form solution refined by constrained least squares.

The closed form (:mod:`armik_pin.solvers.closed_form.analytic`) meets the measured hand
pose and elbow height exactly, but its configuration can violate the joint
limits (noise, a wrong branch, a subject outside the model's range) and it
has no exact answer when the measurements contradict each other (hand out
of reach, a height no elbow can have). This module solves, per sample,

    minimise    ½ ‖(p(q) − p_m) / σ_p‖² + ½ ‖log(R_mᵀ R(q)) / σ_R‖² + ½ ‖(q − q_prev) / σ_q‖²
    subject to  lower ≤ q ≤ upper                                   (hard)
                |up · (elbow(q) − shoulder) − h_m| ≤ b              (elbow height band)

with the hand pose ``(p, R)`` of the model in the base frame, the measured
pose ``(p_m, R_m)``, the measured elbow height ``h_m`` [m] above the shoulder
along ``arm.up``, the previous sample's solution ``q_prev`` and the standard
deviations ``σ_p`` [m] and ``σ_R`` [rad] of the hand-pose measurement noise
model (:class:`armik_pin.model.noise.PoseNoise`, default
:data:`~armik_pin.model.noise.ROBOT_ENCODERS`); ``σ_q`` [rad] is large (1 rad), so
the term toward the previous solution only decides where the hand pose does
not (singular wrist or shoulder at a limit).

Elbow height. The measured height is an accelerometer estimate with the
noise of the sensor model, far less precise than the hand pose (ADXL202:
σ_h ≈ 5 mm against 0.03 mm for robot encoders): it is enforced as a band
``|h(q) − h_m| ≤ b`` of half-width ``b = 3 σ_h`` (:func:`height_band_std`,
from the accelerometer noise model including its calibration errors;
``height_band=0`` makes it the exact equality of the paper). Inside the band
the hand pose (and the prior) decide; the band's constraint is written as
the equality ``c(q) = max(h − h_m − b, 0) + min(h − h_m + b, 0) = 0`` on its
violation (zero with a zero gradient inside the band), which the solver
below treats as it treats the equality: active only where the band binds.
Within the box of the limits the reachable elbow heights form
an interval ``[h_min, h_max]`` (computed once per model: the height is
continuous on a connected box). Where the band meets it the constraint is
exact (met to ~1e-16 m; checked against ``height_tol``, 1e-6 m). Outside it the
height cannot be met together with the limits: the slack ``s = h(q) − h_m``
is then the smallest possible — the limit of an infinitely heavy slack
weight, a lexicographic priority of the height over the hand pose — i.e.
the target becomes the nearest reachable height (1e-7 m inside it, where the
equality stays regular), and the status is ``"height_slack"``.

Solver (one CasADi function per iteration, see :meth:`RefinementProblem._iteration`).
A damped SQP with the exact Hessian of the Lagrangian (the Gauss–Newton
``JᵀJ`` alone converges only linearly here: along the elbow's swivel the
hand pose has no curvature and the curvature of the height constraint,
``λ∇²c``, and the residual's own second derivatives decide), the joint
limits as an active set (primal–dual passes over 8×8 KKT solves, so every
iterate is inside the limits), a second-order correction of the height and
an exact-penalty merit with Levenberg damping. One iteration for one sample
is an expanded ``SX`` function (compiled by CasADi's JIT when a C compiler
is found); three of them are chained per call, which is made zero-copy
through ``Function.buffer()`` — mapped over all the samples being solved
(``Function.map``) in batch mode. Its costs and
those of the alternatives (IPOPT; ``sqpmethod`` with ``qrqp``; the same
algorithm in numpy) are in ``benchmarks/bench_refine.py``.

Seed. The closed-form solution projected into the limits or the previous
sample's solution, whichever has the lower merit; the multiplier of the
height, the merit's penalty and the damping start from the previous solve's. In batch mode runs of consecutive
samples that need a solve are processed like the streaming estimator (the
j-th sample of every run together), so both give the same numbers. When the
closed-form solution is inside the limits and consistent (hand pose met to
``consistent_tol``, height inside the band), it is the exact minimiser and
is returned unchanged — without building or running the solver (Pinocchio
forward kinematics only).

Per-sample status (``Estimate.status``):

* ``"ok"`` — limits respected, height inside the band (to ``height_tol``);
* ``"height_slack"`` — no height of the band can be met within the joint
  limits; the nearest height is used (``extra["height_residual"]`` says by how much);
* ``"reach_clamped"`` — the measured hand position is out of the arm's reach
  (from the closed form); the refined hand is as near as the limits allow;
* ``"swivel_unobservable"``, ``"euler_singular"`` — passed on from the
  closed form when its seed is returned unchanged;
* ``"missing"`` — no measurement: NaN angles.

``Estimate.extra``: ``"seed"`` (N, 7) the closed-form angles [rad];
``"hand_residual"`` (N, 6) position [m] and rotation log map [rad] of the
refined hand pose against the measured one; ``"height_residual"`` (N,) [m]
``h(q) − h_m`` (up to the band ``b`` for an ``"ok"`` sample); ``"height_band"``
(0-d) ``b`` [m];
``"iterations"`` (N,); ``"refined"`` (N,) bool, whether a solve was needed;
``"converged"`` (N,) bool, whether the solve met its stopping test (a solve
that stops at the iteration limit still returns its best configuration,
inside the limits).
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass

import casadi as ca
import numpy as np
import numpy.typing as npt

from ...result import Estimate
from ...solvers.options import option_names
from ...exceptions import InputError, SolverError
from ...model.arm import ArmModel
from ...io.recording import Recording
from ..jit import compile_function
from .symbolic import SymbolicArm, se3_residual

#: Height error [m] that weighs as much as one unit of cost when ranking two
#: starting configurations (the height has priority).
_RANK_HEIGHT_STD = 1e-10

#: Distance [m] inside the reachable heights at which an unreachable height is targeted.
_SLACK_MARGIN = 1e-7

#: Primal–dual active-set passes of the quadratic step (each adds or releases limits).
_QP_PASSES = 4

#: Warm-start row of a cold start: multiplier, penalty, damping, damping floor.
COLD_START = np.array([0.0, 0.0, 1e-8, 1e-12])

#: Solver iterations per call of the compiled iteration function.
_CHAIN = 3

#: Default tolerance [m] on the elbow height: worse is reported as ``"height_slack"``.
HEIGHT_TOL = 1e-6

#: A seed meeting the hand pose and height to this ([m] and [rad]) and inside
#: the limits is consistent: it is the solution.
CONSISTENT_TOL = 1e-9

#: Smallest standard deviations used as weights [m], [rad] (noise-free presets).
_MIN_STD = 1e-7

#: Size of the parameter vector of one sample: p_m (3), vec(R_m) (9), band
#: lower and upper height (2), q_prev (7), the measured height (1, the
#: first stage's equality target; unused by the functions).
_NP = 22

#: Distance [m] from an edge of the height band at which it counts as active.
_EDGE_TOL = 1e-9

#: Half-width of the height band in standard deviations of the measured height.
HEIGHT_BAND_SIGMAS = 3.0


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
    from ..closed_form.height import height_noise_gain
    from ..filters.kalman import SensorNoise

    sigma_f = SensorNoise.from_models(accel_noise).accel_std
    return float(arm.upper_arm_length / float(np.linalg.norm(arm.gravity)) * height_noise_gain(arm) * sigma_f)


def _band(arm: ArmModel, accel_noise, height_band) -> float:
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
            from ...model.noise import ROBOT_ENCODERS

            pose_noise = ROBOT_ENCODERS
        elif isinstance(pose_noise, str):
            from ...model.noise import as_pose_noise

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


class _Evaluator:
    """Zero-copy evaluation of a CasADi function (optionally mapped over N samples).

    Inputs and outputs are preallocated numpy arrays bound once to the
    function's buffer; :meth:`__call__` copies the inputs in and triggers
    the evaluation.
    """

    def __init__(self, fun: ca.Function, n: int) -> None:
        self.fun = fun if n == 1 else fun.map(n, "serial")
        self.n = n
        self.inputs = [np.zeros((n,) + (fun.size1_in(i) * fun.size2_in(i),)) for i in range(fun.n_in())]
        self.outputs = [np.zeros((n,) + (fun.size1_out(i) * fun.size2_out(i),)) for i in range(fun.n_out())]
        self._buf, self._trigger = self.fun.buffer()
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self.outputs):
            self._buf.set_res(i, memoryview(a))

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for dst, src in zip(self.inputs, args):
            dst[...] = src.reshape(dst.shape)
        self._trigger()
        if self._buf.ret() != 0:
            raise SolverError(
                "evaluation of the refinement residual failed", solver="casadi", backend_message=f"{self.fun.name()} returned {self._buf.ret()}"
            )
        return self.outputs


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
        self.height_band = _band(arm, None, height_band)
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
        one = self._compile(self._iteration(step, par.shape[0]), jit)
        # Hand-pose error, height error and cost (without the height) in one function.
        self._err = self._compile(
            ca.Function("hand_error", [q, par], [ca.densify(e), ca.densify(con), ca.densify(f)], ["q", "p"], ["e", "c", "f"]), jit
        )
        self._iterate = self._chain(one, _CHAIN)
        self._iterate_first = self._chain(one, _CHAIN, self._err)
        self._evaluators: dict[tuple[str, int], _Evaluator] = {}
        self.h_min, self.h_max = self._height_range()

    # ------------------------------------------------------------- helpers
    @staticmethod
    def _compile(fun: ca.Function, jit: bool | None) -> ca.Function:
        """``fun`` compiled by CasADi's JIT (:func:`armik_pin.solvers.jit.compile_function`)."""
        return compile_function(fun, jit, "the refinement function")[0]

    @staticmethod
    def _chain(one: ca.Function, k: int, err: ca.Function | None = None) -> ca.Function:
        """``k`` iterations in one call (an MX function calling ``one`` k times).

        Same inputs and outputs as ``one``; info = (done, converged,
        iterations done): one Python call per ``k`` iterations. With
        ``err`` (the hand/height error function) there is a second start
        ``q_alt`` after ``q``; the iterations begin at the one of lower merit
        ``f + |c| / 1e-10 m`` (the height first).
        """
        q0 = ca.MX.sym("q", one.size1_in(0))
        s0 = ca.MX.sym("state", one.size1_in(1))
        par = ca.MX.sym("p", one.size1_in(2))
        inputs, names = [q0, s0, par], ["q", "state", "p"]
        q, state = q0, s0
        if err is not None:
            q_alt = ca.MX.sym("q_alt", one.size1_in(0))
            _, c0, f0 = err(q0, par)
            _, c1, f1 = err(q_alt, par)
            q = ca.if_else(f1 + ca.fabs(c1) / _RANK_HEIGHT_STD < f0 + ca.fabs(c0) / _RANK_HEIGHT_STD, q_alt, q0)
            inputs, names = [q0, q_alt, s0, par], ["q", "q_alt", "state", "p"]
        conv = ca.MX(0)
        count = ca.MX(0)
        for _ in range(k):
            q, state_new, info = one(q, state, par)
            conv = ca.if_else(state[4] > 0, info[1], conv)
            count = count + info[2]
            state = state_new
        info = ca.vertcat(1 - state[4], conv, count)
        return ca.Function("refine_iterations", inputs, [q, state, info], names, ["q_new", "state_new", "info"])

    def _evaluator(self, which: str, n: int) -> _Evaluator:
        key = (which, n)
        if key not in self._evaluators:
            if len(self._evaluators) > 24:
                self._evaluators = {k: v for k, v in self._evaluators.items() if k[1] == 1}
            fun = {"err": self._err, "iterate": self._iterate, "first": self._iterate_first}[which]
            self._evaluators[key] = _Evaluator(fun, n)
        return self._evaluators[key]

    def _height_range(self) -> tuple[float, float]:
        """Elbow heights reachable inside the limits: dense grid over the joints moving the elbow, then polish."""
        from scipy.optimize import minimize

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
    def _params(
        hand_position: np.ndarray,
        hand_rotation: np.ndarray,
        height: np.ndarray,
        q_prev: np.ndarray,
        upper: np.ndarray | None = None,
        target: np.ndarray | None = None,
    ) -> np.ndarray:
        """Parameter rows; ``height`` is the band's lower edge, ``upper`` its
        upper one, ``target`` the equality of the first stage (defaults: ``height``)."""
        n = hand_position.shape[0]
        par = np.empty((n, _NP))
        par[:, 0:3] = hand_position
        # vec() of CasADi is column-major: R[:, 0], R[:, 1], R[:, 2].
        par[:, 3:12] = hand_rotation.transpose(0, 2, 1).reshape(n, 9)
        par[:, 12] = height
        par[:, 13] = height if upper is None else upper
        par[:, 14:21] = q_prev
        par[:, 21] = height if target is None else target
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
                a row :data:`COLD_START` (and the default) starts cold.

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
        par = self._prepare(pos, rot, h_meas, prev)
        alt = None
        if alternative is not None:
            alt = _rows(alternative, n, 7, "alternative")
            if not np.all(np.isfinite(alt)):
                raise InputError("alternative is not finite")
        q, iters, converged, state = self._solve_core(seed, alt, par, None if warm is None else _rows(warm, n, 4, "warm"))
        e, c = self.errors(q, pos, rot, h_meas)
        margin = self._margin()
        b = self.height_band
        slack = (h_meas + b < self.h_min + margin) | (h_meas - b > self.h_max - margin)
        return RefineResult(q=q, hand_residual=e, height_residual=c, slack=slack, iterations=iters, converged=converged, multiplier=state[:, 0].copy(), warm=state[:, [0, 1, 2, 5]].copy())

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

    def _prepare(self, pos: np.ndarray, rot: np.ndarray, h_meas: np.ndarray, prev: np.ndarray) -> np.ndarray:
        """Parameter rows of the solver for validated inputs."""
        lo, hi = self.height_limits(h_meas)
        return self._params(pos, rot, lo, prev, hi, self.height_target(h_meas))

    def _solve_core(self, seed: np.ndarray, alternative: np.ndarray | None, par: np.ndarray, warm: np.ndarray | None):
        """Solve from the better (lower merit) of two starts; inputs already validated.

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
        lo, hi = par[:, 12], par[:, 13]
        if not np.any(hi > lo):
            return self._lm(start, alt, par, warm)
        fixed = par.copy()
        fixed[:, 12] = fixed[:, 13] = par[:, 21]
        q1, it1, _, state1 = self._lm(start, alt, fixed, warm)
        q2, it2, conv2, state2 = self._lm(q1.copy(), q1.copy(), par, None)  # cold: its multiplier is not the band's
        return q2, it1 + it2, conv2, state2

    def _iteration(self, step: ca.Function, npar: int) -> ca.Function:
        """One solver iteration for one sample as an expanded SX function.

        Inputs: ``q`` (7) inside the limits, ``state`` = (λ, ν, μ, growth,
        active, floor of μ), ``p`` the sample's parameters. Outputs: the new ``q`` and
        ``state`` and ``info`` = (done, converged, 1 if it iterated): the
        stopping test. A sample whose ``active`` entry is 0 passes through
        unchanged, so several iterations can be chained in one call.

        The iteration of a damped SQP with the exact Hessian of the
        Lagrangian and the joint limits as an active set:

        1. ``f, g, H = ∇²f + λ∇²c, D = diag(JᵀJ), c, a`` at ``q``;
        2. the step ``d`` of ``min ½ dᵀ(H + μD)d + gᵀd`` s.t. ``aᵀd = −c``
           and the limits, by :data:`_QP_PASSES` primal–dual active-set
           passes (each an 8×8 KKT solve; joints at a limit whose
           multiplier has the wrong sign are released, free joints that
           would cross a limit are held at it);
        3. projection of ``q + d`` into the limits, then a second-order
           correction of the height in the metric of the QP,
           ``δ = −c(q+d) K⁻¹a / (aᵀK⁻¹a)`` (the cheapest pose change that
           restores it);
        4. acceptance when the exact-penalty merit ``f + ν|c|``
           (``ν ≥ 2|λ|``) decreases, and Nielsen's update of ``μ`` from the
           ratio of actual to predicted decrease. An indefinite ``H`` gives
           rejected steps until ``μD`` dominates it.
        """
        lo = ca.DM(self.lower)
        hi = ca.DM(self.upper)
        q = ca.SX.sym("q", 7)
        state = ca.SX.sym("state", 6)
        par = ca.SX.sym("p", npar)
        lam, nu, mu, grow, active, mu_floor = (state[i] for i in range(6))
        f, g, hess, dsc, c, a, ah, hq = step(q, ca.vertcat(par, lam))
        hess = ca.reshape(hess, 7, 7)
        floor = 1e-10 * (1.0 + ca.mmax(dsc))
        hd = hess + (mu * ca.mmax(dsc) + floor) * ca.SX.eye(7)
        eye = ca.SX.eye(7)
        # Symmetric diagonal scaling (equilibration) of the KKT matrix: the
        # hand weights make H ~1e9 while a ~0.3 m/rad.
        sc = 1 / ca.sqrt(ca.fmax(ca.diag(hd), floor))

        def qp(a):
            held = ca.logic_or(ca.logic_and(q <= lo, g > 0), ca.logic_and(q >= hi, g < 0))
            fix = ca.SX.zeros(7)
            for _pass in range(_QP_PASSES):
                free = 1 - held
                af = free * a * sc
                t = 1 / ca.fmax(ca.norm_2(af), 1e-12)
                kkt = ca.SX.zeros(8, 8)
                kkt[:7, :7] = ca.diag(held) @ eye + ca.diag(free) @ (ca.diag(sc) @ hd @ ca.diag(sc))
                kkt[:7, 7] = af * t
                kkt[7, :7] = (af * t).T
                kkt[7, 7] = -1e-20 * t * t
                rhs = ca.vertcat(held * fix / sc - free * sc * g, t * (-c - ca.dot(held * a, fix)))
                sol = ca.solve(kkt, rhs)
                d, lam_new = sol[:7] * sc, sol[7] * t
                used = held
                z = g + hd @ d + a * lam_new
                release = ca.logic_and(held, ca.logic_or(ca.logic_and(q + fix <= lo, z < 0), ca.logic_and(q + fix >= hi, z > 0)))
                new_lo = ca.logic_and(1 - held, q + d < lo)
                new_hi = ca.logic_and(1 - held, q + d > hi)
                keep = ca.logic_and(held, 1 - release)
                fix = new_lo * (lo - q) + new_hi * (hi - q) + keep * fix
                held = ca.logic_or(keep, ca.logic_or(new_lo, new_hi))
            # No joint free in the last solve moves the elbow: no multiplier.
            a_f = a * (1 - used)
            return d, ca.if_else(ca.dot(a_f, a_f) > 1e-16, lam_new, 0)

        # The height band as an active set of one inequality: at an edge (or
        # beyond it) the height's gradient is active; on an edge a multiplier
        # of the wrong sign (pulling into the band) releases it. For the
        # equality (h_lo = h_hi) it is always active, as before.
        h_lo, h_hi = par[12], par[13]
        band_on = h_hi > h_lo
        at_top = hq >= h_hi - _EDGE_TOL
        at_bottom = hq <= h_lo + _EDGE_TOL
        a_edge = ah * ca.logic_or(ca.logic_or(at_top, at_bottom), 1 - band_on)
        d_a, lam_a = qp(a_edge)
        wrong = ca.logic_or(
            ca.logic_and(ca.logic_and(at_top, 1 - at_bottom), lam_a < 0),
            ca.logic_and(ca.logic_and(at_bottom, 1 - at_top), lam_a > 0),
        )
        free_band = ca.logic_and(ca.logic_and(band_on, wrong), ca.fabs(c) <= _EDGE_TOL)
        d_f, _ = qp(ca.SX.zeros(7))
        d = ca.if_else(free_band, d_f, d_a)
        lam_new = ca.if_else(free_band, 0, lam_a)
        a = ca.if_else(free_band, ca.SX.zeros(7), a_edge)
        q_t = ca.fmin(ca.fmax(q + d, lo), hi)
        dq0 = q_t - q
        c_t = self._height(q_t, par)
        free_t = 1 - ca.logic_or(q_t <= lo, q_t >= hi)
        # the height's own gradient (= a for the equality; inside the band a
        # is 0, yet a step that leaves the band must be brought back onto it)
        a_t = ah * free_t
        x = ca.solve(ca.diag(1 - free_t) @ eye + ca.diag(free_t) @ hd, a_t)
        ax = ca.dot(a_t, x)
        q_t = ca.fmin(ca.fmax(q_t - ca.if_else(ax > 0, c_t / ax, 0) * x, lo), hi)
        f_t, c_t = self._fc(q_t, par)
        nu_new = ca.fmax(nu, 2 * ca.fabs(lam_new))
        merit = f + nu_new * ca.fabs(c)
        merit_t = f_t + nu_new * ca.fabs(c_t)
        dq = q_t - q
        # Predicted decrease from the QP step (before the correction, which
        # only removes the height's second-order error).
        model = f + ca.dot(g, dq0) + 0.5 * ca.dot(dq0, hess @ dq0) + nu_new * ca.fabs(c + ca.dot(a, dq0))
        predicted = merit - model
        actual = merit - merit_t
        accept = ca.logic_and(actual > 0, active > 0)
        rho = actual / ca.if_else(predicted > 0, predicted, ca.inf)
        gain = ca.fmax(1.0 / 3.0, 1 - (2 * ca.fmin(ca.fmax(rho, 0), 1) - 1) ** 3)
        # A QP step that does not even predict a decrease means negative
        # curvature left in H + μD: μ was too small — remember it as a floor
        # (halved after each success) and grow fast.
        indefinite = predicted <= 0
        floor_new = ca.if_else(indefinite, ca.fmax(mu_floor, 2 * mu), ca.if_else(accept, ca.fmax(0.5 * mu_floor, 1e-12), mu_floor))
        mu_new = ca.if_else(accept, ca.fmax(mu * gain, floor_new), ca.if_else(indefinite, 10 * mu, mu * grow))
        mu_new = ca.fmin(ca.fmax(mu_new, 1e-12), 1e15)
        # Stopping test: nothing left to gain — the step, the achieved or the
        # predicted decrease is below the merit's rounding level (ν|c| at
        # ~1e-16 |c|) — with the height met, or the damping saturated.
        step_size = ca.mmax(ca.fabs(dq))
        c_new = ca.if_else(accept, c_t, c)
        level = 4e-15 * ca.fabs(merit) + 1e-16 * nu_new
        # (A predicted decrease well below zero is negative curvature, not convergence: μ grows.)
        flat = ca.logic_and(predicted <= level, predicted >= -level)
        tiny = ca.logic_or(ca.logic_or(step_size <= 1e-10, ca.logic_and(accept, actual <= level)), flat)
        stalled = mu_new >= 1e15
        done = ca.logic_or(ca.logic_or(ca.logic_and(tiny, ca.fabs(c_new) <= 1e-12), stalled), step_size <= 1e-14)
        converged = ca.logic_and(ca.logic_and(done, 1 - stalled), ca.fabs(c_new) <= 1e-9)
        on = active > 0
        new_state = ca.vertcat(
            ca.if_else(accept, lam_new, lam),
            ca.if_else(on, nu_new, nu),
            ca.if_else(on, mu_new, mu),
            ca.if_else(on, ca.if_else(accept, 2.0, 2.0 * grow), grow),
            ca.if_else(on, 1 - done, 0),
            ca.if_else(on, floor_new, mu_floor),
        )
        # (done, converged, iterations done) — an inactive sample passes through.
        info = ca.vertcat(ca.if_else(on, done, 1), ca.if_else(on, converged, 0), on)
        return ca.Function("refine_iteration", [q, state, par], [ca.if_else(accept, q_t, q), new_state, info], ["q", "state", "p"], ["q_new", "state_new", "info"])

    def _lm(self, q: np.ndarray, alt: np.ndarray, par: np.ndarray, warm: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Run :meth:`_iteration` on every sample until each has converged (batched, zero-copy).

        The first call starts each sample at the better of ``q`` and ``alt``.
        The samples still iterating are kept compacted (one mapped call per
        iteration for all of them) until the iteration's stopping test says
        done.
        """
        n = q.shape[0]
        # (λ, ν, μ, growth, active, floor of μ). ν: penalty of the height in
        # the merit [cost/m], from the first moment on at least the cost of
        # moving the hand by 1 m, so a step cannot trade the height for the
        # hand pose before λ is known.
        state = np.tile([0.0, 1.0 / self.weights.position_std**2, 1e-8, 2.0, 1.0, 1e-12], (n, 1))
        if warm is not None:
            # (rows of COLD_START are cold starts) multiplier, damping and its
            # floor; the penalty restarts from the multiplier, not from the
            # previous solve's (possibly inflated) penalty
            state[:, [0, 2, 5]] = np.clip(warm[:, [0, 2, 3]], [-np.inf, 1e-12, 1e-12], [np.inf, 1e12, 1e12])
            state[:, 1] = np.maximum(state[:, 1], 2.0 * np.abs(warm[:, 0]))
        converged = np.zeros(n, dtype=bool)
        idx = np.arange(n)
        qa, sa, pa = q.copy(), state.copy(), par
        ev = self._evaluator("iterate", n)
        count = np.zeros(n, dtype=int)
        for call in range(0, self.max_iter, _CHAIN):
            if call == 0:
                qn, sn, info = self._evaluator("first", n)(qa, alt, sa, pa)
            else:
                qn, sn, info = ev(qa, sa, pa)
            qa, sa = qn.copy(), sn.copy()
            count[idx] += info[:, 2].astype(int)
            done = info[:, 0] > 0
            if done.any():
                fin = idx[done]
                q[fin], state[fin] = qa[done], sa[done]
                converged[fin] = info[done, 1] > 0
                keep = ~done
                idx = idx[keep]
                if idx.size == 0:
                    break
                qa, sa, pa = qa[keep], sa[keep], pa[keep]
                ev = self._evaluator("iterate", idx.size)
        if idx.size:
            q[idx], state[idx] = qa, sa
        return q, count, converged, state


# ----------------------------------------------------------------- estimators
_PROBLEMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def problem_for(
    arm: ArmModel, pose_noise=None, prior_std: float = 1.0, height_tol: float = HEIGHT_TOL, max_iter: int = 50, height_band: float = 0.0
) -> RefinementProblem:
    """The :class:`RefinementProblem` of an arm and options, built once and cached per arm model."""
    import copy

    weights = RefineWeights.from_noise(pose_noise, prior_std)
    band = _band(arm, None, height_band)
    key = (weights, float(height_tol), int(max_iter))
    per_arm = _PROBLEMS.setdefault(arm, {})
    if key not in per_arm:
        per_arm[key] = RefinementProblem(arm, weights, height_tol=height_tol, max_iter=max_iter)
    if band == per_arm[key].height_band:
        return per_arm[key]
    # The band is a parameter of the compiled functions: share them.
    if key + (band,) not in per_arm:
        other = copy.copy(per_arm[key])
        other.height_band = band
        per_arm[key + (band,)] = other
    return per_arm[key + (band,)]


def _check_consistent_tol(consistent_tol) -> float:
    if not (isinstance(consistent_tol, (int, float)) and consistent_tol > 0):
        raise InputError(f"consistent_tol must be positive, got {consistent_tol!r}")
    return float(consistent_tol)


def pose_height_errors(arm: ArmModel, q: np.ndarray, pos: np.ndarray, rot: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand-pose and height errors of configurations by Pinocchio forward kinematics.

    The same quantities as :meth:`RefinementProblem.errors` (which evaluates
    the CasADi expressions): ``[p(q) − p_m; log3(R_mᵀ R(q))]`` (N, 6) [m,
    rad] and ``up · (elbow(q) − shoulder) − h`` (N,) [m].
    """
    import pinocchio as pin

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


def _consistent(arm: ArmModel, q: np.ndarray, pos: np.ndarray, rot: np.ndarray, h: np.ndarray, status: np.ndarray, tol: float, band: float) -> np.ndarray:
    """Whether closed-form configurations are inside the limits, meet the pose to ``tol`` and the height band.

    A closed-form ``"ok"`` sample meets pose and height by construction (to
    rounding, ~1e-15; checked by the analytic method's tests), so only the
    other statuses (e.g. ``"height_clamped"``: the nearest height the hand
    pose allows) are evaluated, with Pinocchio (no solver needed).
    """
    inside = arm.within_limits(q)
    ok = inside & (status == "ok")
    other = np.flatnonzero(inside & (status != "ok"))
    if other.size:
        e, c = pose_height_errors(arm, q[other], pos[other], rot[other], h[other])
        ok[other] = (np.abs(c) <= band + tol) & np.all(np.abs(e) <= tol, axis=1)
    return ok


def _refined_status(seed_status: np.ndarray, height_residual: np.ndarray, height_tol: float, band: float = 0.0) -> np.ndarray:
    """Status of refined samples: ``height_slack`` (outside the band), else ``reach_clamped`` from the seed, else ``ok``."""
    out = np.where(seed_status == "reach_clamped", "reach_clamped", "ok").astype(object)
    out[np.abs(height_residual) > band + height_tol] = "height_slack"
    return out


def estimate(
    arm: ArmModel,
    recording: Recording,
    initial: npt.ArrayLike | None = None,
    pose_noise=None,
    prior_std: float = 1.0,
    height_tol: float = HEIGHT_TOL,
    max_iter: int = 50,
    consistent_tol: float = CONSISTENT_TOL,
    problem: RefinementProblem | None = None,
    independent: bool = False,
    accel_noise=None,
    height_band: float | None = None,
) -> Estimate:
    """Refine the closed-form estimate of a whole recording (batch, vectorised).

    Args:
        arm: The arm model.
        recording: Hand poses (base frame) and accelerometer readings.
        initial: Optional configuration hint [rad]: (7,) for the first
            sample (branch choice of the closed form and the previous
            solution of the first sample) or (N, 7) per-sample hints (as in
            :func:`armik_pin.solvers.closed_form.analytic.estimate`).
        pose_noise: Hand-pose noise model (:class:`armik_pin.model.noise.PoseNoise`)
            giving the weights; ``None``: :data:`~armik_pin.model.noise.ROBOT_ENCODERS`.
        prior_std: Spread [rad] of the term toward the previous sample's solution.
        height_tol: Height error [m] above which a sample is ``"height_slack"``.
        max_iter: Solver iterations per sample at most.
        consistent_tol: Tolerance [m, rad] under which a closed-form
            configuration inside the limits is returned unchanged.
        problem: A prebuilt :class:`RefinementProblem` of ``arm`` (then
            ``pose_noise``, ``prior_std``, ``height_tol``, ``max_iter`` and
            the height band are its own).
        independent: Every sample on its own: the closed form without
            continuity (see the analytic method) and, as the previous
            solution, the sample's own hint (``initial[k]``, else its
            closed-form configuration) projected into the limits.
        accel_noise: Accelerometer noise model (or preset name) whose
            height noise σ_h sets the band (``None``: ADXL202).
        height_band: Half-width ``b`` [m] of the height band; ``None``:
            ``3 σ_h`` (:func:`height_band_std`); ``0``: the exact equality.

    Returns:
        The estimate (method ``"refined"``; see the module docstring for
        ``status`` and ``extra``).
    """
    from ..closed_form.batch import estimate as analytic_estimate

    t_start = time.perf_counter()
    tol = _check_consistent_tol(consistent_tol)
    if problem is not None:
        if problem.arm is not arm:
            raise InputError("problem was built for another arm model")
        band = problem.height_band
    else:
        band = _band(arm, accel_noise, height_band)
        RefineWeights.from_noise(pose_noise, prior_std)  # checks the options before any work

    def get_problem() -> RefinementProblem:
        # Built (and compiled) only when a sample needs a solve.
        return problem if problem is not None else problem_for(arm, pose_noise, prior_std, height_tol, max_iter, band)

    t_built = time.perf_counter()
    seed_est = analytic_estimate(arm, recording, initial=initial, independent=independent)
    t_seed = time.perf_counter()
    n = len(recording)
    q0 = np.asarray(seed_est.q, dtype=float)
    st0 = np.asarray(seed_est.status).astype(object)
    h = np.asarray(seed_est.elbow_height, dtype=float)
    pos = recording.hand_position
    rot = recording.hand_rotation()
    valid = (st0 != "missing") & np.all(np.isfinite(q0), axis=1) & np.isfinite(h) & ~recording.missing
    vi = np.flatnonzero(valid)
    q = np.full((n, 7), np.nan)
    status = np.where(valid, st0, "missing").astype(object)
    hand_res = np.full((n, 6), np.nan)
    height_res = np.full(n, np.nan)
    iterations = np.zeros(n, dtype=int)
    refined = np.zeros(n, dtype=bool)
    converged = np.ones(n, dtype=bool)
    if vi.size:
        ok = _consistent(arm, q0[vi], pos[vi], rot[vi], h[vi], st0[vi], tol, band)
        q[vi] = q0[vi]
        hand_res[vi], height_res[vi] = pose_height_errors(arm, q0[vi], pos[vi], rot[vi], h[vi])
        need = vi[~ok]
        refined[need] = True
        if need.size:
            t_solve = time.perf_counter()
            problem = get_problem()
            t_built += time.perf_counter() - t_solve
            init = None if initial is None else np.asarray(initial, dtype=float)
            first = np.clip(init if init is not None and init.ndim == 1 else q0[vi[0]], arm.lower, arm.upper)
            base = np.clip(q0, arm.lower, arm.upper)
            if independent or (init is not None and init.ndim == 2):
                # every sample on its own: one vectorised solve
                own = init[need] if init is not None and init.ndim == 2 else q0[need]
                waves = [(need, np.clip(own, arm.lower, arm.upper))]
            else:
                waves = None
            res_q = np.empty((n, 7))
            res_e = np.empty((n, 6))
            res_c = np.empty(n)
            res_it = np.zeros(n, dtype=int)
            res_conv = np.zeros(n, dtype=bool)
            warm_of = np.zeros((n, 4))
            par_all = np.zeros((n, _NP))

            def run(samples, prev, warm):
                par_all[samples] = problem._prepare(pos[samples], rot[samples], h[samples], prev)
                qs, its, conv, state = problem._solve_core(base[samples], prev, par_all[samples], warm)
                res_q[samples], res_it[samples], res_conv[samples] = qs, its, conv
                # a solve that did not converge passes no warm start on
                warm_of[samples] = np.where(conv[:, None], state[:, [0, 1, 2, 5]], COLD_START)
                q[samples] = qs

            if waves is not None:
                for samples, prev in waves:
                    run(samples, prev, None)
            else:
                # Runs of consecutive samples that need a solve are processed
                # like the streaming estimator: the j-th sample of every run
                # together, each continuing from its predecessor's solution
                # (start, previous-solution term and solver state) — the same
                # numbers as RefinedEstimator, vectorised over runs.
                order = np.searchsorted(vi, need)
                breaks = np.flatnonzero(np.diff(order) != 1) + 1
                runs = np.split(need, breaks)
                starts = np.array([r[0] for r in runs])
                lengths = np.array([len(r) for r in runs])
                first_pos = np.searchsorted(vi, starts)
                pred = np.where(first_pos > 0, vi[np.maximum(first_pos - 1, 0)], -1)
                runs_arr = np.full((len(runs), lengths.max()), -1)
                for i, r in enumerate(runs):
                    runs_arr[i, : len(r)] = r
                for j in range(lengths.max()):
                    live = lengths > j
                    samples = runs_arr[live, j]
                    if j == 0:
                        pj = pred[live]
                        prev = np.where((pj >= 0)[:, None], np.where(np.isfinite(q[np.maximum(pj, 0)]), q[np.maximum(pj, 0)], first), first)
                        warm = None
                    else:
                        before = runs_arr[live, j - 1]
                        prev, warm = q[before], warm_of[before]
                    run(samples, prev, warm)
            res_e[need], res_c[need] = problem.errors(res_q[need], pos[need], rot[need], h[need])
            hand_res[need], height_res[need] = res_e[need], res_c[need]
            iterations[need] = res_it[need]
            converged[need] = res_conv[need]
            status[need] = _refined_status(st0[need], res_c[need], problem.height_tol, band)
    t_end = time.perf_counter()
    return Estimate(
        t=recording.t.copy(),
        q=q,
        status=status.astype(str),
        joint_names=arm.joint_names,
        method="refined",
        elbow_height=h,
        timing={
            "total": t_end - t_start,
            "setup": t_built - t_start,
            "analytic": t_seed - t_built,
            "refine": t_end - t_seed,
            "per_sample": (t_end - t_built) / n,
            "n_refined": float(refined.sum()),
        },
        extra={
            "seed": q0,
            "hand_residual": hand_res,
            "height_residual": height_res,
            "iterations": iterations,
            "refined": refined,
            "converged": converged,
            "height_band": np.asarray(band),
        },
    )

#: Options of method ``refined``: the keyword arguments of :func:`estimate`.
ESTIMATE_OPTIONS = option_names(estimate, exclude=("arm", "recording", "initial"))


class RefinedEstimator:
    """Streaming refinement: the closed form, then the constrained least squares, per sample.

    Args:
        arm: The arm model.
        initial: Optional configuration hint [rad], (7,) (closed-form branch
            choice and previous solution of the first sample).
        pose_noise, prior_std, height_tol, max_iter, consistent_tol, accel_noise, height_band: As in
            :func:`estimate`.

    Attributes:
        problem: The :class:`RefinementProblem` (built once).
        last: The last :class:`RefineResult` of a sample that needed a solve.
    """

    def __init__(
        self,
        arm: ArmModel,
        initial: npt.ArrayLike | None = None,
        pose_noise=None,
        prior_std: float = 1.0,
        height_tol: float = HEIGHT_TOL,
        max_iter: int = 50,
        consistent_tol: float = CONSISTENT_TOL,
        accel_noise=None,
        height_band: float | None = None,
    ) -> None:
        from ..closed_form.streaming import AnalyticEstimator

        self.arm = arm
        self._tol = _check_consistent_tol(consistent_tol)
        self.height_band = _band(arm, accel_noise, height_band)
        self.problem = problem_for(arm, pose_noise, prior_std, height_tol, max_iter, self.height_band)
        # The Python kernels of the closed form (jit=False), as the batch's seed: the refinement amplifies
        # rounding of its seed by its conditioning (~4e6), so its stream equals its batch only on
        # bitwise-equal seeds (the compiled kernel agrees to ~1e-15); its steps cost milliseconds anyway.
        self._analytic = AnalyticEstimator(arm, initial=initial, jit=False)
        self._initial = None if initial is None else np.clip(arm.check_q(initial, "initial"), arm.lower, arm.upper)
        self.last: RefineResult | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the previous samples."""
        self._analytic.reset()
        self._prev = self._initial
        self._warm = None
        self.last = None

    def step(self, hand_pose, acc_a: npt.ArrayLike, acc_b: npt.ArrayLike) -> tuple[np.ndarray, str]:
        """Estimate one sample.

        Args:
            hand_pose: Hand pose in the base frame: a ``pinocchio.SE3`` or
                ``(position (3,) [m], quaternion (4,) x, y, z, w)``.
            acc_a: Specific force of accelerometer A in its frame [m/s²], (3,).
            acc_b: Specific force of accelerometer B in its frame [m/s²], (3,).

        Returns:
            (q [rad] (7,), status). A non-finite input gives NaN and ``"missing"``.
        """
        from ...inputs import hand_pose_floats

        q0, st = self._analytic.step(hand_pose, acc_a, acc_b)
        if st == "missing":
            return q0, st
        p, r = hand_pose_floats(hand_pose)
        pos = np.asarray(p, dtype=float).reshape(1, 3)
        rot = np.asarray(r, dtype=float).reshape(1, 3, 3)
        h = np.array([self._analytic.height])
        q0 = q0.reshape(1, 7)
        if (st == "ok" and self.arm.within_limits(q0[0])) or _consistent(self.arm, q0, pos, rot, h, np.array([st]), self._tol, self.height_band)[0]:
            self._prev = q0[0]
            self._warm = None  # a new run of solves starts cold (as in batch mode)
            return q0[0], st
        prev = self._prev if self._prev is not None else np.clip(q0[0], self.arm.lower, self.arm.upper)
        res = self.problem.solve(q0, pos, rot, h, q_prev=prev[None], alternative=prev[None], warm=self._warm)
        self.last = res
        self._prev = res.q[0]
        self._warm = res.warm if res.converged[0] else None
        if abs(float(res.height_residual[0])) > self.height_band + self.problem.height_tol:
            return res.q[0].copy(), "height_slack"
        return res.q[0].copy(), "reach_clamped" if st == "reach_clamped" else "ok"

