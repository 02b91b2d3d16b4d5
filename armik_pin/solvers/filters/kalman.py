"""Kalman filter on the closed-form angles (method ``kalman``) — the paper's filter.

The closed-form estimator (:mod:`armik_pin.solvers.closed_form.analytic`) gives noisy
angles, sample by sample. This module filters them with one linear Kalman
filter per joint (seven small filters in plain float arithmetic, cheaper in
Python than numpy on (7, 3, 3) arrays), with either motion model

* ``"white_jerk"`` (default): state (q, q̇, q̈) per joint, the jerk is white
  noise of spectral density ``s`` [rad²/s⁵];
* ``"constant_velocity"``: state (q, q̇), the acceleration is white noise of
  density ``s`` [rad²/s³].

The measurement is the closed-form angle, solved with the filter's
prediction as configuration hint (see :class:`KalmanEstimator`); the
innovation is wrapped to (-π, π] and the output angle to the joint's limit
range (centre ± π), so there are no 2π jumps. A ``missing`` sample is a
prediction step only (the filtered angle stays finite and ``std`` grows);
every other sample, degenerate ones included, is a measurement weighted by
its propagated covariance, in which what the sample does not observe gets
:data:`MAX_VARIANCE` (see :data:`UPDATE_STATUSES`). Where the closed form
holds the swivel (``swivel_unobservable``, a straight arm), the hold is the
paper's assumption "the swivel does not move", taken as a zero-rate
pseudo-measurement along the unobservable directions
(:meth:`KalmanEstimator._hold_variance`). After each update the angles are
projected onto the joint limits (:class:`JointKalmanFilter`). The output
status is the closed-form status.

Default noise levels (derived, not tuned; every one can be set by the user):

1. **Sensor noise per sample** (:class:`SensorNoise`): accelerometer
   error ``σ_f`` per axis [m/s²] (white noise plus the per-run bias, scale
   and misalignment errors, see :meth:`SensorNoise.from_models`), hand
   position ``σ_p`` [m] and orientation ``σ_r`` [rad] per axis, from the
   sensor error models of :mod:`armik_pin.model.noise` (defaults: the ``ADXL202``
   and ``ROBOT_ENCODERS`` presets).
2. **Elbow height noise**: the closed form uses
   ``G = (r_b f_a - r_a f_b) / (r_b - r_a)`` and ``h = l_u G / |g|``, with
   ``f`` the reading along the upper-arm axis and ``r`` the sensor distances
   from the shoulder, so ``σ_h = (l_u / |g|) σ_f √(r_a² + r_b²) / |r_b - r_a|``
   (:func:`height_std`).
3. **Angle noise of the closed form** (:func:`closed_form_covariance`): the
   closed form inverts the map ``q → (hand pose, elbow height)``, whose
   Jacobian is ``A = [J_hand (6×7, hand frame); upᵀ J_elbow (1×7)]``; to first
   order ``Cov(q) = A⁻¹ diag(σ_p² I₃, σ_r² I₃, σ_h²) A⁻ᵀ``, regularised at
   the top and bottom of the swivel circle (where ``A`` is singular) by the
   exact second-order behaviour there. Each sample's per-joint measurement
   variance ``r_j`` is the diagonal at that sample's closed-form angles, so
   a sample near a swivel singularity counts little (capped at
   :data:`MAX_VARIANCE`). In streaming (:meth:`KalmanEstimator.step`) the
   slowly varying factors are cached and recomputed when an angle moved by
   more than :data:`VARIANCE_REFRESH`, the fast factor (``dh/dψ`` on the
   sample's own circle) is exact (:class:`_VarianceCache`; the std is within
   2 % of the full model at the median sample). That factor is taken at the
   filter's predicted swivel, not at the sample's own elbow: near the top or
   bottom of the circle the sample's own ``dh/dψ`` depends on its own height
   error (an error towards the extremum makes the sample count less, one
   away from it more), which biased the filtered swivel away from the
   extremum where the arm is nearly straight (reach_forward with a 1 mm
   tracker: 1.2 % worse than the closed form itself). The median
   of the diagonal over seeded random configurations inside the limits
   (:func:`measurement_variance`) is the initial variance and the nominal
   value (:attr:`FilterSettings.variance`). A user-given ``measurement_std``
   replaces both by constants.
4. **Motion prior** (:func:`motion_psd`): the white process that drives
   the motion model gets the energy of a minimum-jerk movement (Flash &
   Hogan, "The coordination of arm movements", J. Neurosci. 5, 1985: human
   point-to-point arm movements minimise the integrated squared jerk). A
   minimum-jerk movement of amplitude ``A`` in time ``T`` has
   ``∫ jerk² dt = 720 A²/T⁵`` and ``∫ acc² dt = (120/7) A²/T³``; spread over
   its bandwidth ``~1/T`` that is a white-jerk density ``s = 720 A²/T⁵``
   [rad²/s⁵] (white-acceleration density ``(120/7) A²/T³`` [rad²/s³] for the
   constant-velocity model). Defaults ``A = 1 rad`` (≈ 57°), ``T = 1 s``: a
   brisk reaching movement (shoulder and elbow travel 50–60° in about a
   second in forward reaching). The filter's bandwidth then follows from the
   ratio to the measurement noise: the steady-state filter of an ``n``-fold
   integrator has Butterworth poles at ``ω_c = (s f_s / r)^(1/(2n))``, i.e.
   each joint is smoothed as much as its own noise warrants (a few Hz for
   the swivel-driven joints, much more for the elbow, which the hand pose
   fixes).
5. **Process noise from the data** (``adapt_time``, default
   :data:`ADAPT_TIME`; ``None``: the prior alone): the prior is the
   smoothest the filter gets. Where the motion is faster than the prior (a
   1 Hz push, a throw, the start of a reach) a fixed prior lags its
   measurement, and then the filter is worse than the closed form it
   filters (up to 6 % on wheelchair propulsion with off-axis sensors).
   Each joint's density is scaled by a factor ``a ≥ 1`` adapted to the
   whiteness of its own innovations (the optimal filter's innovations are
   white; a lagging one's keep their sign), see
   :meth:`JointKalmanFilter._adapt`. The RTS smoother runs backwards over
   the same per-step process noise, so it is the exact smoother of the
   model the forward pass used.

**Elbow branch.** The closed form leaves two elbow candidates (mirror
images across the vertical plane through the shoulder-wrist line) and the
filter keeps the one its prediction hints at. Where they merge (top or
bottom of the swivel circle, a clamped height) the prediction cannot tell
them apart, and the filter could leave on the mirror side and stay there
while the arm rests (reach_forward with the default presets: 9.7° mean
joint RMS against the closed form's 3.6°). A sequential test on the other
axes of the same two accelerometers (:mod:`armik_pin.solvers.filters.mirror`;
the height still comes from the radial axes only, as in the paper) checks
the filter's candidate against its mirror at every sample; when the
readings favour the mirror persistently the filter restarts there
(``Estimate.extra["mirror_switch"]``, :attr:`KalmanEstimator.branch_switches`;
``mirror_test=False`` gives the filter without it).

**Gaps and time steps.** A time step must be positive and finite
(:meth:`KalmanEstimator.step` raises :class:`~armik_pin.exceptions.InputError`
naming the sample, and the state is unchanged). After a gap without an
update longer than :func:`restart_gap` (a time jump, or a run of missing
samples) the motion prior predicts nothing, and the filter restarts from
the next usable sample's closed form (``Estimate.extra["restart"]``).

The same motion prior (``s`` per joint) is used by the EKF
(:mod:`armik_pin.solvers.filters.ekf`); the RTS smoother
(:mod:`armik_pin.solvers.filters.smoother`) runs backwards over this filter.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ...result import Estimate
from ...solvers.options import option_names
from ...exceptions import InputError
from ...model.arm import ArmModel
from ...io.recording import Recording
from ..closed_form.height import height_std as closed_form_height_std
from ..closed_form.swivel import SCALAR, circle_kernel, geometry

#: Motion models: name → number of states per joint.
MOTION_MODELS = {"constant_velocity": 2, "white_jerk": 3}

#: Amplitude [rad] and duration [s] of the minimum-jerk movement that sets
#: the default motion prior (see the module docstring).
MOVEMENT_AMPLITUDE = 1.0
MOVEMENT_DURATION = 1.0

#: Closed-form statuses that are a measurement update: every status but
#: ``missing``. A degenerate sample still fixes most of the configuration:
#: ``height_clamped`` (the clamped elbow, top or bottom of the circle, is
#: the best estimate for a height just outside the circle's range; its
#: variance is the extremum formula of :func:`closed_form_covariance`),
#: ``reach_clamped`` (the straight arm nearest the measured wrist),
#: ``swivel_unobservable`` and ``euler_singular`` (the free swivel or Euler
#: angle is the filter's own prediction, the hint). Each is weighted by its
#: propagated covariance, in which the directions the sample does not
#: observe to first order (the swivel on a vertical shoulder-wrist line, the
#: null directions of a rank-deficient hand Jacobian at a straight arm or an
#: Euler singularity) get :data:`MAX_VARIANCE`. (Skipping them, as a first
#: version did, lets the white-jerk prediction run away over long stretches:
#: on the Vicon trial of ``armik-pin import-c3d`` the arm is straight for
#: 0.65 s and the predicted elbow went 150° past its limit.)
UPDATE_STATUSES = ("ok", "height_clamped", "reach_clamped", "swivel_unobservable", "euler_singular")

#: Prior standard deviation of the initial joint velocity [rad/s] and
#: acceleration [rad/s²] (the filters start at rest with this uncertainty;
#: voluntary arm movements stay within a few rad/s and tens of rad/s²).
INITIAL_VELOCITY_STD = 2.0
INITIAL_ACCELERATION_STD = 20.0

#: Cap of a closed-form angle variance [rad²] (a 1 rad std: the sample then
#: carries practically no information about that joint).
MAX_VARIANCE = 1.0

#: Largest change of a closed-form angle [rad] over which the streaming
#: filter reuses the slowly varying factors of the measurement variance
#: (:class:`_VarianceCache`): they are smooth in ``q`` (Jacobian entries vary
#: by ~sin δ), so over 0.05 rad (3°) they change by a few per cent, well
#: below the spread of the per-sample variance itself.
VARIANCE_REFRESH = 0.05

#: Time constant [s] of the process-noise adaptation of the joint filters
#: (:meth:`JointKalmanFilter._adapt`): the shortest phase of a human arm
#: movement (a tenth of a second: the acceleration phase of a fast reach or
#: of a push), so the filter's bandwidth follows each phase of the motion.
ADAPT_TIME = 0.1

#: Largest normalised innovation [std] one sample adds to the process-noise
#: adaptation of :meth:`JointKalmanFilter._adapt` (a 3σ innovation; beyond it an
#: outlier or a switch of the elbow branch would count as much as a lag).
INNOVATION_CLIP = 3.0

#: Number of seeded random configurations for :func:`measurement_variance`.
VARIANCE_SAMPLES = 200


@dataclass(frozen=True)
class SensorNoise:
    """White measurement noise per sample, per axis.

    Attributes:
        accel_std: Accelerometer noise standard deviation per axis [m/s²]
            (everything that is not modelled, treated as white).
        position_std: Hand position noise per axis, base frame [m].
        orientation_std: Hand orientation noise per axis (rotation vector) [rad].
    """

    accel_std: float
    position_std: float
    orientation_std: float

    def __post_init__(self) -> None:
        for name in ("accel_std", "position_std", "orientation_std"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise InputError(f"SensorNoise.{name} must be a positive finite number, got {value!r}")

    @classmethod
    def from_models(cls, accel_noise=None, pose_noise=None) -> SensorNoise:
        """Per-sample noise from the sensor error models of :mod:`armik_pin.model.noise`.

        The accelerometer variance per axis adds, as if they were white, the
        per-run constant errors the filter does not estimate (they are
        unknown and differ between sensors and sessions)::

            σ_f² = σ_white² + σ_bias² + |b|²/3
                   + (g²/3) (σ_scale² + |s|²/3)          scale error on ~g/√3 per axis
                   + (2 g²/3) (σ_mis² + |m|²/3)          axis tilt δ: δ × f, two terms per axis

        with ``g`` standard gravity (the specific force is about ``g`` in
        magnitude, spread over three axes). The placement error (mm; it only
        scales the small dynamic terms) is neglected. The hand pose noise is
        taken as it is.

        Args:
            accel_noise: An :class:`armik_pin.model.noise.AccelerometerNoise`
                (default: the ``ADXL202`` preset).
            pose_noise: An :class:`armik_pin.model.noise.PoseNoise` (default: the
                ``ROBOT_ENCODERS`` preset).

        Returns:
            The per-sample standard deviations.
        """
        from ...model.noise import ADXL202, ROBOT_ENCODERS, STANDARD_GRAVITY, as_accelerometer_noise, as_pose_noise

        a = ADXL202 if accel_noise is None else as_accelerometer_noise(accel_noise)
        p = ROBOT_ENCODERS if pose_noise is None else as_pose_noise(pose_noise)
        g2 = STANDARD_GRAVITY**2
        var = (
            a.white_std**2
            + a.bias_std**2
            + float(np.mean(np.square(a.bias)))
            + g2 / 3.0 * (a.scale_error_std**2 + float(np.mean(np.square(a.scale_error))))
            + 2.0 * g2 / 3.0 * (a.misalignment_std**2 + float(np.mean(np.square(a.misalignment))))
        )
        tiny = 1e-12  # a noiseless preset still needs a positive variance
        return cls(
            accel_std=max(math.sqrt(var), tiny),
            position_std=max(float(p.position_std), tiny),
            orientation_std=max(float(p.orientation_std), tiny),
        )


def height_std(arm: ArmModel, accel_std: float) -> float:
    """Standard deviation of the closed-form elbow height [m].

    Args:
        arm: The arm model (sensor distances from the shoulder).
        accel_std: Accelerometer noise per axis [m/s²].

    Returns:
        ``σ_h = (l_u / |g|) σ_f √(r_a² + r_b²) / |r_b - r_a|``.
    """
    return closed_form_height_std(arm, accel_std)


def closed_form_covariance(
    arm: ArmModel, q: npt.ArrayLike, noise: SensorNoise, data: pin.Data | None = None
) -> np.ndarray:
    """Covariance of the closed-form angles at a configuration, from the sensor noise.

    The closed form fixes six degrees of freedom with the hand pose and the
    seventh, the swivel angle ``ψ`` of the elbow on its circle, with the
    elbow height ``h``: it inverts ``q → (hand pose, h)``, whose Jacobian is
    ``A = [J; a_h]`` (``J`` the hand Jacobian in the hand frame,
    ``a_h = upᵀ J_elbow``). With ``J⁺`` the pseudo-inverse (swivel held),
    ``t = ∂q/∂ψ`` the self-motion direction (null space of ``J``) scaled so
    the elbow moves ``ρ`` (circle radius) per radian, ``b = a_h J⁺`` (height
    change per pose change) and ``Σ = diag(σ_p² I₃, σ_r² I₃)``, the
    first-order covariance ``A⁻¹ diag(Σ, σ_h²) A⁻ᵀ`` is::

        Cov(q) = J⁺ Σ J⁺ᵀ - J⁺Σbᵀ yᵀ - y bΣJ⁺ᵀ + t tᵀ σ_eff² / D
        σ_eff² = σ_h² + bΣbᵀ,   y = t (dh/dψ) / D,   D = (dh/dψ)²

    which is exact to first order. At the top or bottom of the circle
    (``dh/dψ = 0``, ``A`` singular) a height error ``δh`` moves the estimate
    by ``√(2 |δh| / H)`` (``H = ρ |up ⊥ n|``, half the vertical range; the
    other half of the errors is clamped), whose mean square is
    ``(2/√(2π)) σ / H``; so ``D = (dh/dψ)² + c H σ_eff`` with ``c = √(2π)/2``
    gives both limits (and keeps ``Cov`` positive semi-definite).

    Args:
        arm: The arm model.
        q: Configuration [rad], shape (7,).
        noise: Per-sample sensor noise.
        data: Pinocchio data to use (default: ``arm.data``).

    Returns:
        The covariance [rad²], shape (7, 7), diagonal capped at
        :data:`MAX_VARIANCE`.
    """
    q = arm.check_q(q)
    return _closed_form_covariance(arm, arm.data if data is None else data, q, noise)


#: ``c`` of :func:`closed_form_covariance`: mean square swivel error at a
#: circle extremum is ``σ_h / (c H)``.
_EXTREMUM = math.sqrt(2.0 * math.pi) / 2.0


_EYE7 = np.eye(7)
_MINORS = np.array([[c for c in range(7) if c != i] for i in range(7)])
_SIGNS = np.array([(-1.0) ** i for i in range(7)])


#: Relative singular value of the hand Jacobian below which a direction of
#: the joint space counts as unobservable to first order (straight arm,
#: aligned Euler axes): it gets :data:`MAX_VARIANCE`.
RANK_TOLERANCE = 1e-6


class _CovarianceModel:
    """Constants of :func:`closed_form_covariance` for one arm and noise (hot path).

    :meth:`parts` computes the slowly varying factors at a configuration
    (the pose pseudo-inverse term, the self-motion direction ``t = ∂q/∂ψ``
    oriented with ``ψ`` about the circle normal, the cross term and
    ``σ_eff²``); :meth:`diagonal` combines them with the height sensitivity
    ``dh/dψ`` and half range ``H`` of a sample's own swivel circle, the
    factor that changes fast near the top and bottom of the circle.
    """

    def __init__(self, arm: ArmModel, noise: SensorNoise) -> None:
        self.arm = arm
        self.elbow_local = np.asarray(arm.elbow_in_upper_arm, dtype=float)
        self.wrist_local = np.asarray(arm.wrist_in_last, dtype=float)
        self.elbow = pin.SE3(np.eye(3), self.elbow_local)
        self.shoulder = np.asarray(arm.shoulder_position, dtype=float)
        self.up = np.asarray(arm.up, dtype=float)
        self.sh = height_std(arm, noise.accel_std)
        self.sig = np.array([noise.position_std] * 3 + [noise.orientation_std] * 3)
        self.j3 = arm.joint_ids[2]
        self.j7 = arm.joint_ids[6]
        self.up_t = tuple(float(x) for x in self.up)

    def parts(self, data: pin.Data, q: np.ndarray) -> dict:
        """Slowly varying factors of the covariance at ``q`` (see the class)."""
        arm = self.arm
        model = arm.model
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        j = pin.getFrameJacobian(model, data, arm.hand_frame_id, pin.LOCAL)
        j_elbow = pin.getFrameJacobian(model, data, self.j3, self.elbow, pin.LOCAL_WORLD_ALIGNED)[:3]
        var_pose = self.sig * self.sig
        u, sv, vt = np.linalg.svd(j)
        rank = int(np.sum(sv > RANK_TOLERANCE * sv[0])) if sv[0] > 0.0 else 0
        jpinv = (vt[:rank].T / sv[:rank]) @ u[:, :rank].T  # J⁺ (7, 6), rank-truncated
        null = [vt[k] for k in range(rank, 7)]
        cov = (jpinv * var_pose) @ jpinv.T
        s = self.shoulder
        es = data.oMi[self.j3].act(self.elbow_local) - s
        ws = data.oMi[self.j7].act(self.wrist_local) - s
        dist = math.sqrt(float(ws @ ws))
        n = ws / dist
        radial = es - float(es @ n) * n
        rho = math.sqrt(float(radial @ radial))
        if rank < 6 and rho < 1e-6 * self.arm.upper_arm_length:
            # Straight arm: to first order the hand pose sees neither the swivel nor
            # the elbow, but the elbow is fixed to second order — the reach is at its
            # maximum, |w - s| ≈ d_max - H₄ q₄² with H₄ = l_u l_f / (2 d_max), so a
            # distance error δ gives q₄² = |δ| / H₄, of mean square σ_p / (c H₄)
            # (the extremum formula of the swivel). Add that elbow observation; only
            # the swivel stays unobservable.
            h4 = self.arm.upper_arm_length * self.arm.forearm_length / (2.0 * dist)
            info = (j.T / var_pose) @ j
            info[3, 3] += _EXTREMUM * h4 / self.sig[0]
            w, v = np.linalg.eigh(info)
            keep = w > RANK_TOLERANCE * RANK_TOLERANCE * w[-1]
            cov = (v[:, keep] / w[keep]) @ v[:, keep].T
            null = [v[:, k] for k in np.flatnonzero(~keep)]
        up = self.up
        upp = up - float(up @ n) * n
        out = {"pose": cov, "t": None, "null": null, "dh": 0.0, "half_range": rho * math.sqrt(float(upp @ upp))}
        if rank == 6:
            t = null.pop()
            ve = j_elbow @ t
            speed = math.sqrt(float(ve @ ve))
            if speed < 1e-12 or rho < 1e-9:
                null.append(t)
            else:
                tangent = np.cross(n, radial)  # elbow velocity per unit ψ about n
                t = t * (rho / speed) * (1.0 if float(ve @ tangent) >= 0.0 else -1.0)  # ∂q/∂ψ
                a_h = up @ j_elbow  # dh/dq (7,)
                b = a_h @ jpinv  # height change per pose change with the swivel held (6,)
                out["t"] = t
                out["cross"] = jpinv @ (var_pose * b)  # J⁺ Σ bᵀ (7,)
                out["var_eff"] = self.sh * self.sh + float(b @ (var_pose * b))
                out["dh"] = float(up @ tangent)  # dh/dψ
        return out

    @staticmethod
    def assemble(parts: dict, dh: float, half_range: float) -> np.ndarray:
        """Full covariance from :meth:`parts` and a circle's ``dh/dψ`` [m/rad] and half range [m]."""
        cov = parts["pose"].copy()
        for v in parts["null"]:
            cov += MAX_VARIANCE * (v[:, None] * v)
        t = parts["t"]
        if t is not None:
            var_eff = parts["var_eff"]
            den = dh * dh + _EXTREMUM * half_range * math.sqrt(var_eff)
            y = t * (dh / den)  # ∂q/∂h, regularised at the circle's extrema
            cy = parts["cross"][:, None] * y
            cov += (var_eff / den) * (t[:, None] * t) - cy - cy.T
        d = np.diagonal(cov)
        if not d.max() <= MAX_VARIANCE:
            return np.diag(np.minimum(np.nan_to_num(d, nan=MAX_VARIANCE), MAX_VARIANCE))
        return cov

    def covariance(self, data: pin.Data, q: np.ndarray) -> np.ndarray:
        parts = self.parts(data, q)
        return self.assemble(parts, parts["dh"], parts["half_range"])


