"""The task library: named arm motions (rehabilitation tasks, a throw, wheelchair propulsion, random reaches).

Built from the primitives of :mod:`armik_pin.sim.motions` (minimum-jerk
segments, circles, via-points):

* :func:`task_motion` / :func:`task_trajectory` — named tasks
  (:data:`TASKS`: five rehabilitation tasks and two fast ones, an overhead
  throw and wheelchair propulsion, :data:`FAST_TASKS`) with realistic
  durations and speeds, deterministic under a seed.

Poses of the tasks are given in the joint convention of the shipped arm
(:data:`armik_pin.model.anthropometry.JOINT_NAMES`: positive = shoulder flexion,
abduction, internal rotation, elbow flexion, pronation, wrist flexion,
radial deviation). They keep ``|shoulder_abduction|`` well below 90° (the
shoulder-Euler singularity of the shipped arm), the elbow flexed by at least
10° (a straight elbow is the reach singularity) and the shoulder-wrist line
away from vertical most of the time (the swivel of the elbow is not
observable from the accelerometers when that line is vertical). On another
arm each pose angle is clipped into that arm's joint limits minus
:data:`LIMIT_MARGIN`, so every trajectory stays inside the limits.

Angles in radians, times in seconds.
"""

from __future__ import annotations

import math

import numpy as np

from ..exceptions import InputError
from .motions import CircleSegment, MinimumJerkSegment, Motion, Trajectory, minimum_jerk, sample_times, via_point_motion

#: Distance [rad] (5°) every task keeps from each joint limit.
LIMIT_MARGIN = math.radians(5.0)

#: Names of the tasks of :func:`task_trajectory`: five rehabilitation tasks
#: and two fast ones (:data:`FAST_TASKS`).
TASKS = (
    "reach_forward",
    "hand_to_mouth",
    "lateral_raise",
    "circle_drawing",
    "random_reaches",
    "overhead_throw",
    "wheelchair_push",
)

#: The fast tasks: an overhead throw (peak wrist speed about 9 m/s) and
#: cyclic wheelchair propulsion at :data:`PUSH_FREQUENCY`.
FAST_TASKS = ("overhead_throw", "wheelchair_push")


def _deg(*values: float) -> np.ndarray:
    return np.radians(np.array(values, dtype=float))


#: Seated at a table, hand resting on it in front of the body (deg:
#: flexion, abduction, rotation, elbow, pronation, wrist flexion, deviation).
REST_POSE = _deg(15, 12, 15, 75, 10, 0, 0)

#: Poses of the tasks [rad] in the shipped arm's convention (see the module doc).
TASK_POSES = {
    # Hand forward at about shoulder height, elbow nearly straight.
    "reach_target": _deg(75, 12, 5, 20, -10, 5, 0),
    # Palm at the mouth: about 10 cm in front of and 12 cm above the sternal notch.
    "mouth": _deg(65, 10, 40, 135, -30, 10, 0),
    # Lateral raise: start with the arm at the side (abducted 20°), raise to 65°
    # abduction, short of the shoulder-Euler singularity at 90°.
    "raise_low": _deg(10, 20, 0, 15, 0, 0, 0),
    "raise_high": _deg(15, 65, 0, 15, 0, 0, 0),
    # Centre and amplitudes of the drawing loop: the hand draws a nearly
    # round loop (radius 11-14 cm) in a frontal plane in front of the chest.
    "circle_center": _deg(55, 22, 10, 60, 0, 0, 0),
    "circle_cos": _deg(14, 0, 0, 0, 0, 0, 0),
    "circle_sin": _deg(0, 14, 0, 0, 0, 0, 0),
    # Overhead throw, cocked ("late cocking"): upper arm raised sideways to
    # 68° (the trunk's lateral tilt, absent from the model, gives the rest of
    # the elevation), externally rotated to 80°, elbow flexed 100°, wrist
    # extended; the hand is above and behind the shoulder.
    "throw_cocked": _deg(20, 68, -80, 100, 0, -30, 0),
    # ... follow-through: arm forward and down across the body, internally
    # rotated, elbow nearly extended, forearm pronated, wrist flexed.
    "throw_follow": _deg(75, 20, 40, 30, 45, 35, -10),
    # Wheelchair propulsion: centre and amplitudes of the joint-space loop of
    # one push cycle (phase 0: hand contact on the rim just in front of the
    # shoulder, extended shoulder and flexed elbow; phase π: release, hand
    # 20 cm further forward and the elbow extended; the recovery returns
    # lower and more abducted). The hand stays 33-40 cm below and 10-22 cm
    # lateral of the shoulder.
    "push_center": _deg(0, 25, 5, 72, 10, -10, 0),
    "push_cos": _deg(-25, 0, 0, 30, 0, -10, 0),
    "push_sin": _deg(0, 6, 8, -8, 5, 5, 0),
}

