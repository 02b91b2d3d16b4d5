"""Method ``refined_window``: moving-horizon refinement of a whole recording.

The per-sample problem of :mod:`armik_pin.solvers.refine.problem` over a window of
``W`` consecutive samples solved as one sparse NLP (IPOPT, exact Hessian of
the expanded CasADi graph), with a smoothness term on the joint
accelerations:

    minimise   Σ_k  ½ ‖(p(q_k) − p_k) / σ_p‖² + ½ ‖log(R_kᵀ R(q_k)) / σ_R‖²
                  + ½ ((h(q_k) − h_k) / σ_h)²
             + Σ_k  ½ ‖q̈_k / σ_a‖²,     q̈_k the divided second difference of q
    subject to lower ≤ q_k ≤ upper.

Windows overlap by ``overlap`` samples on each side; each keeps its central
part. The windows start from the ``smoother`` estimate projected into the
limits (option ``guess``; ``refined`` is the fallback), the per-sample
``refined`` solution gives the statuses and heights.

The elbow height. Per sample, the height is an equality (the issue's
problem), which leaves the smoothness term nothing to act on but the very
precise hand pose: the height is by far the noisiest measurement (accelerometer
noise amplified by :func:`armik_pin.solvers.closed_form.analytic.height_noise_gain`).
So by default (``height="soft"``) it is a residual with its own standard
deviation ``σ_h = l_u / g · k · σ_acc`` (``k`` the noise gain,
``σ_acc = sqrt(white² + bias²)`` of the accelerometer noise model, default
:data:`~armik_pin.model.noise.ADXL202`). ``height="hard"`` keeps the per-sample
equality (target projected into the reachable heights, as in ``refined``).

Missing samples have no measurement residual: their angles are interpolated
by the smoothness term (status ``"missing"``, finite angles when the
window has valid samples).

Statuses: ``"missing"``, ``"height_slack"`` (measured height outside the
heights reachable within the limits), ``"reach_clamped"`` (from the closed
form), ``"ok"``. ``Estimate.extra``: ``"per_sample"`` (N, 7) the ``refined``
solution; ``"guess"`` (N, 7) the initial guess; ``"windows"`` the number of windows;
``"ipopt_status"`` (number of windows,) IPOPT's return status per window.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np
import numpy.typing as npt

from ...estimate import METHODS
from ...estimate import estimate as estimate_any
from ...result import Estimate
from ...solvers.options import option_names
from ...exceptions import InputError, SolverError
from ...model.arm import ArmModel
from ...model.noise import ADXL202, as_accelerometer_noise
from ...io.recording import Recording
from . import pointwise as refine
from .problem import RefinementProblem, elbow_height_std
from .symbolic import se3_residual

#: Default standard deviation of the joint accelerations [rad/s²] of the
#: smoothness term (rehabilitation movements: a few rad/s²; on the
#: simulator's tasks, seed 0, 3 rad/s² beat 10 and 20 by 2–6 %).
ACC_STD = 5.0

#: IPOPT return statuses that are results (the others raise SolverError).
_ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Maximum_Iterations_Exceeded")


def height_std(arm: ArmModel, accel_noise=None) -> float:
    """Standard deviation [m] of the elbow height measured by the two accelerometers.

    Args:
        arm: The arm model.
        accel_noise: An :class:`armik_pin.model.noise.AccelerometerNoise` (``None``:
            :data:`~armik_pin.model.noise.ADXL202`); its white noise and bias
            standard deviations per axis are combined.

    Returns:
        ``l_u / |g| · k · sqrt(white_std² + bias_std²)`` [m], at least 1e-6 m.
    """
    if accel_noise is None:
        accel_noise = ADXL202
    elif isinstance(accel_noise, str):
        accel_noise = as_accelerometer_noise(accel_noise)
    try:
        sigma = math.hypot(float(accel_noise.white_std), float(accel_noise.bias_std))
    except AttributeError:
        raise InputError(f"accel_noise must be an AccelerometerNoise (white_std, bias_std), got {accel_noise!r}") from None
    return max(elbow_height_std(arm, sigma), 1e-6)


class WindowProblem:
    """The sparse NLP of one window length, built once and reused.

    Args:
        problem: The per-sample :class:`~armik_pin.solvers.refine.problem.RefinementProblem`
            (weights, symbolic arm, reachable heights).
        length: Samples per window.
        height_std: Standard deviation of the height residual [m]; ``None``
            makes the height a per-sample equality.
        acc_std: Standard deviation of the smoothness term [rad/s²].
        ipopt_options: Extra IPOPT options (``{"max_iter": ..., ...}``).
    """

    def __init__(
        self,
        problem: RefinementProblem,
        length: int,
        height_std: float | None,
        acc_std: float = ACC_STD,
        ipopt_options: dict | None = None,
    ) -> None:
        if length < 3:
            raise InputError(f"window length must be at least 3 samples, got {length}")
        if not acc_std > 0:
            raise InputError(f"acc_std must be positive [rad/s²], got {acc_std!r}")
        self.problem = problem
        self.length = int(length)
        self.height_std = height_std
        arm, sym, w = problem.arm, problem.sym, problem.weights
        q = sym.q
        pm = ca.SX.sym("p_m", 3)
        rm = ca.SX.sym("R_m", 3, 3)
        h = ca.SX.sym("h")
        valid = ca.SX.sym("valid")
        rot, pos = sym.frame_expr(arm.hand_frame)
        e = se3_residual(rot, pos, rm, pm)
        res = ca.vertcat(e[:3] / w.position_std, e[3:] / w.orientation_std)
        con = sym.elbow_height_expr - h
        if height_std is not None:
            res = ca.vertcat(res, con / height_std)
        per = ca.Function("sample_cost", [q, ca.vertcat(pm, ca.vec(rm), h, valid)], [valid * 0.5 * ca.dot(res, res), valid * con])
        n = self.length
        x = ca.MX.sym("q", 7, n)
        par = ca.MX.sym("p", 14, n)
        dt = ca.MX.sym("dt", 1, n - 1)
        costs, cons = per.map(n)(x, par)
        vel = (x[:, 1:] - x[:, :-1]) / ca.repmat(dt, 7, 1)
        acc = (vel[:, 1:] - vel[:, :-1]) / ca.repmat(0.5 * (dt[:, 1:] + dt[:, :-1]), 7, 1)
        f = ca.sum2(costs) + 0.5 * ca.sumsqr(acc) / acc_std**2
        nlp = {"x": ca.vec(x), "p": ca.vertcat(ca.vec(par), dt.T), "f": f}
        if height_std is None:
            nlp["g"] = cons.T
        opts = {
            "expand": True,
            "print_time": False,
            "error_on_fail": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-8,
            "ipopt.max_iter": 200,
        }
        for k, v in (ipopt_options or {}).items():
            opts[f"ipopt.{k}"] = v
        try:
            self.solver = ca.nlpsol(f"window_{n}", "ipopt", nlp, opts)
        except RuntimeError as exc:
            raise SolverError("cannot build the window NLP", solver="ipopt", backend_message=str(exc)) from None
        self._lbx = np.tile(arm.lower, n)
        self._ubx = np.tile(arm.upper, n)

    def solve(self, q0: np.ndarray, pos: np.ndarray, rot: np.ndarray, h: np.ndarray, valid: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, str]:
        """Solve one window.

        Args:
            q0: Initial guess [rad], (W, 7), inside the limits.
            pos: Measured hand positions [m], (W, 3) (any finite value where not valid).
            rot: Measured rotations base←hand, (W, 3, 3).
            h: Measured elbow heights [m], (W,).
            valid: 1 where the sample has a measurement, else 0, (W,).
            t: Sample times [s], (W,).

        Returns:
            (q [rad] (W, 7), IPOPT return status).

        Raises:
            SolverError: IPOPT failed (its status and message are kept).
        """
        n = self.length
        par = np.empty((n, 14))
        par[:, 0:3] = pos
        par[:, 3:12] = rot.transpose(0, 2, 1).reshape(n, 9)
        # as in ``refined``: unreachable heights become the nearest reachable one
        target = h if self.height_std is not None else self.problem.height_target(h)
        par[:, 12] = target
        par[:, 13] = valid
        p = np.concatenate([par.reshape(-1), np.diff(t)])
        args = {"x0": q0.reshape(-1), "p": p, "lbx": self._lbx, "ubx": self._ubx}
        if self.height_std is None:
            args["lbg"] = 0.0
            args["ubg"] = 0.0
        try:
            sol = self.solver(**args)
        except RuntimeError as exc:
            raise SolverError("window NLP evaluation failed", solver="ipopt", backend_message=str(exc)) from None
        stats = self.solver.stats()
        status = str(stats.get("return_status", "unknown"))
        if status not in _ACCEPTED:
            raise SolverError(f"IPOPT did not solve the window of {n} samples starting at t={t[0]:.4f} s", solver="ipopt", backend_message=status)
        q = np.asarray(sol["x"]).reshape(n, 7)
        return np.clip(q, self.problem.lower, self.problem.upper), status


def estimate(
    arm: ArmModel,
    recording: Recording,
    initial: npt.ArrayLike | None = None,
    pose_noise=None,
    accel_noise=None,
    window: int = 100,
    overlap: int = 20,
    acc_std: float = ACC_STD,
    height: str = "soft",
    ipopt_options: dict | None = None,
    guess: str | None = None,
    **refine_options,
) -> Estimate:
    """Moving-horizon refinement of a recording.

    Args:
        arm: The arm model.
        recording: Hand poses (base frame) and accelerometer readings.
        initial: Optional configuration hint [rad], (7,) (as in ``refined``).
        pose_noise: Hand-pose noise model (weights; default ROBOT_ENCODERS).
        accel_noise: Accelerometer noise model (height std; default ADXL202).
        window: Samples per window (the whole recording when it is shorter).
        overlap: Samples discarded at each inner window edge.
        acc_std: Standard deviation of the joint accelerations [rad/s²].
        height: ``"soft"`` (a residual with the measured height's std) or
            ``"hard"`` (a per-sample equality).
        ipopt_options: Extra IPOPT options.
        guess: Method whose estimate (projected into the limits) initialises
            the windows: ``"refined"`` (the per-sample solution) or any
            method of :func:`armik_pin.estimate`; ``None``: ``"smoother"``
            when available (it recovers from the closed form's branch
            flips, which a local NLP started at them cannot), else ``"refined"``.
        **refine_options: Options of :func:`armik_pin.solvers.refine.pointwise.estimate`
            for the per-sample initial guess.

    Returns:
        The estimate (method ``"refined_window"``).
    """
    t_start = time.perf_counter()
    if height not in ("soft", "hard"):
        raise InputError(f"height must be 'soft' or 'hard', got {height!r}")
    window, overlap = int(window), int(overlap)
    if window < 3 or overlap < 0 or 2 * overlap >= window:
        raise InputError(f"need window >= 3 and 0 <= 2*overlap < window, got window={window}, overlap={overlap}")
    problem = refine.problem_for(
        arm,
        pose_noise,
        prior_std=refine_options.pop("prior_std", 1.0),
        height_tol=refine_options.pop("height_tol", refine.HEIGHT_TOL),
        max_iter=refine_options.pop("max_iter", 50),
    )
    per = refine.estimate(arm, recording, initial=initial, problem=problem, **refine_options)
    sigma_h = height_std(arm, accel_noise) if height == "soft" else None
    n = len(recording)
    valid = per.status != "missing"
    if not valid.any():
        raise InputError("the recording has no valid sample")
    q0 = _initial_guess(arm, recording, per, valid, guess, initial)
    pos = np.where(valid[:, None], recording.hand_position, 0.0)
    rot = np.where(valid[:, None, None], recording.hand_rotation(), np.eye(3))
    h = np.where(valid, per.elbow_height, 0.0)
    if n < 3:
        q, statuses = q0, []
    else:
        q, statuses = _solve_windows(problem, min(window, n), overlap, sigma_h, acc_std, ipopt_options, q0, pos, rot, h,
                                     valid, recording.t)  # fmt: skip
    status = np.where(valid, "ok", "missing").astype(object)
    seed_status = np.asarray(per.status).astype(object)
    status[valid & (seed_status == "reach_clamped")] = "reach_clamped"
    hv = per.elbow_height
    slack = valid & ((hv < problem.h_min - problem.height_tol) | (hv > problem.h_max + problem.height_tol))
    status[slack] = "height_slack"
    t_end = time.perf_counter()
    timing = {"total": t_end - t_start, "per_sample_refined": per.timing["total"], "per_sample": (t_end - t_start) / n}
    extra = {"per_sample": per.q, "guess": q0, "windows": np.array(len(statuses)), "ipopt_status": np.array(statuses)}
    return refine.method_estimate(arm, recording, "refined_window", q, status, per.elbow_height, timing, extra)


def _initial_guess(arm: ArmModel, recording: Recording, per: Estimate, valid: np.ndarray, guess: str | None,
                   initial) -> np.ndarray:
    """The windows' initial guess [rad], (N, 7): the per-sample solution ``per`` or another method's estimate
    projected into the limits (``guess``, see :func:`estimate`), held across missing samples."""
    n = valid.shape[0]
    if guess is None:
        guess = "smoother" if "smoother" in METHODS else "refined"
    if guess == "refined":
        q0 = per.q.copy()
    else:
        other = estimate_any(arm, recording, method=guess, initial=initial)
        q0 = np.where(np.isfinite(other.q), np.clip(other.q, arm.lower, arm.upper), per.q)
    vi = np.flatnonzero(valid)
    fill = vi[np.clip(np.searchsorted(vi, np.arange(n)), 0, vi.size - 1)]
    q0[~valid] = per.q[fill[~valid]]
    return q0


def _solve_windows(problem: RefinementProblem, length: int, overlap: int, sigma_h: float | None, acc_std: float,
                   ipopt_options: dict | None, q0: np.ndarray, pos: np.ndarray, rot: np.ndarray, h: np.ndarray,
                   valid: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Solve the overlapping windows of ``length`` samples in turn, each keeping its central part.

    Returns:
        (the angles [rad], (N, 7); IPOPT's return status per window).
    """
    n = q0.shape[0]
    q = q0.copy()
    problems: dict[int, WindowProblem] = {}
    statuses = []
    start = 0
    step = length - 2 * overlap
    while True:
        stop = min(start + length, n)
        begin = max(stop - length, 0)
        w = stop - begin
        if w not in problems:
            problems[w] = WindowProblem(problem, w, sigma_h, acc_std, ipopt_options)
        sl = slice(begin, stop)
        qw, st = problems[w].solve(q0[sl], pos[sl], rot[sl], h[sl], valid[sl].astype(float), t[sl])
        statuses.append(st)
        keep_from = begin if begin == 0 else begin + overlap
        keep_to = stop if stop == n else stop - overlap
        q[keep_from:keep_to] = qw[keep_from - begin : keep_to - begin]
        if stop == n:
            break
        start = begin + step
    return q, statuses


#: Options of method ``refined_window``: the keyword arguments of
#: :func:`estimate` and those of ``refined`` it passes on.
ESTIMATE_OPTIONS = tuple(
    sorted(set(option_names(estimate, exclude=("arm", "recording", "initial"))) | set(refine.ESTIMATE_OPTIONS) - {"problem"})
)