class _VarianceCache:
    """Per-sample closed-form variance for the streaming filter (cheap).

    The factors of :meth:`_CovarianceModel.parts` (pose pseudo-inverse,
    self-motion direction, cross term) vary smoothly with the configuration;
    they are recomputed only when the closed-form angles moved more than
    :data:`VARIANCE_REFRESH` [rad] on some joint from where they were last
    computed. The fast factor — the height sensitivity ``dh/dψ = up·(n × (e
    - c))`` and half range ``H`` of the sample's own swivel circle (normal
    ``n``, centre ``c``, chosen elbow ``e``) — is exact per sample. The
    result depends only on the sequence of samples, so batch and streaming
    (the same code) agree exactly.
    """

    def __init__(self, model: _CovarianceModel, data: pin.Data) -> None:
        self.model = model
        self.data = data
        self.q = None

    def _refresh(self, q) -> None:
        parts = self.model.parts(self.data, np.array(q, dtype=float))
        pose = np.diagonal(parts["pose"]).copy()
        unobserved = np.zeros(7)  # diagonal of Σ v vᵀ over the unobservable unit directions
        for v in parts["null"]:
            unobserved += v * v
        t = parts["t"]
        if t is not None:
            unobserved_held = unobserved + t * t / float(t @ t)
        else:
            unobserved_held = unobserved
        self.pose = pose.tolist()
        self.unobserved_held = unobserved_held.tolist()
        self.base = (pose + MAX_VARIANCE * unobserved).tolist()
        self.t = None
        if t is not None:
            self.tvec = t.tolist()
            self.tnorm2 = float(t @ t)
            self.tt = (t * t).tolist()
            self.ct = (2.0 * parts["cross"] * t).tolist()
            self.var_eff = parts["var_eff"]
            self.sq = _EXTREMUM * math.sqrt(parts["var_eff"])
            self.t = True
        self.q = list(q)

    def _circle_factors(self, sample, q=None, predicted=None) -> tuple[float, float]:
        """``dh/dψ = up·(n × (e - c))`` [m/rad] and half range ``H`` [m] of analytic ``sample``'s own circle.

        ``e`` is the sample's chosen elbow, or with ``predicted`` (7 floats
        [rad]) the point of the circle at the swivel the prediction has: the
        sample's own swivel plus ``δ = t·(predicted - q) / |t|²`` (the angle
        difference projected on the self-motion direction ``t = ∂q/∂ψ``; ``q``
        the sample's angles), where ``dh/dψ = up·(n × r) cos δ - (up·r) sin δ``
        (``r = e - c`` turned by ``δ`` about ``n``).
        """
        circ = sample.circ
        nx, ny, nz = circ["n"]
        cx, cy, cz = circ["c"]
        ex, ey, ez = sample.elbow
        rx, ry, rz = ex - cx, ey - cy, ez - cz
        ux, uy, uz = self.model.up_t
        dh = ux * (ny * rz - nz * ry) + uy * (nz * rx - nx * rz) + uz * (nx * ry - ny * rx)
        if predicted is not None and self.t is not None:
            two_pi, pi = 2.0 * math.pi, math.pi
            num = 0.0
            for tj, a, b in zip(self.tvec, predicted, q):
                d = a - b
                if not -pi < d < pi:
                    d = (d + pi) % two_pi - pi
                num += tj * d
            delta = num / self.tnorm2
            dh = dh * math.cos(delta) - (ux * rx + uy * ry + uz * rz) * math.sin(delta)
        return dh, circ["hr"]

    def variance(self, q, sample, hold=None, predicted=None) -> list[float]:
        """Variance [rad²] (7 floats) of closed-form angles ``q`` of analytic ``sample``.

        ``predicted`` (7 floats [rad]): the filter's prediction; the height
        sensitivity ``dh/dψ`` is taken at its swivel, on the sample's circle
        (see :meth:`_circle_factors`), rather than at the sample's own elbow. Near the top or bottom of the circle the
        sensitivity at the sample's own elbow depends on the sample's own
        height error (a height error towards the extremum makes the sample
        count less, one away from it more), which biases a weighted average
        away from the extremum; at the prediction it does not.

        ``hold`` (float [(rad/s)²]): the sample held its swivel from the previous
        estimate; then ``(variance, rate_variance)`` is returned: the
        unobservable directions (swivel, and at a straight arm the other null
        direction of the hand Jacobian) get :data:`MAX_VARIANCE`, and
        ``rate_variance`` (7 floats, ``inf`` for joints outside those
        directions) weights the zero-velocity pseudo-measurement of the hold.
        """
        qc = self.q
        two_pi, pi, lim = 2.0 * math.pi, math.pi, VARIANCE_REFRESH
        near = lim - 1e-9  # a plain difference this small wraps to itself within 1e-15
        if qc is None:
            self._refresh(q)
        elif hold is None and self.t is not None:
            # The common case: the refresh test and the variance in one pass.
            dh, hr = self._circle_factors(sample, q, predicted)
            den = dh * dh + self.sq * hr
            a, c = self.var_eff / den, dh / den
            cap = MAX_VARIANCE
            out = []
            append = out.append
            for qa, qb, b, tt, ct in zip(q, qc, self.base, self.tt, self.ct):
                d = qa - qb
                if not -near < d < near and abs((d + pi) % two_pi - pi) > lim:
                    break
                v = b + a * tt - c * ct
                append(v if v < cap else cap)
            else:
                return out
            self._refresh(q)
        else:
            for a, b in zip(q, qc):
                d = a - b
                if not -near < d < near and abs((d + pi) % two_pi - pi) > lim:
                    self._refresh(q)
                    break
        if hold is not None:
            # held swivel: the unobservable directions are unobserved (MAX_VARIANCE);
            # the hold itself is the filter's zero-rate pseudo-measurement, weighted
            # by each joint's share of those directions (``hold`` is its variance
            # at full share, [(rad/s)²]).
            out, rate = [], []
            for p, u in zip(self.pose, self.unobserved_held):
                v = p + MAX_VARIANCE * u
                out.append(v if v < MAX_VARIANCE else MAX_VARIANCE)
                rate.append(hold / u if u > 1e-6 else math.inf)
            return out, rate
        if self.t is None:
            return [v if v < MAX_VARIANCE else MAX_VARIANCE for v in self.base]
        dh, hr = self._circle_factors(sample, q, predicted)
        den = dh * dh + self.sq * hr
        a, c = self.var_eff / den, dh / den
        cap = MAX_VARIANCE
        out = []
        append = out.append
        for b, tt, ct in zip(self.base, self.tt, self.ct):
            v = b + a * tt - c * ct
            append(v if v < cap else cap)
        return out


