"""Sensor simulator: hand poses and accelerometer readings from a joint
motion, through Pinocchio, exact or with the noise models of
:mod:`armik_pin.model.noise`.

An accelerometer measures specific force in its own frame: the classical
(not spatial) acceleration of its origin minus gravity, expressed in the
sensor frame, in m/s². At rest an axis pointing straight up reads +|g|.

* :func:`measure` — exact measurements of a sampled trajectory (optionally
  at sensor origins displaced from the modelled ones);
* :func:`recording_from_trajectory` — a noise-free :class:`Recording`;
* :func:`simulate_motion` / :func:`simulate_session` — a recording of a
  :class:`~armik_pin.sim.motions.Motion` / of a named task
  (:data:`~armik_pin.sim.tasks.TASKS`) with sensor and pose noise;
* :func:`add_noise` — the noise models applied to an existing exact
  recording (e.g. synthesised from motion capture);
* :func:`off_axis_placements` — the model's sensors moved off the
  shoulder-elbow line, for ``ArmModel.default(accelerometers=...)``;
* :func:`device_recording` — a recording's hand poses turned into the
  encoder readings of the device holding the hand (its inverse kinematics);
* :func:`reachable_random_motion` — random reaches that a device holding
  the hand can follow (a varied calibration session for a robot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..checks import as_number
from ..exceptions import InputError
from ..io.recording import Recording, quaternion_from_rotation
from ..model.arm import ArmModel
from ..model.noise import (
    ADXL202,
    ROBOT_ENCODERS,
    AccelerometerNoise,
    PoseNoise,
    as_accelerometer_noise,
    as_pose_noise,
    held_index,
    sensor_times,
)
from ..model.sensors import AccelerometerPlacement, link_of
from .motions import Motion, sample_times, via_point_motion
from .tasks import LIMIT_MARGIN, MIN_SWIVEL_TILT, RANDOM_BOX_DEG, REST_POSE, task_motion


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


def measure(
    arm: ArmModel,
    q: npt.ArrayLike,
    v: npt.ArrayLike | None = None,
    a: npt.ArrayLike | None = None,
    sensor_offsets: npt.ArrayLike | None = None,
) -> Measurements:
    """Exact hand poses and specific forces of both accelerometers.

    Args:
        arm: The arm model.
        q: Joint angles [rad], shape (N, 7) or (7,).
        v: Joint velocities [rad/s], same shape; zero when ``None``.
        a: Joint accelerations [rad/s²], same shape; zero when ``None``.
        sensor_offsets: Displacement of each sensor's true origin from its
            model frame origin, in that sensor frame [m], shape (2, 3)
            (A, B); ``None`` for none. The reading is the specific force at
            the displaced point, in the (unchanged) sensor axes:
            ``a_o + α × p + ω × (ω × p) − Rᵀ g`` with ``a_o`` the classical
            acceleration of the frame origin, all in the sensor frame.

    Returns:
        The measurements (hand pose in the base frame, specific forces in
        each sensor's frame).
    """
    q = _as_traj(q, "q")
    n = q.shape[0]
    v = np.zeros_like(q) if v is None else _as_traj(v, "v", n)
    a = np.zeros_like(q) if a is None else _as_traj(a, "a", n)
    offsets = np.zeros((2, 3))
    if sensor_offsets is not None:
        offsets = np.asarray(sensor_offsets, dtype=float)
        if offsets.shape != (2, 3) or not np.all(np.isfinite(offsets)):
            raise InputError(f"sensor_offsets must be finite with shape (2, 3) [m], got {np.shape(sensor_offsets)}")
    displaced = bool(np.any(offsets != 0.0))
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
            if displaced:
                w = pin.getFrameVelocity(model, data, fid, pin.LOCAL).angular
                alpha = pin.getFrameAcceleration(model, data, fid, pin.LOCAL).angular
                p = offsets[i]
                lin = lin + np.cross(alpha, p) + np.cross(w, np.cross(w, p))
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


# ------------------------------------------------------------------ noise
def _check_noise(accel_noise, pose_noise) -> tuple[AccelerometerNoise, PoseNoise]:
    """The two error models, preset names resolved (:func:`armik_pin.model.noise.as_accelerometer_noise`)."""
    return as_accelerometer_noise(accel_noise), as_pose_noise(pose_noise)


def _rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent generators for the accelerometers and the hand pose (the
    motion itself uses ``default_rng(seed)``)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.default_rng([int(seed), 1]), np.random.default_rng([int(seed), 2])


def _noisy_pose(position, rotation, t, t_pose, pose_noise: PoseNoise, rng) -> tuple[np.ndarray, np.ndarray]:
    p, r = pose_noise.apply(position, rotation, rng)
    idx = held_index(t, t_pose)
    return p[idx], quaternion_from_rotation(r[idx])


def simulate_motion(
    arm: ArmModel,
    motion: Motion,
    t: npt.ArrayLike,
    accel_noise: AccelerometerNoise = ADXL202,
    pose_noise: PoseNoise = ROBOT_ENCODERS,
    seed: int = 0,
) -> Recording:
    """A recording of a motion, with sensor and hand-pose noise.

    Each accelerometer gets its own per-run errors
    (:meth:`AccelerometerNoise.draw`); its specific force is evaluated
    exactly (Pinocchio) at the displaced true origin and at the sensor's own
    sample times (``accel_noise.rate``), then corrupted and held to the
    recording times. The hand pose likewise at ``pose_noise.rate``. The
    reference angles are the true joint angles at ``t``.

    Args:
        arm: The arm model (its sensor frames are the modelled ones).
        motion: The joint motion (:class:`~armik_pin.sim.motions.Motion`).
        t: Recording times [s], shape (N,), increasing.
        accel_noise: Accelerometer model (both sensors).
        pose_noise: Hand-pose model.
        seed: Seed of the noise (the accelerometers and the pose draw from
            independent streams).

    Returns:
        The recording, ``reference`` = true angles [rad].
    """
    accel_noise, pose_noise = _check_noise(accel_noise, pose_noise)
    rng_acc, rng_pose = _rngs(seed)
    t = np.asarray(t, dtype=float).reshape(-1)
    if t.shape[0] == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError("t must be a non-empty, finite, strictly increasing vector of times [s]")
    q_true, _, _ = motion.evaluate(t)
    # Hand pose at the pose source's sample times.
    t_pose = sensor_times(t, pose_noise.rate)
    qp, _, _ = motion.evaluate(t_pose)
    exact_pose = measure(arm, qp)
    position, quaternion = _noisy_pose(
        exact_pose.hand_position, exact_pose.hand_rotation, t, t_pose, pose_noise, rng_pose
    )
    # Accelerometers at their own sample times, at the true (displaced) origins.
    errors = [accel_noise.draw(rng_acc) for _ in range(2)]
    t_acc = sensor_times(t, accel_noise.rate)
    qa, va, aa = motion.evaluate(t_acc)
    exact = measure(arm, qa, va, aa, sensor_offsets=np.array([e.placement for e in errors]))
    idx = held_index(t, t_acc)
    acc = [accel_noise.apply(f, e, rng_acc)[idx] for f, e in zip((exact.acc_a, exact.acc_b), errors)]
    return Recording(
        t=t,
        hand_position=position,
        hand_quaternion=quaternion,
        acc_a=acc[0],
        acc_b=acc[1],
        reference={name: q_true[:, i].copy() for i, name in enumerate(arm.joint_names)},
    )


def simulate_session(
    arm: ArmModel,
    task: str = "reach_forward",
    duration: float | None = None,
    rate: float = 100.0,
    accel_noise: AccelerometerNoise = ADXL202,
    pose_noise: PoseNoise = ROBOT_ENCODERS,
    seed: int = 0,
) -> Recording:
    """A simulated recording of a rehabilitation task.

    The motion is :func:`armik_pin.sim.tasks.task_motion` ``(arm, task,
    duration, seed)`` (the same as :func:`~armik_pin.sim.tasks.task_trajectory`
    with that seed), sampled at ``rate`` from t = 0; the measurements are
    made by :func:`simulate_motion`.

    Args:
        arm: The arm model.
        task: One of :data:`armik_pin.sim.tasks.TASKS`.
        duration: Duration [s]; ``None`` for the task's nominal length.
        rate: Recording rate [Hz].
        accel_noise: Accelerometer model (e.g. :data:`~armik_pin.model.noise.ADXL202`).
        pose_noise: Hand-pose model (e.g. :data:`~armik_pin.model.noise.ROBOT_ENCODERS`).
        seed: Seed of the motion's variation and of the noise.

    Returns:
        The recording with the true angles as reference.
    """
    _rngs(seed)  # checks the seed before the motion uses it
    rate = as_number(rate, "rate")
    if duration is not None:
        duration = as_number(duration, "duration")
    motion = task_motion(arm, task, duration, seed)
    t = sample_times(motion.duration if duration is None else duration, rate)
    return simulate_motion(arm, motion, t, accel_noise=accel_noise, pose_noise=pose_noise, seed=seed)


def apply_accelerometer_noise(
    specific_force: npt.ArrayLike,
    noise: AccelerometerNoise,
    rate: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Readings of one accelerometer from its exact specific forces (no motion needed).

    Draws the sensor's per-run errors from ``rng``
    (:meth:`AccelerometerNoise.draw`) and applies misalignment, scale, bias,
    white noise and saturation (:meth:`AccelerometerNoise.apply`). A sensor
    with its own ``noise.rate`` is sampled at the latest input sample at or
    before each of its sample times and held. The placement error is NOT
    applied: it changes the specific force itself and needs the motion (use
    :func:`simulate_motion`, which evaluates the readings at the displaced
    origin); the drawn value is discarded. NaN rows stay NaN.

    Args:
        specific_force: Exact specific force in the sensor frame [m/s²], shape (N, 3),
            sampled uniformly at ``rate``.
        noise: The accelerometer model.
        rate: Sampling rate of ``specific_force`` [Hz].
        rng: Seeded random generator.

    Returns:
        The readings [m/s²], shape (N, 3).
    """
    noise = as_accelerometer_noise(noise, "noise")
    f = np.asarray(specific_force, dtype=float)
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] == 0:
        raise InputError(f"specific force must have shape (N, 3) [m/s²] with N >= 1, got {f.shape}")
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"rate must be a positive number of samples per second, got {rate!r}")
    t = np.arange(f.shape[0]) / float(rate)
    return _held_readings(f, t, noise, rng)


