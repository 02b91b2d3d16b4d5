"""The calibration fit: one session's joint trajectory and the free parameters by Levenberg-Marquardt.

Unknowns are the joint trajectory (7 per sample, started from an estimate)
and the free parameters θ. The steps eliminate the block-banded trajectory
part by a banded Cholesky factorisation and solve the parameters' Schur
complement; they carry the geodesic acceleration. After convergence the
marginal covariance of θ gives the standard deviations, the correlations and
the directions the session does not identify.
"""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from scipy.linalg import cho_solve_banded, cholesky_banded, null_space

from ..estimate import estimate as run_estimate
from ..exceptions import CalibrationError, InputError
from ..io import read_recording
from ..io.recording import Recording
from ..model.arm import ArmModel
from ..model.noise import ADXL202, ROBOT_ENCODERS, AccelerometerNoise, PoseNoise
from ..model.setup import load_setup
from ..solvers.jit import compile_function
from .edits import apply_correction
from .parameters import (
    CONVERGED_DECREASE, GEODESIC_ACCELERATION, GROUP_OF, GROUPS, IDENTIFIABILITY_RATIO, MOTION_HINTS, N_THETA, NAMES,
    SCALE, UNITS, as_free, default_free, prior_std, structural_constraints,
)  # fmt: skip
from .residuals import (
    N_RES, PJ_P, PJ_Q, PJ_THETA, RES_ACC, RES_POSE, RJ_P0, RJ_PM, RJ_PP, RJ_Q0, RJ_R, RJ_THETA, Geometry,
    sample_functions,
)  # fmt: skip
from .result import CalibrationResult

#: Half-width of the band of the trajectory block: q_k couples with q_{k±2}
#: through the central differences (7 angles each).
_BAND = 20


def calibrate(
    arm_or_setup,
    recording: Recording | str | Path,
    free=None,
    device=None,
    accel_noise: AccelerometerNoise = ADXL202,
    pose_noise: PoseNoise = ROBOT_ENCODERS,
    max_iterations: int = 60,
    init_method: str = "robust",
    jit: bool | None = None,
) -> CalibrationResult:
    """Calibrate the set-up from one session (see the module docstring).

    Args:
        arm_or_setup: A :class:`~armik_pin.model.setup.Setup` (its arm and
            device), a setup TOML path, or an :class:`ArmModel`.
        recording: The session (a :class:`Recording` or a file; ``dev_*``
            columns need the set-up's device).
        free: Groups (:data:`GROUPS`) and/or parameter names
            (:data:`PARAMETERS`) to estimate, a list or a comma-separated
            string; default :func:`default_free` (the identifiable ones).
        device: The :class:`~armik_pin.model.device.DeviceModel` when
            ``arm_or_setup`` is an arm.
        accel_noise: Accelerometer noise model (weights of the accelerometer residuals).
        pose_noise: Hand-pose noise model (weights of the pose residuals).
        max_iterations: Levenberg-Marquardt iterations.
        init_method: Estimator of the starting joint trajectory (the
            default method ``robust``: it follows the elbow branch the
            accelerometers support; a start on the mirror elbow or far off
            is a local minimum of the fit).
        jit: Compile the residual functions with the C compiler (``None``:
            when one is on the ``PATH``; see :mod:`armik_pin.solvers.jit`).

    Returns:
        The calibration (parameters, standard deviations, calibrated models).

    Raises:
        CalibrationError: The fit does not converge, or some parameters
            are not identifiable from the session (names them and the motion
            that would identify them).
        InputError: An unknown group, or base/grasp without a device.
    """
    from threadpoolctl import threadpool_limits

    # One BLAS thread: the dense products here are small, and spinning BLAS
    # threads cost more than they give on a shared machine.
    with threadpool_limits(limits=1, user_api="blas"):
        return _calibrate(arm_or_setup, recording, free, device, accel_noise, pose_noise, max_iterations, init_method, jit)