def _closed_form_covariance(arm: ArmModel, data: pin.Data, q: np.ndarray, noise: SensorNoise) -> np.ndarray:
    return _CovarianceModel(arm, noise).covariance(data, q)


def measurement_variance(arm: ArmModel, noise: SensorNoise, n: int = VARIANCE_SAMPLES, seed: int = 0) -> np.ndarray:
    """Per-joint variance of the closed-form angles, typical over the workspace.

    Args:
        arm: The arm model.
        noise: Per-sample sensor noise.
        n: Number of seeded random configurations inside the limits.
        seed: Seed of those configurations.

    Returns:
        Median over the configurations of the diagonal of
        :func:`closed_form_covariance` [rad²], shape (7,).
    """
    qs = arm.random_configurations(n, np.random.default_rng(seed), margin=0.05)
    data = arm.model.createData()
    model = _CovarianceModel(arm, noise)
    diag = np.array([np.diagonal(model.covariance(data, q)) for q in qs])
    return np.median(diag, axis=0)


def motion_psd(
    amplitude: float = MOVEMENT_AMPLITUDE, duration: float = MOVEMENT_DURATION, order: int = 3
) -> float:
    """White-noise density of the motion prior, from a minimum-jerk movement.

    Args:
        amplitude: Joint excursion of a typical movement [rad].
        duration: Its duration [s].
        order: 3 (white jerk, density in rad²/s⁵) or 2 (white acceleration,
            rad²/s³).

    Returns:
        ``720 A²/T⁵`` (order 3) or ``(120/7) A²/T³`` (order 2): the integrated
        squared jerk (acceleration) of the minimum-jerk movement.
    """
    a, t = float(amplitude), float(duration)
    if not (math.isfinite(a) and a > 0.0 and math.isfinite(t) and t > 0.0):
        raise InputError(f"amplitude [rad] and duration [s] must be positive, got {amplitude!r}, {duration!r}")
    if order == 3:
        return 720.0 * a * a / t**5
    if order == 2:
        return 120.0 / 7.0 * a * a / t**3
    raise InputError(f"order must be 2 or 3, got {order!r}")


