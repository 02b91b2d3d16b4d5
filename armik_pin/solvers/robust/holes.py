"""Short holes in a recording, bridged for the offline default method's track.

A marker dropout of a few samples used to split the track into runs: the
derivative windows stopped at each hole (short runs got off-centre or no fits),
and each run was smoothed on its own, with its own process noise. With
dropouts every few samples, as optical trackers give, that lost most of the
information (a throw 0.30° → 2.9° mean joint RMS with 1-4 samples missing
every 8-15). A hole of at most :data:`~armik_pin.solvers.robust.options.HOLE_TIME`
between valid samples at even steps is now bridged: its missing hand pose is
interpolated by a local cubic fit of the valid samples around it, for the
derivative windows and the track's continuity only. Its samples carry no
accelerometer information and keep status ``missing`` (NaN angles).

A recording may also leave the lost samples out (a log of the packets that
arrived): a time step of two or more sampling periods. :func:`on_even_steps`
puts them back as missing rows, so the same bridging applies (with the rows
left out, a throw was 8.8 times worse, and the other tasks 1.2-5.0 times).
"""

from __future__ import annotations

import numpy as np

from ...io.recording import Recording
from .grid import fit_weights
from .options import GAP_FACTOR, HOLE_NEIGHBOURS

__all__ = ["filled_pose", "on_even_steps", "short_holes"]


def short_holes(missing: np.ndarray, t: np.ndarray, longest: float) -> np.ndarray:
    """The missing samples that lie in holes to bridge, (N,) bool.

    Args:
        missing: Samples with any non-finite input, (N,) bool.
        t: Sample times [s], (N,).
        longest: Longest time [s] between the valid samples on either side of a bridged hole.

    A hole is bridged when it has a valid sample on both sides, lasts at most
    ``longest`` from one to the other, and no time step in it is longer than
    :data:`~armik_pin.solvers.robust.options.GAP_FACTOR` median steps.
    """
    n = missing.shape[0]
    out = np.zeros(n, bool)
    if n < 3:
        return out
    dt = float(np.median(np.diff(t)))
    for i, j in _runs_of(missing):
        if i > 0 and j < n and t[j] - t[i - 1] <= longest and np.all(np.diff(t[i - 1:j + 1]) <= GAP_FACTOR * dt):
            out[i:j] = True
    return out


def filled_pose(position: np.ndarray, quaternion: np.ndarray, t: np.ndarray, missing: np.ndarray,
                holes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hand pose with the ``holes``' non-finite values interpolated (base frame; [m], unit quaternions x, y, z, w).

    Each hole's values come from a least-squares polynomial in time (cubic, lower with
    fewer samples) through up to :data:`~armik_pin.solvers.robust.options.HOLE_NEIGHBOURS`
    valid samples on either side; the quaternions are first put in one hemisphere and
    normalised after. Values that are finite (a sample missing only its accelerometer
    reading) are kept.

    Returns:
        Copies of ``position`` (N, 3) and ``quaternion`` (N, 4).
    """
    pos, quat = position.astype(float), quaternion.astype(float)
    for i, j in _runs_of(holes):
        left = np.flatnonzero(~missing[:i])[-HOLE_NEIGHBOURS:]
        right = i + np.flatnonzero(~missing[i:])[:HOLE_NEIGHBOURS]
        near = np.concatenate([left, right])
        centre = t[i - 1]
        fit = fit_weights(t[near] - centre, t[i:j] - centre, min(3, near.size - 1))  # (hole, near)
        q_near = quat[near] * np.where(quat[near] @ quat[i - 1] < 0.0, -1.0, 1.0)[:, None]
        bad_p = ~np.all(np.isfinite(pos[i:j]), axis=1)
        bad_q = ~np.all(np.isfinite(quat[i:j]), axis=1)
        pos[i:j][bad_p] = (fit @ pos[near])[bad_p]
        q_fill = fit @ q_near
        quat[i:j][bad_q] = (q_fill / np.linalg.norm(q_fill, axis=1, keepdims=True))[bad_q]
    return pos, quat


def _runs_of(mask: np.ndarray):
    """``(start, stop)`` of each run of True in ``mask``, in order."""
    n = mask.shape[0]
    i = 0
    while i < n:
        if not mask[i]:
            i += 1
            continue
        j = i
        while j < n and mask[j]:
            j += 1
        yield i, j
        i = j


def on_even_steps(recording: Recording, longest: float) -> tuple[Recording, np.ndarray] | None:
    """The recording with the samples a short time step left out put back as missing rows.

    A step of ``k >= 2`` median steps (within a quarter of one) and at most ``longest``
    [s] gets ``k - 1`` rows of NaN at even times in between (a longer or irregular
    step is left as it is: it breaks the track, or is a step of a jittery clock).

    Returns:
        ``(the recording on even steps, the index of each original row in it)``, or
        ``None`` when no step is such a step.
    """
    t = recording.t
    if t.shape[0] < 3:
        return None
    step = np.diff(t)
    dt = float(np.median(step))
    k = np.rint(step / dt).astype(int)
    gap = (k >= 2) & (np.abs(step - k * dt) <= 0.25 * dt) & (step <= longest + 0.25 * dt)
    if not gap.any():
        return None
    extra = np.where(gap, k - 1, 0)
    rows = np.concatenate([[0], np.cumsum(1 + extra)])
    n = int(rows[-1]) + 1
    times = np.full(n, np.nan)
    times[rows] = t
    for i in np.flatnonzero(gap):
        j = rows[i]
        times[j + 1:rows[i + 1]] = t[i] + step[i] * np.arange(1, k[i]) / k[i]

    def spread(a):
        out = np.full((n,) + a.shape[1:], np.nan)
        out[rows] = a
        return out

    full = Recording(times, spread(recording.hand_position), spread(recording.hand_quaternion), spread(recording.acc_a),
                     spread(recording.acc_b), {name: spread(v) for name, v in recording.reference.items()},
                     recording.source, {name: spread(v) for name, v in recording.device.items()})  # fmt: skip
    return full, rows
