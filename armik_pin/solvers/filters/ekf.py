"""Extended Kalman filter on the full Pinocchio model (method ``ekf``).

State: ``x = (q, q̇, q̈)`` of the seven joints (21 values: [rad], [rad/s],
[rad/s²]) with a white-jerk motion model per joint (the same motion prior as
:mod:`armik_pin.solvers.filters.kalman`, see :func:`~armik_pin.solvers.filters.kalman.motion_psd`).

Measurement (12 values per sample), predicted by the Pinocchio model itself:

* the hand pose on SE(3) as a log-map residual: position error
  ``p_meas - p(q)`` in the base frame [m] and rotation error
  ``log3(R(q)ᵀ R_meas)`` in the hand frame [rad];
* all three axes of both accelerometers [m/s²]: the classical acceleration
  of each sensor origin minus gravity, in the sensor frame, at the sensor's
  true placement (off-axis offsets included), so gravity, centripetal,
  tangential and Coriolis terms are all modelled — the terms the paper
  neglects.

Jacobians are analytic, from Pinocchio's kinematic derivatives
(:func:`pinocchio.computeForwardKinematicsDerivatives`,
:func:`pinocchio.getFrameAccelerationDerivatives`) plus the correction from
spatial to classical acceleration (``ω × v``) and the derivative of the
gravity term; :func:`measurement_residual` returns them, and a test checks
them against central finite differences.

Why an EKF (and not an error-state filter or a UKF):
    The state lives in a vector space (seven bounded revolute angles, no
    rotation in the state), so an error-state formulation would add nothing:
    the only manifold is the hand pose *measurement*, handled by the SE(3)
    log-map residual with its exact Jacobian (``Jlog3``). The measurement
    function is smooth and, at 100 Hz, nearly linear over the one-sample
    uncertainty (about a milliradian), so the linearisation error is far
    below the sensor noise. A UKF would need 43 sigma points, each a full
    forward-kinematics pass with velocities and accelerations (about 10 µs
    each from Python, i.e. > 400 µs per sample), beyond the 300 µs budget;
    the EKF needs one derivative pass.

Accelerometer errors: the per-run bias, scale and misalignment errors of
the sensor model are treated as white noise of the same variance
(:meth:`~armik_pin.solvers.filters.kalman.SensorNoise.from_models`). Adding the six
offsets to the state (27 states) was tried: over 8-10 s sessions the
offsets and the swivel angle are hard to separate while the arm moves
little, and the angles got worse on four of the five benchmark tasks (e.g.
``reach_forward`` with a 0.3 m/s² offset injected on sensor A: 0.35° mean
RMS without the offset states, 0.83° with them), so the state stays
(q, q̇, q̈).

Adaptive measurement noise (``adaptive_noise``, default on, time constant
:data:`ADAPTIVE_TIME`): the noise presets can be optimistic for the data (a
hand pose from markers filtered with the robot-encoder preset, a subject
whose segment lengths vary by millimetres). Each measurement group (hand
position, hand orientation, accelerometers) then uses the larger of its
preset variance and the level its innovations show, ``mean(y² - (H P
Hᵀ)_ii)`` over about a second (covariance matching, Mehra 1972). With
consistent data the innovations stay within ``H P Hᵀ + R`` and nothing
changes (the simulated benchmark is identical with and without); with an
over-confident preset the filter follows the data's own level instead of
gating most samples and wandering: on the Vicon trial of ``armik-pin
import-c3d`` with the encoder preset the mean joint RMS was 5–30° depending
on rounding-level perturbations of the input, and was 1.6° with the
adaptation (2.3° with the optical preset; now 2.0° and 2.2°: the markers'
white noise, about 0.065 mm, also rejects the encoder preset, see below). ``Estimate.extra["noise_std"]``
and :attr:`EKFEstimator.noise_std` give the level used; :func:`estimate`
reports a level well above the preset (:data:`NOISE_WARNING_RATIO`).

The innovations alone do not reveal a preset that is far too confident:
with a tiny ``R`` the state follows the hand-pose noise, ``H P Hᵀ`` grows
with the noisy rates it then estimates and absorbs the innovations, while
the noisy joint accelerations spoil the accelerometer prediction, so the
covariance matching raised the *accelerometers'* level and the filter, left
with the hand pose, followed a wrong swivel for seconds (human.urdf, random
reaches, 0.5 mm / 0.3° data with the encoder preset: 8–14× the matched
preset's error on four of six seeds; the benchmark's reach_forward seed 0:
3.9×). So the measurements' own white-noise level is estimated besides, from
their fourth differences, independently of the filter
(:class:`~armik_pin.solvers.filters.noise_level.NoiseLevel`, a median over the last
0.5 s): where it exceeds a group's preset variance by
:data:`~armik_pin.solvers.filters.noise_level.NOISE_REJECT_RATIO` (possible from the
tenth sample on; with a right preset practically never), the data reject the
preset and that group's floor is the data's level from then on; the
covariance, computed so far with the rejected noise, is scaled by the same
ratio (the measured directions were that much less certain). With a right
preset nothing changes.

Initialisation: from the closed-form solution
(:class:`~armik_pin.solvers.closed_form.analytic.AnalyticEstimator`) at the first
complete sample, zero velocity and acceleration; the angle covariance is the
closed form's own at that sample, propagated from the sensor noise
(:func:`~armik_pin.solvers.filters.kalman.closed_form_covariance`, a full 7×7 matrix
mostly along the swivel direction), the velocity and acceleration variances
``σ_v0²``, ``σ_a0²``. An explicit ``initial_state`` replaces all that; it
is the state at the first sample, which is an update without a prediction
(a prediction over ``dt`` first let the velocity absorb the initial angles'
mismatch with the first measurement divided by ``dt``: a 5° elbow offset
became a 3 rad/s elbow velocity).

Per-sample status (``Estimate.status``):

* ``"ok"``: full update (the first sample carries the closed-form status
  of the initialisation instead).
* ``"missing"``: some measurement is not finite; prediction only (the
  estimate stays finite and its ``std`` grows).
* ``"gated"`` (this module's; listed in :data:`armik_pin.estimate.STATUSES`):
  the hand-pose block or the accelerometer block failed the innovation gate
  and was not used for this sample (the other block was). The gate is a chi-square test of the
  block's normalised innovation squared ``yᵀ S⁻¹ y`` with 6 degrees of
  freedom at ``gate_probability`` (default 0.9999, threshold 27.86: a
  correct measurement is rejected once in 10,000 samples). After
  ``max_gated`` consecutive rejections of a block the block is accepted
  unconditionally until one of its samples passes the gate again, so a real
  jump (or a persistent model mismatch) cannot lock the filter out. (A
  first version accepted only the one next sample and then gated again:
  on the Vicon trial of ``armik-pin import-c3d``, whose hand pose the
  fixed-shoulder model cannot follow to the encoder preset's 0.03 mm, it
  rejected 447 of 580 samples and drifted to 74° mean joint RMS.)
  ``Estimate.extra["gated_pose"]`` and ``["gated_accel"]`` tell which block.
  A block rejected on more than :data:`GATED_WARNING_SHARE` of the samples
  means the noise model does not fit the data: :func:`estimate` warns
  (:class:`~armik_pin.exceptions.NoiseModelWarning`, with the preset to try).

Divergence (``reacquire``, default on): the normalised innovations squared
of both blocks are summed over windows of :data:`CONSISTENCY_WINDOW`; a
window far above its chi-square band (:data:`CONSISTENCY_PROBABILITY`)
means the filter may have lost the solution (the mirror elbow, after a
wrong preset let it drift), and the closed form's discrete hypotheses at
that sample are scored against the accelerometers
(:meth:`EKFEstimator._best_hypothesis`); when one fits clearly better than
the state, the filter restarts there (zero rates, the closed form's
covariance, the adaptive noise forgotten) — at the first sample from then on
where the arm's acceleration field seen by the sensors (``|α| + |ω|²``) is
within the restart's prior (``σ_a0 + σ_v0²``), not in the middle of a throw. ``Estimate.extra["reinit"]``
marks those samples, :attr:`EKFEstimator.reinitialisations` counts them.

Outliers: a sample with a non-finite value is ``"missing"`` (prediction
only); a finite block no sensor can produce (a specific-force component
above :data:`~armik_pin.inputs.MAX_SPECIFIC_FORCE`, a hand farther
than :data:`~armik_pin.inputs.MAX_HAND_DISTANCE` from the
shoulder) is left out like a gated one (status ``"gated"``), and an update
that fails numerically leaves the prediction as the state (both blocks
gated): the state never turns NaN.

Time steps: ``dt`` must be positive and finite (:meth:`EKFEstimator.step`
raises :class:`~armik_pin.exceptions.InputError` naming the sample, the
state unchanged).

Gaps: after more than ``max_gated`` missing samples in a row, or a gap
without an update longer than :attr:`EKFEstimator.restart_gap` (the time
over which the white-jerk prior's angle variance reaches 1 rad²), the filter
restarts from the closed form at the next complete sample (hinted by its
last estimate), as at the start: the white-jerk extrapolation over such a
gap is no better than a lost lock (on the Vicon trial of ``armik-pin
import-c3d`` a 0.3 s marker gap left the prediction tens of degrees off, and
the gate then rejected both blocks).

Joint limits: after each update a state outside the limits is projected
back (angle set to the limit, velocity and acceleration components pointing
further out set to zero), in the metric of the updated covariance, so the
correlated joints move with the constrained one (:meth:`EKFEstimator._project`;
clipping the one joint left a state whose hand pose the next measurements
contradicted, and the gate rejected them while the elbow ran 35° off).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.linalg.lapack import dposv as _dposv
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dtrtrs as _dtrtrs

from ...result import Estimate
from ...solvers.options import option_names
from ...exceptions import InputError, NoiseModelWarning
from ...model.arm import ArmModel
from ...io.recording import Recording
from ...inputs import acc_floats, hand_pose_floats, plausible_acc, plausible_position
from .noise_level import NOISE_REJECT_RATIO, NoiseLevel
from .kalman import (
    INITIAL_ACCELERATION_STD,
    INITIAL_VELOCITY_STD,
    MAX_VARIANCE,
    MOVEMENT_AMPLITUDE,
    MOVEMENT_DURATION,
    SensorNoise,
    _check_dt,
    closed_form_covariance,
    measurement_variance,
    motion_psd,
    white_jerk_matrices,
)

#: Floor of the measurement variances (position [m²], orientation [rad²],
#: specific force [(m/s²)²]): 1e-8 of each measurement's scale (1 m, 1 rad,
#: 10 m/s²) as a standard deviation. Below it (the noiseless presets give
#: ~1e-24) the innovation covariance S is singular to double precision and
#: the update is garbage; at it, cond(S) stays below ~1e10.
_R_FLOOR = np.array([1e-8**2] * 3 + [1e-8**2] * 3 + [1e-7**2] * 6)

#: Status of a sample where a measurement block was rejected by the innovation gate.
GATED = "gated"

_DIAG12 = np.diag_indices(12)
_EYE21 = np.eye(21)
_ZERO21 = np.zeros((21, 21))
_ALL12 = np.ones(12, dtype=bool)
_BLOCKS = (slice(0, 6), slice(6, 12))
_BLOCK_MASKS = (np.arange(12) < 6, np.arange(12) >= 6)
#: The measurement groups of one noise level: hand position, hand orientation, accelerometers.
_GROUPS = (slice(0, 3), slice(3, 6), slice(6, 12))
_GROUP_FIRST = np.array([g.start for g in _GROUPS])  # one component of each group
_GROUP_SPREAD = np.array([[float(g.start <= i < g.stop) for g in _GROUPS] for i in range(12)])  # group → components
_GROUP_MEAN = _GROUP_SPREAD.T / _GROUP_SPREAD.sum(axis=0)[:, None]  # components → group mean

#: Default time constant [s] of the adaptive measurement noise: each group's
#: variance is the larger of the preset's and the innovations' own, averaged
#: over about this long (covariance matching, R. Mehra, "Approaches to
#: adaptive filtering", IEEE TAC 17(5), 1972). When the preset is right it
#: stays at the preset; when the data are noisier (a marker-based hand pose
#: filtered with the encoder preset, a subject the model does not fit) the
#: filter follows the data's own level instead of gating most samples.
ADAPTIVE_TIME = 1.0

#: Cap of one innovation's contribution to the adaptive noise, in units of its
#: predicted variance ``S_ii`` (a 3σ glitch moves the mean by at most
#: ``9 dt / ADAPTIVE_TIME`` of ``S_ii``).
ADAPTIVE_CAP = 9.0



@dataclass
class MeasurementPrediction:
    """Predicted measurements and their Jacobians at one state.

    Attributes:
        hand: Predicted hand pose in the base frame (translation [m]).
        acc: Predicted specific forces of sensors A and B, each in its own
            frame [m/s²], shape (6,).
        jac_hand_local: Hand frame Jacobian in the hand (LOCAL) frame, (6, 7).
        jac_acc: Jacobian of ``acc`` with respect to the state
            ``(q, q̇, q̈)``, shape (6, 21).
    """

    hand: pin.SE3
    acc: np.ndarray
    jac_hand_local: np.ndarray
    jac_acc: np.ndarray


def predict_measurements(arm: ArmModel, x: npt.ArrayLike, data: pin.Data | None = None) -> MeasurementPrediction:
    """Hand pose and accelerometer readings the model predicts at a state.

    Args:
        arm: The arm model (sensor placements from its frames).
        x: State ``(q, q̇, q̈)`` [rad, rad/s, rad/s²], shape (21,).
        data: Pinocchio data to use (default: ``arm.data``).

    Returns:
        The prediction with analytic Jacobians.
    """
    x = np.asarray(x, dtype=float)
    if x.shape != (21,):
        raise InputError(f"state must have shape (21,) (q, q̇, q̈), got {x.shape}")
    hand, acc, jh, jac = _predict(arm, arm.data if data is None else data, x)
    return MeasurementPrediction(hand=hand.copy(), acc=acc, jac_hand_local=jh, jac_acc=jac)


def _predict(arm: ArmModel, data: pin.Data, x: np.ndarray) -> tuple[pin.SE3, np.ndarray, np.ndarray, np.ndarray]:
    """Unchecked core of :func:`predict_measurements` (hot path of the filter)."""
    model = arm.model
    q, v, a = x[:7], x[7:14], x[14:]
    pin.computeForwardKinematicsDerivatives(model, data, q, v, a)
    pin.updateFramePlacements(model, data)
    hand = data.oMf[arm.hand_frame_id]
    jh = pin.getFrameJacobian(model, data, arm.hand_frame_id, pin.LOCAL)
    acc = np.empty(6)
    jac = np.empty((6, 21))
    g = arm.gravity
    for i, sensor in enumerate(arm.accelerometers):
        fid = sensor.frame_id
        v_dq, a_dq, a_dv, a_da = pin.getFrameAccelerationDerivatives(model, data, fid, pin.LOCAL)
        vel = pin.getFrameVelocity(model, data, fid, pin.LOCAL)
        lin = pin.getFrameAcceleration(model, data, fid, pin.LOCAL).linear
        sw = pin.skew(vel.angular)
        sv = pin.skew(vel.linear)
        rg = data.oMf[fid].rotation.T @ g
        r3 = slice(3 * i, 3 * i + 3)
        # Classical acceleration = spatial linear part + ω × v (frame origin).
        acc[r3] = lin + sw @ vel.linear - rg
        # d(ω × v) = ω × dv - v × dω;  d(-Rᵀg)/dq = -[Rᵀg]× J_ω, because a
        # rotation δθ of the sensor frame turns Rᵀg into Rᵀg + (Rᵀg) × δθ.
        jac[r3, :7] = a_dq[:3] + sw @ v_dq[:3] - sv @ v_dq[3:] - pin.skew(rg) @ a_da[3:]
        jac[r3, 7:14] = a_dv[:3] + sw @ a_da[:3] - sv @ a_da[3:]
        jac[r3, 14:] = a_da[:3]
    return hand, acc, jh, jac


def measurement_residual(
    arm: ArmModel,
    x: npt.ArrayLike,
    hand_position: npt.ArrayLike,
    hand_rotation: npt.ArrayLike,
    acc: npt.ArrayLike,
    data: pin.Data | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Measurement residual (measured minus predicted) and its Jacobian.

    Args:
        arm: The arm model.
        x: State ``(q, q̇, q̈)``, shape (21,).
        hand_position: Measured hand position in the base frame [m], (3,).
        hand_rotation: Measured hand orientation base←hand, (3, 3).
        acc: Measured specific forces of A then B in their frames [m/s²], (6,).
        data: Pinocchio data to use (default: ``arm.data``).

    Returns:
        ``(r, H)``: the residual (12,) — position [m] in the base frame,
        rotation ``log3(R(q)ᵀ R_meas)`` [rad] in the hand frame, then the six
        accelerometer axes [m/s²] — and ``H = -∂r/∂x`` (12, 21), the
        measurement Jacobian of the filter.
    """
    x = np.asarray(x, dtype=float)
    if x.shape != (21,):
        raise InputError(f"state must have shape (21,) (q, q̇, q̈), got {x.shape}")
    return _residual(
        arm,
        arm.data if data is None else data,
        x,
        np.asarray(hand_position, dtype=float),
        np.asarray(hand_rotation, dtype=float),
        np.asarray(acc, dtype=float),
    )


