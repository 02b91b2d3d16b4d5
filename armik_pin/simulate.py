"""Sensor simulator: exact hand poses and accelerometer readings from a joint
trajectory, through Pinocchio.

An accelerometer measures specific force in its own frame: the classical
(not spatial) acceleration of its origin minus gravity, expressed in the
sensor frame, in m/s². At rest an axis pointing straight up reads +|g|.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .exceptions import InputError
from .model import ArmModel
from .recording import Recording, quaternion_from_rotation


@dataclass
class Measurements:
    """Exact (noise-free) measurements along a trajectory.

    Attributes:
        hand_position: Hand-frame origin in the base frame [m], (N, 3).
        hand_rotation: Hand orientation base←hand, (N, 3, 3).
        acc_a: Specific force of accelerometer A in its frame [m/s²], (N, 3).
        acc_b: Specific force of accelerometer B in its frame [m/s²], (N, 3).
    """

    hand_position: np.ndarray
    hand_rotation: np.ndarray
    acc_a: np.ndarray
    acc_b: np.ndarray


def _as_traj(x: npt.ArrayLike, name: str, n: int | None = None) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != 7:
        raise InputError(f"{name} must have shape (N, 7) [rad, rad/s or rad/s²], got {np.shape(x)}")
    if n is not None and arr.shape[0] != n:
        raise InputError(f"{name} has {arr.shape[0]} samples, q has {n}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} has non-finite values at samples {np.flatnonzero(~np.isfinite(arr).all(1))[:10].tolist()}")
    return arr


def measure(arm: ArmModel, q: npt.ArrayLike, v: npt.ArrayLike | None = None, a: npt.ArrayLike | None = None) -> Measurements:
    """Exact hand poses and specific forces of both accelerometers.

    Args:
        arm: The arm model.
        q: Joint angles [rad], shape (N, 7) or (7,).
        v: Joint velocities [rad/s], same shape; zero when ``None``.
        a: Joint accelerations [rad/s²], same shape; zero when ``None``.

    Returns:
        The measurements (hand pose in the base frame, specific forces in
        each sensor's frame).
    """
    q = _as_traj(q, "q")
    n = q.shape[0]
    v = np.zeros_like(q) if v is None else _as_traj(v, "v", n)
    a = np.zeros_like(q) if a is None else _as_traj(a, "a", n)
    model, data = arm.model, arm.data
    g = arm.gravity
    fa, fb = (s.frame_id for s in arm.accelerometers)
    hp = np.empty((n, 3))
    hr = np.empty((n, 3, 3))
    acc = np.empty((2, n, 3))
    for k in range(n):
        pin.forwardKinematics(model, data, q[k], v[k], a[k])
        pin.updateFramePlacements(model, data)
        m = data.oMf[arm.hand_frame_id]
        hp[k] = m.translation
        hr[k] = m.rotation
        for i, fid in enumerate((fa, fb)):
            lin = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL).linear
            acc[i, k] = lin - data.oMf[fid].rotation.T @ g
    return Measurements(hand_position=hp, hand_rotation=hr, acc_a=acc[0], acc_b=acc[1])


def recording_from_trajectory(
    arm: ArmModel,
    t: npt.ArrayLike,
    q: npt.ArrayLike,
    v: npt.ArrayLike | None = None,
    a: npt.ArrayLike | None = None,
    with_reference: bool = True,
) -> Recording:
    """A noise-free :class:`Recording` of a joint trajectory.

    Args:
        arm: The arm model.
        t: Sample times [s], shape (N,).
        q: Joint angles [rad], shape (N, 7).
        v: Joint velocities [rad/s], shape (N, 7) (zero when ``None``).
        a: Joint accelerations [rad/s²], shape (N, 7) (zero when ``None``).
        with_reference: Add ``q`` as the reference angles.

    Returns:
        The recording.
    """
    m = measure(arm, q, v, a)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    ref = {name: q[:, i].copy() for i, name in enumerate(arm.joint_names)} if with_reference else {}
    return Recording(
        t=np.asarray(t, dtype=float),
        hand_position=m.hand_position,
        hand_quaternion=quaternion_from_rotation(m.hand_rotation),
        acc_a=m.acc_a,
        acc_b=m.acc_b,
        reference=ref,
    )