class _ToolPoses(NamedTuple):
    """The measured tool poses M_k (device root frame, or the hand poses without a device) and the set-up."""

    position: np.ndarray  # (n, 3) [m], 0 where missing
    rotation: np.ndarray  # (n, 3, 3), identity where missing
    missing: np.ndarray  # (n,) bool
    base0: pin.SE3  # the given device base (identity without a device)
    grasp0: pin.SE3  # the given grasp


def _calibrate(arm_or_setup, recording, free, device, accel_noise, pose_noise, max_iterations, init_method, jit):
    """:func:`calibrate` (BLAS threads limited by the caller)."""
    t_start = time.perf_counter()
    arm, device, rec = _session(arm_or_setup, recording, device)
    names_free = _free_names(free, arm, device)
    n = len(rec)
    if n < 10:
        raise InputError(f"the calibration session has {n} samples; it needs a few seconds of varied motion")
    tool = _tool_poses(rec, device)
    # Directions no session identifies: kept at their nominal values.
    constraints, structural = structural_constraints(names_free, arm.up)
    pinned = [names_free[int(np.flatnonzero(row)[0])] for row in constraints if np.count_nonzero(row) == 1]
    if len(pinned) == len(names_free):
        why = "; ".join(f"{names}: {reason}; fixed by {fix}" for names, reason, fix in structural)
        raise CalibrationError(f"parameters {list(names_free)} are not identifiable by any session ({why})",
                               list(names_free))  # fmt: skip
    q = _initial_trajectory(arm, rec, init_method)
    geom = Geometry(arm)
    fit = _Fit(arm, geom, rec, tool, names_free, constraints, accel_noise, pose_noise, jit)
    t_build = time.perf_counter()
    q, theta, cost, (r, jq, jt), it, converged, history = _levenberg_marquardt(fit, q, max_iterations)
    t_solve = time.perf_counter()
    unc = _uncertainty(fit, r, jq, jt, theta, cost)
    std = unc.std
    for name in pinned:
        std[names_free.index(name)] = math.inf
    t_cov = time.perf_counter()
    result = CalibrationResult(
        names=list(names_free),
        units=[UNITS[i] for i in fit.free_idx],
        correction=theta[fit.free_idx].copy(),
        std=std,
        correlation=unc.correlation,
        unidentifiable=unc.unidentifiable,
        structural=structural,
        arm=arm,
        device=device,
        q=q,
        iterations=it,
        converged=bool(converged),
        cost=cost,
        rms=_block_rms(r, n, fit.w_pose, fit.w_acc),
        cost_history=history,
        information=unc.information,
        directions=unc.directions,
        timing={"build": t_build - t_start, "solve": t_solve - t_build, "covariance": t_cov - t_solve,
                "total": t_cov - t_start, "samples": float(n)},  # fmt: skip
    )
    apply_correction(result, theta, arm, device, geom, tool.base0, tool.grasp0)
    _raise_if_failed(result)
    return result


def _session(arm_or_setup, recording, device):
    """The arm, the device and the recording from what :func:`calibrate` was given."""
    setup = None
    if isinstance(arm_or_setup, (str, Path)):
        arm_or_setup = load_setup(arm_or_setup)
    if isinstance(arm_or_setup, ArmModel):
        arm = arm_or_setup
    else:
        setup = arm_or_setup
        arm = setup.build_model()
        if device is None:
            device = setup.build_device()
    if isinstance(recording, (str, Path)):
        if setup is not None:
            recording = setup.read_recording(recording, arm=arm)
        else:
            recording = read_recording(recording, device=device)
    return arm, device, recording


def _free_names(free, arm: ArmModel, device) -> tuple[str, ...]:
    """The free parameter names, checked: base and grasp need a device."""
    names_free = as_free(free) if free is not None else default_free(arm, device)
    groups = sorted({GROUP_OF[NAMES.index(x)] for x in names_free}, key=GROUPS.index)
    if device is None and ({"base", "grasp"} & set(groups)):
        raise InputError(
            f"calibration parameters {[x for x in names_free if x.startswith(('base', 'grasp'))]} need a [device] "
            "in the set-up (the base and grasp of the device holding the hand)"
        )
    return names_free


