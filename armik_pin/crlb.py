"""Cramér–Rao lower bound of the joint angles at one sample: :func:`crlb`.

For unbiased estimates of ``q`` from one sample of measurements ``y = h(q) +
n`` with Gaussian noise ``n ~ N(0, Σ)``, the covariance is at least the
inverse of the Fisher information ``I(q) = Hᵀ Σ⁻¹ H`` (``H = ∂h/∂q``, the
measurement Jacobian). Two sets of measurements (``information=``):

* ``"paper"`` — what the closed form of Mihelj & Munih uses: the hand pose
  on SE(3) (position in the base frame, σ_p per axis; orientation as a
  rotation vector in the hand frame, σ_r per axis; Jacobian: the hand frame
  Jacobian in the hand frame, Pinocchio ``LOCAL``) and the elbow height
  above the shoulder, ``h = upᵀ (e - s)``, from the two accelerometers' axial
  readings with σ_h of :func:`~armik_pin.solvers.filters.kalman.height_std`
  (Jacobian ``upᵀ J_elbow``). ``H`` is 7×7: the bound is the first-order
  covariance of the closed form (``A⁻¹ Σ A⁻ᵀ`` of
  :func:`~armik_pin.solvers.filters.kalman.closed_form_covariance`, without its
  regularisation at the swivel extrema, where the bound is infinite).
* ``"full"`` — the hand pose and all three axes of both accelerometers
  (σ_f per axis): the EKF's measurement model
  (:func:`armik_pin.solvers.filters.ekf.measurement_residual`), Jacobian with
  respect to ``q`` at known joint velocity and acceleration. At rest (the
  default) the specific force is ``-Rᵀ g`` and its Jacobian is
  ``-[Rᵀg]× J_ω`` (``J_ω`` the sensor's angular Jacobian in its frame); with
  ``velocity``/``acceleration`` given the EKF's own prediction
  (:func:`armik_pin.solvers.filters.ekf.predict_measurements`) supplies it.

The result is the per-joint standard-deviation bound ``sqrt(diag(I⁻¹))``
[rad]; a joint that touches a direction the sample does not observe
(eigenvalue of ``I`` below :data:`SINGULAR_TOLERANCE` of the largest) gets
``inf`` (e.g. the swivel at the top or bottom of its circle with the paper's
information, any joint of a straight arm's self-motion).

The bound is per sample: a filter with a motion prior may beat it.
``benchmarks/bench_crlb.py`` checks it against Monte-Carlo runs of the
closed form (paper) and of a per-sample Gauss–Newton fit (full).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotri as _dpotri

from .exceptions import InputError
from .model.arm import ArmModel
from .solvers.filters.ekf_model import predict_measurements
from .solvers.filters.noise_model import SensorNoise, height_std

#: Information sets of :func:`crlb`.
INFORMATION = ("paper", "full")

#: Eigenvalue of the Fisher information, relative to its largest, at or below
#: which a direction counts as unobserved (its joints get ``inf``): its
#: standard deviation would be a million times the best-observed direction's
#: (e.g. 0.001° → 1000°), and rounding of ``HᵀH`` (~1e-16 of the largest
#: eigenvalue times the condition number) stays well below it.
SINGULAR_TOLERANCE = 1e-12

#: Share of a unit null direction (squared component) above which a joint is
#: affected by it.
_NULL_SHARE = 1e-12


def _default_noise(noise):
    if noise is None:
        return SensorNoise.from_models()
    if not isinstance(noise, SensorNoise):
        raise InputError(
            f"noise must be a SensorNoise (per-axis σ of the accelerometers [m/s²], hand position [m] and "
            f"orientation [rad]; e.g. SensorNoise.from_models(accel_noise, pose_noise)), got {type(noise).__name__}"
        )
    return noise


class BoundModel:
    """Constants of :func:`crlb` for one arm, noise level and information set (the hot path).

    Args:
        arm: The arm model.
        noise: Per-axis sensor noise (:class:`~armik_pin.solvers.filters.kalman.SensorNoise`;
            ``None``: the ADXL202 and robot-encoder presets).
        information: ``"paper"`` or ``"full"``.

    Use :meth:`std` (one configuration, unchecked) in loops; :func:`crlb` checks its inputs.
    """

    def __init__(self, arm: ArmModel, noise=None, information: str = "paper") -> None:
        if information not in INFORMATION:
            raise InputError(f"information {information!r} is not one of {list(INFORMATION)}")
        noise = _default_noise(noise)
        self.arm = arm
        self.noise = noise
        self.information = information
        self.data = arm.model.createData()
        pose = np.array([1.0 / noise.position_std] * 3 + [1.0 / noise.orientation_std] * 3)
        if information == "paper":
            self.weights = np.concatenate([pose, [1.0 / height_std(arm, noise.accel_std)]])
        else:
            self.weights = np.concatenate([pose, np.full(6, 1.0 / noise.accel_std)])
        self._w = self.weights[:, None]
        self._elbow = pin.SE3(np.eye(3), np.asarray(arm.elbow_in_upper_arm, dtype=float))
        self._j3 = arm.joint_ids[2]
        self._sensors = tuple(s.frame_id for s in arm.accelerometers)
        self._g = np.asarray(arm.gravity, dtype=float)
        self._rows = np.empty((len(self.weights), 7))
        self._skew_g = pin.skew(self._g)
        # -R_sᵀ of each sensor frame in the upper-arm joint frame, stacked (6, 3).
        self._sensor_rot = -np.vstack([arm.model.frames[f].placement.rotation.T for f in self._sensors])

    def jacobian(self, q: np.ndarray, velocity: np.ndarray | None = None, acceleration: np.ndarray | None = None) -> np.ndarray:
        """Measurement Jacobian ``∂h/∂q`` (rows: hand position [m/rad], orientation [1], then the
        elbow height [m/rad] or the six specific-force axes [m/s²/rad]), unweighted."""
        arm, model, data = self.arm, self.arm.model, self.data
        rows = self._rows
        dynamic = self.information == "full" and (
            (velocity is not None and np.any(velocity != 0.0)) or (acceleration is not None and np.any(acceleration != 0.0))
        )
        if dynamic:
            x = np.concatenate([q, np.zeros(7) if velocity is None else velocity, np.zeros(7) if acceleration is None else acceleration])
            pred = predict_measurements(arm, x, data)
            rows[:6] = pred.jac_hand_local
            rows[6:] = pred.jac_acc[:, :7]
            return rows.copy()
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        rows[:6] = pin.getFrameJacobian(model, data, arm.hand_frame_id, pin.LOCAL)
        if self.information == "paper":
            je = pin.getFrameJacobian(model, data, self._j3, self._elbow, pin.LOCAL_WORLD_ALIGNED)
            rows[6] = arm.up @ je[:3]
        else:
            # Specific force at rest: f = -Rᵀg; a rotation δθ = J_ω δq of the sensor frame
            # (in its own axes) changes it by δf = -[Rᵀg]× δθ (as in the EKF) = -Rᵀ [g]× J_ω,w δq
            # with J_ω,w the upper arm's angular Jacobian in the base frame (both sensors
            # ride on it): data.J's angular rows of the three shoulder joints.
            gw = self._skew_g @ data.J[3:, :3]
            rows[6:, :3] = self._sensor_rot @ (data.oMi[self._j3].rotation.T @ gw)
            rows[6:, 3:] = 0.0
        return rows.copy()

    def information_matrix(self, q: np.ndarray, velocity=None, acceleration=None) -> np.ndarray:
        """Fisher information ``Hᵀ Σ⁻¹ H`` [1/rad²], shape (7, 7)."""
        a = self.jacobian(q, velocity, acceleration)
        a *= self._w
        return a.T @ a

    def std(self, q: np.ndarray, velocity=None, acceleration=None) -> np.ndarray:
        """Per-joint standard-deviation bound [rad], shape (7,) (``inf`` where unobserved).

        The inverse by Cholesky (LAPACK ``dpotrf``/``dpotri``); where that fails (the
        information is singular to rounding) by eigen-decomposition, the joints
        touching the unobserved directions getting ``inf``.
        """
        info = self.information_matrix(q, velocity, acceleration)
        c, ok = _dpotrf(info, lower=1)
        if ok == 0:
            inv, ok = _dpotri(c, lower=1)
            if ok == 0:
                d = np.diagonal(inv)
                # d_j <= 1/λ_min and λ_max <= trace: a well-conditioned result passes.
                if d.min() > 0.0 and d.max() * np.trace(info) * SINGULAR_TOLERANCE < 1.0:
                    return np.sqrt(d)
        w, v = np.linalg.eigh(info)
        floor = SINGULAR_TOLERANCE * max(w[-1], 0.0)
        good = w > floor
        var = (v[:, good] ** 2) @ (1.0 / w[good])
        var[((v[:, ~good] ** 2) > _NULL_SHARE).any(axis=1)] = math.inf
        return np.sqrt(var)


@functools.lru_cache(maxsize=8)
def _cached_model(arm: ArmModel, noise, information: str) -> BoundModel:
    """The :class:`BoundModel` of recent calls of :func:`crlb` (its constants are built once)."""
    return BoundModel(arm, noise, information)


def crlb(
    arm: ArmModel,
    q: npt.ArrayLike,
    noise=None,
    information: str = "paper",
    velocity: npt.ArrayLike | None = None,
    acceleration: npt.ArrayLike | None = None,
) -> np.ndarray:
    """Per-joint Cramér–Rao bound of one sample's joint angles (see the module doc).

    Args:
        arm: The arm model (its hand frame, accelerometer frames and gravity).
        q: Joint angles [rad], shape (7,) or (N, 7).
        noise: Per-axis noise, a :class:`~armik_pin.solvers.filters.kalman.SensorNoise`
            (hand position [m] in the base frame, orientation [rad] in the hand
            frame, specific force [m/s²] in the sensor frames); ``None``: the
            ADXL202 and robot-encoder presets.
        information: ``"paper"`` (hand pose + elbow height) or ``"full"``
            (hand pose + all six accelerometer axes).
        velocity: Joint velocities [rad/s] (same shape as ``q``), known;
            ``None``: at rest. Only ``"full"`` depends on them.
        acceleration: Joint accelerations [rad/s²], known; ``None``: zero.

    Returns:
        Standard-deviation bound [rad], shape (7,) or (N, 7); ``inf`` for a
        joint the sample does not observe.

    Raises:
        InputError: Bad shapes, non-finite angles, unknown ``information``
            (the message lists the valid ones) or a noise of the wrong type.
    """
    if information not in INFORMATION:
        raise InputError(f"information {information!r} is not one of {list(INFORMATION)}")
    model = _cached_model(arm, _default_noise(noise), information)
    qa = np.asarray(q, dtype=float)
    single = qa.ndim == 1
    qs = np.atleast_2d(qa)
    if qs.ndim != 2 or qs.shape[1] != 7:
        raise InputError(f"q must have shape (7,) or (N, 7) [rad], got {qa.shape}")
    extra = []
    for name, x in (("velocity", velocity), ("acceleration", acceleration)):
        if x is None:
            extra.append(None)
            continue
        xa = np.atleast_2d(np.asarray(x, dtype=float))
        if xa.shape != qs.shape or not np.all(np.isfinite(xa)):
            raise InputError(f"{name} must be finite with the shape of q {qa.shape}, got {np.shape(x)}")
        extra.append(xa)
    out = np.empty(qs.shape)
    for k in range(qs.shape[0]):
        qk = arm.check_q(qs[k], f"q[{k}]" if not single else "q")
        out[k] = model.std(qk, *(None if x is None else x[k] for x in extra))
    return out[0] if single else out


def crlb_along(arm: ArmModel, q: npt.ArrayLike, noise=None, information: str = "paper") -> np.ndarray:
    """Bound at every finite row of ``q`` (N, 7); NaN rows (no estimate) give NaN.

    Args:
        arm: The arm model.
        q: Joint angles [rad], shape (N, 7), NaN where unknown.
        noise: As in :func:`crlb`.
        information: As in :func:`crlb`.

    Returns:
        Standard-deviation bound [rad], shape (N, 7), at rest.
    """
    qs = np.asarray(q, dtype=float)
    if qs.ndim != 2 or qs.shape[1] != 7:
        raise InputError(f"q must have shape (N, 7) [rad], got {qs.shape}")
    model = BoundModel(arm, noise, information)
    out = np.full(qs.shape, np.nan)
    for k in np.flatnonzero(np.all(np.isfinite(qs), axis=1)):
        out[k] = model.std(qs[k])
    return out