def _held_readings(f: np.ndarray, t: np.ndarray, noise: AccelerometerNoise, rng: np.random.Generator) -> np.ndarray:
    errors = noise.draw(rng)
    t_acc = sensor_times(t, noise.rate)
    src = held_index(t_acc, t)
    return noise.apply(f[src], errors, rng)[held_index(t, t_acc)]


def add_noise(
    recording: Recording,
    accel_noise: AccelerometerNoise = ADXL202,
    pose_noise: PoseNoise = ROBOT_ENCODERS,
    seed: int = 0,
) -> Recording:
    """The noise models applied to an exact recording (e.g. synthesised from motion capture).

    Each accelerometer as in :func:`apply_accelerometer_noise` (so WITHOUT
    the placement error, which needs the motion), the hand pose by
    :meth:`PoseNoise.apply`. A source with its own rate is sampled at the
    latest recording sample at or before each of its sample times and held.
    Missing (NaN) samples stay missing.

    Args:
        recording: Exact measurements.
        accel_noise: Accelerometer model.
        pose_noise: Hand-pose model.
        seed: Seed of the noise.

    Returns:
        A new recording (reference and source kept).
    """
    accel_noise, pose_noise = _check_noise(accel_noise, pose_noise)
    rng_acc, rng_pose = _rngs(seed)
    t = recording.t
    t_pose = sensor_times(t, pose_noise.rate)
    src = held_index(t_pose, t)
    position, quaternion = _noisy_pose(
        recording.hand_position[src], recording.hand_rotation()[src], t, t_pose, pose_noise, rng_pose
    )
    acc = [_held_readings(f, t, accel_noise, rng_acc) for f in (recording.acc_a, recording.acc_b)]
    return Recording(
        t=t.copy(),
        hand_position=position,
        hand_quaternion=quaternion,
        acc_a=acc[0],
        acc_b=acc[1],
        reference={k: v.copy() for k, v in recording.reference.items()},
        source=recording.source,
    )