def _tool_poses(rec: Recording, device) -> _ToolPoses:
    """Measured tool poses M_k (device root frame) or hand poses, with the given base and grasp."""
    n = len(rec)
    if device is not None and rec.device:
        bare = device.with_placements(base=pin.SE3.Identity(), grasp=pin.SE3.Identity())
        m_pos, m_rot = bare.hand_poses(rec.device_array(device.joint_names))
        base0, grasp0 = device.base, device.grasp
    elif device is not None:
        # Hand poses given: M = base⁻¹ · hand · grasp⁻¹ under the current set-up.
        base0, grasp0 = device.base, device.grasp
        hp, hr = rec.hand_position, rec.hand_rotation()
        m_pos = np.full((n, 3), np.nan)
        m_rot = np.full((n, 3, 3), np.nan)
        for k in range(n):
            if np.all(np.isfinite(hp[k])):
                m = base0.inverse() * pin.SE3(hr[k], hp[k]) * grasp0.inverse()
                m_pos[k], m_rot[k] = m.translation, m.rotation
    else:
        base0 = grasp0 = pin.SE3.Identity()
        m_pos, m_rot = rec.hand_position, rec.hand_rotation()
    missing = rec.missing | ~np.all(np.isfinite(m_pos), axis=1)
    m_pos = np.where(missing[:, None], 0.0, m_pos)
    m_rot = np.where(missing[:, None, None], np.eye(3), m_rot)
    return _ToolPoses(m_pos, m_rot, missing, base0, grasp0)


