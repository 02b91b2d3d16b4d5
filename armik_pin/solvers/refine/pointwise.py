"""Method ``refined``: the closed-form solution refined by constrained least squares.

The closed form (:mod:`armik_pin.solvers.closed_form.analytic`) meets the measured hand
pose and elbow height exactly, but its configuration can violate the joint
limits (noise, a wrong branch, a subject outside the model's range) and it
has no exact answer when the measurements contradict each other (hand out
of reach, a height no elbow can have). This module solves, per sample, the
least-squares problem of :mod:`armik_pin.solvers.refine.problem` (hand pose,
a term toward the previous solution, hard joint limits, the elbow height as
a band of ``3 σ_h``, :func:`height_band_std`) with the SQP of
:mod:`armik_pin.solvers.refine.sqp`: :func:`estimate` for a whole recording,
:class:`RefinedEstimator` one sample at a time.

Elbow height. The measured height is an accelerometer estimate with the
noise of the sensor model, far less precise than the hand pose (ADXL202:
σ_h ≈ 5 mm against 0.03 mm for robot encoders): inside the band the hand
pose (and the prior) decide. Where the band meets the heights reachable
within the limits the constraint is exact (met to ~1e-16 m; checked against
``height_tol``, 1e-6 m). Outside them the height cannot be met together with
the limits: the target becomes the nearest reachable height (a lexicographic
priority of the height over the hand pose), and the status is ``"height_slack"``.

Solver. One iteration for one sample is an expanded ``SX`` function
(compiled by CasADi's JIT when a C compiler is found); three of them are
chained per call, which is made zero-copy through ``Function.buffer()`` —
mapped over all the samples being solved (``Function.map``) in batch mode.
Its costs and those of the alternatives (IPOPT; ``sqpmethod`` with ``qrqp``;
the same algorithm in numpy) are in ``benchmarks/bench_refine.py``.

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

import copy
import time
import weakref

import numpy as np
import numpy.typing as npt

from ...io.recording import Recording
from ...model.arm import ArmModel
from ...result import Estimate
from ...solvers.options import option_names
from ...exceptions import InputError
from ...inputs import hand_pose_floats
from ..closed_form.analytic import AnalyticEstimator
from ..closed_form.analytic import estimate as analytic_estimate
from . import sqp
from .problem import (
    HEIGHT_TOL,
    RefinementProblem,
    RefineResult,
    RefineWeights,
    band_half_width,
    height_band_std,
    pose_height_errors,
)

__all__ = ["ESTIMATE_OPTIONS", "RefinedEstimator", "estimate", "height_band_std", "problem_for"]

#: A seed meeting the hand pose and height to this ([m] and [rad]) and inside
#: the limits is consistent: it is the solution.
CONSISTENT_TOL = 1e-9

_PROBLEMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def problem_for(
    arm: ArmModel, pose_noise=None, prior_std: float = 1.0, height_tol: float = HEIGHT_TOL, max_iter: int = 50, height_band: float = 0.0
) -> RefinementProblem:
    """The :class:`RefinementProblem` of an arm and options, built once and cached per arm model."""
    weights = RefineWeights.from_noise(pose_noise, prior_std)
    band = band_half_width(arm, None, height_band)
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


def method_estimate(arm: ArmModel, recording: Recording, method: str, q: np.ndarray, status: np.ndarray,
                    elbow_height: np.ndarray, timing: dict, extra: dict) -> Estimate:
    """The :class:`~armik_pin.result.Estimate` of a refinement method (angles [rad], heights [m], times [s])."""
    return Estimate(t=recording.t.copy(), q=q, status=status.astype(str), joint_names=arm.joint_names, method=method,
                    elbow_height=elbow_height, timing=timing, extra=extra)  # fmt: skip


class _BatchSolver:
    """Solves of chosen samples of one recording; each writes its solution into ``q`` (the estimate's rows).

    Args:
        problem: The refinement problem.
        base: Every sample's closed-form angles projected into the limits [rad], (N, 7) (the starts).
        pos, rot, h: Measured hand positions [m] (N, 3), rotations (N, 3, 3), elbow heights [m] (N,).
        q: The estimate's angles [rad], (N, 7), written in place.
    """

    def __init__(self, problem: RefinementProblem, base: np.ndarray, pos: np.ndarray, rot: np.ndarray, h: np.ndarray,
                 q: np.ndarray) -> None:
        n = q.shape[0]
        self.problem, self.base, self.pos, self.rot, self.h, self.q = problem, base, pos, rot, h, q
        self.iterations = np.zeros(n, dtype=int)
        self.converged = np.zeros(n, dtype=bool)
        self.warm = np.zeros((n, len(sqp.WARM)))

    def run(self, samples: np.ndarray, prev: np.ndarray, warm: np.ndarray | None) -> None:
        """Solve ``samples`` together, with previous solutions ``prev`` (also the second start) and solver state ``warm``."""
        par = self.problem.parameters(self.pos[samples], self.rot[samples], self.h[samples], prev)
        qs, its, conv, state = self.problem.solve_parameters(self.base[samples], prev, par, warm)
        self.iterations[samples], self.converged[samples] = its, conv
        # a solve that did not converge passes no warm start on
        self.warm[samples] = np.where(conv[:, None], state[:, sqp.WARM], sqp.COLD_START)
        self.q[samples] = qs

    def run_in_runs(self, need: np.ndarray, vi: np.ndarray, first: np.ndarray) -> None:
        """Solve ``need`` like the streaming estimator, vectorised over runs.

        Runs of consecutive valid samples (``vi``) that need a solve are
        processed the j-th sample of every run together, each continuing from
        its predecessor's solution (start, previous-solution term and solver
        state) — the same numbers as :class:`RefinedEstimator`. A run's first
        sample continues from the valid sample before it (``first`` [rad],
        (7,), when there is none or its angles are not finite), cold.
        """
        q = self.q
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
                prev, warm = q[before], self.warm[before]
            self.run(samples, prev, warm)


def _checked_band(arm: ArmModel, problem: RefinementProblem | None, pose_noise, prior_std, accel_noise, height_band) -> float:
    """The band half-width [m] of :func:`estimate`, its options checked before any work."""
    if problem is not None:
        if problem.arm is not arm:
            raise InputError("problem was built for another arm model")
        return problem.height_band
    band = band_half_width(arm, accel_noise, height_band)
    RefineWeights.from_noise(pose_noise, prior_std)  # checks the options before any work
    return band


def _solve_needed(arm: ArmModel, problem: RefinementProblem, need: np.ndarray, vi: np.ndarray, q: np.ndarray,
                  q0: np.ndarray, pos: np.ndarray, rot: np.ndarray, h: np.ndarray, initial, independent: bool) -> _BatchSolver:
    """Solve the samples ``need`` (valid samples ``vi``) of :func:`estimate`, writing ``q``.

    With ``independent`` or per-sample hints every sample is on its own (one
    vectorised solve, the hint or its closed form as the previous solution);
    else in runs (:meth:`_BatchSolver.run_in_runs`), the first sample's
    previous solution being ``initial`` or the first valid closed form.
    """
    init = None if initial is None else np.asarray(initial, dtype=float)
    first = np.clip(init if init is not None and init.ndim == 1 else q0[vi[0]], arm.lower, arm.upper)
    solver = _BatchSolver(problem, np.clip(q0, arm.lower, arm.upper), pos, rot, h, q)
    if independent or (init is not None and init.ndim == 2):
        own = init[need] if init is not None and init.ndim == 2 else q0[need]
        solver.run(need, np.clip(own, arm.lower, arm.upper), None)
    else:
        solver.run_in_runs(need, vi, first)
    return solver


def estimate(arm: ArmModel, recording: Recording, initial: npt.ArrayLike | None = None, pose_noise=None,
             prior_std: float = 1.0, height_tol: float = HEIGHT_TOL, max_iter: int = 50,
             consistent_tol: float = CONSISTENT_TOL, problem: RefinementProblem | None = None,
             independent: bool = False, accel_noise=None, height_band: float | None = None) -> Estimate:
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
    t_start = time.perf_counter()
    tol = _check_consistent_tol(consistent_tol)
    band = _checked_band(arm, problem, pose_noise, prior_std, accel_noise, height_band)
    t_built = time.perf_counter()
    seed_est = analytic_estimate(arm, recording, initial=initial, independent=independent)
    t_seed = time.perf_counter()

    def get_problem() -> RefinementProblem:
        # built (and compiled) only when a sample needs a solve
        return problem if problem is not None else problem_for(arm, pose_noise, prior_std, height_tol, max_iter, band)

    q, status, extra, t_problem = _refine_seed(arm, recording, seed_est, get_problem, tol, band, initial, independent)
    t_built += t_problem
    t_end = time.perf_counter()
    n = len(recording)
    timing = {"total": t_end - t_start, "setup": t_built - t_start, "analytic": t_seed - t_built, "refine": t_end - t_seed,
              "per_sample": (t_end - t_built) / n, "n_refined": float(extra["refined"].sum())}  # fmt: skip
    return method_estimate(arm, recording, "refined", q, status, np.asarray(seed_est.elbow_height, dtype=float), timing, extra)


def _refine_seed(arm: ArmModel, recording: Recording, seed_est: Estimate, get_problem, tol: float, band: float,
                 initial, independent: bool) -> tuple[np.ndarray, np.ndarray, dict, float]:
    """The refined angles of the closed form's estimate ``seed_est`` (the body of :func:`estimate`).

    Returns:
        (angles [rad] (N, 7), statuses (N,), ``Estimate.extra``, seconds spent building the problem).
    """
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
    t_problem = 0.0
    if vi.size:
        ok = _consistent(arm, q0[vi], pos[vi], rot[vi], h[vi], st0[vi], tol, band)
        q[vi] = q0[vi]
        hand_res[vi], height_res[vi] = pose_height_errors(arm, q0[vi], pos[vi], rot[vi], h[vi])
        need = vi[~ok]
        refined[need] = True
        if need.size:
            t_solve = time.perf_counter()
            problem = get_problem()
            t_problem = time.perf_counter() - t_solve
            solver = _solve_needed(arm, problem, need, vi, q, q0, pos, rot, h, initial, independent)
            hand_res[need], height_res[need] = problem.errors(q[need], pos[need], rot[need], h[need])
            iterations[need] = solver.iterations[need]
            converged[need] = solver.converged[need]
            status[need] = _refined_status(st0[need], height_res[need], problem.height_tol, band)
    extra = {"seed": q0, "hand_residual": hand_res, "height_residual": height_res, "iterations": iterations,
             "refined": refined, "converged": converged, "height_band": np.asarray(band)}  # fmt: skip
    return q, status, extra, t_problem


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
        self.arm = arm
        self._tol = _check_consistent_tol(consistent_tol)
        self.height_band = band_half_width(arm, accel_noise, height_band)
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

