"""The closed form's noise model: sensor noise per sample, and the covariance of the angles it gives.

Noise levels of the filter on the closed form (derived, not tuned; every one can be set by the user):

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
   :data:`MAX_VARIANCE`). In streaming (:meth:`armik_pin.solvers.filters.kalman.KalmanEstimator.step`) the
   slowly varying factors are cached and recomputed when an angle moved by
   more than :data:`VARIANCE_REFRESH`, the fast factor (``dh/dψ`` on the
   sample's own circle) is exact (:class:`VarianceCache`; the std is within
   2 % of the full model at the median sample). That factor is taken at the
   filter's predicted swivel, not at the sample's own elbow: near the top or
   bottom of the circle the sample's own ``dh/dψ`` depends on its own height
   error (an error towards the extremum makes the sample count less, one
   away from it more), which biased the filtered swivel away from the
   extremum where the arm is nearly straight (reach_forward with a 1 mm
   tracker: 1.2 % worse than the closed form itself). The median
   of the diagonal over seeded random configurations inside the limits
   (:func:`measurement_variance`) is the initial variance and the nominal
   value (:attr:`armik_pin.solvers.filters.kalman.FilterSettings.variance`). A user-given ``measurement_std``
   replaces both by constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ...angles import wrap
from ...exceptions import InputError
from ...model.arm import ArmModel
from ...model.noise import ADXL202, ROBOT_ENCODERS, as_accelerometer_noise, as_pose_noise
from ..closed_form.analytic import height_noise_gain

#: Cap of a closed-form angle variance [rad²] (a 1 rad std: the sample then
#: carries practically no information about that joint).
MAX_VARIANCE = 1.0

#: Largest change of a closed-form angle [rad] over which the streaming
#: filter reuses the slowly varying factors of the measurement variance
#: (:class:`VarianceCache`): they are smooth in ``q`` (Jacobian entries vary
#: by ~sin δ), so over 0.05 rad (3°) they change by a few per cent, well
#: below the spread of the per-sample variance itself.
VARIANCE_REFRESH = 0.05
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
        unknown and differ between sensors and sessions), averaged over the
        directions of the specific force (about ``g`` in magnitude, spread
        over three axes;
        :meth:`~armik_pin.model.noise.AccelerometerNoise.per_run_var_mean`)::

            σ_f² = σ_white² + σ_bias² + |b|²/3
                   + (g²/3) (σ_scale² + |s|²/3)          scale error on ~g/√3 per axis
                   + (2 g²/3) (σ_mis² + |m|²/3)          axis tilt δ: δ × f, two terms per axis

        with ``g`` standard gravity. The placement error (mm; it only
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
        a = ADXL202 if accel_noise is None else as_accelerometer_noise(accel_noise)
        p = ROBOT_ENCODERS if pose_noise is None else as_pose_noise(pose_noise)
        var = a.white_std**2 + a.per_run_var_mean()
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
        ``σ_h = (l_u / |g|) σ_f k`` with ``k = √(r_a² + r_b²) / |r_b - r_a|`` the noise gain of the
        closed form's height term (:func:`~armik_pin.solvers.closed_form.analytic.height_noise_gain`).

    Raises:
        SensorGeometryError: Both sensors at the same distance from the shoulder.
    """
    g = float(np.linalg.norm(arm.gravity))
    return arm.upper_arm_length / g * accel_std * height_noise_gain(arm)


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
    return CovarianceModel(arm, noise).covariance(arm.data if data is None else data, q)



#: ``c`` of :func:`closed_form_covariance`: mean square swivel error at a
#: circle extremum is ``σ_h / (c H)``.
EXTREMUM = math.sqrt(2.0 * math.pi) / 2.0



#: Relative singular value of the hand Jacobian below which a direction of
#: the joint space counts as unobservable to first order (straight arm,
#: aligned Euler axes): it gets :data:`MAX_VARIANCE`.
RANK_TOLERANCE = 1e-6


class CovarianceModel:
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
            info[3, 3] += EXTREMUM * h4 / self.sig[0]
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
            den = dh * dh + EXTREMUM * half_range * math.sqrt(var_eff)
            y = t * (dh / den)  # ∂q/∂h, regularised at the circle's extrema
            cy = parts["cross"][:, None] * y
            cov += (var_eff / den) * (t[:, None] * t) - cy - cy.T
        d = np.diagonal(cov)
        if not d.max() <= MAX_VARIANCE:
            return np.diag(np.minimum(np.nan_to_num(d, nan=MAX_VARIANCE), MAX_VARIANCE))
        return cov

    def covariance(self, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """The covariance [rad²] (7, 7) of the closed-form angles at ``q`` (:func:`closed_form_covariance`)."""
        parts = self.parts(data, q)
        return self.assemble(parts, parts["dh"], parts["half_range"])


class VarianceCache:
    """Per-sample closed-form variance for the streaming filter (cheap).

    The factors of :meth:`CovarianceModel.parts` (pose pseudo-inverse,
    self-motion direction, cross term) vary smoothly with the configuration;
    they are recomputed only when the closed-form angles moved more than
    :data:`VARIANCE_REFRESH` [rad] on some joint from where they were last
    computed. The fast factor — the height sensitivity ``dh/dψ = up·(n × (e
    - c))`` and half range ``H`` of the sample's own swivel circle (normal
    ``n``, centre ``c``, chosen elbow ``e``) — is exact per sample. The
    result depends only on the sequence of samples, so batch and streaming
    (the same code) agree exactly.
    """

    def __init__(self, model: CovarianceModel, data: pin.Data) -> None:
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
            self.sq = EXTREMUM * math.sqrt(parts["var_eff"])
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
            pi = math.pi
            num = 0.0
            for tj, a, b in zip(self.tvec, predicted, q):
                d = a - b
                if not -pi < d < pi:
                    d = wrap(d)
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
        lim = VARIANCE_REFRESH
        near = lim - 1e-9  # a plain difference this small wraps to itself within 1e-15
        if qc is None:
            self._refresh(q)
        elif hold is None and self.t is not None:
            # The common case: the refresh test and the variance in one pass.
            a, c = self._weights(sample, q, predicted)
            cap = MAX_VARIANCE
            out = []
            append = out.append
            for qa, qb, b, tt, ct in zip(q, qc, self.base, self.tt, self.ct):
                d = qa - qb
                if not -near < d < near and abs(wrap(d)) > lim:
                    break
                v = b + a * tt - c * ct
                append(v if v < cap else cap)
            else:
                return out
            self._refresh(q)
        else:
            for a, b in zip(q, qc):
                d = a - b
                if not -near < d < near and abs(wrap(d)) > lim:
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
        a, c = self._weights(sample, q, predicted)
        out = (b + a * tt - c * ct for b, tt, ct in zip(self.base, self.tt, self.ct))
        return [v if v < MAX_VARIANCE else MAX_VARIANCE for v in out]

    def _weights(self, sample, q, predicted) -> tuple[float, float]:
        """``(σ_eff² / D, (dh/dψ) / D)`` of :func:`closed_form_covariance` on ``sample``'s circle
        (``D = (dh/dψ)² + c H σ_eff``), the factors of the swivel terms ``t tᵀ`` and ``2 cross t``."""
        dh, hr = self._circle_factors(sample, q, predicted)
        den = dh * dh + self.sq * hr
        return self.var_eff / den, dh / den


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
    model = CovarianceModel(arm, noise)
    diag = np.array([np.diagonal(model.covariance(data, q)) for q in qs])
    return np.median(diag, axis=0)