def _initial_trajectory(arm: ArmModel, rec: Recording, init_method: str) -> np.ndarray:
    """The starting joint trajectory [rad], (n, 7): an estimate with the given set-up, gaps interpolated."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # noise-model warnings of the start: the fit is judged below
        q = run_estimate(arm, rec, method=init_method).q.copy()
    bad = ~np.all(np.isfinite(q), axis=1)
    if bad.all():
        raise CalibrationError("the closed form gives no configuration on any sample; check the set-up")
    good = np.flatnonzero(~bad)
    for j in range(7):
        q[bad, j] = np.interp(np.flatnonzero(bad), good, q[good, j])
    return q


class _Fit:
    """The session's least-squares problem: compiled residuals mapped over the samples, the step basis, the prior.

    θ_free moves only along ``basis`` (the scaled complement of the
    structural directions): θ_free += basis · z.
    """

    def __init__(self, arm, geom, rec, tool: _ToolPoses, names_free, constraints, accel_noise, pose_noise, jit):
        n = len(rec)
        self.n, self.nq = n, 7 * n
        self.free_idx = np.array([NAMES.index(x) for x in names_free], dtype=int)
        self.nt = len(self.free_idx)
        sig_p = max(pose_noise.position_std, 1e-4)
        sig_r = max(pose_noise.orientation_std, math.radians(0.05))
        sig_a = math.sqrt(accel_noise.white_std**2 + accel_noise.bias_std**2 + 1e-4)
        self._compile(sample_functions(arm, geom, sig_p, sig_r, sig_a, self.free_idx), jit)
        self._measurements(arm, rec, tool)
        # Steps of the free parameters: the scaled complement of the structural directions (constraints · θ_free = 0).
        self.scale = np.array([SCALE[UNITS[i]] for i in self.free_idx])
        if len(constraints):
            self.basis = np.diag(self.scale) @ null_space(constraints * self.scale)
        else:
            self.basis = np.diag(self.scale)
        self.nz = self.basis.shape[1]
        # Prior of the sensor errors: the noise model's per-run standard deviations.
        std = np.array([prior_std(NAMES[i], accel_noise) for i in self.free_idx])
        self.w_prior = np.where(std > 0.0, 1.0 / np.where(std > 0.0, std, 1.0) ** 2, 0.0)
        self.prior_h = self.basis.T @ (self.w_prior[:, None] * self.basis)

    def _compile(self, functions, jit) -> None:
        """Compile the sample functions and map them over the samples (θ and the fixed set-up broadcast).

        Serial maps: CasADi's "thread" map cost 400x more per call than the
        serial one on a loaded 2-core machine (0.26 s against 0.6 ms for the
        sensor positions of 2000 samples).
        """
        (pos_fun, pos_jac), (res_fun, jac_fun) = functions
        pos_fun, _ = compile_function(pos_fun, jit, "the calibration sensor positions")
        pos_jac, _ = compile_function(pos_jac, jit, "the calibration sensor position Jacobian")
        res_fun, _ = compile_function(res_fun, jit, "the calibration residual")
        jac_fun, _ = compile_function(jac_fun, jit, "the calibration Jacobian")
        n = self.n
        self.pos_map = pos_fun.map("calib_p_map", "serial", n, [1], [])
        self.pos_jac_map = pos_jac.map("calib_pj_map", "serial", n, [1], [])
        self.res_map = res_fun.map("calib_r_map", "serial", n, [4, 6], [])
        self.jac_map = jac_fun.map("calib_j_map", "serial", n, [4, 6], [])

    def _measurements(self, arm, rec, tool: _ToolPoses) -> None:
        """The per-sample ``meas`` rows and the ``fixed`` vector (layouts in :mod:`.residuals`), and the weights."""
        n, missing = self.n, tool.missing
        h = np.diff(rec.t)
        h1 = np.concatenate([[h[0]], h])
        h2 = np.concatenate([h, [h[-1]]])
        self.w_pose = (~missing).astype(float)
        self.w_acc = np.zeros(n)
        self.w_acc[1:-1] = (~missing[1:-1] & ~missing[:-2] & ~missing[2:]).astype(float)
        meas = np.column_stack([tool.rotation.transpose(0, 2, 1).reshape(n, 9), tool.position, rec.acc_a, rec.acc_b,
                                h1, h2, self.w_pose, self.w_acc])  # fmt: skip
        # (n, 22) C-ordered: the column-major 22 × n input of the mapped functions.
        self.meas = np.ascontiguousarray(np.where(np.isfinite(meas), meas, 0.0))
        base0, grasp0 = tool.base0, tool.grasp0
        wrist_t = grasp0.act(arm.wrist_in_hand)
        # casadi reshape is column-major: R.T flattened row-major is R column-major.
        self.fixed = np.concatenate([base0.rotation.T.reshape(-1), base0.translation, grasp0.rotation.T.reshape(-1),
                                     grasp0.translation, arm.shoulder_position, wrist_t])  # fmt: skip

    # ------------------------------------------------------------ evaluation
    def prior_cost(self, th: np.ndarray) -> float:
        return 0.5 * float(np.sum(self.w_prior * th[self.free_idx] ** 2))

    def with_step(self, th: np.ndarray, dz: np.ndarray) -> np.ndarray:
        """θ moved by ``basis · dz`` in its free entries."""
        out = th.copy()
        out[self.free_idx] += self.basis @ dz
        return out

    def _evaluate(self, fmap, inputs, width, rows):
        """``fmap`` at every sample: (n, width, rows) array (its column-major rows × n·width output),
        evaluated into numpy buffers (no DM conversions)."""
        keep = [np.ascontiguousarray(a, dtype=float) for a in inputs]
        out = np.empty((self.n, width, rows))
        buf, run = fmap.buffer()
        for i, a in enumerate(keep):
            buf.set_arg(i, memoryview(a))
        buf.set_res(0, memoryview(out))
        run()
        return out

    @staticmethod
    def _shifted(x):
        """x at k-1 and k+1 (the boundary samples repeat theirs; their acceleration weight is zero)."""
        return np.concatenate([x[:1], x[:-1]]), np.concatenate([x[1:], x[-1:]])

    def residual(self, q, th):
        """The normalised residuals (12 n) at the trajectory ``q`` (n, 7) and θ."""
        p = self._evaluate(self.pos_map, [q, th], 1, 6)[:, 0, :]
        p_m, p_p = self._shifted(p)
        return self._evaluate(self.res_map, [p_m, p, p_p, q, th, self.meas, self.fixed], 1, N_RES)[:, 0, :].reshape(-1)

    def linearise(self, q, th):
        """Residuals (12 n), the per-sample blocks dr_k/d(q_{k-1}, q_k, q_{k+1}) (n, 12, 21) and dr/dz (n, 12, nz)."""
        n, nt = self.n, self.nt
        pj = self._evaluate(self.pos_jac_map, [q, th], PJ_THETA + nt, 6)
        p = pj[:, PJ_P, :]
        dp_dq = pj[:, PJ_Q, :].transpose(0, 2, 1)  # (n, 6, 7)
        dp_dt = pj[:, PJ_THETA:, :].transpose(0, 2, 1)  # (n, 6, nt)
        p_m, p_p = self._shifted(p)
        out = self._evaluate(self.jac_map, [p_m, p, p_p, q, th, self.meas, self.fixed], RJ_THETA + nt, N_RES)
        r = out[:, RJ_R, :].reshape(-1)
        d_pm, d_p0, d_pp = (out[:, cols, :].transpose(0, 2, 1) for cols in (RJ_PM, RJ_P0, RJ_PP))  # (n, 12, 6)
        d_q0 = out[:, RJ_Q0, :].transpose(0, 2, 1)
        dq_m, dq_p = self._shifted(dp_dq)
        jq = np.concatenate([d_pm @ dq_m, d_q0 + d_p0 @ dp_dq, d_pp @ dq_p], axis=2)
        if nt:
            dt_m, dt_p = self._shifted(dp_dt)
            jt = (out[:, RJ_THETA:, :].transpose(0, 2, 1) + d_pm @ dt_m + d_p0 @ dp_dt + d_pp @ dt_p) @ self.basis
        else:
            jt = np.zeros((n, N_RES, 0))
        return r, jq, jt

    def apply_jq(self, jq, dq):
        """Σ over the blocks of dr_k/dq · dq, (n, 12)."""
        pad = np.vstack([np.zeros((1, 7)), dq.reshape(self.n, 7), np.zeros((1, 7))])
        return np.einsum("kri,ki->kr", jq, np.concatenate([pad[:-2], pad[1:-1], pad[2:]], axis=1))

    def scatter(self, blocks):
        """(n, 21, m) per-sample rows of (q_{k-1}, q_k, q_{k+1}) summed into (7 n, m); the
        boundary samples' outer blocks have zero weight and are dropped."""
        pad = np.zeros((self.n + 2, 7, blocks.shape[2]))
        pad[:-2] += blocks[:, 0:7]
        pad[1:-1] += blocks[:, 7:14]
        pad[2:] += blocks[:, 14:21]
        return pad[1:-1].reshape(self.nq, -1)

    # ------------------------------------------------------------ normal equations
    def normal(self, r, jq, jt, theta):
        """Gauss-Newton normal equations: trajectory block (lower band storage), coupling, θ block, gradients."""
        n, nq = self.n, self.nq
        jqt = jq.transpose(0, 2, 1)
        blocks = jqt @ jq  # (n, 21, 21)
        ab = np.zeros((_BAND + 1, nq + 14))  # lower band storage, padded by one block each side
        for i in range(21):
            for j in range(i + 1):
                ab[i - j, j : j + 7 * n : 7] += blocks[:, i, j]
        ab = ab[:, 7 : 7 + nq]
        gq = self.scatter(jqt @ r.reshape(n, N_RES, 1))[:, 0]
        aqt = self.scatter(jqt @ jt)
        jt2 = jt.reshape(N_RES * n, self.nz)
        att = jt2.T @ jt2 + self.prior_h
        return ab, aqt, att, gq, jt2.T @ r + self.basis.T @ (self.w_prior * theta[self.free_idx])

    def solve(self, ab, aqt, att, gq, gt, lam):
        """The damped step (dq, dz): banded Cholesky of the trajectory block, Schur complement of θ."""
        abl = ab.copy()
        abl[0] += lam * np.maximum(ab[0], 1e-9) + 1e-12
        chol = cholesky_banded(abl, lower=True)
        rhs = np.column_stack([gq, aqt])
        x = cho_solve_banded((chol, True), rhs)
        xg, xt = x[:, 0], x[:, 1:]
        if self.nz:
            s_mat = att + np.diag(lam * np.maximum(np.diag(att), 1e-9)) - aqt.T @ xt
            dt = np.linalg.solve(s_mat, -gt + aqt.T @ xg)
        else:
            dt = np.zeros(0)
        dq = -xg - xt @ dt
        return dq, dt