def white_jerk_matrices(dt: float, order: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Transition and unit-density process covariance of an integrator chain.

    Args:
        dt: Time step [s].
        order: 3 (q, q̇, q̈ with white jerk) or 2 (q, q̇ with white acceleration).

    Returns:
        ``(F, Q1)``, each (order, order); the process covariance of a joint is
        ``s * Q1``.
    """
    t = float(dt)
    if order == 3:
        f = np.array([[1.0, t, 0.5 * t * t], [0.0, 1.0, t], [0.0, 0.0, 1.0]])
        q1 = np.array(
            [
                [t**5 / 20.0, t**4 / 8.0, t**3 / 6.0],
                [t**4 / 8.0, t**3 / 3.0, t**2 / 2.0],
                [t**3 / 6.0, t**2 / 2.0, t],
            ]
        )
    elif order == 2:
        f = np.array([[1.0, t], [0.0, 1.0]])
        q1 = np.array([[t**3 / 3.0, t**2 / 2.0], [t**2 / 2.0, t]])
    else:
        raise InputError(f"order must be 2 or 3, got {order!r}")
    return f, q1


def restart_gap(settings: FilterSettings) -> float:
    """Time [s] without an update after which :class:`KalmanEstimator` restarts from the closed form.

    Over a gap ``Δ`` the motion prior alone spreads the predicted angle by a
    variance ``s Δ⁵/20`` (white jerk) or ``s Δ³/3`` (constant velocity),
    ``s`` the largest joint density; once that reaches :data:`MAX_VARIANCE`
    (a 1 rad std) the prediction says nothing about the angle, nor about
    the elbow branch it would hint at. (Defaults: 0.49 s, white jerk.)
    """
    s = float(np.max(settings.psd))
    if settings.order == 3:
        return (20.0 * MAX_VARIANCE / s) ** 0.2
    return (3.0 * MAX_VARIANCE / s) ** (1.0 / 3.0)


def _check_dt(dt, index: int) -> float:
    """A time step [s] given to a streaming ``step``: positive and finite, else :class:`InputError`."""
    try:
        t = float(dt)
    except (TypeError, ValueError):
        t = math.nan
    if not (t > 0.0 and t < math.inf):
        raise InputError(
            f"sample {index} (counting from 0 since the last reset): dt must be a positive finite time step [s], "
            f"got {dt!r}; the estimator's state is unchanged"
        )
    return t


def _check_rate(rate: float) -> float:
    if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)):
        raise InputError(f"rate must be a positive sampling rate [Hz] (a number), got {type(rate).__name__} {rate!r}")
    rate = float(rate)
    if not (math.isfinite(rate) and rate > 0.0):
        raise InputError(f"rate must be a positive sampling rate [Hz], got {rate!r}")
    return rate


class JointKalmanFilter:
    """Seven independent linear Kalman filters on joint angles (plain floats).

    Each joint's state is a list of floats and its covariance the upper
    triangle (3 or 6 floats): in Python, 7 small filters in scalar
    arithmetic cost less than numpy's per-call overhead on (7, 3, 3) arrays.
    :attr:`mean` and :attr:`cov` give numpy copies.

    Joint limits (``lower``/``upper``, optional): after each update an angle
    outside its joint's range is projected back onto it (estimate
    projection, D. Simon and T. Chia, "Kalman filtering with state equality
    constraints", IEEE TAES 38(1), 2002: the constrained estimate nearest the
    unconstrained one), and the velocity and acceleration components that
    point further out are set to zero — the joint is at its stop. Joints
    whose range spans a full turn are not projected. :attr:`overshoot` says
    how far beyond its limits each angle was before a projection.

    Args:
        variance: Measurement variance per joint [rad²], shape (7,).
        psd: Process noise density per joint (see :func:`motion_psd`), shape (7,).
        order: 3 (white jerk) or 2 (constant velocity).
        center: Centre of each joint's output range [rad], shape (7,).
        initial_velocity_std: Prior std of the initial velocity [rad/s].
        initial_acceleration_std: Prior std of the initial acceleration [rad/s²].
        lower: Lower joint limits [rad] (7,) to project onto (``None``: none).
        upper: Upper joint limits [rad] (7,).
        adapt_time: Time constant [s] of the process-noise adaptation
            (:meth:`_adapt`); ``None`` (default): the density ``psd`` throughout.
        release_time: Time constant [s] over which the adapted scale relaxes
            back to the prior (default :data:`MOVEMENT_DURATION`).

    Attributes:
        mean: State mean (7, order): angle [rad], velocity [rad/s] (and
            acceleration [rad/s²]); ``None`` before the first measurement.
        cov: State covariance per joint (7, order, order).
        overshoot: Per joint, the largest distance [rad] beyond its limit at
            which an update (or :meth:`initialise`) left the angle before the
            projection brought it back, since the last :meth:`reset`, (7,)
            (0: the projection changed nothing).
        scale: Process-noise scale per joint (7,) (1 without ``adapt_time``).
    """

    def __init__(
        self,
        variance: npt.ArrayLike,
        psd: npt.ArrayLike,
        order: int = 3,
        center: npt.ArrayLike = 0.0,
        initial_velocity_std: float = INITIAL_VELOCITY_STD,
        initial_acceleration_std: float = INITIAL_ACCELERATION_STD,
        lower: npt.ArrayLike | None = None,
        upper: npt.ArrayLike | None = None,
        adapt_time: float | None = None,
        release_time: float = MOVEMENT_DURATION,
    ) -> None:
        self.variance = np.broadcast_to(np.asarray(variance, dtype=float), (7,)).copy()
        self.psd = np.broadcast_to(np.asarray(psd, dtype=float), (7,)).copy()
        for name, arr in (("variance", self.variance), ("psd", self.psd)):
            if not np.all(np.isfinite(arr) & (arr > 0.0)):
                raise InputError(f"{name} must be positive and finite for every joint, got {arr}")
        if order not in (2, 3):
            raise InputError(f"order must be 2 or 3, got {order!r}")
        self.order = order
        self.center = np.broadcast_to(np.asarray(center, dtype=float), (7,)).copy()
        self._c = self.center.tolist()
        self._var = self.variance.tolist()
        self._psd = self.psd.tolist()
        self._prior = [1.0, initial_velocity_std**2, initial_acceleration_std**2][:order]
        self._limits = None
        if lower is not None and upper is not None:
            lo = np.broadcast_to(np.asarray(lower, dtype=float), (7,))
            hi = np.broadcast_to(np.asarray(upper, dtype=float), (7,))
            self._limits = [
                (float(a), float(b)) if b - a < 2.0 * math.pi - 1e-12 else None for a, b in zip(lo, hi)
            ]
        if adapt_time is not None and not (isinstance(adapt_time, (int, float)) and 0.0 < adapt_time < math.inf):
            raise InputError(f"adapt_time must be a positive time [s] or None, got {adapt_time!r}")
        self.adapt_time = None if adapt_time is None else float(adapt_time)
        if not (isinstance(release_time, (int, float)) and 0.0 < release_time < math.inf):
            raise InputError(f"release_time must be a positive time [s], got {release_time!r}")
        self.release_time = float(release_time)
        self._dt = None
        self.reset()

    def reset(self) -> None:
        """Forget the state (the next measurement initialises the filter)."""
        self._m = None
        self._p = None
        self._angles = None  # angles_floats() of the state, where known (hot path)
        self._over = [0.0] * 7
        self._reset_scale()

    def _reset_scale(self) -> None:
        self._scale = [1.0] * 7  # process-noise scale per joint (adapt_time; 1: the prior's density)
        self._nu = [0.0] * 7  # running mean of the normalised innovations per joint
        self._v = [None] * 7  # running mean square of the innovations per joint [rad²]

    @property
    def scale(self) -> np.ndarray:
        """Process-noise scale per joint (7,): the density in use over the prior's (1 without ``adapt_time``)."""
        return np.array(self._scale)

    def initialise(self, q: npt.ArrayLike, variance: npt.ArrayLike | None = None, keep_scale: bool = False) -> None:
        """Start at angles ``q`` [rad] at rest, with angle variance ``variance`` [rad²].

        ``keep_scale``: keep the adapted process noise (:attr:`scale`, and the
        innovations' mean square): the motion before a gap says how fast it
        goes after it. Otherwise (a first start, a switch to the mirror elbow,
        whose innovations before the switch came from the wrong candidate)
        the adaptation starts again from the prior.
        """
        q = [float(x) for x in np.asarray(q, dtype=float).reshape(7)]
        var = self._var if variance is None else [float(x) for x in np.broadcast_to(np.asarray(variance, dtype=float), (7,))]
        pr = self._prior
        if keep_scale:
            self._nu = [0.0] * 7  # the innovations' running mean starts again with the state
        else:
            self._reset_scale()
        if self.order == 3:
            self._m = [[x, 0.0, 0.0] for x in q]
            self._p = [[v, 0.0, 0.0, pr[1], 0.0, pr[2]] for v in var]
        else:
            self._m = [[x, 0.0] for x in q]
            self._p = [[v, 0.0, pr[1]] for v in var]
        self._project()

    def _coefficients(self, dt: float) -> None:
        t = float(dt)
        self._dt = dt
        if self.order == 3:
            # s * [t⁵/20, t⁴/8, t³/6, t³/3, t²/2, t] (upper triangle of Q)
            q1 = (t**5 / 20.0, t**4 / 8.0, t**3 / 6.0, t**3 / 3.0, t**2 / 2.0, t)
        else:
            q1 = (t**3 / 3.0, t**2 / 2.0, t)
        self._qs = [tuple(s * c for c in q1) for s in self._psd]
        self._t = t
        if self.adapt_time is None:
            self._eta = 0.0
        else:
            # Rate of the scale's log per unit of innovation correlation [1/sample], and the
            # largest scale: the one at which one step of process noise alone spreads the
            # angle by MAX_VARIANCE (the prediction then says nothing; no use going further).
            self._eta = min(1.0, t / self.adapt_time)
            self._eta_release = t / max(self.release_time, self.adapt_time)
            self._beta = min(1.0, self._eta)  # weight of one sample in the running means
            # 1 / std of the running mean of white unit innovations: sqrt((2 - β) / β)
            self._mean_gain = math.sqrt((2.0 - self._beta) / self._beta)
            self._scale_max = [MAX_VARIANCE / q[0] for q in self._qs]

    def predict(self, dt: float) -> None:
        """Propagate the state by ``dt`` [s]."""
        self._predict_mean(dt)
        self._predict_cov()

    def _predict_mean(self, dt: float) -> tuple[list[float], list[float]]:
        """First half of :meth:`predict`: the means only (hot path of :meth:`KalmanEstimator.step`).

        The covariance must follow before anything else uses the filter:
        :meth:`_predict_cov`, or :meth:`_predict_cov_update` (both halves give
        exactly the numbers of :meth:`predict`).

        Returns:
            ``(previous, predicted)``: :meth:`angles_floats` before and after.
        """
        if dt != self._dt:
            self._coefficients(dt)
        before = self._angles
        if before is None:
            before = self.angles_floats()
        self._angles = None
        t = self._t
        two_pi, pi = 2.0 * math.pi, math.pi
        after = []
        if self.order == 3:
            h = 0.5 * t * t
            for m, c in zip(self._m, self._c):
                x, v, a = m
                x += t * v + h * a
                m[0] = x
                m[1] = v + t * a
                after.append((x - c + pi) % two_pi - pi + c)
        else:
            for m, c in zip(self._m, self._c):
                x, v = m
                x += t * v
                m[0] = x
                after.append((x - c + pi) % two_pi - pi + c)
        return before, after

    def _predict_cov(self) -> None:
        """Second half of :meth:`predict`: ``P ← F P Fᵀ + a Q`` per joint (after :meth:`_predict_mean`;
        ``a`` the joint's :attr:`scale`)."""
        t = self._t
        if self.order == 3:
            h = 0.5 * t * t
            for p, q, sc in zip(self._p, self._qs, self._scale):
                p00, p01, p02, p11, p12, p22 = p
                a0 = p00 + t * p01 + h * p02
                a1 = p01 + t * p11 + h * p12
                a2 = p02 + t * p12 + h * p22
                b1 = p11 + t * p12
                b2 = p12 + t * p22
                p[0] = a0 + t * a1 + h * a2 + sc * q[0]
                p[1] = a1 + t * a2 + sc * q[1]
                p[2] = a2 + sc * q[2]
                p[3] = b1 + t * b2 + sc * q[3]
                p[4] = b2 + sc * q[4]
                p[5] = p22 + sc * q[5]
        else:
            for p, q, sc in zip(self._p, self._qs, self._scale):
                p00, p01, p11 = p
                a1 = p01 + t * p11
                p[0] = p00 + t * p01 + t * a1 + sc * q[0]
                p[1] = a1 + sc * q[1]
                p[2] = p11 + sc * q[2]

    def _adapt(self, j: int, y: float, si: float) -> None:
        """Adapt joint ``j``'s process-noise scale to its innovation ``y`` [rad] (model variance ``1/si``).

        The innovations of the optimal filter are white (uncorrelated in
        time). A filter whose process noise is too small for the motion lags
        the measurements, and its innovations keep one sign for as long as
        the lag lasts; one whose process noise is too large follows their
        noise, and consecutive innovations alternate. So with ``ν_k = y_k /
        √v`` (the innovation over its own running RMS, ``v`` an exponential
        average of ``y²`` over ``adapt_time``: a measurement variance that is
        wrong by a constant factor, e.g. a preset that counts per-run sensor
        errors as white noise, does not matter), clipped to
        ±:data:`INNOVATION_CLIP`, and ``ν̄`` the running mean of the ``ν``
        before it (same weight ``β = dt / adapt_time``), the statistic ``c =
        ν_k ν̄ √((2 - β)/β)`` has zero mean and unit variance for white
        innovations and is positive while the filter lags. The scale's log
        moves by ``c dt / adapt_time`` when ``c > 0`` and by ``c dt /
        release_time`` when ``c < 0`` (a stochastic approximation of the
        whiteness condition): it rises within a phase of the motion and
        relaxes to the prior over one prior movement
        (:data:`MOVEMENT_DURATION`). The asymmetry follows the two errors'
        costs: too little process noise costs a lag that grows with the
        motion's speed, too much costs at most the measurement noise, the
        closed form's own error. The scale stays within ``[1, a_max]``:
        never below the prior (the paper's filter is the smoothest it
        gets), never past the scale at which one step's process noise alone
        reaches :data:`MAX_VARIANCE`.
        """
        v = self._v[j]
        if v is None:
            v = 1.0 / si  # the model's innovation variance until there is a running one
        nu = y / math.sqrt(v) if v > 0.0 else 0.0
        if nu > INNOVATION_CLIP:
            nu = INNOVATION_CLIP
        elif nu < -INNOVATION_CLIP:
            nu = -INNOVATION_CLIP
        beta = self._beta
        mean = self._nu[j]
        c = nu * mean * self._mean_gain
        a = self._scale[j] * math.exp(c * (self._eta if c > 0.0 else self._eta_release))
        top = self._scale_max[j]
        self._scale[j] = 1.0 if a < 1.0 else (a if a < top else top)
        self._nu[j] = mean + beta * (nu - mean)
        self._v[j] = v + beta * (y * y - v)

    def _predict_cov_update(self, z, variance) -> list[float]:
        """:meth:`_predict_cov`, :meth:`update` and :meth:`angles_floats` fused, joint by joint (hot path).

        After :meth:`_predict_mean`; ``z`` and ``variance`` are 7 floats each.
        The same arithmetic in the same order as those three calls (the
        projection onto the limits included), so the same numbers.

        Returns:
            The filtered angles [rad], wrapped to the joints' ranges.
        """
        t = self._t
        two_pi, pi = 2.0 * math.pi, math.pi
        lim = self._limits or (None,) * 7
        eta = self._eta
        if eta:
            sqrt, exp, clip = math.sqrt, math.exp, INNOVATION_CLIP
            vs, nus, scales, tops = self._v, self._nu, self._scale, self._scale_max
            gain, beta, eta_r = self._mean_gain, self._beta, self._eta_release
        out = []
        if self.order == 3:
            h = 0.5 * t * t
            for j, (m, p, q, zj, r, c, lh, sc) in enumerate(zip(self._m, self._p, self._qs, z, variance, self._c, lim, self._scale)):
                p00, p01, p02, p11, p12, p22 = p
                q0, q1, q2, q3, q4, q5 = q
                if sc != 1.0:
                    q0, q1, q2, q3, q4, q5 = sc * q0, sc * q1, sc * q2, sc * q3, sc * q4, sc * q5
                a0 = p00 + t * p01 + h * p02
                a1 = p01 + t * p11 + h * p12
                a2 = p02 + t * p12 + h * p22
                b1 = p11 + t * p12
                b2 = p12 + t * p22
                p00 = a0 + t * a1 + h * a2 + q0
                p01 = a1 + t * a2 + q1
                p02 = a2 + q2
                x, v, a = m
                y = (zj - x + pi) % two_pi - pi
                si = 1.0 / (p00 + r)
                if eta:  # _adapt(j, y, si), written out (the same arithmetic)
                    w = vs[j]
                    if w is None:
                        w = 1.0 / si
                    nu = y / sqrt(w) if w > 0.0 else 0.0
                    if nu > clip:
                        nu = clip
                    elif nu < -clip:
                        nu = -clip
                    mean = nus[j]
                    cc = nu * mean * gain
                    sc = sc * exp(cc * (eta if cc > 0.0 else eta_r))
                    top = tops[j]
                    scales[j] = 1.0 if sc < 1.0 else (sc if sc < top else top)
                    nus[j] = mean + beta * (nu - mean)
                    vs[j] = w + beta * (y * y - w)
                k0, k1, k2 = p00 * si, p01 * si, p02 * si
                x += k0 * y
                m[0] = x
                m[1] = v + k1 * y
                m[2] = a + k2 * y
                p[0] = p00 - k0 * p00
                p[1] = p01 - k0 * p01
                p[2] = p02 - k0 * p02
                p[3] = b1 + t * b2 + q3 - k1 * p01
                p[4] = b2 + q4 - k1 * p02
                p[5] = p22 + q5 - k2 * p02
                w = (x - c + pi) % two_pi - pi + c
                if lh is not None and (w < lh[0] or w > lh[1]):
                    w = self._project_joint(m, c, lh, w)
                out.append(w)
        else:
            for j, (m, p, q, zj, r, c, lh, sc) in enumerate(zip(self._m, self._p, self._qs, z, variance, self._c, lim, self._scale)):
                p00, p01, p11 = p
                a1 = p01 + t * p11
                p00 = p00 + t * p01 + t * a1 + sc * q[0]
                p01 = a1 + sc * q[1]
                x, v = m
                y = (zj - x + pi) % two_pi - pi
                si = 1.0 / (p00 + r)
                if eta:
                    self._adapt(j, y, si)
                k0, k1 = p00 * si, p01 * si
                x += k0 * y
                m[0] = x
                m[1] = v + k1 * y
                p[0] = p00 - k0 * p00
                p[1] = p01 - k0 * p01
                p[2] = p11 + sc * q[2] - k1 * p01
                w = (x - c + pi) % two_pi - pi + c
                if lh is not None and (w < lh[0] or w > lh[1]):
                    w = self._project_joint(m, c, lh, w)
                out.append(w)
        self._angles = out
        return out

    def _project_joint(self, m: list[float], c: float, lh: tuple[float, float], w: float) -> float:
        """:meth:`_project` of one joint whose wrapped angle ``w`` is outside ``lh``; its new wrapped angle."""
        two_pi, pi = 2.0 * math.pi, math.pi
        lo, hi = lh
        self._note_overshoot(m, lo - w if w < lo else w - hi)
        if w < lo:
            m[0] = lo
            for i in range(1, len(m)):
                if m[i] < 0.0:
                    m[i] = 0.0
        else:
            m[0] = hi
            for i in range(1, len(m)):
                if m[i] > 0.0:
                    m[i] = 0.0
        return (m[0] - c + pi) % two_pi - pi + c

    def update(self, z, variance=None) -> None:
        """Measurement update with closed-form angles ``z`` [rad], shape (7,).

        Args:
            z: Measured angles [rad], (7,).
            variance: Their variance [rad²], (7,) (default: :attr:`variance`).
        """
        var = self._var if variance is None else variance
        two_pi, pi = 2.0 * math.pi, math.pi
        o3 = self.order == 3
        eta = self._eta if self._dt is not None else 0.0
        for j, (m, p) in enumerate(zip(self._m, self._p)):
            y = (float(z[j]) - m[0] + pi) % two_pi - pi
            p00 = p[0]
            si = 1.0 / (p00 + float(var[j]))
            if eta:
                self._adapt(j, y, si)
            if o3:
                p01, p02 = p[1], p[2]
                k0, k1, k2 = p00 * si, p01 * si, p02 * si
                m[0] += k0 * y
                m[1] += k1 * y
                m[2] += k2 * y
                p[0] = p00 - k0 * p00
                p[1] = p01 - k0 * p01
                p[2] = p02 - k0 * p02
                p[3] -= k1 * p01
                p[4] -= k1 * p02
                p[5] -= k2 * p02
            else:
                p01 = p[1]
                k0, k1 = p00 * si, p01 * si
                m[0] += k0 * y
                m[1] += k1 * y
                p[0] = p00 - k0 * p00
                p[1] = p01 - k0 * p01
                p[2] -= k1 * p01
        self._project()

    def update_rate(self, variance) -> None:
        """Pseudo-measurement "the joint velocity is zero" [rad/s], variance per joint [(rad/s)²].

        ``inf`` skips a joint. The angle variance is only reduced through its
        correlation with the velocity (no information on the angle itself).
        """
        o3 = self.order == 3
        for m, p, r in zip(self._m, self._p, variance):
            if not r < math.inf:
                continue
            if o3:
                p01, p11, p12 = p[1], p[3], p[4]
                si = 1.0 / (p11 + r)
                k0, k1, k2 = p01 * si, p11 * si, p12 * si
                y = -m[1]
                m[0] += k0 * y
                m[1] += k1 * y
                m[2] += k2 * y
                p[0] -= k0 * p01
                p[1] -= k0 * p11
                p[2] -= k0 * p12
                p[3] -= k1 * p11
                p[4] -= k1 * p12
                p[5] -= k2 * p12
            else:
                p01, p11 = p[1], p[2]
                si = 1.0 / (p11 + r)
                k0, k1 = p01 * si, p11 * si
                y = -m[1]
                m[0] += k0 * y
                m[1] += k1 * y
                p[0] -= k0 * p01
                p[1] -= k0 * p11
                p[2] -= k1 * p11
        self._project()

    def _note_overshoot(self, m: list[float], d: float) -> None:
        """Record that joint ``m`` (its state list) was ``d`` [rad] beyond its limit before a projection."""
        for j, mj in enumerate(self._m):
            if mj is m and d > self._over[j]:
                self._over[j] = d

    @property
    def overshoot(self) -> np.ndarray:
        """See the class's attributes: distance [rad] beyond the limits before a projection, (7,) (a copy)."""
        return np.array(self._over)

    def _project(self) -> None:
        self._angles = None
        lim = self._limits
        if lim is None:
            return
        two_pi, pi = 2.0 * math.pi, math.pi
        for m, c, lh in zip(self._m, self._c, lim):
            if lh is None:
                continue
            x = (m[0] - c + pi) % two_pi - pi + c
            lo, hi = lh
            if x < lo or x > hi:
                self._note_overshoot(m, lo - x if x < lo else x - hi)
            if x < lo:
                m[0] = lo
                for i in range(1, len(m)):
                    if m[i] < 0.0:
                        m[i] = 0.0
            elif x > hi:
                m[0] = hi
                for i in range(1, len(m)):
                    if m[i] > 0.0:
                        m[i] = 0.0

    def angles_floats(self) -> list[float]:
        """Filtered angles [rad], wrapped to the joints' ranges (plain floats)."""
        two_pi, pi = 2.0 * math.pi, math.pi
        return [(m[0] - c + pi) % two_pi - pi + c for m, c in zip(self._m, self._c)]

    @property
    def mean(self) -> np.ndarray | None:
        """State mean (7, order) (a copy; ``None`` before the filter starts)."""
        return None if self._m is None else np.array(self._m)

    @property
    def cov(self) -> np.ndarray | None:
        """State covariance (7, order, order) (a copy; ``None`` before the filter starts)."""
        if self._p is None:
            return None
        p = np.array(self._p)
        if self.order == 3:
            idx = ([0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2])
        else:
            idx = ([0, 0, 1], [0, 1, 1])
        out = np.empty((7, self.order, self.order))
        out[:, idx[0], idx[1]] = p
        out[:, idx[1], idx[0]] = p
        return out

    @property
    def started(self) -> bool:
        """Whether the filter has been initialised."""
        return self._m is not None

    @property
    def angles(self) -> np.ndarray:
        """Filtered angles [rad], wrapped to the joints' ranges, shape (7,)."""
        return np.array(self.angles_floats())

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of the filtered angles [rad], shape (7,)."""
        return np.sqrt([p[0] for p in self._p])


@dataclass
class FilterSettings:
    """Resolved noise levels of the joint filter (see the module docstring).

    Attributes:
        variance: Nominal (initial) measurement variance per joint [rad²], (7,).
        psd: Process noise density per joint, (7,).
        order: 3 (white jerk) or 2 (constant velocity).
        rate: Sampling rate [Hz].
        noise: The sensor noise used.
        per_sample: Whether each sample's variance is propagated from the
            sensor noise at its own closed-form angles (else ``variance``).
    """

    variance: np.ndarray
    psd: np.ndarray
    order: int
    rate: float
    noise: SensorNoise
    per_sample: bool = True

    def sample_variance(self, arm: ArmModel, data: pin.Data, q: np.ndarray) -> np.ndarray | None:
        """Measurement variance [rad²] (7,) of closed-form angles ``q`` (``None``: use :attr:`variance`)."""
        if not self.per_sample:
            return None
        return np.diagonal(self.covariance_model(arm).covariance(data, q)).copy()

    def covariance_model(self, arm: ArmModel) -> _CovarianceModel:
        """The (cached) closed-form covariance model of ``arm`` at this noise."""
        model = self.__dict__.get("_cov_model")
        if model is None or model.arm is not arm:
            model = _CovarianceModel(arm, self.noise)
            self.__dict__["_cov_model"] = model
        return model

    @property
    def bandwidth(self) -> np.ndarray:
        """Steady-state bandwidth of each joint's filter [Hz]: ``(s f_s / r)^(1/(2n)) / 2π``."""
        return (self.psd * self.rate / self.variance) ** (1.0 / (2 * self.order)) / (2.0 * math.pi)


