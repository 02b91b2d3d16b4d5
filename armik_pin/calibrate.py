"""Set-up calibration: the device base, the grasp, the shoulder centre, the
segment lengths and the sensors' placement from one session.

Nonlinear least squares over the whole session (CasADi for the residuals
and their exact Jacobians, compiled once and mapped over the samples; a
Levenberg-Marquardt with geodesic acceleration whose steps eliminate the
block-banded trajectory part by a banded Cholesky factorisation and solve
the parameters' Schur complement). Unknowns: the joint trajectory ``q_k``
(7 per sample, started from the default estimator ``robust``) and the free
set-up parameters θ. Residuals of every sample ``k``:

* hand pose: ``FK_hand(q_k; θ)`` against ``B(θ) · M_k · G(θ)`` with ``M_k``
  the device's tool pose (its FK of the encoders, device root frame) or the
  recorded hand pose; position over ``σ_p`` and rotation (log map) over
  ``σ_r`` of the pose noise model;
* accelerometers, all six axes: the specific force predicted at each
  sensor, ``R_sᵀ (a_s − g)`` with ``a_s`` the central second difference of
  the sensor's position over ``q_{k−1}, q_k, q_{k+1}`` (uneven steps
  allowed), against the readings, over the sensor noise's standard deviation
  (white noise and per-run bias together).

Parameters (groups of ``free``):

* ``base`` (6): device base correction, translation [m] and rotation vector
  [rad] about the shoulder centre, both in the arm's base frame;
* ``grasp`` (6): grasp correction in the tool frame: the wrist centre's
  translation [m] and a rotation about the wrist centre [rad];
* ``shoulder`` (3): shoulder centre translation in the base frame [m]
  (moves the first arm joint);
* ``lengths`` (2): upper-arm length (moves the elbow joint along the upper
  arm) and forearm length (moves the wrist joints along the pronation axis) [m];
* ``sensors`` (4): each accelerometer's shift along the upper arm [m] and
  rotation about it [rad].

Directions no session can identify (:data:`STRUCTURAL`) are kept at their
nominal values and reported with the reason and what would fix them: a turn
of the device base about the vertical through the shoulder centre (gravity
is unchanged by a rotation about the vertical, so the readings are the same
and the hand poses are reached by the shoulder turned as much), the grasp's
rotation about the wrist centre (the spherical wrist absorbs it; the
accelerometers are on the upper arm) and the shoulder centre moved together
with the device base (the whole scene translates). The fit's steps are
confined to the complement of those directions, so the normal equations
stay regular. The sensor errors carry the accelerometer noise model's prior
(per-run bias, misalignment and scale standard deviations), which damps the
directions a session excites little.

After convergence the marginal covariance of θ (Schur complement of the
trajectory block, scaled by the residual variance, plus the prior) gives
each parameter's standard deviation and the correlations; eigen-directions
of the scaled information matrix of the data with almost no information are
reported as not identifiable, with the motion that would identify them, and
raise :class:`CalibrationError` naming the parameters.

Lengths in metres, angles in radians (printed in mm and degrees).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .exceptions import CalibrationError, InputError
from .model.arm import ArmModel
from .model.noise import ADXL202, ROBOT_ENCODERS, AccelerometerNoise, PoseNoise
from .io.recording import Recording

#: The parameter groups, in the order of the parameter vector.
GROUPS = ("base", "grasp", "shoulder", "lengths", "sensors", "sensor_errors")

#: Parameter names by group, and their units ("m" or "rad").
PARAMETERS = {
    "base": [("base_x", "m"), ("base_y", "m"), ("base_z", "m"), ("base_rx", "rad"), ("base_ry", "rad"), ("base_rz", "rad")],
    "grasp": [("grasp_x", "m"), ("grasp_y", "m"), ("grasp_z", "m"), ("grasp_rx", "rad"), ("grasp_ry", "rad"),
              ("grasp_rz", "rad")],
    "shoulder": [("shoulder_x", "m"), ("shoulder_y", "m"), ("shoulder_z", "m")],
    "lengths": [("upper_arm_length", "m"), ("forearm_length", "m")],
    "sensors": [("acc_a_along", "m"), ("acc_b_along", "m"), ("acc_a_about", "rad"), ("acc_b_about", "rad")],
    # Per-run errors of each accelerometer (its noise model's bias, misalignment
    # and scale factor): reading = (1 + s) ∘ (exp(μ)ᵀ f) + b, in the sensor frame.
    "sensor_errors": [(f"{a}_{k}_{x}", u) for a in ("acc_a", "acc_b")
                      for k, u in (("bias", "m/s2"), ("misalign", "rad"), ("scale", "1")) for x in "xyz"],
}  # fmt: skip
_NAMES = [n for g in GROUPS for n, _ in PARAMETERS[g]]
_UNITS = [u for g in GROUPS for _, u in PARAMETERS[g]]
_GROUP_OF = [g for g in GROUPS for _ in PARAMETERS[g]]
#: Length of the full parameter vector.
N_THETA = len(_NAMES)
_ERR0 = _NAMES.index("acc_a_bias_x")
#: Typical size of each kind of parameter for the identifiability test (1 mm, 0.1 deg).
_SCALE = {"m": 1e-3, "rad": math.radians(0.1), "m/s2": 0.01, "1": 1e-3}
#: Motion that identifies each group (printed for non-identifiable parameters).
MOTION_HINTS = {
    "base": "raise and lower the arm in several directions and rotate the hand (varied upper-arm tilts)",
    "grasp": "rotate the hand about all three axes (pronation, wrist flexion and deviation) while moving the elbow",
    "shoulder": "move the elbow through large shoulder angles in several planes",
    "lengths": "flex and extend the elbow with the upper arm at different tilts",
    "sensors": "fast shoulder rotations and arm swings (centripetal and tangential accelerations); a rotation "
    "about the arm of a sensor on the shoulder-elbow line is the same as its misalignment",
    "sensor_errors": "hold the upper arm still in several orientations (hanging, forward, sideways, up) with "
    "the forearm in different planes",
}
#: Directions of the parameters that no session identifies: (reason, what fixes it).
STRUCTURAL = {
    "base_heading": (
        "a turn of the device base about the vertical through the shoulder centre changes no reading: the arm "
        "turns with it (the shoulder re-solves the same hand poses) and gravity is unchanged by a rotation about "
        "the vertical, so the upper-arm accelerometers read the same",
        "a measured heading of the device base relative to the thorax (e.g. a thorax marker cluster or IMU, or "
        "the base aligned with the trunk by measurement)",
    ),
    "grasp_rotation": (
        "a rotation of the grasp about the wrist centre changes no reading: the spherical wrist absorbs it (only "
        "the pronation and wrist angles change) and the accelerometers are on the upper arm",
        "a reference of the hand's orientation on the forearm (a static trial with the wrist in a measured "
        "posture, or a sensor on the hand)",
    ),
    "shoulder_and_base": (
        "moving the shoulder centre and the device base together translates the whole scene and changes no reading",
        "a measured position of one of them (free the shoulder or the base translation, not both)",
    ),
}
#: Largest ratio between the smallest and largest scaled eigenvalue before a
#: direction counts as not identifiable.
IDENTIFIABILITY_RATIO = 1e-8
#: Decrease of the cost (half the chi-square of the normalised residuals)
#: below which the fit has converged: the last step moved the estimate by
#: less than sqrt(2 * 1e-3) = 0.045 standard deviations along any direction.
CONVERGED_DECREASE = 1e-3
#: Whether the Levenberg-Marquardt steps carry the geodesic acceleration.
GEODESIC_ACCELERATION = True
#: Correlations printed above this magnitude.
CORRELATION_THRESHOLD = 0.9


@dataclass
class CalibrationResult:
    """What :func:`calibrate` found.

    Attributes:
        names: Free parameter names.
        units: ``"m"`` or ``"rad"`` per parameter.
        correction: Estimated correction of each parameter (from the
            given set-up) [m or rad].
        std: Its standard deviation [m or rad].
        correlation: Correlation matrix of the corrections.
        unidentifiable: ``(parameter names, motion hint)`` of each direction
            the session cannot identify.
        structural: ``(parameter names, reason, what fixes it)`` of each
            direction no session identifies (:data:`STRUCTURAL`), kept at
            its nominal value; a parameter that lies wholly in one has a
            zero correction and an infinite ``std``.
        arm: The calibrated arm model.
        device: The calibrated device (``None`` without one).
        q: The joint trajectory of the fit [rad], shape (N, 7).
        iterations: Levenberg-Marquardt iterations.
        converged: Whether the step and gradient tests were met.
        cost: Final cost (half the sum of squared normalised residuals).
        rms: RMS of the normalised residuals, by block (``pose``, ``acc``).
        timing: Wall-clock [s] (``build``, ``solve``, ``covariance``, ``total``).
        changes: Set-up values after calibration, by key (for the writer).
        cost_history: The cost at the start and after each accepted step.
        information: Eigenvalues of the data's information matrix of the
            corrections scaled to 1 mm / 0.1 deg (ascending; in the
            complement of the :attr:`structural` directions), and
        directions: its eigenvectors (columns) as scaled corrections of ``names``.
    """

    names: list[str]
    units: list[str]
    correction: np.ndarray
    std: np.ndarray
    correlation: np.ndarray
    unidentifiable: list[tuple[list[str], str]]
    structural: list[tuple[list[str], str, str]]
    arm: ArmModel
    device: object
    q: np.ndarray
    iterations: int
    converged: bool
    cost: float
    rms: dict[str, float]
    timing: dict[str, float] = field(default_factory=dict)
    changes: dict = field(default_factory=dict)
    cost_history: list[float] = field(default_factory=list)
    information: np.ndarray | None = None
    directions: np.ndarray | None = None

    def corrected_readings(self, recording: Recording) -> Recording:
        """A copy of ``recording`` with the estimated accelerometer bias and scale removed
        (what :meth:`~armik_pin.model.setup.Setup.read_recording` of the written set-up does);
        misalignment is in the calibrated sensor frames of :attr:`arm`."""
        import copy

        from .model.noise import remove_bias_scale

        out = copy.copy(recording)
        errors = self.changes.get("accelerometer_errors")
        if errors is not None:
            out.acc_a = remove_bias_scale(recording.acc_a, *errors[0])
            out.acc_b = remove_bias_scale(recording.acc_b, *errors[1])
        return out

    def correlations(self, threshold: float = CORRELATION_THRESHOLD) -> list[tuple[str, str, float]]:
        """Pairs of parameters whose correlation exceeds ``threshold`` in magnitude."""
        out = []
        n = len(self.names)
        for i in range(n):
            for j in range(i + 1, n):
                c = float(self.correlation[i, j])
                if abs(c) > threshold:
                    out.append((self.names[i], self.names[j], c))
        return out

    def report(self) -> list[str]:
        """The parameters with their standard deviation, correlations and non-identifiable directions."""
        lines = [f"{'parameter':<18}{'correction':>14}{'std':>12}  unit"]
        shown = {"m": (1e3, "mm"), "rad": (180.0 / math.pi, "deg"), "m/s2": (1.0, "m/s2"), "1": (100.0, "%")}
        for name, unit, c, s in zip(self.names, self.units, self.correction, self.std):
            k, u = shown[unit]
            sd = f"{s * k:>12.4f}" if math.isfinite(s) else f"{'nominal':>12}"
            lines.append(f"{name:<18}{c * k:>14.4f}{sd}  {u}")
        corr = self.correlations()
        for names, reason, fix in self.structural:
            lines.append(f"kept at nominal (no session identifies it): {names}: {reason}; fixed by {fix}")
        lines.append("correlations above 0.9: " + (", ".join(f"{a}~{b} {c:+.3f}" for a, b, c in corr) if corr else "none"))
        if self.unidentifiable:
            for names, hint in self.unidentifiable:
                lines.append(f"not identifiable: {names}; would need: {hint}")
        else:
            lines.append("not identifiable: none")
        lines.append(
            f"{self.iterations} iterations, {'converged' if self.converged else 'NOT converged'}, residual RMS "
            f"pose {self.rms['pose']:.3f}, accelerometers {self.rms['acc']:.3f} (in noise standard deviations), "
            f"{self.timing.get('total', float('nan')):.1f} s"
        )
        return lines


# ------------------------------------------------------------------ model
def _skew(v):
    import casadi as ca

    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


def _exp3(w):
    """Rotation of a rotation vector [rad] (CasADi, smooth at zero)."""
    import casadi as ca

    th2 = ca.dot(w, w)
    th = ca.sqrt(th2 + 1e-300)
    a = ca.if_else(th2 < 1e-12, 1 - th2 / 6, ca.sin(th) / th)
    b = ca.if_else(th2 < 1e-12, 0.5 - th2 / 24, (1 - ca.cos(th)) / th2)
    k = _skew(w)
    return ca.DM.eye(3) + a * k + b * (k @ k)


def _rot_axis(u: np.ndarray, angle):
    import casadi as ca

    k = ca.DM(np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]]))
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


class _Geometry:
    """Where each parameter acts in the reduced arm model (constants from the model)."""

    def __init__(self, arm: ArmModel) -> None:
        model = arm.model
        ids = list(arm.joint_ids)
        if model.parents[ids[0]] != 0:
            raise InputError("the first arm joint must hang from the base frame in the reduced model")
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        o3, o5 = data.oMi[ids[2]], data.oMi[ids[4]]
        elbow = o3.act(arm.elbow_in_upper_arm)
        self.u_upper = o3.rotation.T @ ((elbow - arm.shoulder_position) / arm.upper_arm_length)  # joint-3 frame
        self.shoulder_in_3 = o3.actInv(arm.shoulder_position)
        a5 = arm.joint_axes_local[4]  # joint-5 frame
        wrist = data.oMi[ids[6]].act(arm.wrist_in_last)
        if a5 @ (o5.rotation.T @ (wrist - elbow)) < 0:
            a5 = -a5
        self.u_forearm = a5
        self.ids = ids


def _fk_builder(arm: ArmModel, geom: _Geometry):
    """CasADi FK of the hand and both sensors as a function of q and θ (:data:`N_THETA` parameters)."""
    import casadi as ca

    from .solvers.refine.symbolic import joint_rotation

    model = arm.model
    q = ca.SX.sym("q", 7)
    th = ca.SX.sym("theta", N_THETA)
    ds, dlu, dlf = th[12:15], th[15], th[16]
    rots = {0: ca.DM.eye(3)}
    poss = {0: ca.DM.zeros(3)}
    for k, jid in enumerate(geom.ids):
        pl = model.jointPlacements[jid]
        t = ca.DM(pl.translation)
        if k == 0:
            t = t + ds
        elif k == 3:
            t = t + dlu * ca.DM(geom.u_upper)
        elif k == 5:
            t = t + dlf * ca.DM(geom.u_forearm)
        parent = model.parents[jid]
        poss[jid] = rots[parent] @ t + poss[parent]
        rots[jid] = rots[parent] @ ca.DM(pl.rotation) @ joint_rotation(model.joints[jid], q[k], model.names[jid])
    hf = model.frames[arm.hand_frame_id]
    r_hand = rots[hf.parentJoint] @ ca.DM(hf.placement.rotation)
    p_hand = rots[hf.parentJoint] @ ca.DM(hf.placement.translation) + poss[hf.parentJoint]
    j3 = geom.ids[2]
    sensors = []
    for i, acc in enumerate(arm.accelerometers):
        f = model.frames[acc.frame_id]
        along, about = th[17 + i], th[19 + i]
        rot_u = _rot_axis(geom.u_upper, about)
        c = ca.DM(geom.shoulder_in_3)
        p_local = rot_u @ (ca.DM(f.placement.translation) - c) + c + along * ca.DM(geom.u_upper)
        r_local = rot_u @ ca.DM(f.placement.rotation)
        sensors.append((rots[j3] @ r_local, rots[j3] @ p_local + poss[j3]))
    return q, th, (r_hand, p_hand), sensors


def _sample_functions(arm: ArmModel, geom: _Geometry, sig_p: float, sig_r: float, sig_a: float, free_idx):
    """CasADi functions of one sample, in two stages so that each sample's
    forward kinematics is evaluated once.

    * ``P(q, θ) -> p`` (both sensors' positions, 6) and ``PJ(q, θ) ->
      [p, dp/dq, dp/dθ_free]`` (one 6 × (8 + n_free) matrix);
    * ``R(pm, p0, pp, q0, θ, meas, fixed) -> r`` (12 residuals of sample k
      from the sensor positions at k-1, k, k+1 and q_k) and ``RJ(...) -> [r,
      dr/dpm, dr/dp0, dr/dpp, dr/dq0, dr/dθ_free]`` (one 12 × (26 + n_free)
      matrix; the partial derivatives, p held fixed).

    ``meas`` holds the tool pose M (rotation column-major, translation), both
    sensors' readings, the two time steps and the pose/accelerometer
    weights; ``fixed`` the given base and grasp, the shoulder centre (base
    rotations turn about it) and the wrist centre in the tool frame (grasp
    rotations turn about it). Outputs are dense (the buffers of the mapped
    functions hold every entry).
    """
    import casadi as ca

    from .solvers.refine.symbolic import log3

    q, th, (r_hand, p_hand), sensors = _fk_builder(arm, geom)
    th_free = ca.vertcat(*[th[int(i)] for i in free_idx]) if len(free_idx) else ca.SX(0, 1)
    pos = ca.vertcat(sensors[0][1], sensors[1][1])
    pos_fun = ca.Function("calib_p", [q, th], [ca.densify(pos)])
    pos_jac = ca.Function("calib_pj", [q, th], [ca.densify(ca.horzcat(pos, ca.jacobian(pos, q), ca.jacobian(pos, th_free)))])
    sens_rot = ca.Function("sr", [q, th], [s[0] for s in sensors])
    hand = ca.Function("hand", [q, th], [r_hand, p_hand])
    pm, p0, pp = ca.SX.sym("pm", 6), ca.SX.sym("p0", 6), ca.SX.sym("pp", 6)
    q0 = ca.SX.sym("q0", 7)
    meas = ca.SX.sym("meas", 22)
    fixed = ca.SX.sym("fixed", 30)
    m_rot = ca.reshape(meas[0:9], 3, 3)
    m_pos = meas[9:12]
    h1, h2, w_pose, w_acc = meas[18], meas[19], meas[20], meas[21]
    base_r, base_t = ca.reshape(fixed[0:9], 3, 3), fixed[9:12]
    grasp_r, grasp_t = ca.reshape(fixed[12:21], 3, 3), fixed[21:24]
    centre, wrist_t = fixed[24:27], fixed[27:30]
    eb, eg = _exp3(th[3:6]), _exp3(th[9:12])
    r_b = eb @ base_r
    t_b = eb @ (base_t - centre) + centre + th[0:3]
    r_g = eg @ grasp_r
    t_g = eg @ (grasp_t - wrist_t) + wrist_t + th[6:9]
    meas_rot = r_b @ m_rot @ r_g
    meas_pos = r_b @ (m_rot @ t_g + m_pos) + t_b
    rh, ph = hand(q0, th)
    res = [ca.vertcat((ph - meas_pos) / sig_p, log3(meas_rot.T @ rh) / sig_r) * w_pose]
    g = ca.DM(arm.gravity)
    srot = sens_rot(q0, th)
    for i in range(2):
        sl = slice(3 * i, 3 * i + 3)
        acc = 2.0 * ((pp[sl] - p0[sl]) / h2 - (p0[sl] - pm[sl]) / h1) / (h1 + h2)
        e0 = _ERR0 + 9 * i
        f_true = srot[i].T @ (acc - g)
        f_read = (1 + th[e0 + 6 : e0 + 9]) * (_exp3(th[e0 + 3 : e0 + 6]).T @ f_true) + th[e0 : e0 + 3]
        res.append((f_read - meas[12 + 3 * i : 15 + 3 * i]) / sig_a * w_acc)
    r = ca.vertcat(*res)
    args = [pm, p0, pp, q0, th, meas, fixed]
    res_fun = ca.Function("calib_r", args, [ca.densify(r)])
    jac_fun = ca.Function(
        "calib_j", args, [ca.densify(ca.horzcat(r, ca.jacobian(r, pm), ca.jacobian(r, p0), ca.jacobian(r, pp),
                                                ca.jacobian(r, q0), ca.jacobian(r, th_free)))],  # fmt: skip
    )
    return (pos_fun, pos_jac), (res_fun, jac_fun)


# ------------------------------------------------------------------ solve
def default_free(arm: ArmModel, device) -> tuple[str, ...]:
    """The parameters calibrated by default.

    With a device: the whole base and grasp (their directions no session
    identifies, :data:`STRUCTURAL`, are kept at their nominal values and
    reported), both lengths and the sensor errors. Without a device: the
    lengths and the sensor errors.
    """
    errors = tuple(n for n, _ in PARAMETERS["sensor_errors"])
    if device is None:
        return ("upper_arm_length", "forearm_length", *errors)
    return (*(n for g in ("base", "grasp") for n, _ in PARAMETERS[g]), "upper_arm_length", "forearm_length", *errors)


def _as_free(free) -> tuple[str, ...]:
    """Parameter names from groups and/or names (a list or a comma-separated string)."""
    if isinstance(free, str):
        free = [x.strip() for x in free.split(",") if x.strip()]
    out: list[str] = []
    for item in free:
        names = [n for n, _ in PARAMETERS[item]] if item in PARAMETERS else [item] if item in _NAMES else None
        if names is None:
            raise InputError(f"unknown calibration parameter or group {item!r}; valid groups are {list(GROUPS)}, "
                             f"parameters {_NAMES}")  # fmt: skip
        out += [n for n in names if n not in out]
    if not out:
        raise InputError(f"no calibration parameter given; valid groups are {list(GROUPS)}")
    return tuple(sorted(out, key=_NAMES.index))


def structural_constraints(names_free, up: npt.ArrayLike) -> tuple[np.ndarray, list[tuple[list[str], str, str]]]:
    """The linear constraints that keep the directions no session identifies at their nominal values.

    * Base heading: the twist about ``up`` of the base rotation correction
      ``exp(θ_r)`` (the calibration's rotation vector ``base_rx..rz`` about
      the shoulder centre, base frame) is zero exactly when ``up · θ_r = 0``
      (swing-twist decomposition: the twist quaternion is the projection of
      the rotation's axis on ``up``). A turn about the vertical through the
      shoulder multiplies the rotation by a twist, so the constraint fixes
      that direction and nothing else. Applied when ``up`` lies in the span
      of the free base rotation axes.
    * Grasp rotation about the wrist centre: ``grasp_rx..rz`` = 0.
    * Shoulder and base translation along the same axis: the shoulder's
      component is kept (``shoulder_c`` = 0).

    Args:
        names_free: Free parameter names.
        up: Unit vector against gravity in the arm's base frame.

    Returns:
        ``(C, notes)``: constraint rows ``C θ_free = 0`` (one per row) and
        ``(parameter names, reason, what fixes it)`` per direction.
    """
    idx = {n: i for i, n in enumerate(names_free)}
    nt = len(names_free)
    rows: list[np.ndarray] = []
    notes: list[tuple[list[str], str, str]] = []
    u = np.asarray(up, dtype=float)
    axes = ("base_rx", "base_ry", "base_rz")
    free_axes = [k for k in range(3) if axes[k] in idx]
    if free_axes and float(np.linalg.norm(u[free_axes])) > 1.0 - 1e-9:
        row = np.zeros(nt)
        for k in free_axes:
            row[idx[axes[k]]] = u[k]
        rows.append(row)
        notes.append(([axes[k] for k in free_axes if abs(u[k]) > 1e-9], *STRUCTURAL["base_heading"]))
    grasp = [n for n in ("grasp_rx", "grasp_ry", "grasp_rz") if n in idx]
    for n in grasp:
        row = np.zeros(nt)
        row[idx[n]] = 1.0
        rows.append(row)
    if grasp:
        notes.append((grasp, *STRUCTURAL["grasp_rotation"]))
    both = [c for c in "xyz" if f"shoulder_{c}" in idx and f"base_{c}" in idx]
    for c in both:
        row = np.zeros(nt)
        row[idx[f"shoulder_{c}"]] = 1.0
        rows.append(row)
    if both:
        notes.append(([f"shoulder_{c}" for c in both], *STRUCTURAL["shoulder_and_base"]))
    return (np.array(rows) if rows else np.zeros((0, nt))), notes


def _prior_std(name: str, noise: AccelerometerNoise) -> float:
    """Prior standard deviation of a sensor error from the noise model (0: no prior)."""
    if "_bias_" in name:
        return float(noise.bias_std)
    if "_misalign_" in name:
        return float(noise.misalignment_std)
    if "_scale_" in name:
        return float(noise.scale_error_std)
    return 0.0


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


def _calibrate(arm_or_setup, recording, free, device, accel_noise, pose_noise, max_iterations, init_method, jit):
    """:func:`calibrate` (BLAS threads limited by the caller)."""
    t_start = time.perf_counter()
    setup = None
    if isinstance(arm_or_setup, (str, Path)):
        from .model.setup import load_setup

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
            from .io import read_recording

            recording = read_recording(recording, device=device)
    names_free = _as_free(free) if free is not None else default_free(arm, device)
    groups = sorted({_GROUP_OF[_NAMES.index(x)] for x in names_free}, key=GROUPS.index)
    if device is None and ({"base", "grasp"} & set(groups)):
        raise InputError(
            f"calibration parameters {[x for x in names_free if x.startswith(('base', 'grasp'))]} need a [device] "
            "in the set-up (the base and grasp of the device holding the hand)"
        )
    rec = recording
    n = len(rec)
    if n < 10:
        raise InputError(f"the calibration session has {n} samples; it needs a few seconds of varied motion")
    # Measured tool poses M_k (device root frame) or hand poses.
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
    # Directions no session identifies: kept at their nominal values.
    constraints, structural = structural_constraints(names_free, arm.up)
    pinned = [names_free[int(np.flatnonzero(row)[0])] for row in constraints if np.count_nonzero(row) == 1]
    if len(pinned) == len(names_free):
        why = "; ".join(f"{names}: {reason}; fixed by {fix}" for names, reason, fix in structural)
        raise CalibrationError(f"parameters {list(names_free)} are not identifiable by any session ({why})",
                               list(names_free))  # fmt: skip
    # Initial trajectory: an estimate with the given set-up.
    import warnings

    from .estimate import estimate as run_estimate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # noise-model warnings of the start: the fit is judged below
        q = run_estimate(arm, rec, method=init_method).q.copy()
    bad = ~np.all(np.isfinite(q), axis=1)
    if bad.all():
        raise CalibrationError("the closed form gives no configuration on any sample; check the set-up")
    good = np.flatnonzero(~bad)
    for j in range(7):
        q[bad, j] = np.interp(np.flatnonzero(bad), good, q[good, j])
    geom = _Geometry(arm)
    free_idx = np.array([_NAMES.index(x) for x in names_free], dtype=int)
    nt = len(free_idx)
    sig_p = max(pose_noise.position_std, 1e-4)
    sig_r = max(pose_noise.orientation_std, math.radians(0.05))
    sig_a = math.sqrt(accel_noise.white_std**2 + accel_noise.bias_std**2 + 1e-4)
    (pos_fun, pos_jac), (res_fun, jac_fun) = _sample_functions(arm, geom, sig_p, sig_r, sig_a, free_idx)
    from .solvers.jit import compile_function

    pos_fun, _ = compile_function(pos_fun, jit, "the calibration sensor positions")
    pos_jac, _ = compile_function(pos_jac, jit, "the calibration sensor position Jacobian")
    res_fun, _ = compile_function(res_fun, jit, "the calibration residual")
    jac_fun, _ = compile_function(jac_fun, jit, "the calibration Jacobian")
    h = np.diff(rec.t)
    h1 = np.concatenate([[h[0]], h])
    h2 = np.concatenate([h, [h[-1]]])
    w_pose = (~missing).astype(float)
    w_acc = np.zeros(n)
    w_acc[1:-1] = (~missing[1:-1] & ~missing[:-2] & ~missing[2:]).astype(float)
    meas = np.column_stack([m_rot.transpose(0, 2, 1).reshape(n, 9), m_pos, rec.acc_a, rec.acc_b, h1, h2, w_pose, w_acc])
    # (n, 22) C-ordered: the column-major 22 × n input of the mapped functions.
    meas = np.ascontiguousarray(np.where(np.isfinite(meas), meas, 0.0))
    wrist_t = grasp0.act(arm.wrist_in_hand)
    # casadi reshape is column-major: R.T flattened row-major is R column-major.
    fixed = np.concatenate([base0.rotation.T.reshape(-1), base0.translation, grasp0.rotation.T.reshape(-1),
                            grasp0.translation, arm.shoulder_position, wrist_t])  # fmt: skip
    # Mapped over the samples (θ and the fixed set-up broadcast), evaluated
    # into numpy buffers (no DM conversions). Serial: CasADi's "thread" map
    # cost 400x more per call than the serial one on a loaded 2-core machine
    # (0.26 s against 0.6 ms for the sensor positions of 2000 samples).
    pos_map = pos_fun.map("calib_p_map", "serial", n, [1], [])
    pos_jac_map = pos_jac.map("calib_pj_map", "serial", n, [1], [])
    res_map = res_fun.map("calib_r_map", "serial", n, [4, 6], [])
    jac_map = jac_fun.map("calib_j_map", "serial", n, [4, 6], [])
    theta = np.zeros(N_THETA)
    # Steps of the free parameters: θ_free += basis · z, with ``basis`` the
    # scaled complement of the structural directions (constraints · θ_free = 0).
    scale = np.array([_SCALE[_UNITS[i]] for i in free_idx])
    if len(constraints):
        from scipy.linalg import null_space

        basis = np.diag(scale) @ null_space(constraints * scale)
    else:
        basis = np.diag(scale)
    nz = basis.shape[1]
    # Prior of the sensor errors: the noise model's per-run standard deviations.
    prior_std = np.array([_prior_std(_NAMES[i], accel_noise) for i in free_idx])
    w_prior = np.where(prior_std > 0.0, 1.0 / np.where(prior_std > 0.0, prior_std, 1.0) ** 2, 0.0)
    prior_h = basis.T @ (w_prior[:, None] * basis)

    def th_free(th):
        return th[free_idx]

    def prior_cost(th):
        return 0.5 * float(np.sum(w_prior * th_free(th) ** 2))

    t_build = time.perf_counter()
    nq = 7 * n
    band = 20  # q_k couples with q_{k±2} through the central differences
    n_cols = 22 + nt

    def evaluate(fmap, inputs, width, rows):
        """``fmap`` at every sample: (n, width, rows) array (its column-major rows × n·width output)."""
        keep = [np.ascontiguousarray(a, dtype=float) for a in inputs]
        out = np.empty((n, width, rows))
        buf, run = fmap.buffer()
        for i, a in enumerate(keep):
            buf.set_arg(i, memoryview(a))
        buf.set_res(0, memoryview(out))
        run()
        return out

    def shifted(x):
        """x at k-1 and k+1 (the boundary samples repeat theirs; their acceleration weight is zero)."""
        return np.concatenate([x[:1], x[:-1]]), np.concatenate([x[1:], x[-1:]])

    def residual(q, th):
        p = evaluate(pos_map, [q, th], 1, 6)[:, 0, :]
        p_m, p_p = shifted(p)
        return evaluate(res_map, [p_m, p, p_p, q, th, meas, fixed], 1, 12)[:, 0, :].reshape(-1)

    def linearise(q, th):
        """Residuals (12 n), the per-sample blocks dr_k/d(q_{k-1}, q_k, q_{k+1}) (n, 12, 21) and dr/dz (n, 12, nz)."""
        pj = evaluate(pos_jac_map, [q, th], 8 + nt, 6)
        p = pj[:, 0, :]
        dp_dq = pj[:, 1:8, :].transpose(0, 2, 1)  # (n, 6, 7)
        dp_dt = pj[:, 8:, :].transpose(0, 2, 1)  # (n, 6, nt)
        p_m, p_p = shifted(p)
        out = evaluate(jac_map, [p_m, p, p_p, q, th, meas, fixed], 26 + nt, 12)
        r = out[:, 0, :].reshape(-1)
        d_pm, d_p0, d_pp = (out[:, a : a + 6, :].transpose(0, 2, 1) for a in (1, 7, 13))  # (n, 12, 6)
        d_q0 = out[:, 19:26, :].transpose(0, 2, 1)
        dq_m, dq_p = shifted(dp_dq)
        jq = np.concatenate([d_pm @ dq_m, d_q0 + d_p0 @ dp_dq, d_pp @ dq_p], axis=2)
        if nt:
            dt_m, dt_p = shifted(dp_dt)
            jt = (out[:, 26:, :].transpose(0, 2, 1) + d_pm @ dt_m + d_p0 @ dp_dt + d_pp @ dt_p) @ basis
        else:
            jt = np.zeros((n, 12, 0))
        return r, jq, jt

    def apply_jq(jq, dq):
        """Σ over the blocks of dr_k/dq · dq, (n, 12)."""
        pad = np.vstack([np.zeros((1, 7)), dq.reshape(n, 7), np.zeros((1, 7))])
        return np.einsum("kri,ki->kr", jq, np.concatenate([pad[:-2], pad[1:-1], pad[2:]], axis=1))

    def _with(th, dt):
        out = th.copy()
        out[free_idx] += dt
        return out

    def scatter(blocks):
        """(n, 21, m) per-sample rows of (q_{k-1}, q_k, q_{k+1}) summed into (7 n, m); the
        boundary samples' outer blocks have zero weight and are dropped."""
        pad = np.zeros((n + 2, 7, blocks.shape[2]))
        pad[:-2] += blocks[:, 0:7]
        pad[1:-1] += blocks[:, 7:14]
        pad[2:] += blocks[:, 14:21]
        return pad[1:-1].reshape(nq, -1)

    def normal(r, jq, jt):
        jqt = jq.transpose(0, 2, 1)
        blocks = jqt @ jq  # (n, 21, 21)
        ab = np.zeros((band + 1, nq + 14))  # lower band storage, padded by one block each side
        for i in range(21):
            for j in range(i + 1):
                ab[i - j, j : j + 7 * n : 7] += blocks[:, i, j]
        ab = ab[:, 7 : 7 + nq]
        rr = r.reshape(n, 12, 1)
        gq = scatter(jqt @ rr)[:, 0]
        aqt = scatter(jqt @ jt)
        jt2 = jt.reshape(12 * n, nz)
        att = jt2.T @ jt2 + prior_h
        return ab, aqt, att, gq, jt2.T @ r + basis.T @ (w_prior * th_free(theta))

    def solve(ab, aqt, att, gq, gt, lam):
        from scipy.linalg import cho_solve_banded, cholesky_banded

        abl = ab.copy()
        abl[0] += lam * np.maximum(ab[0], 1e-9) + 1e-12
        chol = cholesky_banded(abl, lower=True)
        rhs = np.column_stack([gq, aqt])
        x = cho_solve_banded((chol, True), rhs)
        xg, xt = x[:, 0], x[:, 1:]
        if nz:
            s_mat = att + np.diag(lam * np.maximum(np.diag(att), 1e-9)) - aqt.T @ xt
            dt = np.linalg.solve(s_mat, -gt + aqt.T @ xg)
        else:
            dt = np.zeros(0)
        dq = -xg - xt @ dt
        return dq, dt

    r, jq, jt = linearise(q, theta)
    if not np.all(np.isfinite(r)):
        raise CalibrationError("the residuals are not finite at the start; check the recording and the set-up")
    cost = 0.5 * float(r @ r) + prior_cost(theta)
    lam = 1e-3
    converged = False
    it = 0
    history = [cost]
    for it in range(1, max_iterations + 1):
        ab, aqt, att, gq, gt = normal(r, jq, jt)
        accepted = False
        for _ in range(10):
            dq, dz = solve(ab, aqt, att, gq, gt, lam)
            if GEODESIC_ACCELERATION:
                # Geodesic acceleration (Transtrum & Sethna 2012): the second directional
                # derivative of the residuals along the step, by a finite difference, bends
                # the step along the valley of the cost; refused when it is not small.
                hs = 0.1
                r_h = residual(q + hs * dq.reshape(n, 7), _with(theta, basis @ (hs * dz)))
                r_vv = (2.0 / hs) * ((r_h - r) / hs - (apply_jq(jq, dq) + jt @ dz).reshape(-1))
                if np.all(np.isfinite(r_vv)):
                    jqt = jq.transpose(0, 2, 1)
                    ga_q = scatter(jqt @ r_vv.reshape(n, 12, 1))[:, 0]
                    ga_t = jt.reshape(12 * n, nz).T @ r_vv
                    aq, az = solve(ab, aqt, att, ga_q, ga_t, lam)
                    aq, az = 0.5 * aq, 0.5 * az
                    ratio = math.sqrt((aq @ aq + az @ az) / max(dq @ dq + dz @ dz, 1e-300))
                    if ratio > 0.75:
                        lam *= 10.0
                        continue
                    dq, dz = dq + aq, dz + az
            dt = basis @ dz
            q_new = q + dq.reshape(n, 7)
            th_new = theta.copy()
            th_new[free_idx] += dt
            r_new = residual(q_new, th_new)
            c_new = 0.5 * float(r_new @ r_new) + prior_cost(th_new) if np.all(np.isfinite(r_new)) else math.inf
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
        r, jq, jt = linearise(q, theta)
        step_size = float((np.abs(dt) / scale).max()) if nt else 0.0
        # A decrease of the cost (half the chi-square) below CONVERGED_DECREASE moves no
        # parameter by more than a few hundredths of its standard deviation.
        if (rel < 1e-9 or decrease < CONVERGED_DECREASE or (step_size < 1e-3 and rel < 1e-6) or step_size < 1e-5
                or cost < 1e-12 * n):  # fmt: skip
            converged = True
            break
    t_solve = time.perf_counter()
    # Marginal covariance of θ: Schur complement of the trajectory block,
    # scaled by the residual variance per degree of freedom, in the
    # coordinates z of the identifiable complement.
    n_res = int(np.count_nonzero(w_pose)) * 6 + int(np.count_nonzero(w_acc)) * 6
    s2 = max(2.0 * (cost - prior_cost(theta)) / max(1, n_res - nq - nz), 1e-300)
    ab, aqt, att, gq, gt = normal(r, jq, jt)
    from scipy.linalg import cho_solve_banded, cholesky_banded

    abl = ab.copy()
    abl[0] += 1e-12
    xt = cho_solve_banded((cholesky_banded(abl, lower=True), True), aqt) if nz else np.zeros((nq, 0))
    schur = att - prior_h - aqt.T @ xt  # the data's information
    # z is already scaled (1 mm, 0.1 deg, ...): its eigen-directions compare parameters of every kind.
    w, v = np.linalg.eigh(0.5 * (schur + schur.T)) if nz else (np.zeros(0), np.zeros((0, 0)))
    unident = []
    top = max(float(w.max()), 1e-300) if nz else 1.0
    to_scaled = basis / scale[:, None]
    for k in np.flatnonzero(w < IDENTIFIABILITY_RATIO * top):
        vec = to_scaled @ v[:, k]
        involved = np.flatnonzero(np.abs(vec) > 0.3)
        names = [_NAMES[free_idx[i]] for i in involved]
        gs = sorted({_GROUP_OF[free_idx[i]] for i in involved}, key=GROUPS.index)
        unident.append((names, "; ".join(MOTION_HINTS[g] for g in gs)))
    cov_z = np.linalg.pinv(schur / s2 + prior_h) if nz else np.zeros((0, 0))
    cov = basis @ cov_z @ basis.T
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.nan_to_num(cov / np.outer(std, std))
    for name in pinned:
        std[names_free.index(name)] = math.inf
    t_cov = time.perf_counter()
    result = CalibrationResult(
        names=list(names_free),
        units=[_UNITS[i] for i in free_idx],
        correction=theta[free_idx].copy(),
        std=std,
        correlation=corr,
        unidentifiable=unident,
        structural=structural,
        arm=arm,
        device=device,
        q=q,
        iterations=it,
        converged=bool(converged),
        cost=cost,
        rms=_block_rms(r, n, w_pose, w_acc),
        cost_history=history,
        information=w,
        directions=to_scaled @ v if nz else np.zeros((nt, 0)),
        timing={"build": t_build - t_start, "solve": t_solve - t_build, "covariance": t_cov - t_solve,
                "total": t_cov - t_start, "samples": float(n)},  # fmt: skip
    )
    _apply(result, theta, arm, device, geom, base0, grasp0)
    if unident:
        flat = sorted({x for names_, _ in unident for x in names_}, key=_NAMES.index)
        hints = sorted({h for _, h in unident})
        raise CalibrationError(
            f"parameters {flat} are not identifiable from this session (would need: {' | '.join(hints)}); "
            "fix them (leave them out of free=) or record that motion",
            flat,
            result,
        )
    if not converged:
        raise CalibrationError(
            f"the calibration did not converge in {it} iterations (parameters {list(names_free)}); check the "
            "set-up's starting values and the recording",
            list(names_free),
            result,
        )
    return result


def _block_rms(r: np.ndarray, n: int, w_pose: np.ndarray, w_acc: np.ndarray) -> dict[str, float]:
    rr = r.reshape(n, 12)
    pose = rr[w_pose > 0, :6]
    acc = rr[w_acc > 0, 6:]
    return {
        "pose": float(np.sqrt(np.mean(pose**2))) if pose.size else float("nan"),
        "acc": float(np.sqrt(np.mean(acc**2))) if acc.size else float("nan"),
    }


# ------------------------------------------------------------------ results
def _exp(w: np.ndarray) -> np.ndarray:
    return pin.exp3(np.asarray(w, dtype=float))


def corrected_placements(theta_base, theta_grasp, base0: pin.SE3, grasp0: pin.SE3, shoulder, wrist_in_tool):
    """Base and grasp after a correction (the calibration's parametrisation).

    Args:
        theta_base: ``(dx, dy, dz [m], rx, ry, rz [rad])``: rotation vector
            about the shoulder centre and translation, in the arm's base frame.
        theta_grasp: The same for the grasp, in the tool frame, the
            rotation about the wrist centre.
        base0: Base before the correction.
        grasp0: Grasp before the correction.
        shoulder: Shoulder centre in the arm's base frame [m].
        wrist_in_tool: Wrist centre in the tool frame under ``grasp0`` [m].
    """
    tb, tg = np.asarray(theta_base, dtype=float), np.asarray(theta_grasp, dtype=float)
    eb, eg = _exp(tb[3:]), _exp(tg[3:])
    c, w = np.asarray(shoulder, dtype=float), np.asarray(wrist_in_tool, dtype=float)
    base = pin.SE3(eb @ base0.rotation, eb @ (base0.translation - c) + c + tb[:3])
    grasp = pin.SE3(eg @ grasp0.rotation, eg @ (grasp0.translation - w) + w + tg[:3])
    return base, grasp


def _apply(result: CalibrationResult, theta, arm, device, geom, base0, grasp0) -> None:
    """The calibrated arm (URDF edits) and device from θ, and the setup values."""
    changes: dict = {}
    if device is not None:
        base, grasp = corrected_placements(theta[0:6], theta[6:12], base0, grasp0, arm.shoulder_position,
                                           grasp0.act(arm.wrist_in_hand))  # fmt: skip
        result.device = device.with_placements(base=base, grasp=grasp)
        changes["base"] = base
        changes["grasp"] = grasp
    xml = None
    if np.any(theta[12:17] != 0.0):
        xml = _edited_urdf(arm, geom, theta[12:15], theta[15], theta[16])
        changes["urdf_xml"] = xml
    placements = None
    misalign = [theta[_ERR0 + 9 * i + 3 : _ERR0 + 9 * i + 6] for i in range(2)]
    if np.any(theta[17:21] != 0.0) or np.any(np.array(misalign) != 0.0):
        placements = _sensor_placements(arm, geom, theta[17:19], theta[19:21], misalign)
        changes["accelerometers"] = placements
    # Bias and scale: written to the set-up, whose reader removes them from the readings.
    if any(_GROUP_OF[i] == "sensor_errors" and ("_bias_" in _NAMES[i] or "_scale_" in _NAMES[i])
           for i in np.flatnonzero(theta != 0.0)):  # fmt: skip
        changes["accelerometer_errors"] = [
            (tuple(float(x) for x in theta[_ERR0 + 9 * i : _ERR0 + 9 * i + 3]),
             tuple(float(x) for x in theta[_ERR0 + 9 * i + 6 : _ERR0 + 9 * i + 9]))
            for i in range(2)
        ]  # fmt: skip
    result.changes = changes
    if xml is not None or placements is not None:
        result.arm = _rebuild_arm(arm, xml, placements)


def _sensor_placements(arm: ArmModel, geom, along, about, misalign):
    from .model.arm import AccelerometerPlacement
    from .sim.simulate import link_of

    out = []
    for i, acc in enumerate(arm.accelerometers):
        f = arm.model.frames[acc.frame_id]
        u = geom.u_upper
        rot_u = pin.AngleAxis(float(about[i]), u).toRotationMatrix()
        c = geom.shoulder_in_3
        p = rot_u @ (f.placement.translation - c) + c + along[i] * u
        r = rot_u @ f.placement.rotation @ _exp(misalign[i])
        link = link_of(arm, acc.frame_id)
        m = link.placement.inverse() * pin.SE3(r, p)
        name = acc.name if acc.name not in _urdf_link_names(arm) else f"{acc.name}_calibrated"
        out.append(
            AccelerometerPlacement(
                name=name,
                parent=link.name,
                xyz=tuple(float(x) for x in m.translation),
                rpy=tuple(float(x) for x in pin.rpy.matrixToRpy(m.rotation)),
            )
        )
    return out


def _urdf_link_names(arm: ArmModel) -> set[str]:
    import xml.etree.ElementTree as ET

    root = ET.fromstring(arm.urdf_xml.encode("utf-8"))
    return {el.get("name") for el in root.iter("link")} | {el.get("name") for el in root.iter("joint")}


def _edited_urdf(arm: ArmModel, geom, d_shoulder, d_upper, d_forearm) -> str:
    """The arm's URDF with the first, elbow and second wrist joints' origins moved."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(arm.urdf_xml.encode("utf-8"))
    model = arm.model
    joints = {el.get("name"): el for el in root.iter("joint")}
    for k, delta in ((0, d_shoulder), (3, d_upper * geom.u_upper), (5, d_forearm * geom.u_forearm)):
        name = arm.joint_names[k]
        el = joints[name]
        origin = el.find("origin")
        if origin is None:
            origin = ET.SubElement(el, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
        xyz = np.array([float(x) for x in (origin.get("xyz") or "0 0 0").split()])
        rpy = np.array([float(x) for x in (origin.get("rpy") or "0 0 0").split()])
        o = pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)
        # jointPlacements = (parent joint frame -> parent link) * origin; delta is in the parent joint frame.
        to_link = model.jointPlacements[geom.ids[k]] * o.inverse()
        xyz = xyz + to_link.rotation.T @ np.asarray(delta, dtype=float)
        origin.set("xyz", " ".join(repr(float(x)) for x in xyz))
    return ET.tostring(root, encoding="unicode")


def edited_arm(arm: ArmModel, shoulder: npt.ArrayLike = (0.0, 0.0, 0.0), upper_arm: float = 0.0,
               forearm: float = 0.0) -> ArmModel:  # fmt: skip
    """The arm with its shoulder centre moved and segments lengthened, as the calibration edits it.

    Args:
        arm: The arm model.
        shoulder: Shoulder centre translation in the base frame [m].
        upper_arm: Upper-arm length change [m] (the elbow joint moves along the upper arm).
        forearm: Forearm length change [m] (the wrist joints move along the pronation axis).

    Returns:
        A new :class:`ArmModel` (sensors and hand frame where they were on their links).
    """
    xml = _edited_urdf(arm, _Geometry(arm), np.asarray(shoulder, dtype=float), float(upper_arm), float(forearm))
    return _rebuild_arm(arm, xml, None)


def _rebuild_arm(arm: ArmModel, xml: str | None, placements) -> ArmModel:
    accs = placements
    if accs is None:
        accs = [_placement_or_name(arm, a) for a in arm.accelerometers]
    text = xml if xml is not None else arm.urdf_xml
    return ArmModel(
        pin.buildModelFromXML(text), text, arm.urdf_path, list(arm.joint_names), arm.hand_frame, arm.gravity,
        accs, locked=dict(arm.locked) or None,
    )  # fmt: skip


def _placement_or_name(arm: ArmModel, acc):
    from .model.arm import AccelerometerPlacement
    from .sim.simulate import link_of

    if acc.name in _urdf_link_names(arm):
        return acc.name
    f = arm.model.frames[acc.frame_id]
    link = link_of(arm, acc.frame_id)
    m = link.placement.inverse() * f.placement
    return AccelerometerPlacement(acc.name, link.name, tuple(m.translation), tuple(pin.rpy.matrixToRpy(m.rotation)))


def write_calibrated_setup(result: CalibrationResult, setup, path: str | Path) -> list[Path]:
    """Write the calibrated set-up (and the edited URDF next to it when the arm changed).

    Args:
        result: From :func:`calibrate`.
        setup: The :class:`~armik_pin.model.setup.Setup` calibrated (its other keys are kept).
        path: The TOML to write; the URDF goes to ``<stem>.urdf`` beside it.

    Returns:
        The files written.
    """
    from .model.urdf import xyz_rpy_from_se3
    from .model.arm import AccelerometerPlacement

    path = Path(path)
    folder = path.resolve().parent
    written = []
    lines = [f"# Calibrated by armik-pin calibrate ({', '.join(result.names)})"]

    def rel(p: Path) -> str:
        try:
            return Path(p).resolve().relative_to(folder).as_posix()
        except ValueError:
            return Path(p).resolve().as_posix()

    lines.append("[model]")
    if "urdf_xml" in result.changes:
        urdf_out = path.with_suffix(".urdf")
        urdf_out.write_text(result.changes["urdf_xml"])
        written.append(urdf_out)
        lines.append(f'urdf = "{rel(urdf_out)}"')
    elif setup.urdf is not None:
        lines.append(f'urdf = "{rel(setup.urdf)}"')
    elif setup.urdf is None:
        from .model.anthropometry import generate_urdf

        urdf_out = path.with_suffix(".urdf")
        urdf_out.write_text(generate_urdf())
        written.append(urdf_out)
        lines.append(f'urdf = "{rel(urdf_out)}"')
    lines.append("joints = [" + ", ".join(f'"{j}"' for j in result.arm.joint_names) + "]")
    lines.append(f'hand_frame = "{setup.hand_frame}"')
    lines.append("gravity = [" + ", ".join(repr(float(g)) for g in setup.gravity) + "]")
    if setup.locked:
        lines.append("locked = { " + ", ".join(f"{k} = {float(v)!r}" for k, v in setup.locked.items()) + " }")
    accs = result.changes.get("accelerometers")
    if accs is None and setup.accelerometers is not None:
        accs = list(setup.accelerometers)
    errors = result.changes.get("accelerometer_errors")
    if errors is not None and accs is None:
        accs = ["acc_a", "acc_b"]  # the URDF frames the set-up uses without tables
    for i, a in enumerate(accs or []):
        lines.append("")
        lines.append("[[accelerometer]]")
        if isinstance(a, AccelerometerPlacement):
            lines.append(f'name = "{a.name}"')
            lines.append(f'parent = "{a.parent}"')
            lines.append("xyz = [" + ", ".join(repr(float(x)) for x in a.xyz) + "]")
            lines.append("rpy = [" + ", ".join(repr(float(x)) for x in a.rpy) + "]")
        else:
            lines.append(f'frame = "{a}"')
        if errors is not None:
            bias, scale = errors[i]
            lines.append("bias = [" + ", ".join(repr(float(x)) for x in bias) + "]   # [m/s²]")
            lines.append("scale = [" + ", ".join(repr(float(x)) for x in scale) + "]")
    if setup.device is not None:
        d = setup.device
        dev = result.device
        bxyz, brpy = xyz_rpy_from_se3(dev.base)
        gxyz, grpy = xyz_rpy_from_se3(dev.grasp)
        lines += ["", "[device]", f'urdf = "{rel(d.urdf)}"', "joints = [" + ", ".join(f'"{j}"' for j in d.joints) + "]",
                  f'tool_frame = "{d.tool_frame}"']  # fmt: skip
        for key, vals in (("base_xyz", bxyz), ("base_rpy", brpy), ("grasp_xyz", gxyz), ("grasp_rpy", grpy)):
            lines.append(f"{key} = [" + ", ".join(repr(float(x)) for x in vals) + "]")
        if d.locked:
            lines.append("locked = { " + ", ".join(f"{k} = {float(v)!r}" for k, v in d.locked.items()) + " }")
    path.write_text("\n".join(lines) + "\n")
    written.insert(0, path)
    return written


def heading(rotation: npt.ArrayLike, up: npt.ArrayLike) -> float:
    """Twist angle [rad] of a rotation about ``up`` (swing-twist decomposition), in (-π, π].

    The rotation is ``T · S`` (equally ``S' · T``) with ``T`` a turn about
    ``up`` and ``S``, ``S'`` turns about axes perpendicular to it; this is
    the angle of ``T`` (its quaternion is the rotation's quaternion with the
    vector part projected on ``up``). It is zero exactly when the rotation
    vector is perpendicular to ``up``.
    """
    quat = pin.Quaternion(np.asarray(rotation, dtype=float))
    u = np.asarray(up, dtype=float)
    ang = 2.0 * math.atan2(float(quat.vec() @ u), quat.w)
    return (ang + math.pi) % (2.0 * math.pi) - math.pi


def base_error_split(estimated: pin.SE3, reference: pin.SE3, arm: ArmModel) -> dict[str, float]:
    """A device base's error split into what a session identifies and the heading it cannot.

    The error ``E = estimated · reference⁻¹`` (arm base frame) is a turn
    about the vertical through the shoulder centre by ``heading`` (the
    twist about ``arm.up`` of its rotation, :func:`heading`) followed by the
    rest; the rest is what calibration can recover.

    Args:
        estimated: Device base in the arm's base frame (e.g. calibrated).
        reference: The true (or measured) base.
        arm: The arm model (its ``up`` and shoulder centre).

    Returns:
        ``heading`` [rad] (not identifiable), ``rotation`` [rad] (angle of
        the rest of the rotation error) and ``translation`` [m] (distance
        of the base origins once the heading is turned back about the
        shoulder), plus ``rotation_total`` [rad] and ``translation_total`` [m]
        of the whole error.
    """
    u = np.asarray(arm.up, dtype=float)
    c = np.asarray(arm.shoulder_position, dtype=float)
    r_err = estimated.rotation @ reference.rotation.T
    psi = heading(r_err, u)
    back = pin.AngleAxis(-psi, u).toRotationMatrix()
    rest = back @ r_err
    t_rest = back @ (estimated.translation - c) + c - reference.translation
    return {
        "heading": psi,
        "rotation": float(np.linalg.norm(pin.log3(rest))),
        "translation": float(np.linalg.norm(t_rest)),
        "rotation_total": float(np.linalg.norm(pin.log3(r_err))),
        "translation_total": float(np.linalg.norm(estimated.translation - reference.translation)),
    }


def perturbed_device(device, arm: ArmModel, base_error: npt.ArrayLike, grasp_error: npt.ArrayLike):
    """A device with its base and grasp moved by 6-vectors ``(dx, dy, dz [m], rx, ry, rz [rad])``.

    The calibration's parametrisation (:func:`corrected_placements`).
    """
    base, grasp = corrected_placements(base_error, grasp_error, device.base, device.grasp, arm.shoulder_position,
                                       device.grasp.act(arm.wrist_in_hand))  # fmt: skip
    return device.with_placements(base=base, grasp=grasp)