def _geodesic_step(fit: _Fit, q, theta, r, jq, jt, neq, dq, dz, lam):
    """The step with its geodesic acceleration (Transtrum & Sethna 2012), or ``None`` when it is refused.

    The second directional derivative of the residuals along the step, by a
    finite difference, bends the step along the valley of the cost; refused
    when the correction is not small against the step.
    """
    n = fit.n
    hs = 0.1
    r_h = fit.residual(q + hs * dq.reshape(n, 7), fit.with_step(theta, hs * dz))
    r_vv = (2.0 / hs) * ((r_h - r) / hs - (fit.apply_jq(jq, dq) + jt @ dz).reshape(-1))
    if not np.all(np.isfinite(r_vv)):
        return dq, dz
    ab, aqt, att, _, _ = neq
    ga_q = fit.scatter(jq.transpose(0, 2, 1) @ r_vv.reshape(n, N_RES, 1))[:, 0]
    ga_t = jt.reshape(N_RES * n, fit.nz).T @ r_vv
    aq, az = fit.solve(ab, aqt, att, ga_q, ga_t, lam)
    aq, az = 0.5 * aq, 0.5 * az
    ratio = math.sqrt((aq @ aq + az @ az) / max(dq @ dq + dz @ dz, 1e-300))
    if ratio > 0.75:
        return None
    return dq + aq, dz + az