# ------------------------------------------------------------------ device
#: Largest inverse-kinematics residual (position [m], orientation [rad]) of
#: :func:`device_recording` before a sample counts as out of the device's reach.
DEVICE_REACH_TOLERANCE = 1e-7


def device_recording(recording: Recording, device, initial: npt.ArrayLike | None = None):
    """The recording as the device would give it: encoders instead of the hand pose.

    Each sample's hand pose (base frame) is reached by the device's inverse
    kinematics (:meth:`~armik_pin.model.device.DeviceModel.inverse`, warm-started
    from the previous sample); the returned recording carries the encoders
    in ``device`` and, as hand pose, their forward kinematics (what a reader
    of its ``dev_*`` columns computes), so it differs from the input pose by
    the IK residual only.

    Args:
        recording: A recording with hand poses.
        device: The :class:`~armik_pin.model.device.DeviceModel`.
        initial: Encoders [rad or m] to start the first sample from.

    Returns:
        ``(recording, result)``: the device recording and the
        :class:`~armik_pin.model.device.InverseResult` (encoders, residuals).

    Raises:
        InputError: The device cannot reach some hand pose (residual above
            :data:`DEVICE_REACH_TOLERANCE`); names the first sample.
    """
    result = device.inverse(
        recording.hand_position, recording.hand_rotation(), initial=initial, stop_above=DEVICE_REACH_TOLERANCE
    )
    bad = np.isfinite(result.position_residual) & (
        (result.position_residual > DEVICE_REACH_TOLERANCE) | (result.orientation_residual > DEVICE_REACH_TOLERANCE)
    )
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"the device {list(device.joint_names)} cannot reach the hand pose of sample {k + 1} (t = "
            f"{recording.t[k]:.3f} s): best residual {result.position_residual[k] * 1000:.3f} mm, "
            f"{math.degrees(result.orientation_residual[k]):.4f} deg (check [device] base_xyz/base_rpy, "
            "grasp_xyz/grasp_rpy and the joint limits)"
        )
    pos, rot = device.hand_poses(result.encoders)
    ok = np.all(np.isfinite(pos), axis=1)
    quat = np.full((len(recording), 4), np.nan)
    if ok.any():
        quat[ok] = quaternion_from_rotation(rot[ok])
    out = Recording(
        t=recording.t.copy(),
        hand_position=pos,
        hand_quaternion=quat,
        acc_a=recording.acc_a.copy(),
        acc_b=recording.acc_b.copy(),
        reference={k: v.copy() for k, v in recording.reference.items()},
        source=recording.source,
        device={j: result.encoders[:, i].copy() for i, j in enumerate(device.joint_names)},
    )
    return out, result