#: Comfortable box of random via-points [deg], intersected with the limits.
RANDOM_BOX_DEG = (
    (-20.0, 110.0),
    (0.0, 70.0),
    (-40.0, 50.0),
    (15.0, 130.0),
    (-60.0, 60.0),
    (-40.0, 50.0),
    (-20.0, 12.0),
)

#: Smallest angle [rad] between the shoulder-wrist line and the vertical at a
#: random via-point (the swivel is unobservable when that line is vertical).
MIN_SWIVEL_TILT = math.radians(25.0)

# Nominal phases of each cyclic task [s]: (pose, duration-to-reach-it); the
# cycle starts and ends at the rest pose.
_CYCLES = {
    "reach_forward": (("rest", 0.5), ("reach_target", 1.2), ("reach_target", 0.6), ("rest", 1.2), ("rest", 0.5)),
    "hand_to_mouth": (("rest", 0.5), ("mouth", 1.2), ("mouth", 0.8), ("rest", 1.2), ("rest", 0.5)),
    "lateral_raise": (("rest", 0.5), ("raise_low", 1.0), ("raise_low", 0.5), ("raise_high", 2.0), ("raise_high", 1.0),
                      ("raise_low", 2.0), ("raise_low", 0.5), ("rest", 1.0), ("rest", 0.5)),
}

#: Default number of repetitions / loops per task.
_DEFAULT_REPS = {"reach_forward": 2, "hand_to_mouth": 2, "lateral_raise": 1, "circle_drawing": 3}

#: Circle drawing: approach [s], one loop [s], ramp [s], return [s], holds [s].
_CIRCLE_TIMING = {"hold": 0.5, "approach": 1.0, "loop": 2.5, "ramp": 0.6, "return": 1.0}

#: Overhead throw: phases (pose, duration [s]) of one throw; ``None`` is the
#: fast move, whose duration follows from :data:`THROW_WRIST_SPEED`.
_THROW_PHASES = (("rest", 0.5), ("throw_cocked", 1.0), ("throw_cocked", 0.25), ("throw_follow", None),
                 ("throw_follow", 0.3), ("rest", 1.2), ("rest", 0.4))  # fmt: skip

#: Peak speed of the wrist centre in the throw [m/s] (nominal; each throw
#: draws ×U(0.95, 1.1) under the seed). Amateur overhead throws and serves
#: reach 8-12 m/s at the wrist, elite ones more.
THROW_WRIST_SPEED = 9.0

#: Shortest and longest duration of the throw's fast move [s] (cocked pose
#: to follow-through; the speed target is met inside these bounds on any
#: adult-sized arm).
THROW_DURATION_RANGE = (0.1, 0.6)

#: Default number of throws.
_THROW_REPS = 2

#: Push frequency of ``wheelchair_push`` [Hz] (everyday propulsion: about 1 push per second).
PUSH_FREQUENCY = 1.0

#: Wheelchair push: holds [s], approach and return [s], ramp of the loop [s], default pushes.
_PUSH_TIMING = {"hold": 0.5, "approach": 0.8, "return": 0.8, "ramp": 0.5}
_PUSH_REPS = 6

#: Default duration of ``random_reaches`` [s].
_RANDOM_DURATION = 10.0

