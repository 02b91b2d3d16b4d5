"""Joint ranges for a measured reference: one decomposition, chosen with continuity.

A three-axis group with mutually orthogonal axes (the subject arm's
shoulder flexion–abduction–rotation and its pronation–wrist flexion–
deviation) writes every rotation in two ways,
``(q1, q2, q3)`` and ``(q1 + π, π − q2, q3 + π)`` (both give
``Rot(a1, q1) Rot(a2, q2) Rot(a3, q3)``, since two half-turns about
orthogonal axes are a half-turn about the third). Joint limits decide which
one a solver reports; a range wide enough for both makes the choice
arbitrary, and a reference that flips between them jumps by half a turn.

* :func:`continuous_decomposition` chooses, for a measured reference, the
  sequence of decompositions with the smallest sum of squared jumps between
  samples (Viterbi over the two per sample, across gaps from the last
  sample before them), with a small preference for the one inside the
  default limits, then unwraps each angle and shifts it by whole turns:
  the first run towards its range, later runs to continue the one before.
* :func:`widen_limits` widens the limits to the observed reference plus a
  margin, but never so far that both decompositions of one rotation fit:
  no range reaches :data:`MAX_RANGE_DEG`, and in each group at least one of
  the first and third ranges stays narrower than
  ``180° − DECOMPOSITION_MARGIN_DEG``, or the middle one stays
  ``DECOMPOSITION_MARGIN_DEG / 2`` away from ±90°. The elbow's lower limit
  stays above :data:`ELBOW_LOWEST_DEG` (a negative flexion fits the other
  elbow bend too). Samples left outside are counted.

Angles in radians inside, limits in degrees (as in
:class:`armik_pin.model.anthropometry.ArmParameters`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .c3d import gap_runs
from ..exceptions import InputError
from ..angles import wrap

#: Margin [deg] kept from a range where two decompositions both fit.
DECOMPOSITION_MARGIN_DEG = 5.0
#: No joint range reaches this width [deg] (a full turn less 10 deg at each end).
MAX_RANGE_DEG = 340.0
#: The elbow's lower limit is never widened below this [deg] (with a
#: negative flexion range both elbow bends fit the smaller flexions).
ELBOW_LOWEST_DEG = -5.0
#: Weight of a sample's limit violation [1/rad] against a squared jump
#: [rad²] in the decomposition choice: a half-turn flip of two angles costs
#: about 2π², so a decomposition is left only when the other stays inside
#: the limits where this one is out by about 2000 rad·samples.
VIOLATION_WEIGHT = 0.01
#: Margin [deg] added beyond the observed reference range when the subject's
#: joint limits are widened (:func:`armik_pin.mocap.importer.import_c3d`).
LIMIT_MARGIN_DEG = 5.0


def orthogonal_groups(arm) -> list[tuple[int, int, int]]:
    """Three-axis groups of an arm model whose consecutive axes are mutually orthogonal.

    Args:
        arm: :class:`armik_pin.model.arm.ArmModel` (seven joints).

    Returns:
        The index triples among (0, 1, 2) and (4, 5, 6) with mutually
        orthogonal axes at the zero pose (to 1e-9).
    """
    _, axes = arm.joint_axes(np.zeros(7))
    axes = np.asarray(axes, dtype=float)
    out = []
    for g in ((0, 1, 2), (4, 5, 6)):
        a = axes[list(g)]
        if abs(a[0] @ a[1]) < 1e-9 and abs(a[1] @ a[2]) < 1e-9 and abs(a[0] @ a[2]) < 1e-9:
            out.append(g)
    return out


def alternative_decomposition(q: npt.ArrayLike, group: tuple[int, int, int]) -> np.ndarray:
    """The other decomposition of a group's rotation: (q1 + π, π − q2, q3 + π) [rad], (N, 7)."""
    q = np.array(q, dtype=float)
    i, j, k = group
    q[..., i] = q[..., i] + math.pi
    q[..., j] = math.pi - q[..., j]
    q[..., k] = q[..., k] + math.pi
    return q