def reachable_random_motion(
    arm: ArmModel,
    device,
    duration: float,
    seed: int = 0,
    initial: npt.ArrayLike | None = None,
    check_rate: float = 50.0,
    attempts: int = 200,
) -> Motion:
    """Random reaches (as the ``random_reaches`` task) that ``device`` can follow.

    Minimum-jerk reaches from the rest pose between random via-points of
    :data:`~armik_pin.sim.tasks.RANDOM_BOX_DEG` (within the arm's limits less
    :data:`~armik_pin.sim.tasks.LIMIT_MARGIN`, the shoulder-wrist line at least
    :data:`~armik_pin.sim.tasks.MIN_SWIVEL_TILT` from the vertical), 0.7-2.5 s
    each by distance and 0.2-0.6 s holds; a reach is kept only when the
    device's inverse kinematics follows it (checked at ``check_rate``,
    warm-started from the end of the previous reach, residual below
    :data:`DEVICE_REACH_TOLERANCE`), otherwise another via-point is drawn.

    Args:
        arm: The arm model.
        device: The :class:`~armik_pin.model.device.DeviceModel` holding the hand.
        duration: Length of the motion [s] (the last reach ends at or after it).
        seed: Seed of the via-points and timing.
        initial: Encoders [rad or m] of the device at the rest pose (default:
            its inverse kinematics from random starts).
        check_rate: Rate [Hz] of the reachability check.
        attempts: Via-points drawn per reach before giving up.

    Returns:
        The motion (joint space), starting at the rest pose at t = 0.

    Raises:
        InputError: The device cannot hold the rest pose, or no reachable
            via-point was found in ``attempts`` draws (names the reach).
    """

    rng = np.random.default_rng(seed)
    lo = np.asarray(arm.lower, dtype=float) + LIMIT_MARGIN
    hi = np.asarray(arm.upper, dtype=float) - LIMIT_MARGIN
    box = np.radians(np.array(RANDOM_BOX_DEG))
    blo, bhi = np.maximum(lo, box[:, 0]), np.minimum(hi, box[:, 1])
    empty = blo >= bhi
    blo[empty], bhi[empty] = lo[empty], hi[empty]
    up = np.asarray(arm.up, dtype=float)
    q = np.clip(REST_POSE, lo, hi)
    start = measure(arm, q[None, :])
    res = device.inverse(start.hand_position, start.hand_rotation, initial=initial)
    if not (res.position_residual[0] <= DEVICE_REACH_TOLERANCE and res.orientation_residual[0] <= DEVICE_REACH_TOLERANCE):
        raise InputError(f"the device {list(device.joint_names)} cannot hold the hand at the rest pose "
                         f"(residual {res.position_residual[0] * 1000:.3f} mm); check [device] base and grasp")  # fmt: skip
    enc = res.encoders[0]
    waypoints, durations = [q, q], [0.5]
    t = 0.5
    while t < duration:
        for _ in range(attempts):
            target = rng.uniform(blo, bhi)
            sw = arm.wrist_position(target) - arm.shoulder_position
            if abs(float(sw @ up)) > math.cos(MIN_SWIVEL_TILT) * float(np.linalg.norm(sw)):
                continue
            d = float(np.clip(0.5 + 0.6 * np.max(np.abs(target - q)), 0.7, 2.5)) * rng.uniform(0.9, 1.1)
            seg = via_point_motion(np.array([q, target]), np.array([d]))
            ts = np.linspace(0.0, d, max(2, int(math.ceil(d * check_rate)) + 1))
            path = measure(arm, seg.evaluate(ts)[0])
            ik = device.inverse(path.hand_position, path.hand_rotation, initial=enc, restarts=0,
                                stop_above=DEVICE_REACH_TOLERANCE)  # fmt: skip
            ok = (ik.position_residual <= DEVICE_REACH_TOLERANCE) & (ik.orientation_residual <= DEVICE_REACH_TOLERANCE)
            if ok.all():
                break
        else:
            raise InputError(f"no reach the device can follow from t = {t:.2f} s in {attempts} random via-points")
        hold = rng.uniform(0.2, 0.6)
        waypoints += [target, target]
        durations += [d, hold]
        t += d + hold
        q, enc = target, ik.encoders[-1]
    return via_point_motion(np.array(waypoints), np.array(durations))