#: Size of the seeded variation of every task pose [rad] (uniform ±4°) and of
#: every phase duration (×U(0.9, 1.1)).
_POSE_JITTER = math.radians(4.0)
_TIME_JITTER = 0.1


def _limits(arm) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(arm.lower, dtype=float) + LIMIT_MARGIN
    hi = np.asarray(arm.upper, dtype=float) - LIMIT_MARGIN
    bad = [arm.joint_names[i] for i in np.flatnonzero(lo > hi)]
    if bad:
        raise InputError(
            f"joints {bad} have a range smaller than twice the task margin {math.degrees(LIMIT_MARGIN):.0f}°"
        )
    return lo, hi


def _pose(arm, name: str, rng: np.random.Generator) -> np.ndarray:
    lo, hi = _limits(arm)
    base = REST_POSE if name == "rest" else TASK_POSES[name]
    return np.clip(base + rng.uniform(-_POSE_JITTER, _POSE_JITTER, 7), lo, hi)


def _cyclic_motion(arm, task: str, duration: float | None, rng: np.random.Generator) -> Motion:
    phases = _CYCLES[task]
    cycle = sum(d for _, d in phases)
    reps = _DEFAULT_REPS[task] if duration is None else max(1, int(round(duration / cycle)))
    start = _pose(arm, "rest", rng)
    waypoints = [start]
    durations = []
    for _ in range(reps):
        poses = {}
        for name, d in phases:
            if name not in poses:
                # A pose is drawn once per repetition, so a hold keeps it; the
                # rest pose at the end of a cycle is the next cycle's start.
                poses[name] = start if name == "rest" else _pose(arm, name, rng)
            waypoints.append(poses[name])
            durations.append(d * rng.uniform(1.0 - _TIME_JITTER, 1.0 + _TIME_JITTER))
        # The cycle ends at the pose of its last phase (rest).
        start = waypoints[-1]
    durations = np.array(durations)
    if duration is not None:
        durations *= duration / durations.sum()
    return via_point_motion(np.array(waypoints), durations)


def _circle_motion(arm, duration: float | None, rng: np.random.Generator) -> Motion:
    lo, hi = _limits(arm)
    tm = dict(_CIRCLE_TIMING)
    turns = _DEFAULT_REPS["circle_drawing"]
    fixed = 2 * tm["hold"] + tm["approach"] + tm["return"]
    if duration is not None:
        turns = max(1, int(round((duration - fixed) / tm["loop"]))) if duration > fixed else 1
        nominal = fixed + turns * tm["loop"]
        tm = {k: v * duration / nominal for k, v in tm.items()}
    jit = rng.uniform(-_POSE_JITTER, _POSE_JITTER, 7)
    center = TASK_POSES["circle_center"] + jit
    amp_a = TASK_POSES["circle_cos"] * rng.uniform(0.85, 1.15)
    amp_b = TASK_POSES["circle_sin"] * rng.uniform(0.85, 1.15)
    radius = np.hypot(amp_a, amp_b)
    # Keep the loop inside the limits: shift the centre, then shrink if needed.
    center = np.clip(center, lo + radius, hi - radius)
    shrink = np.where(radius > 0, np.minimum(1.0, (hi - lo) / np.maximum(2.0 * radius, 1e-300)), 1.0)
    amp_a, amp_b = amp_a * shrink, amp_b * shrink
    center = np.clip(center, lo + np.hypot(amp_a, amp_b), hi - np.hypot(amp_a, amp_b))
    rest = _pose(arm, "rest", rng)
    loop = turns * tm["loop"] * rng.uniform(1.0 - _TIME_JITTER, 1.0 + _TIME_JITTER)
    if duration is not None:
        loop = turns * tm["loop"]
    circle_start = center + amp_a
    t = 0.0
    segs = [MinimumJerkSegment(t, tm["hold"], rest, rest)]
    t += tm["hold"]
    segs.append(MinimumJerkSegment(t, tm["approach"], rest, circle_start))
    t += tm["approach"]
    segs.append(CircleSegment(t, loop, center, amp_a, amp_b, turns=float(turns), ramp=tm["ramp"]))
    t += loop
    end = segs[-1].end
    segs.append(MinimumJerkSegment(t, tm["return"], end, rest))
    t += tm["return"]
    segs.append(MinimumJerkSegment(t, tm["hold"], rest, rest))
    return Motion(segs)


