"""Joint trajectories with exact (analytic) velocities and accelerations: the building blocks.

* :func:`minimum_jerk` — the quintic point-to-point profile of Flash & Hogan
  (1985), zero velocity and acceleration at both ends;
* :class:`MinimumJerkSegment` and :class:`CircleSegment` — pieces of a
  :class:`Motion` (a sequence of segments contiguous in time, C² at the
  joins because every segment starts and ends at rest);
* :func:`via_point_motion` — minimum-jerk reaches through via-points (the
  arm stops at each one; a repeated via-point is a hold);
* :class:`Trajectory` — a motion sampled at :func:`sample_times`.

The named tasks built from them are in :mod:`armik_pin.sim.tasks`.
Angles in radians, times in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..exceptions import InputError

# --------------------------------------------------------------- primitives
def _min_jerk_profile(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its first two derivatives, τ clipped to [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    t2 = tau * tau
    s = t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * t2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


def minimum_jerk(
    q0: npt.ArrayLike, q1: npt.ArrayLike, t: npt.ArrayLike, t0: float = 0.0, duration: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk move from ``q0`` to ``q1`` (Flash & Hogan 1985).

    ``q(t) = q0 + (q1 - q0) s(τ)``, ``τ = (t - t0) / duration``,
    ``s = 10τ³ − 15τ⁴ + 6τ⁵``; before ``t0`` it rests at ``q0`` and after
    ``t0 + duration`` at ``q1``. Velocity and acceleration are the exact
    derivatives; both vanish at the ends. The peak speed is
    ``1.875 |q1 - q0| / duration`` at mid-time. Each coordinate moves
    monotonically, so the move stays in the box spanned by ``q0`` and ``q1``.

    Args:
        q0: Start position (any unit, e.g. [rad]), shape (n,).
        q1: End position, shape (n,).
        t: Times [s], scalar or shape (N,).
        t0: Start time [s].
        duration: Duration [s], > 0.

    Returns:
        ``(q, v, a)``: position, velocity [unit/s] and acceleration
        [unit/s²], each shape (N, n) (or (n,) for a scalar ``t``).
    """
    q0 = np.atleast_1d(np.asarray(q0, dtype=float))
    q1 = np.atleast_1d(np.asarray(q1, dtype=float))
    if q0.ndim != 1 or q0.shape != q1.shape:
        raise InputError(f"q0 and q1 must be vectors of the same length, got {q0.shape} and {q1.shape}")
    if not (math.isfinite(duration) and duration > 0.0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(q1)) and math.isfinite(t0)):
        raise InputError("q0, q1 and t0 must be finite")
    t_arr = np.asarray(t, dtype=float)
    scalar = t_arr.ndim == 0
    t_arr = np.atleast_1d(t_arr)
    if t_arr.ndim != 1 or not np.all(np.isfinite(t_arr)):
        raise InputError(f"t must be a finite scalar or vector of times [s], got shape {np.shape(t)}")
    s, ds, dds = _min_jerk_profile((t_arr - t0) / duration)
    dq = q1 - q0
    q = q0 + s[:, None] * dq
    v = (ds / duration)[:, None] * dq
    a = (dds / duration**2)[:, None] * dq
    if scalar:
        return q[0], v[0], a[0]
    return q, v, a


# ------------------------------------------------------------------ segments
@dataclass(frozen=True)
class MinimumJerkSegment:
    """A minimum-jerk move (a hold when ``q0 == q1``).

    Attributes:
        t0: Start time [s].
        duration: Duration [s].
        q0: Start joint angles [rad], shape (n,).
        q1: End joint angles [rad], shape (n,).
    """

    t0: float
    duration: float
    q0: np.ndarray
    q1: np.ndarray

    @property
    def t1(self) -> float:
        """End time [s]."""
        return self.t0 + self.duration

    @property
    def start(self) -> np.ndarray:
        """Joint angles at the start [rad]."""
        return np.asarray(self.q0, dtype=float)

    @property
    def end(self) -> np.ndarray:
        """Joint angles at the end [rad]."""
        return np.asarray(self.q1, dtype=float)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest angle of each joint over the segment [rad]."""
        return np.minimum(self.start, self.end), np.maximum(self.start, self.end)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, v, a)`` at times ``t`` [s], shape (N,) → each (N, n)."""
        return minimum_jerk(self.q0, self.q1, np.atleast_1d(t), self.t0, self.duration)