def _residual(
    arm: ArmModel, data: pin.Data, x: np.ndarray, pos: np.ndarray, rot: np.ndarray, acc: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Unchecked core of :func:`measurement_residual` (hot path of the filter)."""
    hand, acc_pred, jh, jac = _predict(arm, data, x)
    r_hand = hand.rotation
    err = r_hand.T @ rot
    res = np.empty(12)
    res[:3] = pos - hand.translation
    res[3:6] = pin.log3(err)
    res[6:] = acc - acc_pred
    h = np.zeros((12, 21))
    h[:3, :7] = r_hand @ jh[:3]
    # R(q + δq) = R exp(J_ω δq): log3(exp(-J_ω δq) E) = log3(E exp(-Eᵀ J_ω δq))
    # ≈ log3(E) - Jlog3(E) Eᵀ J_ω δq.
    h[3:6, :7] = pin.Jlog3(err) @ err.T @ jh[3:]
    h[6:] = jac
    return res, h


#: Length [s] of the windows over which the innovation sequence is checked
#: for consistency: the sum of the normalised innovations squared of both
#: blocks (12 degrees of freedom a sample) over a window is chi-square with
#: ``12 n`` degrees of freedom when the filter is right; far above its band
#: (:data:`CONSISTENCY_PROBABILITY`) the filter has lost the solution (or the
#: noise model is wrong), and it checks the closed form's discrete
#: hypotheses (:meth:`EKFEstimator._best_hypothesis`).
CONSISTENCY_WINDOW = 0.25

#: Upper-tail probability of the consistency band (a right filter leaves it
#: once in 10,000 windows).
CONSISTENCY_PROBABILITY = 0.9999

#: Cap of one sample's NIS in the window sum (one glitch cannot fail a window alone).
CONSISTENCY_CAP = 1000.0

#: Score margin (sum of squared residuals over the preset variances, i.e.
#: twice a log-likelihood ratio) by which a hypothesis must beat the current
#: solution to replace it: odds of e^10 ≈ 22,000 to 1.
HYPOTHESIS_MARGIN = 20.0


def chi2_quantile_6dof(probability: float) -> float:
    """Quantile of the chi-square distribution with 6 degrees of freedom.

    For an even number of degrees of freedom the tail is elementary:
    ``P(X > x) = exp(-x/2) (1 + x/2 + (x/2)²/2)``; it is inverted by
    bisection (to 1e-12 relative).

    Args:
        probability: Lower-tail probability in (0, 1).

    Returns:
        ``x`` with ``P(X <= x) = probability``.
    """
    tail = 1.0 - float(probability)
    lo, hi = 0.0, 1000.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        u = 0.5 * mid
        if math.exp(-u) * (1.0 + u + 0.5 * u * u) > tail:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


def _as_vector(x: npt.ArrayLike, n: int, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise InputError(f"{name} must have shape ({n},), got {np.shape(x)}")
    return arr


class EKFEstimator:
    """Streaming EKF on the Pinocchio model, one sample at a time.

    Args:
        arm: The arm model (its accelerometer frames are the true placements).
        initial: Configuration hint [rad] for the closed-form initialisation.
        rate: Sampling rate [Hz] (time step of :meth:`step` when ``dt`` is not given).
        movement_amplitude: Amplitude [rad] of the minimum-jerk movement of
            the white-jerk prior (:func:`~armik_pin.solvers.filters.kalman.motion_psd`).
        movement_duration: Its duration [s].
        noise: Sensor noise (:class:`~armik_pin.solvers.filters.kalman.SensorNoise`;
            default from ``accel_noise`` and ``pose_noise``).
        jerk_density: Per-joint white-jerk density [rad²/s⁵] (overrides the movement).
        gate_probability: Chi-square gate of each 6-dim measurement block
            (``None`` disables gating).
        max_gated: Consecutive rejections of a block after which it is
            accepted unconditionally until it passes the gate again.
        adaptive_noise: Time constant [s] of the adaptive measurement noise
            (see the module docstring), ``None`` for the presets as given.
        reacquire: Check the innovations' consistency and re-initialise
            from the most likely closed-form hypothesis when the filter is
            lost (see the module docstring).
        iterations: Most Gauss-Newton iterations of the update (iterated
            EKF); 1 is the plain EKF.
        relinearise: An update that moves an angle by more than this [rad]
            is relinearised at the new state and repeated (up to
            ``iterations``); ordinary steps (≪ 1 mrad) need one pass.
        initial_state: Start at this state instead of the closed form:
            angles (7,) [rad] at rest, or the full (21,) state.
        initial_std: Std [rad] of the initial angles when ``initial_state``
            is given (default: the typical closed-form std,
            :func:`~armik_pin.solvers.filters.kalman.measurement_variance`).
        initial_velocity_std: Prior std of the initial velocity [rad/s].
        initial_acceleration_std: Prior std of the initial acceleration [rad/s²].
        accel_noise: Accelerometer error model
            (:class:`armik_pin.model.noise.AccelerometerNoise`) to derive ``noise``
            from when ``noise`` is not given (default ``ADXL202``).
        pose_noise: Hand-pose error model (:class:`armik_pin.model.noise.PoseNoise`),
            likewise (default ``ROBOT_ENCODERS``).
        jit: Compile the hinted closed form of the restarts (see
            :class:`armik_pin.solvers.closed_form.analytic.AnalyticEstimator`).

    Attributes:
        x: State ``(q, q̇, q̈)`` (21,) [rad, rad/s, rad/s²] (``None`` before the first sample).
        P: Its covariance (21, 21).
        event: What the last :meth:`step` did besides an update: ``"start"``,
            ``"restart"`` (after a gap), ``"reinit"`` (re-initialised from a
            closed-form hypothesis, see ``reacquire``) or ``None``.
        reinitialisations: Number of re-initialisations since the last reset.
        restarts: Number of restarts after a gap since the last reset.
        restart_gap: Time [s] without an update after which the filter
            restarts (the white-jerk prior's angle variance reaches 1 rad²).
        last_gated: Whether the hand-pose and accelerometer blocks were left
            out at the last sample.
        last_nis: Their normalised innovations squared at the last sample
            (NaN where not computed).
    """

    def __init__(
        self,
        arm: ArmModel,
        initial: npt.ArrayLike | None = None,
        rate: float = 100.0,
        movement_amplitude: float = MOVEMENT_AMPLITUDE,
        movement_duration: float = MOVEMENT_DURATION,
        noise: SensorNoise | None = None,
        jerk_density: npt.ArrayLike | None = None,
        gate_probability: float | None = 0.9999,
        max_gated: int = 10,
        iterations: int = 5,
        relinearise: float = 1e-3,
        initial_state: npt.ArrayLike | None = None,
        initial_std: float | None = None,
        initial_velocity_std: float = INITIAL_VELOCITY_STD,
        initial_acceleration_std: float = INITIAL_ACCELERATION_STD,
        accel_noise=None,
        pose_noise=None,
        jit: bool | None = None,
        adaptive_noise: float | None = ADAPTIVE_TIME,
        reacquire: bool = True,
    ) -> None:
        from ..closed_form.streaming import AnalyticEstimator
        from .kalman import _check_rate
        from .mirror import MirrorTest

        self.arm = arm
        self.rate = _check_rate(rate)
        self.noise = SensorNoise.from_models(accel_noise, pose_noise) if noise is None else noise
        self.q_variance = measurement_variance(arm, self.noise)
        if jerk_density is None:
            self.jerk_density = np.full(7, motion_psd(movement_amplitude, movement_duration, 3))
        else:
            self.jerk_density = np.broadcast_to(np.asarray(jerk_density, dtype=float), (7,)).copy()
            if not np.all(np.isfinite(self.jerk_density) & (self.jerk_density > 0)):
                raise InputError(f"jerk_density must be positive and finite, got {jerk_density!r}")
        n = self.noise
        self.r_diag = np.maximum(
            np.array([n.position_std**2] * 3 + [n.orientation_std**2] * 3 + [n.accel_std**2] * 6), _R_FLOOR
        )
        if adaptive_noise is not None and not (isinstance(adaptive_noise, (int, float)) and adaptive_noise > 0.0):
            raise InputError(f"adaptive_noise must be a positive time constant [s] or None, got {adaptive_noise!r}")
        self.adaptive_noise = None if adaptive_noise is None else float(adaptive_noise)
        if gate_probability is None:
            self.gate = math.inf
        else:
            if not (isinstance(gate_probability, (int, float)) and 0.0 < gate_probability < 1.0):
                raise InputError(f"gate_probability must be in (0, 1) or None, got {gate_probability!r}")
            self.gate = chi2_quantile_6dof(gate_probability)
        if not (isinstance(max_gated, int) and max_gated >= 0):
            raise InputError(f"max_gated must be a non-negative integer, got {max_gated!r}")
        self.max_gated = max_gated
        if not (isinstance(iterations, int) and iterations >= 1):
            raise InputError(f"iterations must be a positive integer, got {iterations!r}")
        self.iterations = iterations
        self.relinearise = float(relinearise)
        if not isinstance(reacquire, bool):
            raise InputError(f"reacquire must be True or False, got {reacquire!r}")
        self.reacquire = reacquire
        self._window_size = max(2, int(round(CONSISTENCY_WINDOW * self.rate)))
        from scipy.stats import chi2

        # upper quantile of the window's NIS sum (12 degrees of freedom a sample)
        self._window_threshold = float(chi2.ppf(CONSISTENCY_PROBABILITY, 12 * self._window_size))
        self.restart_gap = (20.0 * MAX_VARIANCE / float(np.max(self.jerk_density))) ** 0.2
        self._shoulder = tuple(float(v) for v in arm.shoulder_position)
        self._analytic = AnalyticEstimator(arm, initial=initial, jit=jit)
        self._mirror = MirrorTest(arm, self.noise.accel_std)
        self._level = NoiseLevel(self.rate)
        self._r_groups = self.r_diag[_GROUP_FIRST]  # the preset's variance per group
        self._reject_level = NOISE_REJECT_RATIO * self._r_groups
        # the acceleration field [1/s²] a restart at rest covers: |α| + |ω|² within the
        # prior's spread of the joint accelerations and squared rates
        self._calm = float(initial_acceleration_std) + float(initial_velocity_std) ** 2
        self._analytic.compile_hinted()  # restarts after a gap solve hinted: no stall in a loop
        self._data = arm.model.createData()
        self._prior = np.concatenate(
            [self.q_variance, np.full(7, initial_velocity_std**2), np.full(7, initial_acceleration_std**2)]
        )
        self._initial_state = None
        if initial_state is not None:
            s = np.asarray(initial_state, dtype=float).reshape(-1)
            if s.shape == (7,):
                s = np.concatenate([s, np.zeros(14)])
            s = _as_vector(s, 21, "initial_state")
            if not np.all(np.isfinite(s)):
                raise InputError("initial_state is not finite")
            self._initial_state = s
        self._initial_std = initial_std
        self._dt = None
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget the state (the next complete sample re-initialises)."""
        self._analytic.reset()
        self.x = None
        self.P = None
        self._gated_run = [0, 0]
        self._missing_run = 0
        self._gap = 0.0
        self._count = 0
        self._window = [0.0, 0]
        self._suspect = False
        self._last_consistent = None
        self.event = None
        self.reinitialisations = 0
        self.restarts = 0
        self.last_gated = (False, False)
        self.last_nis = [math.nan, math.nan]
        self.r_eff = self.r_diag.copy()
        self._rejected = np.zeros(3, dtype=bool)
        self._r_base = self.r_diag.copy()  # the preset, or the data's level where it rejects the preset
        self._excess = np.zeros(3)  # EWMA of the innovation power beyond H P Hᵀ, per group
        self._level.reset()
        self._at_initial = False
        if self._initial_state is not None:
            p = self._prior.copy()
            if self._initial_std is not None:
                p[:7] = float(self._initial_std) ** 2
            self.x = self._initial_state.copy()
            self.P = np.diag(p)
            self._project()
            self._at_initial = True

    def _matrices(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        if dt != self._dt:
            f1, q1 = white_jerk_matrices(dt, 3)
            self._F = np.kron(f1, np.eye(7))
            self._FT = self._F.T.copy()
            self._Q = np.kron(q1, np.diag(self.jerk_density))
            self._dt = dt
        return self._F, self._Q

    def _project(self, weighted: bool = False) -> None:
        """Bring the state back inside the joint limits.

        The angle of a joint beyond a limit is set to the limit, and its velocity and
        acceleration when they point further out are set to zero (so the prediction
        does not push it through the stop again). ``weighted`` (after an update, with
        its posterior ``P``): the angle constraints are imposed in the metric of ``P``
        (the conditional mean given the constraints, D. Simon and T. L. Chia,
        "Kalman filtering with state equality constraints", IEEE TAES 38(1), 2002),
        so the correlated joints move with the clipped one: clipping one joint of a
        correlated update (an elbow pinned at its stop, the update having spread
        the "beyond straight" hand pose over the shoulder and wrist) left a state
        whose hand pose the measurements then contradicted, and the gate rejected
        them while the estimate drifted. ``P`` is kept (conservative).
        """
        x = self.x
        lower, upper = self.arm.lower, self.arm.upper
        lo = x[:7] < lower
        hi = x[:7] > upper
        if not (lo.any() or hi.any()):
            return
        if weighted and self.P is not None:
            x0 = x.copy()
            fixed: dict[int, float] = {}
            for _ in range(7):
                for i in np.flatnonzero(lo | hi):
                    fixed.setdefault(int(i), float(lower[i] if lo[i] else upper[i]))
                idx = np.fromiter(fixed, dtype=int)
                target = np.fromiter(fixed.values(), dtype=float)
                pd = self.P[:, idx]
                try:
                    corr = np.linalg.solve(pd[idx], x0[idx] - target)
                except np.linalg.LinAlgError:
                    corr = np.linalg.lstsq(pd[idx], x0[idx] - target, rcond=None)[0]
                x[:] = x0 - pd @ corr
                x[idx] = target
                lo = x[:7] < lower
                hi = x[:7] > upper
                if not (lo.any() or hi.any()):  # the correlated joints may have crossed a limit too
                    break
            # the constrained joints (at their limits now) and any left beyond one
            for i, v in fixed.items():
                if v == lower[i]:
                    lo[i] = True
                else:
                    hi[i] = True
        x[:7] = np.clip(x[:7], lower, upper)
        for off in (7, 14):
            seg = x[off : off + 7]
            seg[lo & (seg < 0.0)] = 0.0
            seg[hi & (seg > 0.0)] = 0.0

    @property
    def q(self) -> np.ndarray:
        """Current angles [rad], (7,) (NaN before initialisation)."""
        return np.full(7, np.nan) if self.x is None else self.x[:7].copy()

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of the current angles [rad], (7,)."""
        if self.P is None:
            return np.full(7, np.nan)
        # A variance below zero is rounding in a near-certain direction (the noiseless
        # presets, variances ~1e-24): it is zero, not NaN.
        return np.sqrt(np.maximum(np.diag(self.P)[:7], 0.0))

    @property
    def noise_std(self) -> np.ndarray:
        """Measurement noise the filter uses now, per axis (3,): hand position [m] and
        orientation [rad] in the hand frame, specific force [m/s²] in the sensor frames —
        the preset's, or the data's own level where that is higher (``adaptive_noise``)."""
        return np.sqrt(self.r_eff[[0, 3, 6]])

    # ------------------------------------------------------------------ step
    def step(self, hand_pose, acc_a: npt.ArrayLike, acc_b: npt.ArrayLike, dt: float | None = None) -> tuple[np.ndarray, str]:
        """One sample: predict, then update with the hand pose and both accelerometers.

        Args:
            hand_pose: Hand pose in the base frame (``pin.SE3`` or
                ``(position [m], quaternion x, y, z, w)``).
            acc_a: Specific force of sensor A in its frame [m/s²], (3,).
            acc_b: Specific force of sensor B in its frame [m/s²], (3,).
            dt: Time since the previous sample [s] (default ``1 / rate``).

        Returns:
            ``(q, status)``: angles [rad] and ``"ok"``, ``"missing"`` or ``"gated"``
            (or the closed-form status of an initialising sample).

        Raises:
            InputError: ``dt`` is not a positive finite number (the message
                names the sample; the state is unchanged), or the sample is
                malformed.
        """
        k = self._count
        step_dt = 1.0 / self.rate if dt is None else _check_dt(dt, k)
        p, r = hand_pose_floats(hand_pose)
        fa, fb = acc_floats(acc_a, "acc_a"), acc_floats(acc_b, "acc_b")
        pos, rot = np.array(p, dtype=float), np.array(r, dtype=float).reshape(3, 3)
        acc = np.array(fa + fb)
        self._count = k + 1
        self.event = None
        complete = math.isfinite(sum(p) + sum(r) + sum(fa) + sum(fb))
        # A finite block no sensor can produce is an outlier: excluded like a gated one.
        bad = (
            complete and not plausible_position(p, self._shoulder),
            complete and not plausible_acc(fa, fb),
        )
        if bad[0] and bad[1]:
            complete = False
        self.last_gated = (False, False)
        self.last_nis = [math.nan, math.nan]
        usable = complete and not (bad[0] or bad[1])
        restart = self.x is not None and usable and (
            self._missing_run > self.max_gated or self._gap + step_dt > self.restart_gap
        )
        if self.x is None or restart:
            if not usable:
                if self.x is not None:
                    self._gap += step_dt
                    self._missing_run += 1
                    return self.x[:7].copy(), "missing"
                return np.full(7, np.nan), "missing"
            if restart:
                # After a gap of more than max_gated samples (or longer than restart_gap)
                # the white-jerk extrapolation is no better than a lost lock: restart
                # from the closed form, hinted by the last estimate (elbow branch, held
                # swivel).
                hint = np.clip(self.x[:7], self.arm.lower, self.arm.upper)
                q0, status = self._analytic.step(hand_pose, acc_a, acc_b, hint=hint)
                self._gated_run = [0, 0]
                self.restarts += 1
                self.event = "restart"
            else:
                q0, status = self._analytic.step(hand_pose, acc_a, acc_b)
                self.event = "start"
            self._start(q0)
            return self.x[:7].copy(), status
        if self._at_initial:
            # An explicit initial state is the state at the first sample: no prediction
            # (a prediction over dt would let the velocity absorb the mismatch between
            # the initial angles and the first measurement, divided by dt).
            self._at_initial = False
            f, qn, ft = _EYE21, _ZERO21, _EYE21
        else:
            f, qn = self._matrices(step_dt)
            ft = self._FT
        x_prior, p_prior = self.x, self.P
        self.x = f @ self.x
        self.P = f @ self.P @ ft + qn
        if not complete:
            self._level.interrupt()
            self._project()
            self._missing_run += 1
            self._gap += step_dt
            return self.x[:7].copy(), "missing"
        self._missing_run = 0
        self._gap = 0.0
        if self.adaptive_noise is not None:
            self._data_level(pos, rot, acc, bad)
        res, h = _residual(self.arm, self._data, self.x, pos, rot, acc)
        ph = self.P @ h.T
        s = h @ ph
        hph = s[_DIAG12].copy()
        s[_DIAG12] += self.r_eff
        use = _ALL12
        gated = [False, False]
        for b, sl in enumerate(_BLOCKS):
            if bad[b]:
                gated[b] = True
                use = use & ~_BLOCK_MASKS[b]
                continue
            # Normalised innovation squared of the block: |L⁻¹ y|² with S_bb = L Lᵀ.
            chol, info = _dpotrf(s[sl, sl], lower=1)
            z, info2 = _dtrtrs(chol, res[sl], lower=1)
            d2 = float(z @ z) if info == 0 and info2 == 0 else math.inf
            self.last_nis[b] = d2
            if d2 <= self.gate:
                self._gated_run[b] = 0
            elif self._gated_run[b] < self.max_gated:
                gated[b] = True
                use = use & ~_BLOCK_MASKS[b]
                self._gated_run[b] += 1
            # else: the block has been rejected max_gated times in a row, so it is
            # no glitch: it is accepted (and the run is kept) until it passes the gate
            # again, so the filter re-acquires instead of rejecting 10 of every 11.
        if self.reacquire and not (bad[0] or bad[1]):
            verdict = self._consistency(self.last_nis[0] + self.last_nis[1])
            if verdict is not None:
                self._suspect = verdict
            # A restart is at rest (the prior's rate spread): wait for a sample where the
            # arm's acceleration field is within it (not in the middle of a throw).
            if self._suspect and self._mirror.acceleration_field(
                acc[:3], acc[3:], self._mirror.gravity_term(acc[:3], acc[3:])
            ) <= self._calm:
                self._suspect = False
                best = self._best_hypothesis(hand_pose, acc_a, acc_b, pos, rot, acc)
                if best is not None:
                    # the innovations that raised the adaptive noise came from the lost solution
                    self._start(np.asarray(best), forget_noise=True)
                    self.reinitialisations += 1
                    self.event = "reinit"
                    return self.x[:7].copy(), "ok"
        if self.adaptive_noise is not None and not (bad[0] or bad[1]):
            self._adapt(res, hph, s[_DIAG12], step_dt)
        if use.any():
            try:
                self._correct(use, res, h, ph, s, pos, rot, acc)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                self.x, self.P = None, None
            if self.x is None or not math.isfinite(float(self.x.sum()) + float(self.P.sum())):
                # The update failed numerically (an absurd reading the gate let through
                # after max_gated rejections): the sample is an outlier, the state is
                # the prediction.
                self.x = f @ x_prior
                self.P = f @ p_prior @ ft + qn
                gated = [True, True]
        self.P = 0.5 * (self.P + self.P.T)
        self._project(weighted=True)
        self.last_gated = (gated[0], gated[1])
        return self.x[:7].copy(), GATED if (gated[0] or gated[1]) else "ok"

    def _start(self, q0, forget_noise: bool = False) -> None:
        """(Re)start at angles ``q0`` [rad] at rest, with the closed form's covariance and a
        fresh consistency window (``forget_noise``: the adaptive noise too)."""
        self.x = np.concatenate([np.asarray(q0, dtype=float), np.zeros(14)])
        self._project()
        # Angle covariance: the closed form's own, propagated from the sensor
        # noise at q0 (mostly along the swivel direction), capped where singular.
        self.P = np.diag(self._prior)
        self.P[:7, :7] = closed_form_covariance(self.arm, self.x[:7], self.noise, self._data)
        self._missing_run = 0
        self._gap = 0.0
        self._window = [0.0, 0]
        self._suspect = False
        if forget_noise:
            self._excess[:] = 0.0
            self.r_eff = self._r_base.copy()
            self._gated_run = [0, 0]

    def _consistency(self, nis: float) -> bool | None:
        """Add one sample's NIS (both blocks, 12 degrees of freedom) to the consistency window.

        Returns:
            ``None`` while the window is open; when it closes, whether it is far
            above its chi-square band (see :data:`CONSISTENCY_WINDOW`).
        """
        w = self._window
        w[0] += nis if nis < CONSISTENCY_CAP else CONSISTENCY_CAP
        w[1] += 1
        if w[1] < self._window_size:
            return None
        total, count = w
        self._window = [0.0, 0]
        if total > self._window_threshold:
            return True
        self._last_consistent = self.x[:7].copy()
        return False

    def _best_hypothesis(self, hand_pose, acc_a, acc_b, pos, rot, acc):
        """The most likely discrete solution at this sample, when it is not the current one.

        Hypotheses: both elbow candidates of the closed form at the measured
        height (hinted by the current angles), each with the other solution
        of either three-axis group where it fits the limits
        (:func:`~armik_pin.solvers.closed_form.euler.decompositions`). They all fit
        the hand pose exactly (by construction) and differ in the upper
        arm's orientation, which all six accelerometer axes measure: the
        combination of the two sensors that cancels the centripetal and
        tangential terms (:meth:`armik_pin.solvers.filters.mirror.MirrorTest.gravity_term`,
        ``Γ = Sᵀ(-g)``, noise ``σ_γ`` per axis) is compared with each
        hypothesis' and the current state's own ``Sᵀ(-g)``: ``|Γ - Sᵀ(-g)|² / σ_γ²``
        (sensors off the axis leave ``α × d + ω × (ω × d)`` in ``Γ``; the
        check runs only where the arm moves slowly, see :meth:`step`).
        (Scoring with the filter's dynamic accelerometer model needs joint
        rates, and those of a lost filter are as wrong as its angles: on
        human.urdf the true candidate then scored worse than the lost state.)
        The best candidate replaces the state when it scores better by more
        than :data:`HYPOTHESIS_MARGIN`, in the decomposition nearest the
        state at the end of the last consistent window (the decompositions
        of one pose fit every measurement alike: continuity decides, from
        before the filter was lost).

        Returns:
            The best configuration [rad] (7,), or ``None`` (keep the state).
        """
        from ..closed_form.euler import decompositions, rotation_matrix

        an = self._analytic
        q = np.clip(self.x[:7], self.arm.lower, self.arm.upper)
        hint = tuple(float(v) for v in q)
        z, status = an.step_floats(hand_pose, acc_a, acc_b, hint)
        if status == "missing":
            return None
        elbows = [z]
        if an.last is not None and an.last.branch >= 0:
            elbows.append(an.mirror_last(hand_pose, hint)[0])
        G = an.geometry
        gamma = self._mirror.gravity_term(acc[:3], acc[3:])
        var = self._mirror.variance
        down = -np.asarray(self.arm.gravity, dtype=float)
        b = [np.asarray(v, dtype=float) for v in G.b[:3]]

        def score(qq):
            s = rotation_matrix(b[0], qq[0]) @ rotation_matrix(b[1], qq[1]) @ rotation_matrix(b[2], qq[2])
            d = gamma - s.T @ down
            return float(d @ d) / var

        def nearest(options, ref):
            d = [float(np.sum(((np.asarray(o) - ref + math.pi) % (2.0 * math.pi) - math.pi) ** 2)) for o in options]
            return options[int(np.argmin(d))]

        own = score(q)
        best, best_cost = None, math.inf
        for e in elbows:
            cost = score(e)
            if cost < best_cost:
                best, best_cost = decompositions(G, e), cost
        if not own - best_cost > HYPOTHESIS_MARGIN:
            return None
        # The decompositions of one pose fit every measurement alike: continuity decides,
        # from the last state the consistency test passed (the current one is lost).
        ref = q if self._last_consistent is None else self._last_consistent
        return np.array(nearest(best, ref))
        return np.array(hyps[best])

    def _adapt(self, res: np.ndarray, hph: np.ndarray, s_diag: np.ndarray, dt: float) -> None:
        """Covariance matching of the measurement noise (see :data:`ADAPTIVE_TIME`).

        ``res``: prior innovation (12,); ``hph``: diagonal of H P Hᵀ; ``s_diag``:
        diagonal of S with the current noise. Each group (position,
        orientation, accelerometers) keeps an exponentially weighted mean of
        ``y² - (H P Hᵀ)_ii`` over every complete sample, gated ones included
        (each term capped at ``ADAPTIVE_CAP · S_ii``, so a glitch moves it
        little); its effective variance is the larger of that mean and the
        floor: the preset's, or the data's own level where it rejected the preset
        (:meth:`_data_level`). (Leaving the gated samples out was tried: with an
        over-confident preset nearly every sample is gated, so the level was
        never learnt, 0.91° against 0.82° mean RMS on eight sessions.)
        """
        beta = min(1.0, dt / self.adaptive_noise)
        y2 = np.minimum(res * res, ADAPTIVE_CAP * s_diag) - hph
        excess = self._excess
        excess += beta * (_GROUP_MEAN @ y2 - excess)
        np.maximum(self._r_base, _GROUP_SPREAD @ excess, out=self.r_eff)

    def _data_level(self, pos, rot, acc, bad) -> None:
        """The measurements' own white-noise level (:class:`~armik_pin.solvers.filters.noise_level.NoiseLevel`):
        where it rejects the preset of a group (:data:`~armik_pin.solvers.filters.noise_level.NOISE_REJECT_RATIO`),
        it is that group's noise floor from then on."""
        level = self._level
        if bad[0] or bad[1]:
            level.interrupt()
            return
        level.update(pos, rot, acc)
        v = level.variance
        new = (v > self._reject_level) & ~self._rejected  # NaN (too few samples yet) compares False
        if new.any():
            # The covariance was computed with the rejected (too small) noise: the measured
            # directions are that much less certain (P of a measurement-dominated update
            # scales with R).
            self.P *= max(1.0, float(np.max(v[new] / self.r_eff[_GROUP_FIRST][new])))
            self._rejected |= new
        if self._rejected.any():
            preset = self._r_groups
            self._r_base = _GROUP_SPREAD @ np.where(self._rejected, np.maximum(v, preset), preset)
            np.maximum(self._r_base, _GROUP_SPREAD @ self._excess, out=self.r_eff)

    def _correct(self, use, res, h, ph, s, pos, rot, acc) -> None:
        """Measurement update of the blocks in ``use``; iterated (Gauss-Newton) when the correction is large."""
        x_prior = self.x
        p_prior = self.P
        all_used = bool(use.all())
        for it in range(self.iterations):
            if all_used:
                su, phu, hu, ru = s, ph, h, res
            else:
                su, phu, hu, ru = s[np.ix_(use, use)], ph[:, use], h[use], res[use]
            # Kᵀ = S⁻¹ (P Hᵀ)ᵀ by Cholesky (S is symmetric positive definite).
            _, kt, info = _dposv(su, phu.T)
            if info != 0:
                # S not numerically positive definite (e.g. the noiseless presets, whose
                # variances are ~1e-24): the minimum-norm solution (pseudo-inverse).
                kt = np.linalg.lstsq(su, phu.T, rcond=None)[0]
            if it == 0:
                x_new = x_prior + kt.T @ ru
            else:  # iterated EKF: innovation of the model linearised at the current iterate
                x_new = x_prior + kt.T @ (ru - hu @ (x_prior - self.x))
            step = float(np.max(np.abs(x_new[:7] - self.x[:7])))
            self.x = x_new
            self.P = p_prior - kt.T @ phu.T
            if step < self.relinearise or it + 1 == self.iterations:
                break
            res, h = _residual(self.arm, self._data, self.x, pos, rot, acc)
            ph = p_prior @ h.T
            s = h @ ph
            s[_DIAG12] += self.r_eff


#: Options of method ``ekf``: the keyword arguments of :class:`EKFEstimator`
#: (the rate is the recording's).
ESTIMATE_OPTIONS = option_names(EKFEstimator, exclude=("arm", "initial", "rate"))

#: Share of the samples with measurements above which a block rejected by
#: the gate is reported (:class:`armik_pin.exceptions.NoiseModelWarning`):
#: with the noise model right, the gate (probability 0.9999) rejects about
#: one sample in 10,000.
GATED_WARNING_SHARE = 0.05

#: Ratio of the data's noise level (median over the samples of the adaptive
#: standard deviation) to the preset's above which it is reported.
NOISE_WARNING_RATIO = 3.0

#: Assumed hand-position [m] and accelerometer [m/s²] noise below which the
#: warning treats the noise model as "noiseless" (the presets' 1e-12 scale).
NOISELESS_STD = (1e-6, 1e-6)


def _warn_noise_model(ekf: EKFEstimator, gated_pose: np.ndarray, gated_accel: np.ndarray, noise_std: np.ndarray,
                      total: int, source) -> None:  # fmt: skip
    """Warn about each block that the gate rejected on more than :data:`GATED_WARNING_SHARE` of
    the samples, or whose noise level in the data (``noise_std``, (N, 3)) exceeds the
    preset's by more than :data:`NOISE_WARNING_RATIO`."""
    import warnings

    from ...model.noise import OPTICAL_TRACKER

    n = ekf.noise
    optical = SensorNoise.from_models(pose_noise=OPTICAL_TRACKER)
    adxl = SensorNoise.from_models()  # the ADXL202 preset
    preset = np.sqrt(ekf.r_diag[[0, 3, 6]])
    finite = np.all(np.isfinite(noise_std), axis=1)
    data = np.median(noise_std[finite], axis=0) if finite.any() else preset
    check = "check the arm model (segment lengths, frames, joint limits) against the data"
    exact = ("with a noiseless model the gate and the adaptive noise react to the filter's own "
             "linearisation error: for exact (simulated) data pass gate_probability=None, adaptive_noise=None")  # fmt: skip
    where = f"{source}: " if source else ""
    for block, mask, groups, hint in (
        ("hand pose", gated_pose, (0, 1),
         exact if n.position_std < NOISELESS_STD[0] else
         "for a hand pose from motion capture use pose_noise=OPTICAL_TRACKER (CLI: --pose-noise optical)"
         if n.position_std < optical.position_std else check),
        ("accelerometers", gated_accel, (2,),
         exact if n.accel_std < NOISELESS_STD[1] else
         "for ADXL202-class sensors use accel_noise=ADXL202 (CLI: --noise adxl202)"
         if n.accel_std < adxl.accel_std else check + "; the method assumes a fixed shoulder"),
    ):  # fmt: skip
        count = int(np.sum(mask))
        ratio = max(float(data[g] / preset[g]) for g in groups)
        if not total or (count <= GATED_WARNING_SHARE * total and not ratio > NOISE_WARNING_RATIO):
            continue
        first = np.flatnonzero(mask)[:10].tolist()
        units = [(1e3, "mm"), (180.0 / math.pi, "deg"), (1.0, "m/s^2")]
        level = " and ".join(f"{units[g][0] * data[g]:.3g} {units[g][1]}" for g in groups)
        assumed = " and ".join(f"{units[g][0] * preset[g]:.3g} {units[g][1]}" for g in groups)
        message = (
            f"{where}ekf: the {block} {'disagrees' if block == 'hand pose' else 'disagree'} with the assumed "
            f"noise: the innovations show {level} per axis "
            f"(median; assumed {assumed}); the gate rejected it on {count} of {total} samples "
            f"({100.0 * count / total:.0f} %, status 'gated'; first samples {first}); {hint}"
        )
        warning = NoiseModelWarning(message, block=block, count=count, total=total, samples=first,
                                    assumed_std=preset[list(groups)], data_std=data[list(groups)])  # fmt: skip
        warnings.warn(warning, stacklevel=4)  # stacklevel: the caller of armik_pin.estimate()


def estimate(arm: ArmModel, recording: Recording, initial: npt.ArrayLike | None = None, **options) -> Estimate:
    """EKF over a recording (method ``ekf``); the same code as :meth:`EKFEstimator.step`.

    Args:
        arm: The arm model.
        recording: The recording (hand pose in the base frame, specific
            forces in the sensor frames).
        initial: Configuration hint [rad] for the closed-form initialisation.
        **options: Keyword arguments of :class:`EKFEstimator` (the rate is
            the recording's median rate; each step uses the actual time step).

    Returns:
        The estimate with ``std`` [rad]; ``extra`` holds ``"gated_pose"``,
        ``"gated_accel"`` (bool, (N,)), ``"velocity"`` [rad/s] (N, 7) and
        ``"noise_std"`` (N, 3): the measurement noise the filter used (see
        :attr:`EKFEstimator.noise_std`).

    Warns:
        NoiseModelWarning: The data disagree with the assumed sensor noise
            (many gated samples, or a noise level well above the preset's).
    """
    n = len(recording)
    rate = recording.rate if n > 1 else 100.0
    t0 = time.perf_counter()
    ekf = EKFEstimator(arm, initial=initial, rate=rate, **options)
    setup = time.perf_counter() - t0
    q = np.empty((n, 7))
    std = np.full((n, 7), np.nan)
    vel = np.full((n, 7), np.nan)
    noise_std = np.full((n, 3), np.nan)
    status = np.empty(n, dtype=object)
    gp = np.zeros(n, dtype=bool)
    ga = np.zeros(n, dtype=bool)
    events = np.full(n, "", dtype=object)
    t = recording.t
    t1 = time.perf_counter()
    for k in range(n):
        pose = (recording.hand_position[k], recording.hand_quaternion[k])
        q[k], status[k] = ekf.step(pose, recording.acc_a[k], recording.acc_b[k], None if k == 0 else t[k] - t[k - 1])
        if ekf.P is not None:
            std[k] = ekf.std
            vel[k] = ekf.x[7:14]
            noise_std[k] = ekf.noise_std
        gp[k], ga[k] = ekf.last_gated
        if ekf.event is not None:
            events[k] = ekf.event
    loop = time.perf_counter() - t1
    _warn_noise_model(ekf, gp, ga, noise_std, int(np.sum(~recording.missing)), recording.source)
    return Estimate(
        t=t.copy(),
        q=q,
        status=np.asarray(status, dtype=str),
        joint_names=arm.joint_names,
        method="ekf",
        std=std,
        timing={"total": setup + loop, "setup": setup, "per_sample": loop / n},
        extra={"gated_pose": gp, "gated_accel": ga, "velocity": vel, "noise_std": noise_std,
               "reinit": events == "reinit", "restart": events == "restart"},  # fmt: skip
    )