def _wrist_path_speed(arm, q0: np.ndarray, q1: np.ndarray, n: int = 400) -> float:
    """Largest |d wrist / dτ| [m] of the minimum-jerk move ``q0 → q1`` over
    normalised time τ ∈ [0, 1] (forward kinematics, central differences);
    the peak wrist speed of the move lasting ``T`` seconds is this over ``T``."""
    tau = np.linspace(0.0, 1.0, n + 1)
    q, _, _ = minimum_jerk(q0, q1, tau)
    w = arm.wrist_positions(q)
    return float(np.max(np.linalg.norm(np.gradient(w, tau, axis=0), axis=1)))


def _throw_motion(arm, duration: float | None, rng: np.random.Generator) -> Motion:
    reps = _THROW_REPS
    slow_nominal = sum(d for _, d in _THROW_PHASES if d is not None)
    if duration is not None:
        reps = max(1, int(round(duration / (slow_nominal + 0.2))))
    start = _pose(arm, "rest", rng)
    waypoints, durations, fast = [start], [], []
    for _ in range(reps):
        cocked, follow = _pose(arm, "throw_cocked", rng), _pose(arm, "throw_follow", rng)
        poses = {"rest": start, "throw_cocked": cocked, "throw_follow": follow}
        speed = THROW_WRIST_SPEED * rng.uniform(0.95, 1.1)
        for name, d in _THROW_PHASES:
            waypoints.append(poses[name])
            if d is None:
                t_fast = float(np.clip(_wrist_path_speed(arm, cocked, follow) / speed, *THROW_DURATION_RANGE))
                fast.append(len(durations))
                durations.append(t_fast)
            else:
                durations.append(d * rng.uniform(1.0 - _TIME_JITTER, 1.0 + _TIME_JITTER))
    durations = np.array(durations)
    if duration is not None:
        is_fast = np.zeros(durations.shape[0], dtype=bool)
        is_fast[fast] = True
        t_fast = durations[is_fast].sum()
        if duration - t_fast >= 0.5 * duration:
            # Keep the fast moves (their speed) and fit the slow phases.
            durations[~is_fast] *= (duration - t_fast) / durations[~is_fast].sum()
        else:
            durations *= duration / durations.sum()
    return via_point_motion(np.array(waypoints), durations)


def _push_motion(arm, duration: float | None, rng: np.random.Generator) -> Motion:
    lo, hi = _limits(arm)
    tm = dict(_PUSH_TIMING)
    fixed = 2 * tm["hold"] + tm["approach"] + tm["return"]
    period = 1.0 / PUSH_FREQUENCY
    extra_hold = 0.0
    if duration is None:
        turns = float(_PUSH_REPS)
    else:
        # Short sessions shrink the approach, return and holds (at most 35 % of
        # the session); the pushes keep their frequency, the time left after
        # the last whole push is added to the final hold.
        scale = min(1.0, 0.35 * duration / fixed)
        for k in ("hold", "approach", "return"):
            tm[k] *= scale
        loop_time = duration - scale * fixed
        tm["ramp"] = min(tm["ramp"], 0.25 * loop_time)
        turns = (loop_time - tm["ramp"]) / period
        if turns >= 1.0:
            whole = math.floor(turns + 1e-9)
            extra_hold = (turns - whole) * period
            turns = float(whole)
    jit = rng.uniform(-_POSE_JITTER, _POSE_JITTER, 7)
    center = TASK_POSES["push_center"] + jit
    amp_a = TASK_POSES["push_cos"] * rng.uniform(0.85, 1.15)
    amp_b = TASK_POSES["push_sin"] * rng.uniform(0.85, 1.15)
    # Keep the loop inside the limits: shrink it where the range is too
    # small, then shift its centre.
    radius = np.hypot(amp_a, amp_b)
    shrink = np.where(radius > 0, np.minimum(1.0, (hi - lo) / np.maximum(2.0 * radius, 1e-300)), 1.0)
    amp_a, amp_b = amp_a * shrink, amp_b * shrink
    radius = np.hypot(amp_a, amp_b)
    center = np.clip(center, lo + radius, hi - radius)
    rest = _pose(arm, "rest", rng)
    t = 0.0
    segs = [MinimumJerkSegment(t, tm["hold"], rest, rest)]
    t += tm["hold"]
    # The loop starts (and, after whole pushes, ends) at c + A: hand contact.
    segs.append(MinimumJerkSegment(t, tm["approach"], rest, center + amp_a))
    t += tm["approach"]
    # A constant phase rate of 2π f between the ramps: φ covers 2π turns in
    # turns / f + ramp seconds (see CircleSegment).
    loop = CircleSegment(t, turns * period + tm["ramp"], center, amp_a, amp_b, turns=turns, ramp=tm["ramp"])
    segs.append(loop)
    t += loop.duration
    segs.append(MinimumJerkSegment(t, tm["return"], loop.end, rest))
    t += tm["return"]
    segs.append(MinimumJerkSegment(t, tm["hold"] + extra_hold, rest, rest))
    return Motion(segs)