def _levenberg_marquardt(fit: _Fit, q, max_iterations: int):
    """Minimise the cost from the trajectory ``q`` and θ = 0.

    Returns:
        ``(q, theta, cost, (r, jq, jt), iterations, converged, cost history)``
        with the linearisation at the solution.
    """
    n, nt = fit.n, fit.nt
    theta = np.zeros(N_THETA)
    r, jq, jt = fit.linearise(q, theta)
    if not np.all(np.isfinite(r)):
        raise CalibrationError("the residuals are not finite at the start; check the recording and the set-up")
    cost = 0.5 * float(r @ r) + fit.prior_cost(theta)
    lam = 1e-3
    converged = False
    it = 0
    history = [cost]
    for it in range(1, max_iterations + 1):
        neq = fit.normal(r, jq, jt, theta)
        accepted = False
        for _ in range(10):
            dq, dz = fit.solve(*neq, lam)
            if GEODESIC_ACCELERATION:
                step = _geodesic_step(fit, q, theta, r, jq, jt, neq, dq, dz, lam)
                if step is None:
                    lam *= 10.0
                    continue
                dq, dz = step
            dt = fit.basis @ dz
            q_new = q + dq.reshape(n, 7)
            th_new = theta.copy()
            th_new[fit.free_idx] += dt
            r_new = fit.residual(q_new, th_new)
            c_new = 0.5 * float(r_new @ r_new) + fit.prior_cost(th_new) if np.all(np.isfinite(r_new)) else math.inf
            if c_new < cost:
                rel = (cost - c_new) / max(cost, 1e-300)
                decrease = cost - c_new if lam <= 1e-4 else math.inf  # a damped step says little
                q, theta, cost = q_new, th_new, c_new
                history.append(cost)
                lam = max(lam / 10.0, 1e-9)
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            converged = True  # no step lowers the cost: a minimum (to rounding)
            break
        r, jq, jt = fit.linearise(q, theta)
        step_size = float((np.abs(dt) / fit.scale).max()) if nt else 0.0
        # A decrease of the cost (half the chi-square) below CONVERGED_DECREASE moves no
        # parameter by more than a few hundredths of its standard deviation.
        if (rel < 1e-9 or decrease < CONVERGED_DECREASE or (step_size < 1e-3 and rel < 1e-6) or step_size < 1e-5
                or cost < 1e-12 * n):  # fmt: skip
            converged = True
            break
    return q, theta, cost, (r, jq, jt), it, converged, history


