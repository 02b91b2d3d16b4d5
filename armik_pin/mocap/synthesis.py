"""Accelerometer readings synthesised from the measured motion of the upper arm.

The upper-arm pose is the subject model's, at the reference shoulder angles;
each sensor's origin and orientation are low-pass filtered with a
Butterworth filter (order :data:`FILTER_ORDER`, cut-off :data:`CUTOFF_HZ` Hz
by default) run forward and backward (``scipy.signal.filtfilt``, zero
phase), the origin is differentiated twice (second-order central
differences), and the specific force is ``R_sᵀ (a − g)``
(:func:`synthesize_accelerometers`). :func:`sensor_poses` gives the sensor
frames of the model at given joint angles.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..exceptions import InputError
from ..model.arm import ArmModel
from .c3d import gap_runs

#: Default low-pass cut-off of the accelerometer synthesis [Hz] (Winter 2009,
#: ch. 3: 6 Hz keeps the voluntary content of arm movements, noise above).
CUTOFF_HZ = 6.0
#: Order of the Butterworth filter (applied twice by filtfilt: 8th-order
#: magnitude response, zero phase).
FILTER_ORDER = 4
#: Shortest run of valid samples that is filtered and differentiated; shorter
#: runs get NaN accelerometer readings (filtfilt needs 3 × (order + 1) samples).
MIN_SEGMENT = 3 * (FILTER_ORDER + 1) + 1


def _lowpass(x: np.ndarray, rate: float, cutoff: float, order: int) -> np.ndarray:
    """Butterworth low-pass of ``x`` along axis 0, run forward and backward (zero phase)."""
    from scipy.signal import butter, filtfilt

    b, a = butter(order, cutoff / (rate / 2.0))
    return filtfilt(b, a, x, axis=0, padlen=min(3 * max(len(a), len(b)), x.shape[0] - 1))


def _orthonormalise(r: np.ndarray) -> np.ndarray:
    """The nearest rotations (SVD) of matrices ``r`` (N, 3, 3)."""
    u, _, vt = np.linalg.svd(r)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def synthesize_accelerometers(
    arm: ArmModel,
    t: npt.ArrayLike,
    sensor_positions: npt.ArrayLike,
    sensor_rotations: npt.ArrayLike,
    gravity: npt.ArrayLike,
    cutoff: float = CUTOFF_HZ,
    order: int = FILTER_ORDER,
) -> tuple[np.ndarray, np.ndarray]:
    """Specific forces of sensors from their sampled poses.

    Each run of valid samples (at least :data:`MIN_SEGMENT` long) is filtered
    with a Butterworth low-pass run forward and backward (positions and the
    entries of the rotations, which are then re-orthonormalised), the
    positions are differentiated twice (``numpy.gradient``, second-order
    accurate), and ``f = R_sᵀ (a − g)``.

    Args:
        arm: The model (only for messages and the sensor count).
        t: Sample times [s], shape (N,), uniformly spaced.
        sensor_positions: Sensor origins in an inertial frame [m], (S, N, 3).
        sensor_rotations: Rotations inertial←sensor, (S, N, 3, 3).
        gravity: Gravity in the inertial frame [m/s²], shape (3,).
        cutoff: Cut-off frequency [Hz], below the Nyquist frequency.
        order: Filter order.

    Returns:
        (specific forces in each sensor's frame [m/s²], (S, N, 3); mask of
        samples left without a reading (NaN), (N,)).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    p = np.asarray(sensor_positions, dtype=float)
    r = np.asarray(sensor_rotations, dtype=float)
    g = np.asarray(gravity, dtype=float).reshape(3)
    n = t.shape[0]
    if p.ndim != 3 or p.shape[1:] != (n, 3) or r.shape != p.shape[:2] + (3, 3):
        raise InputError(f"sensor poses must have shapes (S, {n}, 3) and (S, {n}, 3, 3), got {p.shape}, {r.shape}")
    rate = 1.0 / float(np.median(np.diff(t)))
    if not (0.0 < cutoff < rate / 2.0):
        raise InputError(f"cut-off {cutoff!r} Hz must be in (0, {rate / 2.0:g}) Hz (the Nyquist frequency)")
    valid = np.all(np.isfinite(p.reshape(p.shape[0], n, -1)), axis=(0, 2)) & np.all(
        np.isfinite(r.reshape(r.shape[0], n, -1)), axis=(0, 2)
    )
    out = np.full(p.shape, np.nan)
    ok = np.zeros(n, dtype=bool)
    for start, stop in gap_runs(valid):  # runs of valid samples
        if stop - start < MIN_SEGMENT:
            continue
        sl = slice(start, stop)
        ts = t[sl]
        for s in range(p.shape[0]):
            pf = _lowpass(p[s, sl], rate, cutoff, order)
            rf = _orthonormalise(_lowpass(r[s, sl].reshape(-1, 9), rate, cutoff, order).reshape(-1, 3, 3))
            acc = np.gradient(np.gradient(pf, ts, axis=0, edge_order=2), ts, axis=0, edge_order=2)
            out[s, sl] = np.einsum("nji,nj->ni", rf, acc - g)
        ok[sl] = True
    return out, ~ok


def sensor_poses(arm: ArmModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Accelerometer frames of the model at joint angles ``q`` [rad] (N, 7): origins [m] (2, N, 3) and rotations base←sensor (2, N, 3, 3), NaN where ``q`` is."""
    n = q.shape[0]
    pos = np.full((2, n, 3), np.nan)
    rot = np.full((2, n, 3, 3), np.nan)
    ids = [s.frame_id for s in arm.accelerometers]
    for k in range(n):
        if not np.all(np.isfinite(q[k])):
            continue
        pin.framesForwardKinematics(arm.model, arm.data, q[k])
        for i, fid in enumerate(ids):
            pos[i, k] = arm.data.oMf[fid].translation
            rot[i, k] = arm.data.oMf[fid].rotation
    return pos, rot