def _random_pose(arm, rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    up = np.asarray(arm.up, dtype=float)
    shoulder = np.asarray(arm.shoulder_position, dtype=float)
    for _ in range(1000):
        q = rng.uniform(lo, hi)
        sw = arm.wrist_position(q) - shoulder
        if abs(float(sw @ up)) <= math.cos(MIN_SWIVEL_TILT) * float(np.linalg.norm(sw)):
            return q
    raise InputError("could not draw a random via-point away from a vertical shoulder-wrist line in 1000 tries")


def _random_motion(arm, duration: float | None, rng: np.random.Generator) -> Motion:
    lim_lo, lim_hi = _limits(arm)
    box = np.radians(np.array(RANDOM_BOX_DEG))
    lo = np.maximum(lim_lo, box[:, 0])
    hi = np.minimum(lim_hi, box[:, 1])
    empty = lo >= hi
    lo[empty], hi[empty] = lim_lo[empty], lim_hi[empty]
    total = _RANDOM_DURATION if duration is None else float(duration)
    q = _pose(arm, "rest", rng)
    waypoints, durations = [q, q], [0.5]
    t = 0.5
    while t < total:
        target = _random_pose(arm, rng, lo, hi)
        d = float(np.clip(0.5 + 0.6 * np.max(np.abs(target - q)), 0.7, 2.5)) * rng.uniform(0.9, 1.1)
        hold = rng.uniform(0.2, 0.6)
        waypoints += [target, target]
        durations += [d, hold]
        t += d + hold
        q = target
    # Scale the timing so the motion ends exactly at ``total`` (a small speed-up
    # unless the duration is only a few seconds).
    durations = np.array(durations) * (total / t)
    return via_point_motion(np.array(waypoints), durations)


def task_motion(arm, task: str = "reach_forward", duration: float | None = None, seed: int = 0) -> Motion:
    """A named task as a :class:`Motion` (evaluable at any time).

    Tasks (nominal timing; speeds as in healthy adults; the five
    rehabilitation tasks have peak hand speeds of about 0.6–1.2 m/s on the
    shipped arm, the two fast ones are described last):

    * ``reach_forward``: from the rest pose (hand on a table) reach forward
      to shoulder height with the elbow nearly straight in 1.2 s, hold
      0.6 s, return in 1.2 s; 2 repetitions (about 8 s).
    * ``hand_to_mouth``: hand from the table to the mouth in 1.2 s (elbow
      flexed to 135°, forearm supinated), hold 0.8 s, back in 1.2 s;
      2 repetitions (about 8.4 s).
    * ``lateral_raise``: from the rest pose to the arm at the side
      (abducted 20°, elbow nearly straight) in 1.0 s, raise to 65°
      abduction in 2.0 s, hold 1.0 s, lower in 2.0 s, then back to the
      rest pose (about 9 s).
    * ``circle_drawing``: approach in 1.0 s, then 3 hand circles (radius
      11–14 cm, frontal plane, in front of the chest; shoulder flexion and
      abduction ±14° in quadrature), 2.5 s per circle, then return in
      1.0 s (about 10.5 s).
    * ``random_reaches``: minimum-jerk reaches between random via-points in
      a comfortable workspace (:data:`RANDOM_BOX_DEG`) with the
      shoulder-wrist line at least 25° from vertical, each lasting
      0.7–2.5 s depending on the distance, with 0.2–0.6 s holds, the
      timing scaled so the last hold ends at the duration (10 s).
    * ``overhead_throw`` (fast): from the rest pose wind up in 1.0 s to the
      cocked pose (upper arm raised sideways 68°, externally rotated 80°,
      elbow flexed 100°, hand above and behind the shoulder), hold 0.25 s,
      throw to the follow-through (arm forward and down across the body,
      internally rotated 40°, elbow at 30°, forearm pronated, wrist flexed)
      in one minimum-jerk move whose duration is computed from the arm's
      forward kinematics so that the wrist centre peaks at
      :data:`THROW_WRIST_SPEED` (9 m/s, ×U(0.95, 1.1) per throw; about
      0.17 s on the shipped arm, within :data:`THROW_DURATION_RANGE`), hold
      0.3 s, return in 1.2 s; 2 throws (about 8 s). With ``duration`` the
      slow phases are scaled, the throws keep their speed.
    * ``wheelchair_push`` (fast, cyclic): from the rest pose approach the rim in 0.8 s, then push at
      exactly :data:`PUSH_FREQUENCY` (1 Hz): a joint-space loop (shoulder
      flexion -25°…+25° and elbow 102°…42° in phase, abduction and rotation
      in quadrature for the lower recovery path) that brings the hand along
      the rim from contact to release and back, with 0.5 s ramps; return in
      0.8 s; 6 pushes (about 9.1 s). With ``duration`` the number of whole
      pushes that fits (after approach, return and holds, at most 35 % of
      the session), the rest added to the final hold.

    Poses are given in the shipped arm's convention and clipped into the
    limits of other arms; the throw's speed is computed on the arm itself.

    Every task starts and ends with a hold at the rest pose (0.5 s).
    Every pose is varied by up to ±4° per joint and every phase duration by
    ±10% under ``seed``. With ``duration`` the task is repeated the number
    of times closest to fitting and its timing scaled to last exactly
    ``duration`` (``random_reaches`` adds reaches until it is covered).

    Args:
        arm: The arm model (for the joint limits; :class:`~armik_pin.ArmModel`).
        task: One of :data:`TASKS`.
        duration: Total duration [s]; ``None`` for the task's nominal length.
        seed: Seed of the variation.

    Returns:
        The motion, starting at t = 0.
    """
    if task not in TASKS:
        raise InputError(f"unknown task {task!r}; available: {list(TASKS)}")
    if duration is not None and not (math.isfinite(duration) and duration > 0.0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")
    rng = np.random.default_rng(seed)
    if task in _CYCLES:
        return _cyclic_motion(arm, task, duration, rng)
    if task == "circle_drawing":
        return _circle_motion(arm, duration, rng)
    if task == "overhead_throw":
        return _throw_motion(arm, duration, rng)
    if task == "wheelchair_push":
        return _push_motion(arm, duration, rng)
    return _random_motion(arm, duration, rng)


def task_trajectory(
    arm, task: str = "reach_forward", duration: float | None = None, rate: float = 100.0, seed: int = 0
) -> Trajectory:
    """A named rehabilitation task sampled at ``rate`` (see :func:`task_motion`).

    Args:
        arm: The arm model.
        task: One of :data:`TASKS`.
        duration: Total duration [s]; ``None`` for the task's nominal length.
        rate: Sampling rate [Hz].
        seed: Seed of the variation.

    Returns:
        The trajectory at ``t = k / rate`` from 0 to ``duration`` (inclusive
        when it falls on a sample), with exact velocities and accelerations.
    """
    motion = task_motion(arm, task, duration, seed)
    t = sample_times(motion.duration if duration is None else duration, rate)
    return motion.sample(t)