# -------------------------------------------------------------- placements
def off_axis_placements(
    arm: ArmModel, offset: float = 0.01, direction: npt.ArrayLike = (1.0, 0.0, 0.0)
) -> list[AccelerometerPlacement]:
    """The arm's two accelerometers displaced perpendicular to the upper-arm axis.

    Each new placement keeps the sensor's orientation and moves its origin
    by ``offset`` metres along ``direction`` with its component along the
    upper-arm axis removed (so the distance from the shoulder along the arm
    is unchanged). Use it as
    ``ArmModel.default(accelerometers=off_axis_placements(arm))``; the new
    frames are named ``<name>_off`` and attached to the upper-arm link.

    Args:
        arm: The arm whose sensors are moved.
        offset: Perpendicular displacement [m].
        direction: Direction of the displacement in each sensor's frame
            (default its x axis: forward on the shipped arm).

    Returns:
        Two placements (A, B).
    """
    if not np.isfinite(offset):
        raise InputError(f"offset must be a finite distance [m], got {offset!r}")
    d = np.asarray(direction, dtype=float).reshape(-1)
    if d.shape != (3,) or not np.all(np.isfinite(d)):
        raise InputError(f"direction must be a finite 3-vector in the sensor frame, got {direction!r}")
    out = []
    for acc in arm.accelerometers:
        u = np.asarray(acc.axis, dtype=float)
        perp = d - (d @ u) * u
        norm = float(np.linalg.norm(perp))
        if norm < 1e-9:
            raise InputError(f"direction {d.tolist()} is along the upper-arm axis of sensor {acc.name!r}")
        frame = arm.model.frames[acc.frame_id]
        link = link_of(arm.model, acc.frame_id)
        m = link.placement.inverse() * frame.placement * pin.SE3(np.eye(3), offset * perp / norm)
        out.append(
            AccelerometerPlacement(
                name=f"{acc.name}_off",
                parent=link.name,
                xyz=tuple(float(x) for x in m.translation),
                rpy=tuple(float(x) for x in pin.rpy.matrixToRpy(m.rotation)),
            )
        )
    return out
