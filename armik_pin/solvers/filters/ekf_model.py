"""The EKF's measurement model: what the Pinocchio model predicts the sensors read at a state.

State ``x = (q, q̇, q̈)`` of the seven joints (21 values: [rad], [rad/s],
[rad/s²]; named slices :data:`ANGLES`, :data:`RATES`, :data:`ACCELERATIONS`).

Measurement (12 values per sample; named slices :data:`POSITION`,
:data:`ORIENTATION`, :data:`ACC`), predicted by the Pinocchio model itself:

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
them against central finite differences. :func:`chi2_quantile_6dof` gives
the gate of the two 6-dimensional blocks (:data:`BLOCKS`: hand pose,
accelerometers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ...exceptions import InputError
from ...model.arm import ArmModel

#: Size of the state ``(q, q̇, q̈)``.
STATE_SIZE = 21
#: The state's angles [rad], rates [rad/s] and accelerations [rad/s²].
ANGLES = slice(0, 7)
RATES = slice(7, 14)
ACCELERATIONS = slice(14, 21)

#: Size of one sample's measurement (hand pose 6, accelerometers 6).
MEASUREMENT_SIZE = 12
#: The measurement's hand position [m] (base frame), hand orientation [rad]
#: (hand frame), specific forces of both sensors [m/s²] (A then B, each in its frame).
POSITION = slice(0, 3)
ORIENTATION = slice(3, 6)
ACC = slice(6, 12)
#: The two blocks the gate tests: the hand pose and the accelerometers.
HAND = slice(0, 6)
BLOCKS = (HAND, ACC)
#: The groups of one noise level each: hand position, hand orientation, accelerometers.
GROUPS = (POSITION, ORIENTATION, ACC)

#: Floor of the measurement variances (position [m²], orientation [rad²],
#: specific force [(m/s²)²]), per component (12,): 1e-8 of each measurement's
#: scale (1 m, 1 rad, 10 m/s²) as a standard deviation. Below it (the noiseless
#: presets give ~1e-24) the innovation covariance S is singular to double
#: precision and the update is garbage; at it, cond(S) stays below ~1e10.
VARIANCE_FLOOR = np.array([1e-8**2] * 3 + [1e-8**2] * 3 + [1e-7**2] * 6)


def noise_variances(position_std: float, orientation_std: float, accel_std: float) -> np.ndarray:
    """Variance per measurement component (12,) from per-axis standard deviations (position [m],
    orientation [rad], specific force [m/s²]), floored at :data:`VARIANCE_FLOOR`."""
    return np.maximum(np.array([position_std**2] * 3 + [orientation_std**2] * 3 + [accel_std**2] * 6), VARIANCE_FLOOR)


def _check_state(x: npt.ArrayLike) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (STATE_SIZE,):
        raise InputError(f"state must have shape (21,) (q, q̇, q̈), got {x.shape}")
    return x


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
    x = _check_state(x)
    hand, acc, jh, jac = predict(arm, arm.data if data is None else data, x)
    return MeasurementPrediction(hand=hand.copy(), acc=acc, jac_hand_local=jh, jac_acc=jac)


def predict(arm: ArmModel, data: pin.Data, x: np.ndarray) -> tuple[pin.SE3, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`predict_measurements` unchecked, as a tuple (the filter's hot path).

    Args:
        arm: The arm model.
        data: Pinocchio data of ``arm.model`` (overwritten).
        x: State (21,) (not checked).

    Returns:
        ``(hand, acc, jac_hand_local, jac_acc)``: the fields of
        :class:`MeasurementPrediction` (``hand`` is ``data``'s, not a copy).
    """
    model = arm.model
    q, v, a = x[ANGLES], x[RATES], x[ACCELERATIONS]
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
        jac[r3, ANGLES] = a_dq[:3] + sw @ v_dq[:3] - sv @ v_dq[3:] - pin.skew(rg) @ a_da[3:]
        jac[r3, RATES] = a_dv[:3] + sw @ a_da[:3] - sv @ a_da[3:]
        jac[r3, ACCELERATIONS] = a_da[:3]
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
    return residual(
        arm,
        arm.data if data is None else data,
        _check_state(x),
        np.asarray(hand_position, dtype=float),
        np.asarray(hand_rotation, dtype=float),
        np.asarray(acc, dtype=float),
    )


def residual(
    arm: ArmModel, data: pin.Data, x: np.ndarray, pos: np.ndarray, rot: np.ndarray, acc: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`measurement_residual` unchecked (the filter's hot path): ``x`` (21,), ``pos``
    (3,) [m], ``rot`` (3, 3), ``acc`` (6,) [m/s²], float arrays; ``data`` is overwritten."""
    hand, acc_pred, jh, jac = predict(arm, data, x)
    r_hand = hand.rotation
    err = r_hand.T @ rot
    res = np.empty(MEASUREMENT_SIZE)
    res[POSITION] = pos - hand.translation
    res[ORIENTATION] = pin.log3(err)
    res[ACC] = acc - acc_pred
    h = np.zeros((MEASUREMENT_SIZE, STATE_SIZE))
    h[POSITION, ANGLES] = r_hand @ jh[:3]
    # R(q + δq) = R exp(J_ω δq): log3(exp(-J_ω δq) E) = log3(E exp(-Eᵀ J_ω δq))
    # ≈ log3(E) - Jlog3(E) Eᵀ J_ω δq.
    h[ORIENTATION, ANGLES] = pin.Jlog3(err) @ err.T @ jh[3:]
    h[ACC] = jac
    return res, h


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