class _Uncertainty(NamedTuple):
    std: np.ndarray  # per free parameter [m or rad]
    correlation: np.ndarray
    unidentifiable: list  # (parameter names, motion hint) per direction
    information: np.ndarray  # eigenvalues of the data's scaled information (ascending)
    directions: np.ndarray  # their directions in the scaled free parameters, (nt, nz)


def _uncertainty(fit: _Fit, r, jq, jt, theta, cost) -> _Uncertainty:
    """Marginal covariance of θ: Schur complement of the trajectory block, scaled by the residual
    variance per degree of freedom, in the coordinates z of the identifiable complement."""
    nz, nt, free_idx = fit.nz, fit.nt, fit.free_idx
    n_res = int(np.count_nonzero(fit.w_pose)) * 6 + int(np.count_nonzero(fit.w_acc)) * 6
    s2 = max(2.0 * (cost - fit.prior_cost(theta)) / max(1, n_res - fit.nq - nz), 1e-300)
    ab, aqt, att, _, _ = fit.normal(r, jq, jt, theta)
    abl = ab.copy()
    abl[0] += 1e-12
    xt = cho_solve_banded((cholesky_banded(abl, lower=True), True), aqt) if nz else np.zeros((fit.nq, 0))
    schur = att - fit.prior_h - aqt.T @ xt  # the data's information
    # z is already scaled (1 mm, 0.1 deg, ...): its eigen-directions compare parameters of every kind.
    w, v = np.linalg.eigh(0.5 * (schur + schur.T)) if nz else (np.zeros(0), np.zeros((0, 0)))
    unident = []
    top = max(float(w.max()), 1e-300) if nz else 1.0
    to_scaled = fit.basis / fit.scale[:, None]
    for k in np.flatnonzero(w < IDENTIFIABILITY_RATIO * top):
        vec = to_scaled @ v[:, k]
        involved = np.flatnonzero(np.abs(vec) > 0.3)
        names = [NAMES[free_idx[i]] for i in involved]
        gs = sorted({GROUP_OF[free_idx[i]] for i in involved}, key=GROUPS.index)
        unident.append((names, "; ".join(MOTION_HINTS[g] for g in gs)))
    cov_z = np.linalg.pinv(schur / s2 + fit.prior_h) if nz else np.zeros((0, 0))
    cov = fit.basis @ cov_z @ fit.basis.T
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.nan_to_num(cov / np.outer(std, std))
    return _Uncertainty(std, corr, unident, w, to_scaled @ v if nz else np.zeros((nt, 0)))


def _raise_if_failed(result: CalibrationResult) -> None:
    """Raise :class:`CalibrationError` (carrying ``result``) for unidentifiable parameters or no convergence."""
    if result.unidentifiable:
        flat = sorted({x for names_, _ in result.unidentifiable for x in names_}, key=NAMES.index)
        hints = sorted({h for _, h in result.unidentifiable})
        raise CalibrationError(
            f"parameters {flat} are not identifiable from this session (would need: {' | '.join(hints)}); "
            "fix them (leave them out of free=) or record that motion",
            flat,
            result,
        )
    if not result.converged:
        raise CalibrationError(
            f"the calibration did not converge in {result.iterations} iterations (parameters {result.names}); "
            "check the set-up's starting values and the recording",
            list(result.names),
            result,
        )


def _block_rms(r: np.ndarray, n: int, w_pose: np.ndarray, w_acc: np.ndarray) -> dict[str, float]:
    """RMS of the normalised residuals of the pose and the accelerometer blocks."""
    rr = r.reshape(n, N_RES)
    pose = rr[w_pose > 0, RES_POSE]
    acc = rr[w_acc > 0, RES_ACC]
    return {
        "pose": float(np.sqrt(np.mean(pose**2))) if pose.size else float("nan"),
        "acc": float(np.sqrt(np.mean(acc**2))) if acc.size else float("nan"),
    }