def filter_settings(
    arm: ArmModel,
    rate: float,
    motion: str = "white_jerk",
    movement_amplitude: float = MOVEMENT_AMPLITUDE,
    movement_duration: float = MOVEMENT_DURATION,
    noise: SensorNoise | None = None,
    measurement_std: npt.ArrayLike | None = None,
    process_psd: npt.ArrayLike | None = None,
) -> FilterSettings:
    """Derive (or take from the user) the joint filter's noise levels.

    Args:
        arm: The arm model.
        rate: Sampling rate [Hz].
        motion: ``"white_jerk"`` or ``"constant_velocity"``.
        movement_amplitude: Amplitude [rad] of the minimum-jerk movement of
            the motion prior (:func:`motion_psd`).
        movement_duration: Its duration [s].
        noise: Sensor noise (default: :meth:`SensorNoise.from_models`).
        measurement_std: Constant per-joint closed-form angle noise [rad]
            (scalar or (7,)); default: propagated per sample (nominal value
            ``√`` :func:`measurement_variance`).
        process_psd: Per-joint process noise density (scalar or (7,));
            default: :func:`motion_psd` for every joint.

    Returns:
        The settings.
    """
    rate = _check_rate(rate)
    if motion not in MOTION_MODELS:
        raise InputError(f"motion {motion!r} not in {sorted(MOTION_MODELS)}")
    order = MOTION_MODELS[motion]
    noise = SensorNoise.from_models() if noise is None else noise
    if measurement_std is None:
        variance = measurement_variance(arm, noise)
    else:
        std = np.broadcast_to(np.asarray(measurement_std, dtype=float), (7,))
        if not np.all(np.isfinite(std) & (std > 0.0)):
            raise InputError(f"measurement_std must be positive and finite [rad], got {measurement_std!r}")
        variance = std**2
    if process_psd is None:
        psd = np.full(7, motion_psd(movement_amplitude, movement_duration, order))
    else:
        psd = np.broadcast_to(np.asarray(process_psd, dtype=float), (7,)).copy()
    return FilterSettings(
        np.array(variance, dtype=float), np.array(psd, dtype=float), order, rate, noise, measurement_std is None
    )