def _violation(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Limit violation [rad] of angles x (..., 3) taken at their representative nearest each range."""
    mid = 0.5 * (lo + hi)
    r = mid + wrap(x - mid)
    return np.sum(np.maximum(np.abs(r - mid) - 0.5 * (hi - lo), 0.0), axis=-1)


@dataclass
class DecompositionChoice:
    """What :func:`continuous_decomposition` changed.

    Attributes:
        switched: Per group (joint names), samples whose decomposition differs
            from the input's.
        input_flips: Per group, how many times the input switched between
            decompositions from one sample to the next.
    """

    switched: dict = field(default_factory=dict)
    input_flips: dict = field(default_factory=dict)


def continuous_decomposition(
    q: npt.ArrayLike,
    groups: list[tuple[int, int, int]],
    lower: npt.ArrayLike,
    upper: npt.ArrayLike,
    joint_names=None,
) -> tuple[np.ndarray, DecompositionChoice]:
    """A reference with one continuous decomposition per group.

    Args:
        q: Reference angles [rad], (N, 7), NaN where missing.
        groups: Orthogonal three-axis groups (:func:`orthogonal_groups`).
        lower: Default lower limits [rad], (7,).
        upper: Default upper limits [rad], (7,).
        joint_names: Names for the report (default ``q0..q6``).

    Returns:
        (angles [rad] (N, 7): the same rotations, continuous; the first run of
        finite samples shifted by whole turns so its median is nearest the
        range's centre, later runs so they continue the one before; what changed).
    """
    q = np.array(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 7:
        raise InputError(f"q must have shape (N, 7) [rad], got {q.shape}")
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    names = list(joint_names) if joint_names is not None else [f"q{i}" for i in range(7)]
    out = q.copy()
    choice = DecompositionChoice()
    ok = np.all(np.isfinite(q), axis=1)
    for g in groups:
        gi = list(g)
        key = "/".join(names[i] for i in gi)
        alt = alternative_decomposition(q, g)
        switched = 0
        flips = 0
        last = None  # the previous run's last chosen angles: continuity across a gap
        for a, b in gap_runs(ok):
            cand = np.stack([q[a:b][:, gi], alt[a:b][:, gi]], axis=1)  # (m, 2, 3)
            m = b - a
            unary = VIOLATION_WEIGHT * _violation(cand, lo[gi], hi[gi])  # (m, 2)
            cost = unary[0].copy()
            if last is not None:
                cost += np.sum(wrap(cand[0] - last) ** 2, axis=1)
            back = np.zeros((m, 2), dtype=np.int64)
            for k in range(1, m):
                d = wrap(cand[k][None, :, :] - cand[k - 1][:, None, :])  # (prev, cur, 3)
                tot = cost[:, None] + np.sum(d * d, axis=2)
                back[k] = np.argmin(tot, axis=0)
                cost = tot[back[k], [0, 1]] + unary[k]
            path = np.zeros(m, dtype=np.int64)
            path[-1] = int(np.argmin(cost))
            for k in range(m - 1, 0, -1):
                path[k - 1] = back[k, path[k]]
            chosen = cand[np.arange(m), path]
            # Input flips: consecutive input samples nearer the other decomposition.
            d_same = np.sum(wrap(np.diff(cand[:, 0], axis=0)) ** 2, axis=1)
            d_cross = np.sum(wrap(cand[1:, 1] - cand[:-1, 0]) ** 2, axis=1)
            flips += int(np.sum(d_cross < d_same))
            chosen = np.unwrap(chosen, axis=0)
            if last is None:
                mid = 0.5 * (lo[gi] + hi[gi])
                turns = np.round((np.median(chosen, axis=0) - mid) / (2.0 * math.pi))
            else:
                turns = np.round((chosen[0] - last) / (2.0 * math.pi))
            out[a:b, gi] = chosen - 2.0 * math.pi * turns
            last = out[b - 1, gi]
            switched += int(np.sum(path == 1))
        choice.switched[key] = switched
        choice.input_flips[key] = flips
    return out, choice


@dataclass
class LimitChange:
    """One joint's limits after :func:`widen_limits`.

    Attributes:
        old: Default limits [deg].
        new: Limits given to the model [deg].
        wanted: Observed reference range plus the margin [deg].
        outside: Reference samples outside ``new``.
        capped: Why ``new`` does not cover ``wanted`` (empty if it does).
    """

    old: tuple[float, float]
    new: tuple[float, float]
    wanted: tuple[float, float]
    outside: int
    capped: str = ""


def _window(x: np.ndarray, width: float, must: tuple[float, float], want: tuple[float, float]) -> tuple[float, float]:
    """Interval of ``width`` containing ``must`` and the most of ``x`` (within ``want``) [deg]."""
    lo_min = max(must[1] - width, want[0])
    lo_max = min(must[0], want[1] - width)
    if lo_max < lo_min:
        lo_max = lo_min
    cands = np.concatenate([[lo_min, lo_max], x[(x >= lo_min) & (x <= lo_max)], x[(x - width >= lo_min) & (x - width <= lo_max)] - width])
    best, best_n = lo_min, -1
    xs = np.sort(x)
    for c in cands:
        cnt = int(np.searchsorted(xs, c + width, side="right") - np.searchsorted(xs, c, side="left"))
        if cnt > best_n:
            best, best_n = float(c), cnt
    return float(math.floor(best)), float(math.floor(best) + width)


def _ambiguous(l1, l2, l3, m: float) -> bool:
    """Whether a group's ranges [deg] let both decompositions fit (with margin m)."""
    w1, w3 = l1[1] - l1[0], l3[1] - l3[0]
    near = any(l2[0] < c + m / 2 and l2[1] > c - m / 2 for c in (-270.0, -90.0, 90.0, 270.0))
    return w1 > 180.0 - m and w3 > 180.0 - m and near


def widen_limits(
    limits_deg: dict,
    joint_names,
    q: npt.ArrayLike,
    groups: list[tuple[int, int, int]],
    margin_deg: float,
) -> dict:
    """Limits covering a reference plus a margin, without a second decomposition.

    Args:
        limits_deg: Default limits [deg] by joint name.
        joint_names: The seven joint names, in order.
        q: Reference angles [rad], (N, 7) (NaN rows skipped).
        groups: Orthogonal three-axis groups (:func:`orthogonal_groups`).
        margin_deg: Margin added beyond the observed range [deg].

    Returns:
        Joint name → :class:`LimitChange` for every joint (``new == old``
        where nothing changed).
    """
    qd = np.degrees(np.asarray(q, dtype=float))
    names = list(joint_names)
    m = DECOMPOSITION_MARGIN_DEG
    out = {}
    data = {}
    for i, name in enumerate(names):
        data[name] = qd[:, i][np.isfinite(qd[:, i])]
        out[name] = _widened(i, tuple(float(v) for v in limits_deg[name]), data[name], margin_deg)
    for g in groups:
        _narrow_group(out, data, [names[i] for i in g], m)
    for name, ch in out.items():
        x = data[name]
        ch.outside = int(np.sum((x < ch.new[0] - 1e-9) | (x > ch.new[1] + 1e-9)))
    return out


def _widened(i: int, old: tuple[float, float], x: np.ndarray, margin_deg: float) -> LimitChange:
    """Joint ``i``'s limits [deg] widened to its observed angles ``x`` [deg] plus the margin, capped (full turn, elbow)."""
    a, b = old
    want = (a, b)
    if x.size:
        want = (min(a, float(math.floor(x.min() - margin_deg))), max(b, float(math.ceil(x.max() + margin_deg))))
    new, why = want, ""
    if want[1] - want[0] >= MAX_RANGE_DEG:
        new = _window(x, MAX_RANGE_DEG - 1.0, (a, b), want)
        why = f"kept under {MAX_RANGE_DEG:g} deg (a full turn less the margin)"
    if i == 3 and new[0] < min(a, ELBOW_LOWEST_DEG):
        new = (min(a, ELBOW_LOWEST_DEG), new[1])
        why = f"lower limit kept at {new[0]:g} deg (a negative flexion fits the other elbow bend too)"
    return LimitChange((a, b), new, want, 0, why)


def _narrow_group(out: dict, data: dict, gn: list[str], m: float) -> None:
    """If a group's widened ranges let both decompositions fit, narrow the one joint whose cap leaves the fewest samples outside."""
    rng = [out[k].new for k in gn]
    if not _ambiguous(*rng, m):
        return
    options = []
    for pos, k in enumerate(gn):
        ch = out[k]
        if pos in (0, 2):
            width = 180.0 - m
            if ch.old[1] - ch.old[0] > width:
                continue
            new = _window(data[k], width, ch.old, ch.new)
        else:
            # Middle angle: keep the side of +-90 deg the default range holds.
            lo, hi = ch.new
            new = None
            for c in (-90.0, 90.0):
                if ch.old[1] <= c - m / 2:
                    new = (lo, min(hi, c - m / 2))
                elif ch.old[0] >= c + m / 2:
                    new = (max(lo, c + m / 2), hi)
            if new is None:
                continue
        trial = list(rng)
        trial[pos] = new
        if _ambiguous(*trial, m):
            continue
        x = data[k]
        options.append((int(np.sum((x < new[0]) | (x > new[1]))), pos, new))
    if not options:
        return
    _, pos, new = min(options)
    k = gn[pos]
    out[k].new = new
    out[k].capped = (
        f"narrowed so that two decompositions of the {'/'.join(gn)} rotation cannot both fit "
        f"(margin {m:g} deg)"
    )

__all__ = [
    "DECOMPOSITION_MARGIN_DEG",
    "ELBOW_LOWEST_DEG",
    "LIMIT_MARGIN_DEG",
    "MAX_RANGE_DEG",
    "DecompositionChoice",
    "LimitChange",
    "alternative_decomposition",
    "continuous_decomposition",
    "orthogonal_groups",
    "widen_limits",
]