@dataclass(frozen=True)
class CircleSegment:
    """A periodic joint-space loop ``q = c + A cos φ + B sin φ``, from rest to rest.

    The phase ``φ(t)`` accelerates from rest over ``ramp`` seconds (its rate
    follows the smoothstep ``3x² − 2x³``, so φ̇ and φ̈ start and end at 0),
    runs at a constant rate, and decelerates symmetrically, covering
    ``2π turns`` in total. Start and end pose are both ``c + A``.

    Attributes:
        t0: Start time [s].
        duration: Duration [s] (> 2 ramp).
        center: Centre ``c`` of the loop [rad], shape (n,).
        cos_amplitude: ``A`` [rad], shape (n,).
        sin_amplitude: ``B`` [rad], shape (n,).
        turns: Number of loops (> 0).
        ramp: Speed-up (and slow-down) time [s].
    """

    t0: float
    duration: float
    center: np.ndarray
    cos_amplitude: np.ndarray
    sin_amplitude: np.ndarray
    turns: float = 1.0
    ramp: float = 0.5

    def __post_init__(self) -> None:
        if not (self.duration > 2.0 * self.ramp > 0.0):
            raise InputError(f"circle: duration {self.duration} s must exceed twice the ramp {self.ramp} s > 0")
        if not self.turns > 0:
            raise InputError(f"circle: turns must be positive, got {self.turns}")

    @property
    def t1(self) -> float:
        """End time [s]."""
        return self.t0 + self.duration

    @property
    def rate(self) -> float:
        """Constant phase rate between the ramps [rad/s]."""
        return 2.0 * math.pi * self.turns / (self.duration - self.ramp)

    @property
    def start(self) -> np.ndarray:
        """Joint angles at the start (and end) [rad]."""
        return np.asarray(self.center, dtype=float) + np.asarray(self.cos_amplitude, dtype=float)

    @property
    def end(self) -> np.ndarray:
        """Joint angles at the end [rad] (equal to the start for whole turns)."""
        phi, _, _ = self._phase(np.array([self.t1]))
        c, a, b = (np.asarray(x, dtype=float) for x in (self.center, self.cos_amplitude, self.sin_amplitude))
        return c + a * math.cos(phi[0]) + b * math.sin(phi[0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of each joint over the loop [rad] (``c ± sqrt(A² + B²)``, conservative)."""
        c = np.asarray(self.center, dtype=float)
        r = np.hypot(np.asarray(self.cos_amplitude, dtype=float), np.asarray(self.sin_amplitude, dtype=float))
        return c - r, c + r

    def _phase(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w, tr, T = self.rate, self.ramp, self.duration
        u = np.clip(np.asarray(t, dtype=float) - self.t0, 0.0, T)
        phi = np.empty_like(u)
        dphi = np.empty_like(u)
        ddphi = np.empty_like(u)
        # Ramp up: φ̇ = w S(x), S = 3x² − 2x³, x = u / tr; φ = w tr (x³ − x⁴/2).
        m1 = u < tr
        x = u[m1] / tr
        phi[m1] = w * tr * (x**3 - 0.5 * x**4)
        dphi[m1] = w * (3.0 * x**2 - 2.0 * x**3)
        ddphi[m1] = w * 6.0 * x * (1.0 - x) / tr
        # Constant rate.
        m2 = (u >= tr) & (u <= T - tr)
        phi[m2] = w * (0.5 * tr + (u[m2] - tr))
        dphi[m2] = w
        ddphi[m2] = 0.0
        # Ramp down (mirror image of the ramp up).
        m3 = u > T - tr
        x = (T - u[m3]) / tr
        total = w * (T - tr)
        phi[m3] = total - w * tr * (x**3 - 0.5 * x**4)
        dphi[m3] = w * (3.0 * x**2 - 2.0 * x**3)
        ddphi[m3] = -w * 6.0 * x * (1.0 - x) / tr
        return phi, dphi, ddphi

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, v, a)`` at times ``t`` [s], shape (N,) → each (N, n)."""
        phi, dphi, ddphi = self._phase(np.atleast_1d(t))
        c, a, b = (np.asarray(x, dtype=float) for x in (self.center, self.cos_amplitude, self.sin_amplitude))
        cp, sp = np.cos(phi)[:, None], np.sin(phi)[:, None]
        q = c + a * cp + b * sp
        dq_dphi = -a * sp + b * cp
        d2q_dphi2 = -a * cp - b * sp
        v = dq_dphi * dphi[:, None]
        acc = d2q_dphi2 * (dphi**2)[:, None] + dq_dphi * ddphi[:, None]
        return q, v, acc


# ------------------------------------------------------------------ motions
@dataclass(frozen=True)
class Trajectory:
    """A sampled joint trajectory.

    Attributes:
        t: Sample times [s], shape (N,).
        q: Joint angles [rad], shape (N, 7).
        v: Joint velocities [rad/s] (exact derivative of ``q``), shape (N, 7).
        a: Joint accelerations [rad/s²] (exact), shape (N, 7).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray

    def __len__(self) -> int:
        return int(self.t.shape[0])


class Motion:
    """A joint motion: segments contiguous in time, each from rest to rest.

    Before the first segment the motion rests at its start pose, after the
    last at its end pose. Because every segment starts and ends with zero
    velocity and acceleration, the motion is C² everywhere.

    Args:
        segments: :class:`MinimumJerkSegment` / :class:`CircleSegment`
            objects, each starting where (and when) the previous one ends.

    Raises:
        InputError: The segments are empty, not contiguous in time, or do
            not join in position.
    """

    def __init__(self, segments: list) -> None:
        segments = list(segments)
        if not segments:
            raise InputError("a motion needs at least one segment")
        for k in range(1, len(segments)):
            prev, seg = segments[k - 1], segments[k]
            if abs(seg.t0 - prev.t1) > 1e-9:
                raise InputError(f"segment {k} starts at {seg.t0} s but segment {k - 1} ends at {prev.t1} s")
            if not np.allclose(seg.start, prev.end, atol=1e-12, rtol=0.0):
                raise InputError(f"segment {k} does not start where segment {k - 1} ends")
        self.segments = tuple(segments)
        self._t0 = np.array([s.t0 for s in segments])

    @property
    def start_time(self) -> float:
        """Start of the first segment [s]."""
        return float(self.segments[0].t0)

    @property
    def end_time(self) -> float:
        """End of the last segment [s]."""
        return float(self.segments[-1].t1)

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return self.end_time - self.start_time

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest angle of each joint over the motion [rad] (exact for
        minimum-jerk segments, ``c ± sqrt(A² + B²)`` for loops)."""
        lo, hi = zip(*(s.bounds() for s in self.segments))
        return np.min(lo, axis=0), np.max(hi, axis=0)

    def evaluate(self, t: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles, velocities and accelerations at arbitrary times.

        Args:
            t: Times [s], shape (N,) (any order, may lie outside the motion).

        Returns:
            ``(q, v, a)`` in [rad], [rad/s], [rad/s²], each shape (N, n).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            raise InputError(f"t must be a finite vector of times [s], got shape {t.shape}")
        idx = np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, len(self.segments) - 1)
        n = np.asarray(self.segments[0].start).shape[0]
        q = np.empty((t.shape[0], n))
        v = np.empty_like(q)
        a = np.empty_like(q)
        for k in np.unique(idx):
            m = idx == k
            q[m], v[m], a[m] = self.segments[k].evaluate(t[m])
        return q, v, a

    def sample(self, t: npt.ArrayLike) -> Trajectory:
        """The motion at times ``t`` [s] as a :class:`Trajectory`."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        q, v, a = self.evaluate(t)
        return Trajectory(t=t, q=q, v=v, a=a)


def via_point_motion(waypoints: npt.ArrayLike, durations: npt.ArrayLike, t0: float = 0.0) -> Motion:
    """Minimum-jerk reaches through via-points, stopping at each.

    Args:
        waypoints: Poses [rad], shape (K + 1, n); two equal consecutive
            poses make a hold.
        durations: Duration of each of the K moves [s], shape (K,), > 0.
        t0: Start time [s].

    Returns:
        The motion (it stays inside the box spanned by the waypoints).
    """
    w = np.asarray(waypoints, dtype=float)
    d = np.atleast_1d(np.asarray(durations, dtype=float))
    if w.ndim != 2 or w.shape[0] < 2:
        raise InputError(f"waypoints must have shape (K + 1, n) with K >= 1, got {w.shape}")
    if d.shape != (w.shape[0] - 1,):
        raise InputError(f"durations must have shape ({w.shape[0] - 1},), got {d.shape}")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(d)) and np.all(d > 0)):
        raise InputError("waypoints must be finite and durations finite and positive")
    segs = []
    t = float(t0)
    for k in range(d.shape[0]):
        segs.append(MinimumJerkSegment(t, float(d[k]), w[k].copy(), w[k + 1].copy()))
        t += float(d[k])
    return Motion(segs)


def sample_times(duration: float, rate: float) -> np.ndarray:
    """Sample times ``k / rate`` for ``k = 0 .. floor(duration * rate)`` [s]."""
    if not (math.isfinite(rate) and rate > 0.0):
        raise InputError(f"rate must be a positive number of samples per second, got {rate!r}")
    if not (math.isfinite(duration) and duration > 0.0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")
    n = int(math.floor(duration * rate + 1e-9)) + 1
    return np.arange(n) / rate