class _AnglesSample:
    """The parts of a closed-form sample that :class:`_VarianceCache` reads, computed from angles."""

    __slots__ = ("circ", "elbow")


class KalmanEstimator:
    """Streaming closed form + joint Kalman filter, one sample at a time.

    Once the filter runs, each sample's closed form is solved on its own with
    the filter's predicted angles as its configuration hint
    (``AnalyticEstimator.step(..., hint=prediction)``, no estimator built per
    sample), so the elbow branch and the free Euler angle follow the filter's
    motion model rather than the previous noisy sample: near the bottom of
    the swivel circle the two elbow candidates nearly meet and the closed
    form's own continuity rule (nearest the previous noisy elbow) picks
    either, then keeps the mirror branch. (Checking the branch first and
    re-solving only on disagreement was tried: it keeps most of those
    mirror-branch errors, 9.4° against 3.4° mean RMS on ten sessions. Taking
    simply the candidate nearest the prediction's elbow, one solve instead
    of up to two, was tried too: 29° against 15° mean joint RMS on the Vicon
    trial.) A held swivel is carried over from the previous estimate. The
    hinted solve runs compiled (:mod:`armik_pin.solvers.closed_form.hinted`: 26–39 µs
    a sample in Python, about 9 µs compiled), which puts a whole step at
    about 20 µs.

    Args:
        arm: The arm model.
        initial: Configuration hint [rad] for the closed form before the
            filter starts.
        rate: Sampling rate [Hz] (time step of :meth:`step` when ``dt`` is not given).
        motion: ``"white_jerk"`` or ``"constant_velocity"``.
        movement_amplitude: Amplitude [rad] of the motion prior's movement.
        movement_duration: Its duration [s].
        noise: Sensor noise (:class:`SensorNoise`).
        measurement_std: Constant per-joint closed-form angle noise [rad]
            (default: propagated per sample).
        process_psd: Per-joint process noise density.
        initial_state: Start the filter at these angles [rad] (7,) at rest
            instead of at the first usable closed-form sample.
        initial_std: Angle std [rad] of ``initial_state``.
        settings: Pre-computed :class:`FilterSettings` (overrides the noise
            arguments).
        accel_noise: Accelerometer error model
            (:class:`armik_pin.model.noise.AccelerometerNoise`) to derive ``noise``
            from when ``noise`` is not given (default ``ADXL202``).
        pose_noise: Hand-pose error model (:class:`armik_pin.model.noise.PoseNoise`),
            likewise (default ``ROBOT_ENCODERS``).
        jit: Run the hinted closed form compiled (see
            :class:`armik_pin.solvers.closed_form.analytic.AnalyticEstimator`; ``None``:
            when a C compiler is on the ``PATH``).
        mirror_test: Check the elbow branch against its mirror with the
            accelerometers' transverse axes and switch when they disagree
            persistently (:mod:`armik_pin.solvers.filters.mirror`); ``False``: the
            prediction alone keeps the branch.
        adapt_time: Time constant [s] of the process-noise adaptation
            (:meth:`JointKalmanFilter._adapt`; it relaxes back to the prior
            over ``movement_duration``); ``None``: the prior's density throughout.

    Attributes:
        closed_form: Closed-form angles [rad] of the last sample (7,).
        prediction: ``(mean, cov)`` of the last prediction step, or ``None``.
        event: What the last :meth:`step` did besides a filter update:
            ``"start"`` (first filtered sample), ``"restart"`` (after a gap
            longer than :attr:`restart_gap`), ``"mirror"`` (switched to the
            mirror elbow and restarted there), or ``None``.
        branch_switches: Number of switches to the mirror elbow since the last reset.
        restarts: Number of restarts after a gap since the last reset.
        restart_gap: Time [s] without an update after which the filter
            restarts (:func:`restart_gap`).
    """

    def __init__(
        self,
        arm: ArmModel,
        initial: npt.ArrayLike | None = None,
        rate: float = 100.0,
        motion: str = "white_jerk",
        movement_amplitude: float = MOVEMENT_AMPLITUDE,
        movement_duration: float = MOVEMENT_DURATION,
        noise: SensorNoise | None = None,
        measurement_std: npt.ArrayLike | None = None,
        process_psd: npt.ArrayLike | None = None,
        initial_state: npt.ArrayLike | None = None,
        initial_std: float = 0.5,
        settings: FilterSettings | None = None,
        accel_noise=None,
        pose_noise=None,
        jit: bool | None = None,
        mirror_test: bool = True,
        adapt_time: float | None = ADAPT_TIME,
    ) -> None:
        from ..closed_form.streaming import AnalyticEstimator
        from .mirror import MirrorTest

        self.arm = arm
        self.rate = _check_rate(rate)
        if settings is None:
            if noise is None:
                noise = SensorNoise.from_models(accel_noise, pose_noise)
            settings = filter_settings(
                arm, self.rate, motion, movement_amplitude, movement_duration, noise, measurement_std, process_psd
            )
        self.settings = settings
        self._analytic_cls = AnalyticEstimator
        self._jit = jit
        center = 0.5 * (arm.lower + arm.upper)
        self.filter = JointKalmanFilter(
            settings.variance, settings.psd, settings.order, center, lower=arm.lower, upper=arm.upper,
            adapt_time=adapt_time, release_time=float(movement_duration),
        )
        self._data = arm.model.createData()
        self._initial = initial
        self._initial_state = None if initial_state is None else arm.check_q(initial_state, "initial_state")
        self._initial_std = float(initial_std)
        if not (math.isfinite(self._initial_std) and self._initial_std > 0.0):
            raise InputError(f"initial_std must be a positive angle [rad], got {initial_std!r}")
        if not isinstance(mirror_test, bool):
            raise InputError(f"mirror_test must be True or False, got {mirror_test!r}")
        self._mirror = MirrorTest(arm, settings.noise.accel_std) if mirror_test else None
        self.restart_gap = restart_gap(settings)
        self.reset()

    def reset(self) -> None:
        """Forget all state (closed form and filter)."""
        self._analytic = self._analytic_cls(self.arm, initial=self._initial, jit=self._jit)
        self._analytic.compile_hinted()  # now, not at the first sample of a control loop
        if self._mirror is not None:
            self._mirror.reset()
        self._count = 0
        self._gap = 0.0
        self.branch_switches = 0
        self.restarts = 0
        self.event = None
        self._cache = None
        if self.settings.per_sample:
            self._cache = _VarianceCache(self.settings.covariance_model(self.arm), self._data)
        self.filter.reset()
        self._z = (math.nan,) * 7
        self.prediction = None
        self.record = False
        if self._initial_state is not None:
            self.filter.initialise(self._initial_state, self._initial_std**2)

    @property
    def closed_form(self) -> np.ndarray:
        """Closed-form angles [rad] of the last sample (7,)."""
        return np.array(self._z, dtype=float)

    def _hold_variance(self, dt: float) -> float:
        """Variance [(rad/s)²] of the zero swivel rate of a held swivel (the paper's rule).

        The closed form holds the swivel of the previous estimate (status
        ``swivel_unobservable``, or a straight arm, ``reach_clamped``): the
        paper assumes the swivel does not move while it cannot be seen. The
        filter takes that as a pseudo-measurement "rate zero" along the
        unobservable directions, as certain as one step of its own motion
        prior makes a rate: ``s dt³/3`` (white jerk: the rate variance one
        step adds) or ``s dt`` (constant velocity), with ``s`` the largest
        joint density. It stops the prediction from carrying the rate of the
        last observed samples through the stretch (on the Vicon trial the
        straight arm, 0.65 s, drove shoulder rotation and pronation to their
        limits) without claiming to know the held angle itself: its std keeps
        growing with the motion prior.
        """
        if dt != self.__dict__.get("_hold_dt"):
            s = float(np.max(self.settings.psd))
            self._hold = s * (dt**3 / 3.0 if self.settings.order == 3 else dt)
            self._hold_dt = dt
        return self._hold

    def _variance(self, z, sample, predicted=None):
        """Measurement variance of closed-form angles ``z`` (``None``: the constant one); with
        ``predicted`` (7 floats [rad]) the height sensitivity is taken at its elbow."""
        if self._cache is None:
            return None
        if sample is None:  # no analytic intermediates (update()): the circle of z itself
            sample = self._circle_of(z)
        return self._cache.variance(z, sample, None, predicted)

    def _circle_of(self, z) -> _AnglesSample:
        """The swivel circle and elbow of configuration ``z`` [rad] (base frame), as the
        variance cache reads them from a closed-form sample (:meth:`update`'s path)."""
        cm = self._cache.model
        data = self._data
        pin.forwardKinematics(self.arm.model, data, np.asarray(z, dtype=float))
        out = _AnglesSample()
        out.elbow = tuple(data.oMi[cm.j3].act(cm.elbow_local).tolist())
        out.circ = circle_kernel(SCALAR, geometry(self.arm), *data.oMi[cm.j7].act(cm.wrist_local).tolist())
        return out

    def _start(self, z, status: str, sample) -> bool:
        if status not in UPDATE_STATUSES:
            return False
        self.filter.initialise(z, self._variance(z, sample))
        return True

    def update(self, q_meas: npt.ArrayLike, status: str, dt: float | None = None) -> tuple[np.ndarray, str]:
        """Filter one closed-form sample computed elsewhere (no branch feedback).

        The measurement variance is the per-sample model of :meth:`step`
        (the cached slowly varying factors, the exact circle factors of the
        sample), its circle and elbow taken from ``q_meas`` by forward
        kinematics.

        Args:
            q_meas: Closed-form angles [rad], shape (7,) (NaN when missing).
            status: Their closed-form status.
            dt: Time since the previous sample [s] (default ``1 / rate``).

        Returns:
            ``(q, status)``: filtered angles [rad] and the status.
        """
        z = np.asarray(q_meas, dtype=float)
        if z.shape != (7,):
            raise InputError(f"q_meas must be 7 joint angles [rad], got shape {z.shape}")
        if status in UPDATE_STATUSES and not np.all(np.isfinite(z)):
            raise InputError(
                f"q_meas must be finite for status {status!r} (got {z.tolist()}); give NaN angles status 'missing'"
            )
        step = 1.0 / self.rate if dt is None else _check_dt(dt, self._count)
        self._count += 1
        self._z = tuple(z.tolist())
        f = self.filter
        if not f.started:
            return (f.angles, status) if self._start(z, status, None) else (z.copy(), status)
        f.predict(step)
        if self.record:
            self.prediction = (f.mean, f.cov)
        if status in UPDATE_STATUSES:
            f.update(z, self._variance(z, None, f.angles_floats()))
        return f.angles, status

    def step(self, hand_pose, acc_a: npt.ArrayLike, acc_b: npt.ArrayLike, dt: float | None = None) -> tuple[np.ndarray, str]:
        """One sample: predict, closed form hinted by the prediction, update.

        Args:
            hand_pose: Hand pose in the base frame (``pin.SE3`` or
                ``(position [m], quaternion x, y, z, w)``).
            acc_a: Specific force of sensor A in its frame [m/s²], (3,).
            acc_b: Specific force of sensor B in its frame [m/s²], (3,).
            dt: Time since the previous sample [s] (default ``1 / rate``).

        Returns:
            ``(q, status)``: filtered angles [rad] and the closed-form status
            (``q`` is the closed form itself before the filter starts).

        Raises:
            InputError: ``dt`` is not a positive finite number (the message
                names the sample; the state is unchanged), or the sample is
                malformed.
        """
        f = self.filter
        an = self._analytic
        k = self._count
        if dt is None:
            step = 1.0 / self.rate
        else:
            step = _check_dt(dt, k)
        self._count = k + 1
        self.event = None
        if f.started and self._gap + step > self.restart_gap:
            # A gap (in time, or of samples without an update) over which the motion
            # prior predicts nothing: restart from this sample's closed form, hinted
            # by the last estimate (where the arm was, not where it was heading).
            hint = f.angles_floats()
            z, status = an.step_floats(hand_pose, acc_a, acc_b, hint)
            self._z = z
            if status not in UPDATE_STATUSES:
                self._gap += step
                return np.array(hint), status
            self._gap = 0.0
            f.initialise(z, self._variance(z, an.last), keep_scale=True)
            self.restarts += 1
            self.event = "restart"
            return f.angles, status
        if not f.started:
            z, status = an.step_floats(hand_pose, acc_a, acc_b, None)
            self._z = z
            if self._start(z, status, an.last):
                self.event = "start"
                return f.angles, status
            return np.array(z), status
        # The prediction in two halves (the same numbers as f.predict): the means
        # now, the covariance fused with the update (every path below completes it).
        previous, predicted = f._predict_mean(step)
        if self.record:
            f._predict_cov()
            self.prediction = (f.mean, f.cov)
        # Closed form of this sample with the prediction as its hint (branch,
        # free Euler angle, 2π representative); a held swivel is held from the
        # previous estimate (see _hold_variance).
        try:
            z, status = an.step_floats(hand_pose, acc_a, acc_b, predicted, previous)
        except BaseException:
            if not self.record:
                f._predict_cov()
            raise
        self._z = z
        if status not in UPDATE_STATUSES:
            self._gap += step
        else:
            self._gap = 0.0
            sample = an.last
            if self._mirror is not None and sample.branch >= 0 and self._mirror.update(sample, *sample.acc, step):
                # The readings' transverse axes have favoured the mirror candidate for
                # a while (mirror.py): restart the filter there.
                z, status = an.mirror_last(hand_pose, predicted)
                self._z = z
                if not self.record:
                    f._predict_cov()
                f.initialise(z, self._variance(z, an.last))
                self.branch_switches += 1
                self.event = "mirror"
                return f.angles, status
        cache = self._cache
        if status not in UPDATE_STATUSES or self.record or (cache is not None and an.last.branch < 0):
            if not self.record:
                f._predict_cov()
            if status not in UPDATE_STATUSES:
                return np.array(f.angles_floats()), status
            sample = an.last
            if cache is not None and sample.branch < 0:
                var, rate = cache.variance(z, sample, self._hold_variance(step))
                f.update(z, var)
                f.update_rate(rate)
            else:
                f.update(z, self._variance(z, sample, predicted))
            return np.array(f.angles_floats()), status
        var = f._var if cache is None else cache.variance(z, an.last, None, predicted)
        return np.array(f._predict_cov_update(z, var)), status

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of the current angles [rad], (7,) (NaN before the filter starts)."""
        if not self.filter.started:
            return np.full(7, np.nan)
        return self.filter.std


#: Options of method ``kalman`` (and ``smoother``): the keyword arguments of
#: :class:`KalmanEstimator` (the rate is the recording's).
ESTIMATE_OPTIONS = option_names(KalmanEstimator, exclude=("arm", "initial", "rate"))


@dataclass
class FilterRun:
    """Every intermediate of a forward pass over a recording (for the smoother).

    Attributes:
        q: Filtered angles [rad], (N, 7).
        std: Their standard deviations [rad], (N, 7).
        status: Closed-form status per sample, (N,).
        closed_form: The closed-form angles that were filtered [rad], (N, 7).
        mean_pred: Predicted means (N, 7, n) (NaN before the filter starts).
        cov_pred: Predicted covariances (N, 7, n, n).
        mean_filt: Filtered means (N, 7, n).
        cov_filt: Filtered covariances (N, 7, n, n).
        dt: Time steps [s], (N,) (``dt[k]`` from sample k-1 to k; ``dt[0] = 0``).
        first: Index of the first filtered sample (N when never started).
        settings: The noise levels used.
        per_sample: Mean time of one :meth:`KalmanEstimator.step` [s].
        restart: Whether the filter (re)started at each sample, (N,): its
            first sample, a restart after a gap, a switch to the mirror
            elbow (the smoother does not smooth across them); ``None``: only at ``first``.
        mirror: Whether the filter switched to the mirror elbow at each sample, (N,).
        gap_restart: Whether it restarted after a gap at each sample, (N,).
    """

    q: np.ndarray
    std: np.ndarray
    status: np.ndarray
    closed_form: np.ndarray
    mean_pred: np.ndarray
    cov_pred: np.ndarray
    mean_filt: np.ndarray
    cov_filt: np.ndarray
    dt: np.ndarray
    first: int
    settings: FilterSettings
    per_sample: float
    restart: np.ndarray | None = None
    mirror: np.ndarray | None = None
    gap_restart: np.ndarray | None = None


def run_filter(arm: ArmModel, recording: Recording, initial: npt.ArrayLike | None = None, **options) -> FilterRun:
    """Forward pass over a recording: :meth:`KalmanEstimator.step` on every sample.

    Args:
        arm: The arm model.
        recording: The recording.
        initial: Configuration hint [rad] for the closed form before the filter starts.
        **options: Keyword arguments of :class:`KalmanEstimator` (the rate is
            the recording's median rate; each step uses the actual time step).

    Returns:
        The forward pass with every intermediate.
    """
    n = len(recording)
    rate = recording.rate if n > 1 else 100.0
    kf = KalmanEstimator(arm, initial=initial, rate=rate, **options)
    order = kf.settings.order
    dt = np.zeros(n)
    dt[1:] = np.diff(recording.t)
    q = np.empty((n, 7))
    std = np.full((n, 7), np.nan)
    closed = np.empty((n, 7))
    status = np.empty(n, dtype=object)
    mp = np.full((n, 7, order), np.nan)
    cp = np.full((n, 7, order, order), np.nan)
    mf = np.full((n, 7, order), np.nan)
    cf = np.full((n, 7, order, order), np.nan)
    first = n
    events = np.full(n, "", dtype=object)
    pos, quat = recording.hand_position, recording.hand_quaternion
    t0 = time.perf_counter()
    kf.record = True
    for k in range(n):
        kf.prediction = None
        q[k], status[k] = kf.step((pos[k], quat[k]), recording.acc_a[k], recording.acc_b[k], dt[k] if k else None)
        closed[k] = kf._z
        if kf.event is not None:
            events[k] = kf.event
        f = kf.filter
        if not f.started:
            continue
        if first == n:
            first = k
        if kf.prediction is None:  # the filter started here: prediction = initial state
            mp[k], cp[k] = f.mean, f.cov
        else:
            mp[k], cp[k] = kf.prediction
        mf[k], cf[k] = f.mean, f.cov
        std[k] = f.std
    per_sample = (time.perf_counter() - t0) / max(n, 1)
    return FilterRun(q, std, np.asarray(status, dtype=str), closed, mp, cp, mf, cf, dt, first, kf.settings, per_sample,
                     events != "", events == "mirror", events == "restart")  # fmt: skip


def estimate(arm: ArmModel, recording: Recording, initial: npt.ArrayLike | None = None, **options) -> Estimate:
    """Closed form then a Kalman filter per joint (method ``kalman``).

    Args:
        arm: The arm model.
        recording: The recording (hand pose in the base frame, specific
            forces in the sensor frames).
        initial: Configuration hint [rad] for the closed form before the filter starts.
        **options: Keyword arguments of :class:`KalmanEstimator`
            (``motion``, ``movement_amplitude``, ``movement_duration``,
            ``noise`` or ``accel_noise``/``pose_noise``, ``measurement_std``,
            ``process_psd``, ``initial_state``, ``initial_std``, ``jit``).

    Returns:
        The estimate with ``std`` [rad] per sample and joint; ``extra``
        holds ``"closed_form"`` (the closed-form angles that were filtered, (N, 7)),
        ``"mirror_switch"`` (bool (N,): the filter switched to the mirror elbow
        there) and ``"restart"`` (bool (N,): it restarted after a gap there).
    """
    t0 = time.perf_counter()
    run = run_filter(arm, recording, initial=initial, **options)
    total = time.perf_counter() - t0
    return Estimate(
        t=recording.t.copy(),
        q=run.q,
        status=run.status,
        joint_names=arm.joint_names,
        method="kalman",
        std=run.std,
        timing={"total": total, "per_sample": run.per_sample},
        extra={"closed_form": run.closed_form, "mirror_switch": run.mirror, "restart": run.gap_restart},
    )
