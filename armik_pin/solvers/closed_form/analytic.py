"""The closed-form estimator of Mihelj & Munih, for any S-R-S URDF arm.

Method (every formula derived again from the model; see
``shared/reference/NOTES.md`` for the paper's misprints):

1. **Elbow height** from the two accelerometers. For a sensor on the
   shoulder-elbow line at distance ``r`` from a fixed shoulder, the specific
   force along its axis (unit elbow → shoulder) is
   ``f = g (up·axis) + r |omega_perp|²`` exactly, and ``up·axis = -h / l_u``
   with ``h`` the elbow height above the shoulder along ``arm.up``. Two
   sensors cancel the centripetal term:
   ``G = (r_b f_a - r_a f_b) / (r_b - r_a) = -g h / l_u``, so
   ``h = -l_u G / g`` (:func:`elbow_height`). Independent reading noise
   ``sigma`` on both sensors gives ``sigma_G = k sigma`` with
   ``k = sqrt(r_a² + r_b²) / |r_b - r_a|`` (:func:`height_noise_gain`).
2. **Elbow on the swivel circle** (:mod:`armik_pin.solvers.closed_form.swivel`): two
   candidates at that height (mirror images about the vertical plane through
   the shoulder-wrist line). The branch is chosen by continuity — the
   candidate nearest the elbow extrapolated (quadratically, in sample index)
   from the last three chosen elbows, so passes through the top or bottom of
   the circle, where the candidates meet, are followed — else by the hint
   ``initial`` (the candidate whose full solution has the smaller limit
   violation, then is nearest the hint), else the same with the limits'
   centre as hint. Sampling is assumed uniform; missing samples count as
   steps of the extrapolation (up to :data:`HISTORY_SPAN` samples back).
3. **Seven angles** in the product-of-exponentials form of the URDF,
   ``R(q) = Rot(b1, q1) ... Rot(b7, q7) R(0)`` with ``b_i`` the joint axes
   at ``q = 0`` in the base frame: the elbow angle from the law of cosines
   on ``|w - s|`` (two bends ``±``), the shoulder rotation ``S`` as the
   rotation taking the ``q = 0`` triad (shoulder→wrist, shoulder-wrist
   line→elbow) onto the measured one, ``q1..q3`` from ``S`` and
   ``q5..q7`` from ``Rot(b4, -q4) S^T R_hand R_hand(0)^T`` by a general
   three-axis decomposition for arbitrary unit axes (two solutions each).

Choices among the discrete solutions (elbow bend, each Euler pair, the 2π
representative): each angle is wrapped into its joint's limit range (the
representative nearest the range); among solutions, the one with the
smaller limit violation wins; on a tie (e.g. both inside the limits) the one
nearest the reference — the previous estimates extrapolated to this sample
(quadratically from three consecutive ones, linearly from two, see
:func:`_sequence_reference`: where the two solutions of a non-orthogonal
three-axis group meet, only the motion's continuation tells them apart),
else the previous estimate, else ``initial``, else the limits' centre.

Statuses (first that applies): ``missing`` (non-finite or implausible
input, see :func:`plausible_sample`: NaN out, the state is kept so the
next valid sample continues), ``reach_clamped`` (wrist
out of the elbow's reach: clamped along the shoulder-wrist line; or, on an
arm with non-orthogonal shoulder or wrist axes, the hand's rotation out of
the reach of a three-axis group for the chosen elbow, see :func:`_euler`:
the nearest reachable middle angle is used),
``swivel_unobservable`` (half vertical range of the circle below
``swivel_tolerance``: shoulder-wrist line near vertical or arm straight —
the previous elbow direction is carried over to the new circle),
``height_clamped`` (measured height outside the circle's vertical range:
the nearest point, top or bottom, is used), ``euler_singular`` (first and
third axis of a three-axis group aligned within ``singular_tolerance``: the
free first angle keeps its value of the previous estimate, else of the
hint). ``Estimate.extra`` has every flag as a bit of ``"flags"`` (1 reach,
2 swivel unobservable, 4 height, 8 shoulder singular, 16 distal singular,
32 missing, 64 rotation out of reach).
Among the discrete solutions, one that meets the hand rotation wins over one
that cannot (the missed angle counts as a limit violation).

The batch :func:`estimate` is vectorised with numpy over samples (blocks
of ``chunk_size``); the few samples whose result depends on the previous one
in a way the vectorised pass cannot know (the candidates nearly meeting, a
held swivel, a limit tie, a singularity) are redone one by one with the same
scalar kernel that :class:`AnalyticEstimator` uses, so batch and streaming
agree to rounding (same operations in the same order).

Per-sample estimation: ``estimate(arm, recording, initial=Q)`` with ``Q`` of
shape (N, 7) (or ``independent=True``) treats every sample on its own with
its own hint. One sample has two exact solutions (the two candidates); the
hint decides, so near the top or bottom of the circle a hint far from the
truth can select the mirror solution (exact for the measurements as well).
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ...result import Estimate
from ...exceptions import InputError, SensorGeometryError, SensorGeometryWarning
from ...io.recording import Recording
from .swivel import (
    SCALAR,
    SWIVEL_TOLERANCE,
    VECTOR,
    Geometry,
    SwivelCircle,
    as_points,
    candidates_kernel,
    circle_kernel,
    elbow_candidates,
    geometry,
    swivel_circle,
    transport_kernel,
)

__all__ = [
    "AnalyticEstimator",
    "SwivelCircle",
    "angles_from_elbow",
    "angles_from_swivel",
    "elbow_candidates",
    "elbow_height",
    "estimate",
    "elbow_bend",
    "height_noise_gain",
    "shoulder_rotation_for",
    "solve_swivel_sample",
    "swivel_circle",
    "wrist_from_hand",
]

#: Default of ``singular_tolerance``: sine of the angle between the first and
#: third axis of a three-axis group below which the group is singular.
SINGULAR_TOLERANCE = 1e-6

#: Limit violations [rad] closer than this count as equal (a tie).
TIE_TOLERANCE = 1e-9

#: A rotation whose ``cos(q2 - gamma)`` of a non-orthogonal three-axis group
#: (see :func:`_euler`) is outside ±1 by more than this is out of the group's
#: reach (rounding of an exact rotation stays below 1e-15; at the limit of
#: this tolerance the rotation is missed by at most ``sqrt(2e-12)`` ≈ 1.4e-6
#: rad, at a group's singularity, else by about 1e-12 rad).
REACH_TOLERANCE = 1e-12
_REACH_COS = 1.0 + REACH_TOLERANCE

#: The warning threshold on :func:`height_noise_gain`.
NOISE_GAIN_WARNING = 5.0

#: The two sensors count as at the same distance below this [m].
SAME_DISTANCE = 1e-6

_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI
_PI = math.pi

# Flag bits of Estimate.extra["flags"].
FLAG_REACH = 1
FLAG_UNOBSERVABLE = 2
FLAG_HEIGHT = 4
FLAG_SHOULDER_SINGULAR = 8
FLAG_DISTAL_SINGULAR = 16
FLAG_MISSING = 32
FLAG_ROTATION = 64


# --------------------------------------------------------------- elbow height
def height_noise_gain(arm) -> float:
    """Noise amplification of the elbow-height gravity term.

    With independent noise ``sigma`` on each sensor's axial reading, the
    gravity term ``G`` has noise ``k sigma``, ``k = sqrt(r_a² + r_b²) /
    |r_b - r_a|`` (exact propagation of the linear combination).

    Raises:
        SensorGeometryError: Both sensors at the same distance from the shoulder.
    """
    ra, rb = (float(s.distance) for s in arm.accelerometers)
    if abs(rb - ra) < SAME_DISTANCE:
        names = [s.name for s in arm.accelerometers]
        raise SensorGeometryError(
            f"accelerometers {names} are both {ra:.6f} m from the shoulder along the upper arm; the "
            f"centripetal term cannot be cancelled (place them at different distances)"
        )
    return math.hypot(ra, rb) / abs(rb - ra)


def _height_coefficients(arm) -> tuple[tuple[float, ...], tuple[float, ...]]:
    gain = height_noise_gain(arm)
    if gain > NOISE_GAIN_WARNING:
        ra, rb = (float(s.distance) for s in arm.accelerometers)
        warnings.warn(
            SensorGeometryWarning(
                f"accelerometers at {ra:.4f} m and {rb:.4f} m from the shoulder amplify reading noise "
                f"{gain:.1f}x in the elbow height (more than {NOISE_GAIN_WARNING:g}x); move them apart"
            ),
            stacklevel=3,
        )
    sa, sb = arm.accelerometers
    ra, rb = float(sa.distance), float(sb.distance)
    k = float(arm.upper_arm_length) / (float(np.linalg.norm(arm.gravity)) * (rb - ra))
    ca = tuple(float(x) for x in -k * rb * np.asarray(sa.axis, dtype=float))
    cb = tuple(float(x) for x in k * ra * np.asarray(sb.axis, dtype=float))
    return ca, cb


def elbow_height(arm, acc_a: npt.ArrayLike, acc_b: npt.ArrayLike) -> np.ndarray:
    """Elbow height above the shoulder centre along ``arm.up`` from two accelerometers.

    Args:
        arm: The arm model.
        acc_a: Specific force of accelerometer A in its frame [m/s²], shape (N, 3).
        acc_b: Specific force of accelerometer B in its frame [m/s²], shape (N, 3).

    Returns:
        Heights [m], shape (N,) (negative: elbow below the shoulder; NaN where
        an input is NaN).

    Raises:
        SensorGeometryError: The sensors are at the same distance from the shoulder.

    Warns:
        SensorGeometryWarning: Their placement amplifies noise more than 5x
            (see :func:`height_noise_gain`).
    """
    fa = as_points(acc_a, "acc_a")
    fb = as_points(acc_b, "acc_b")
    if fa.shape != fb.shape:
        raise InputError(f"acc_a has shape {fa.shape}, acc_b {fb.shape}")
    ca, cb = _height_coefficients(arm)
    return fa @ np.array(ca) + fb @ np.array(cb)


def wrist_from_hand(arm, hand_position: npt.ArrayLike, hand_rotation: npt.ArrayLike) -> np.ndarray:
    """Wrist centre from the measured hand pose.

    Args:
        arm: The arm model.
        hand_position: Hand-frame origin in the base frame [m], shape (N, 3).
        hand_rotation: Rotation base ← hand, shape (N, 3, 3).

    Returns:
        Wrist centres in the base frame [m], shape (N, 3).
    """
    p = as_points(hand_position, "hand_position")
    r = _as_rotations(hand_rotation, p.shape[0])
    return p + r @ np.asarray(arm.wrist_in_hand, dtype=float)


def _as_rotations(r: npt.ArrayLike, n: int) -> np.ndarray:
    a = np.asarray(r, dtype=float)
    if a.ndim == 2:
        a = a[None]
    if a.shape != (n, 3, 3):
        raise InputError(f"hand_rotation must have shape ({n}, 3, 3) (base <- hand), got {np.shape(r)}")
    return a


# ----------------------------------------------------------------- the kernels
def _into(xp, x, c0):
    """``x`` plus a multiple of 2π, in ``[c0, c0 + 2π)`` (to rounding) [rad]."""
    return x - _TWO_PI * xp.floor((x - c0) * _INV_TWO_PI)


def _wrap(xp, x, lo, hi, wide, ref):
    """Representative of angle ``x`` in the joint range and its limit violation [rad].

    For a range narrower than 2π: the representative nearest the range (the
    cut is the middle of the excluded arc, ``centre ± π``); for a wider one:
    the representative nearest ``ref`` inside the range.
    """
    mid = 0.5 * (lo + hi)
    if wide:
        r = _into(xp, x, ref - _PI)
        r = xp.where(r > hi, r - _TWO_PI, r)
        r = xp.where(r < lo, r + _TWO_PI, r)
    else:
        c0 = mid - _PI
        r = x - _TWO_PI * xp.floor((x - c0) * _INV_TWO_PI)
    v = xp.abs(r - mid) - 0.5 * (hi - lo)
    return r, (v if v > 0.0 else 0.0) if not xp.vector else xp.maximum(v, 0.0)


def _sqdist(xp, a, ref):
    d = _into(xp, a, ref - _PI) - ref
    return d * d


def _euler(xp, E, ux, uy, uz, xx, xy, xz):
    """Both solutions of ``R = Rot(a1,q1) Rot(a2,q2) Rot(a3,q3)`` from ``u = R a3``, ``x = R^T a1``.

    ``q2 = gamma ± delta`` from ``a1·u``; then ``Rot(a1, q1) v = u`` with
    ``v = Rot(a2, q2) a3`` and ``Rot(a3, q3) x = y`` with ``y = Rot(a2, -q2) a1``,
    each angle from the parts perpendicular to its axis (accurate near the
    singularity; ``a1·v = a1·u`` and ``a3·y = a3·x``). ``v`` and ``y`` are
    linear in ``(cos q2, sin q2, 1)``, so the four dot products the two
    ``atan2`` need are formed once for both branches.

    With non-orthogonal axes not every rotation is reachable: ``a1·Rot(a2, q2) a3``
    only spans ``[K - r, K + r]``. Where ``a1·u`` is outside that band (by more
    than :data:`REACH_TOLERANCE` in ``cos(q2 - gamma)``), ``q2`` is the band's
    edge (``cos(q2 - gamma)`` clipped to ±1) and the rotation is missed by the
    angle between ``u`` and the cone of reachable ``R a3`` about ``a1``.

    Returns:
        ((q1, q2, q3) for ``q2 = gamma + delta``, the same for ``gamma - delta``,
        ``|a1 × u|`` (0 at the singularity, where only q1 ± q3 is defined),
        the missed angle [rad] (0 where the rotation is reachable)).
    """
    a1x, a1y, a1z = E.a1
    a3x, a3y, a3z = E.a3
    au = a1x * ux + a1y * uy + a1z * uz
    cx, cy, cz = a1y * uz - a1z * uy, a1z * ux - a1x * uz, a1x * uy - a1y * ux
    sing = xp.sqrt(cx * cx + cy * cy + cz * cz)
    if E.orthogonal:
        cd, sd = au, sing
        miss = 0.0
    else:
        cr = (au - E.k) / E.r
        cd = xp.clip(cr, -1.0, 1.0)
        sd = xp.sqrt(xp.maximum(1.0 - cd * cd, 0.0))
        if xp.vector or not -_REACH_COS <= cr <= _REACH_COS:
            # angle of u from the nearest reachable a1·(R a3) = b = K ± r (cos b, sin b of the
            # cone's half angle; cos, sin of u's are a1·u and |a1 × u|)
            b = E.k + E.r * cd
            sb = xp.sqrt(xp.maximum(1.0 - b * b, 0.0))
            miss = xp.abs(xp.atan2(sing * b - au * sb, au * b + sing * sb))
            if xp.vector:
                miss = xp.where(xp.abs(cr) > _REACH_COS, miss, 0.0)
        else:
            miss = 0.0
    delta = xp.atan2(sd, cd)
    ax_ = a3x * xx + a3y * xy + a3z * xz
    # perpendicular parts of u (to a1) and x (to a3)
    upx, upy, upz = ux - au * a1x, uy - au * a1y, uz - au * a1z
    xpx, xpy, xpz = xx - ax_ * a3x, xy - ax_ * a3y, xz - ax_ * a3z
    # g = u_perp × a1, h = a3 × x_perp: q1 = atan2(v_perp·g, v_perp·u_perp), q3 = atan2(y_perp·h, y_perp·x_perp)
    gx, gy, gz = upy * a1z - upz * a1y, upz * a1x - upx * a1z, upx * a1y - upy * a1x
    hx, hy, hz = a3y * xpz - a3z * xpy, a3z * xpx - a3x * xpz, a3x * xpy - a3y * xpx
    # v_perp = A c2 + B s2 + C, y_perp = D c2 + F s2 + H
    (acx, acy, acz), (bsx, bsy, bsz), (p3x, p3y, p3z) = E.v_c, E.v_s, E.p3
    (dcx, dcy, dcz), (fsx, fsy, fsz), (p1x, p1y, p1z) = E.y_c, E.y_s, E.p1
    c0x, c0y, c0z = p3x - au * a1x, p3y - au * a1y, p3z - au * a1z
    h0x, h0y, h0z = p1x - ax_ * a3x, p1y - ax_ * a3y, p1z - ax_ * a3z
    n1c = acx * gx + acy * gy + acz * gz
    n1s = bsx * gx + bsy * gy + bsz * gz
    n10 = c0x * gx + c0y * gy + c0z * gz
    d1c = acx * upx + acy * upy + acz * upz
    d1s = bsx * upx + bsy * upy + bsz * upz
    d10 = c0x * upx + c0y * upy + c0z * upz
    n3c = dcx * hx + dcy * hy + dcz * hz
    n3s = fsx * hx + fsy * hy + fsz * hz
    n30 = h0x * hx + h0y * hy + h0z * hz
    d3c = dcx * xpx + dcy * xpy + dcz * xpz
    d3s = fsx * xpx + fsy * xpy + fsz * xpz
    d30 = h0x * xpx + h0y * xpy + h0z * xpz
    k1, k2 = E.cg * cd, E.sg * sd
    k3, k4 = E.sg * cd, E.cg * sd
    atan2, gamma = xp.atan2, E.gamma
    # q2 = gamma + delta (the sign ±1 of the formula written out)
    c2, s2 = k1 - k2, k3 + k4
    q1 = atan2(n1c * c2 + n1s * s2 + n10, d1c * c2 + d1s * s2 + d10)
    q3 = atan2(n3c * c2 + n3s * s2 + n30, d3c * c2 + d3s * s2 + d30)
    first = (q1, gamma + delta, q3)
    if E.orthogonal:
        # a1 ⟂ a2 ⟂ a3: Rot(a1, π) Rot(a3, π) = Rot(a2, 2 gamma), so the second
        # solution is (q1 + π, 2 gamma - q2, q3 + π)
        return first, (q1 + _PI, gamma - delta, q3 + _PI), sing, miss
    # q2 = gamma - delta
    c2, s2 = k1 + k2, k3 - k4
    q1 = atan2(n1c * c2 + n1s * s2 + n10, d1c * c2 + d1s * s2 + d10)
    q3 = atan2(n3c * c2 + n3s * s2 + n30, d3c * c2 + d3s * s2 + d30)
    return first, (q1, gamma - delta, q3), sing, miss


def _rodrigues(ax, v, c, s):
    """``Rot(ax, theta) v`` for unit ``ax`` with ``cos theta = c``, ``sin theta = s`` (scalars)."""
    kx, ky, kz = ax
    vx, vy, vz = v
    d = (kx * vx + ky * vy + kz * vz) * (1.0 - c)
    return (
        vx * c + (ky * vz - kz * vy) * s + kx * d,
        vy * c + (kz * vx - kx * vz) * s + ky * d,
        vz * c + (kx * vy - ky * vx) * s + kz * d,
    )


def _subproblem(ax, x, y):
    """Angle of the rotation about unit ``ax`` taking ``x`` to ``y`` (scalars)."""
    kx, ky, kz = ax
    cx, cy, cz = x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]
    kxv = kx * x[0] + ky * x[1] + kz * x[2]
    kyv = kx * y[0] + ky * y[1] + kz * y[2]
    return math.atan2(kx * cx + ky * cy + kz * cz, x[0] * y[0] + x[1] * y[1] + x[2] * y[2] - kxv * kyv)


def _singular_third(E, q1, q2, target_p):
    """At a singularity, q3 given q1 and q2 from ``R p3`` (scalars): ``Rot(a3,q3) p3 = Rot(a2,-q2) Rot(a1,-q1) R p3``."""
    y = _rodrigues(E.a1, target_p, math.cos(q1), -math.sin(q1))
    y = _rodrigues(E.a2, y, math.cos(q2), -math.sin(q2))
    return _subproblem(E.a3, E.perp3, y)


def _pick(xp, qa, va, da, qb, vb, db):
    """Choose between two solutions by limit violation, then by distance to the reference."""
    tie = xp.abs(va - vb) <= TIE_TOLERANCE
    if not xp.vector:
        take_b = (db < da) if tie else (vb < va)
        return (qb, vb, db, tie) if take_b else (qa, va, da, tie)
    take_b = xp.where(tie, db < da, vb < va)
    q = tuple(xp.where(take_b, b, a) for a, b in zip(qa, qb))
    return q, xp.where(take_b, vb, va), xp.where(take_b, db, da), tie


_WRAP_GROUPS = "_analytic_wrap_groups"


def _wrap_groups(G: Geometry) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The wrapping constants (cut ``c0``, middle, half width; see :func:`_wrap`) of joints 1-3 and 5-7.

    Computed once per :class:`Geometry` (kept on it).
    """
    w = G.__dict__.get(_WRAP_GROUPS)
    if w is None:
        w = tuple(
            tuple(G.wrap_c0[k] for k in r) + tuple(G.wrap_mid[k] for k in r) + tuple(G.wrap_half[k] for k in r)
            for r in (range(0, 3), range(4, 7))
        )
        G.__dict__[_WRAP_GROUPS] = w
    return w


def _sqdist3_scalar(off: int, r, ref) -> float:
    """:func:`_sqdist` summed over joints ``off..off+2`` (scalars).

    ``floor(k)`` is 0 for ``0 <= k < 1`` (then ``r - 2π·0 = r`` exactly): skipped.
    """
    floor, tp, itp = math.floor, _TWO_PI, _INV_TWO_PI
    f0, f1, f2 = ref[off], ref[off + 1], ref[off + 2]
    r0, r1, r2 = r
    k = (r0 - (f0 - _PI)) * itp
    d0 = (r0 if 0.0 <= k < 1.0 else r0 - tp * floor(k)) - f0
    k = (r1 - (f1 - _PI)) * itp
    d1 = (r1 if 0.0 <= k < 1.0 else r1 - tp * floor(k)) - f1
    k = (r2 - (f2 - _PI)) * itp
    d2 = (r2 if 0.0 <= k < 1.0 else r2 - tp * floor(k)) - f2
    return (d0 * d0 + d1 * d1) + d2 * d2


def _pick_scalar(group, off: int, a, b, ref, need_dist: bool):
    """:func:`_wrap` and :func:`_pick` of the two Euler solutions ``a``, ``b`` of joints ``off..off+2`` (scalars).

    For joint ranges narrower than 2π; ``group`` are their constants (see
    :func:`_wrap_groups`). The distances to ``ref`` are formed only where the
    choice (a tie) or the caller (``need_dist``, the chosen one) needs them;
    without ``need_dist`` they are 0 (as in :func:`_solve_bend`). ``floor(k)``
    is 0 for ``0 <= k < 1`` (then ``x - 2π·0 = x`` exactly): skipped.
    """
    c0, c1, c2, m0, m1, m2, h0, h1, h2 = group
    floor, tp, itp = math.floor, _TWO_PI, _INV_TWO_PI
    x0, x1, x2 = a
    k = (x0 - c0) * itp
    r0 = x0 if 0.0 <= k < 1.0 else x0 - tp * floor(k)
    k = (x1 - c1) * itp
    r1 = x1 if 0.0 <= k < 1.0 else x1 - tp * floor(k)
    k = (x2 - c2) * itp
    r2 = x2 if 0.0 <= k < 1.0 else x2 - tp * floor(k)
    v0 = abs(r0 - m0) - h0
    v1 = abs(r1 - m1) - h1
    v2 = abs(r2 - m2) - h2
    va = ((v0 if v0 > 0.0 else 0.0) + (v1 if v1 > 0.0 else 0.0)) + (v2 if v2 > 0.0 else 0.0)
    x0, x1, x2 = b
    k = (x0 - c0) * itp
    s0 = x0 if 0.0 <= k < 1.0 else x0 - tp * floor(k)
    k = (x1 - c1) * itp
    s1 = x1 if 0.0 <= k < 1.0 else x1 - tp * floor(k)
    k = (x2 - c2) * itp
    s2 = x2 if 0.0 <= k < 1.0 else x2 - tp * floor(k)
    v0 = abs(s0 - m0) - h0
    v1 = abs(s1 - m1) - h1
    v2 = abs(s2 - m2) - h2
    vb = ((v0 if v0 > 0.0 else 0.0) + (v1 if v1 > 0.0 else 0.0)) + (v2 if v2 > 0.0 else 0.0)
    ra, rb = (r0, r1, r2), (s0, s1, s2)
    tie = abs(va - vb) <= TIE_TOLERANCE
    if not need_dist:
        return (ra, va, 0.0, tie) if (tie or not vb < va) else (rb, vb, 0.0, tie)
    if tie:
        da = _sqdist3_scalar(off, ra, ref)
        db = _sqdist3_scalar(off, rb, ref)
        return (rb, vb, db, tie) if db < da else (ra, va, da, tie)
    if vb < va:
        return rb, vb, _sqdist3_scalar(off, rb, ref), tie
    return ra, va, _sqdist3_scalar(off, ra, ref), tie


def _local_triad(xp, G: Geometry, c4, s4m, sigma):
    """The shoulder-wrist triad at ``q = 0`` for an elbow angle, in the elbow basis.

    Returns:
        (s4, yh, zh, n0, m0, k0): the signed sine of the in-plane forearm
        angle, two constants of the triad, and its columns: ``n0`` along
        shoulder → wrist, ``m0`` towards the elbow, ``k0 = n0 × m0``.
    """
    lu, rf = G.l_u, G.r_f
    s4 = sigma * s4m
    px = lu + rf * c4
    py = rf * s4
    if G.planar:
        qq = rf * s4m
        yh, zh = sigma, 0.0
    else:
        qq = xp.sqrt(py * py + G.a * G.a)
        yh, zh = py / qq, G.a / qq
    dinv = 1.0 / xp.sqrt(px * px + qq * qq)
    # Local triad in the elbow basis (columns of L): n0, m0, k0 = (0, zh, -yh).
    n0 = (px * dinv, qq * yh * dinv, qq * zh * dinv)
    m0 = (qq * dinv, -px * yh * dinv, -px * zh * dinv)
    k0 = (0.0, zh, -yh)
    return s4, yh, zh, n0, m0, k0


def shoulder_rotation_for(xp, G: Geometry, n, m, c4, s4m, sigma):
    """The upper arm's rotation (from ``q = 0``, base frame) for a wrist direction, elbow direction and bend.

    ``S = W Lᵀ Eᵀ`` with ``W = [n, m, n × m]`` (measured), ``L`` the same
    triad at ``q = 0`` in the elbow basis (:func:`_local_triad`) and ``E``
    the elbow basis: the rotation the closed form decomposes into the three
    shoulder angles, without decomposing it.

    Args:
        xp: Backend.
        G: The arm's constants.
        n: Unit shoulder → wrist direction (components).
        m: Unit elbow direction from the circle's centre, perpendicular to ``n``.
        c4, s4m: Cosine and |sine| of the in-plane forearm angle (``circle_kernel``'s ``c4``, ``s4``).
        sigma: Elbow bend, ±1.

    Returns:
        9 components, row-major.
    """
    _, _, _, n0, m0, k0 = _local_triad(xp, G, c4, s4m, sigma)
    nx, ny, nz = n
    mx, my, mz = m
    k = (ny * mz - nz * my, nz * mx - nx * mz, nx * my - ny * mx)
    w = (n, m, k)
    mm = [[w[0][i] * n0[j] + w[1][i] * m0[j] + w[2][i] * k0[j] for j in range(3)] for i in range(3)]
    e = G.basis_rows
    return tuple(mm[i][0] * e[j][0] + mm[i][1] * e[j][1] + mm[i][2] * e[j][2] for i in range(3) for j in range(3))


def elbow_bend(xp, G: Geometry, c4, s4m, ref4):
    """The elbow bend (±1) the closed form picks: the smaller limit violation of the elbow angle, then nearer ``ref4``."""
    vp = _q4_violation(xp, G, c4, s4m, 1.0, ref4)
    vm = _q4_violation(xp, G, c4, s4m, -1.0, ref4)
    qp = xp.atan2(s4m, c4) - G.phi0
    qm = xp.atan2(-s4m, c4) - G.phi0
    tie = xp.abs(vp - vm) <= TIE_TOLERANCE
    nearer = xp.where(xp.abs(qp - ref4) <= xp.abs(qm - ref4), 1.0, -1.0)
    return xp.where(tie, nearer, xp.where(vp < vm, 1.0, -1.0))


def _solve_bend(xp, G: Geometry, n, m, c4, s4m, sigma, rot, ref, sing_tol, need_dist=True, hold=None):
    """All seven angles for one elbow direction ``m`` and one elbow bend ``sigma`` (±1).

    ``hold`` (7 floats [rad], default ``ref``): the free first angle of a
    singular group keeps its value from it (scalars).

    Returns:
        (q (7-tuple), violation, squared distance to ``ref``, tie, shoulder
        singular, distal singular, missed rotation). The violation [rad] is
        the angles' distance outside their limits plus the rotation that a
        non-orthogonal group cannot reach (:func:`_euler`, the last output:
        0 where the hand rotation is met), so an exact solution wins over an
        inexact one.
    """
    lo, hi, wide = G.lower, G.upper, G.wide
    s4, yh, zh, n0, m0, k0 = _local_triad(xp, G, c4, s4m, sigma)
    nx, ny, nz = n
    mx, my, mz = m
    kx, ky, kz = ny * mz - nz * my, nz * mx - nx * mz, nx * my - ny * mx
    planar = G.planar
    n00, n01, n02 = n0
    m00, m01, m02 = m0
    # L^T v and L c (elbow basis) are written out below; the planar elbow has
    # n0_z = m0_z = 0 and k0 = (0, 0, -sigma).
    # --- shoulder: S = W L^T E^T; u = S b3, x = S^T b1
    w0, w1, w2 = G.b_basis[2]
    if planar:
        l1, l2, l3 = n00 * w0 + n01 * w1, m00 * w0 + m01 * w1, -yh * w2
    else:
        l1, l2, l3 = n00 * w0 + n01 * w1 + n02 * w2, m00 * w0 + m01 * w1 + m02 * w2, zh * w1 - yh * w2
    ux, uy, uz = l1 * nx + l2 * mx + l3 * kx, l1 * ny + l2 * my + l3 * ky, l1 * nz + l2 * mz + l3 * kz
    b1x, b1y, b1z = G.b[0]
    c1, c2, c3 = nx * b1x + ny * b1y + nz * b1z, mx * b1x + my * b1y + mz * b1z, kx * b1x + ky * b1y + kz * b1z
    if planar:
        v0, v1, v2 = n00 * c1 + m00 * c2, n01 * c1 + m01 * c2, -yh * c3
    else:
        v0, v1, v2 = n00 * c1 + m00 * c2, n01 * c1 + m01 * c2 + zh * c3, n02 * c1 + m02 * c2 - yh * c3
    e0, e1, e2 = G.basis_rows
    xx = e0[0] * v0 + e0[1] * v1 + e0[2] * v2
    xy = e1[0] * v0 + e1[1] * v1 + e1[2] * v2
    xz = e2[0] * v0 + e2[1] * v1 + e2[2] * v2
    sa, sb, ssing, smiss = _euler(xp, G.shoulder_euler, ux, uy, uz, xx, xy, xz)
    # --- elbow
    q4raw = xp.atan2(s4, c4) - G.phi0
    cphi, sphi = math.cos(G.phi0), math.sin(G.phi0)
    cq4 = c4 * cphi + s4 * sphi
    sq4 = s4 * cphi - c4 * sphi
    # --- distal, in the elbow basis: Wr' = Rz(-q4) L W^T R_H R_H0^T E
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    h0, h1, h2 = G.h7
    zx = r00 * h0 + r01 * h1 + r02 * h2
    zy = r10 * h0 + r11 * h1 + r12 * h2
    zz = r20 * h0 + r21 * h1 + r22 * h2
    c1, c2, c3 = nx * zx + ny * zy + nz * zz, mx * zx + my * zy + mz * zz, kx * zx + ky * zy + kz * zz
    if planar:
        t0, t1, t2 = n00 * c1 + m00 * c2, n01 * c1 + m01 * c2, -yh * c3
    else:
        t0, t1, t2 = n00 * c1 + m00 * c2, n01 * c1 + m01 * c2 + zh * c3, n02 * c1 + m02 * c2 - yh * c3
    dux, duy, duz = t0 * cq4 + t1 * sq4, -t0 * sq4 + t1 * cq4, t2
    b5 = G.b_basis[4]
    w0, w1, w2 = b5[0] * cq4 - b5[1] * sq4, b5[0] * sq4 + b5[1] * cq4, b5[2]
    if planar:
        g1, g2, g3 = n00 * w0 + n01 * w1, m00 * w0 + m01 * w1, -yh * w2
    else:
        g1, g2, g3 = n00 * w0 + n01 * w1 + n02 * w2, m00 * w0 + m01 * w1 + m02 * w2, zh * w1 - yh * w2
    wx, wy, wz = g1 * nx + g2 * mx + g3 * kx, g1 * ny + g2 * my + g3 * ky, g1 * nz + g2 * mz + g3 * kz
    hx = r00 * wx + r10 * wy + r20 * wz
    hy = r01 * wx + r11 * wy + r21 * wz
    hz = r02 * wx + r12 * wy + r22 * wz
    f0, f1, f2 = G.basis_from_hand0
    dxx = f0[0] * hx + f0[1] * hy + f0[2] * hz
    dxy = f1[0] * hx + f1[1] * hy + f1[2] * hz
    dxz = f2[0] * hx + f2[1] * hy + f2[2] * hz
    da, db, dsing, dmiss = _euler(xp, G.distal_euler, dux, duy, duz, dxx, dxy, dxz)
    s_sing = ssing < sing_tol
    d_sing = dsing < sing_tol
    if not xp.vector and (s_sing or d_sing):
        # Singular group: the free first angle keeps its reference value (scalars only;
        # the batch redoes these samples here).
        if s_sing:
            p = G.shoulder_euler.perp3
            pb = G.basis_rows
            pp = (
                pb[0][0] * p[0] + pb[1][0] * p[1] + pb[2][0] * p[2],
                pb[0][1] * p[0] + pb[1][1] * p[1] + pb[2][1] * p[2],
                pb[0][2] * p[0] + pb[1][2] * p[1] + pb[2][2] * p[2],
            )
            c1 = n0[0] * pp[0] + n0[1] * pp[1] + n0[2] * pp[2]
            c2 = m0[0] * pp[0] + m0[1] * pp[1] + m0[2] * pp[2]
            c3 = k0[1] * pp[1] + k0[2] * pp[2]
            sp = (c1 * nx + c2 * mx + c3 * kx, c1 * ny + c2 * my + c3 * ky, c1 * nz + c2 * mz + c3 * kz)
            q1 = (ref if hold is None else hold)[0]
            sa = sb = (q1, sa[1], _singular_third(G.shoulder_euler, q1, sa[1], sp))
        if d_sing:
            p = G.distal_euler.perp3
            # Wr' p = Rz(-q4) L W^T R_H (R_H0^T E p)
            ep = (
                e0[0] * p[0] + e0[1] * p[1] + e0[2] * p[2],
                e1[0] * p[0] + e1[1] * p[1] + e1[2] * p[2],
                e2[0] * p[0] + e2[1] * p[1] + e2[2] * p[2],
            )
            rh = G.r_h0
            hp = (
                rh[0][0] * ep[0] + rh[1][0] * ep[1] + rh[2][0] * ep[2],
                rh[0][1] * ep[0] + rh[1][1] * ep[1] + rh[2][1] * ep[2],
                rh[0][2] * ep[0] + rh[1][2] * ep[1] + rh[2][2] * ep[2],
            )
            px_ = r00 * hp[0] + r01 * hp[1] + r02 * hp[2]
            py_ = r10 * hp[0] + r11 * hp[1] + r12 * hp[2]
            pz_ = r20 * hp[0] + r21 * hp[1] + r22 * hp[2]
            y1, y2, y3 = nx * px_ + ny * py_ + nz * pz_, mx * px_ + my * py_ + mz * pz_, kx * px_ + ky * py_ + kz * pz_
            u0_ = n0[0] * y1 + m0[0] * y2
            u1_ = n0[1] * y1 + m0[1] * y2 + k0[1] * y3
            u2_ = n0[2] * y1 + m0[2] * y2 + k0[2] * y3
            wp = (u0_ * cq4 + u1_ * sq4, -u0_ * sq4 + u1_ * cq4, u2_)
            q5 = (ref if hold is None else hold)[4]
            da = db = (q5, da[1], _singular_third(G.distal_euler, q5, da[1], wp))
    # --- wrap every candidate angle into its range and pick the pairs
    if not xp.vector and not G.any_wide:
        # the same arithmetic as _wrap, _sqdist and _pick, inlined for the streaming step
        g_s, g_d = _wrap_groups(G)
        qs, vs, ds, tie_s = _pick_scalar(g_s, 0, sa, sb, ref, need_dist)
        qd, vd, dd, tie_d = _pick_scalar(g_d, 4, da, db, ref, need_dist)
        k = (q4raw - G.wrap_c0[3]) * _INV_TWO_PI
        q4 = q4raw if 0.0 <= k < 1.0 else q4raw - _TWO_PI * math.floor(k)  # floor(k) = 0 skipped
        v4 = abs(q4 - G.wrap_mid[3]) - G.wrap_half[3]
        if not v4 > 0.0:
            v4 = 0.0
        if need_dist:
            r3 = ref[3]
            d4 = q4 - _TWO_PI * math.floor((q4 - (r3 - _PI)) * _INV_TWO_PI) - r3
            d4 = d4 * d4
        else:
            d4 = 0.0
    else:
        sols = []
        for off, pair in ((0, (sa, sb)), (4, (da, db))):
            for cand in pair:
                reps, viol, dist = [], 0.0, 0.0
                for j in range(3):
                    r, v = _wrap(xp, cand[j], lo[off + j], hi[off + j], wide[off + j], ref[off + j])
                    reps.append(r)
                    viol = viol + v
                    if need_dist:
                        dist = dist + _sqdist(xp, r, ref[off + j])
                sols.append((reps, viol, dist))
        qs, vs, ds, tie_s = _pick(xp, *sols[0], *sols[1])
        qd, vd, dd, tie_d = _pick(xp, *sols[2], *sols[3])
        q4, v4 = _wrap(xp, q4raw, lo[3], hi[3], wide[3], ref[3])
        d4 = _sqdist(xp, q4, ref[3]) if need_dist else 0.0
    q = (qs[0], qs[1], qs[2], q4, qd[0], qd[1], qd[2])
    tie = xp.logic_or(xp.logic_or(tie_s, tie_d), xp.logic_or(s_sing, d_sing))
    if G.any_wide:
        tie = xp.logic_or(tie, True)
    miss = smiss + dmiss
    return q, vs + v4 + vd + miss, ds + d4 + dd, tie, s_sing, d_sing, miss


def _q4_violation(xp, G: Geometry, c4, s4m, sigma, ref3):
    r, v = _wrap(xp, xp.atan2(sigma * s4m, c4) - G.phi0, G.lower[3], G.upper[3], G.wide[3], ref3)
    return v


def _solve_scalar(G: Geometry, n, m, c4, s4m, rot, ref, sing_tol, need_dist=True, hold=None):
    """Both elbow bends when needed; the better one (scalars).

    With ``need_dist=False`` the distances to ``ref`` are computed only
    when a tie needs them (same result, faster). ``hold``: see :func:`_solve_bend`.

    Returns:
        (q, violation, distance, ref_used, shoulder singular, distal singular,
        missed rotation [rad]).
    """
    if G.wide[3]:
        vp = _q4_violation(SCALAR, G, c4, s4m, 1.0, ref[3])
        vm = _q4_violation(SCALAR, G, c4, s4m, -1.0, ref[3])
    else:  # _q4_violation inlined (the arithmetic of _wrap)
        c0, mid, half, phi0, floor, atan2 = G.wrap_c0[3], G.wrap_mid[3], G.wrap_half[3], G.phi0, math.floor, math.atan2
        x = atan2(1.0 * s4m, c4) - phi0
        k = (x - c0) * _INV_TWO_PI
        vp = abs((x if 0.0 <= k < 1.0 else x - _TWO_PI * floor(k)) - mid) - half  # floor(k) = 0 skipped
        x = atan2(-1.0 * s4m, c4) - phi0
        k = (x - c0) * _INV_TWO_PI
        vm = abs((x if 0.0 <= k < 1.0 else x - _TWO_PI * floor(k)) - mid) - half
        vp = vp if vp > 0.0 else 0.0
        vm = vm if vm > 0.0 else 0.0
    if abs(vp - vm) > TIE_TOLERANCE:
        sol = _solve_bend(SCALAR, G, n, m, c4, s4m, 1.0 if vp < vm else -1.0, rot, ref, sing_tol, need_dist, hold)
        if sol[3] and not need_dist:
            sol = _solve_bend(SCALAR, G, n, m, c4, s4m, 1.0 if vp < vm else -1.0, rot, ref, sing_tol, True, hold)
        return sol
    a = _solve_bend(SCALAR, G, n, m, c4, s4m, 1.0, rot, ref, sing_tol, True, hold)
    b = _solve_bend(SCALAR, G, n, m, c4, s4m, -1.0, rot, ref, sing_tol, True, hold)
    tie = abs(a[1] - b[1]) <= TIE_TOLERANCE
    take_b = (b[2] < a[2]) if tie else (b[1] < a[1])
    best = b if take_b else a
    return best[0], best[1], best[2], best[3] or tie, best[4], best[5], best[6]


def _solve_vector(G: Geometry, n, m, c4, s4m, rot, ref, sing_tol, need_dist=True):
    """Vectorised :func:`_solve_scalar` (same choices; ``ref`` floats or arrays).

    With ``need_dist=False`` the distances to ``ref`` are not computed (the
    caller redoes every tie).
    """
    xp = VECTOR
    vp = _q4_violation(xp, G, c4, s4m, 1.0, ref[3])
    vm = _q4_violation(xp, G, c4, s4m, -1.0, ref[3])
    both = np.abs(vp - vm) <= TIE_TOLERANCE
    sigma = np.where(vp <= vm, 1.0, -1.0)
    sigma[both] = 1.0
    q, v, d, tie, ss, ds, miss = _solve_bend(xp, G, n, m, c4, s4m, sigma, rot, ref, sing_tol, need_dist)
    q = [np.array(x, dtype=float) for x in q]
    v = np.array(v, dtype=float)
    d = np.array(np.broadcast_to(d, c4.shape), dtype=float)
    miss = np.array(np.broadcast_to(miss, c4.shape), dtype=float)
    tie, ss, ds = (np.array(np.broadcast_to(x, c4.shape)) for x in (tie, ss, ds))
    idx = np.flatnonzero(both)
    if idx.size:
        sub = _take(idx, n, m, c4, s4m, rot, ref)
        b = _solve_bend(xp, G, *sub[:4], -1.0, sub[4], sub[5], sing_tol, need_dist)
        bq = [np.broadcast_to(x, idx.shape) for x in b[0]]
        t2 = np.abs(v[idx] - b[1]) <= TIE_TOLERANCE
        take_b = np.where(t2, b[2] < d[idx], b[1] < v[idx])
        sel = idx[take_b]
        for j in range(7):
            q[j][sel] = bq[j][take_b]
        v[sel] = np.broadcast_to(b[1], idx.shape)[take_b]
        d[sel] = np.broadcast_to(b[2], idx.shape)[take_b]
        tie[sel] = np.broadcast_to(b[3], idx.shape)[take_b]
        ss[sel] = np.broadcast_to(b[4], idx.shape)[take_b]
        ds[sel] = np.broadcast_to(b[5], idx.shape)[take_b]
        miss[sel] = np.broadcast_to(b[6], idx.shape)[take_b]
        tie[idx] |= t2
    return q, v, d, tie, ss, ds, miss


def _take(idx, n, m, c4, s4m, rot, ref):
    """The samples ``idx`` of the vectorised inputs (scalars stay scalars)."""

    def sub(t):
        return tuple(x[idx] if isinstance(x, np.ndarray) and x.ndim else x for x in t)

    return sub(n), sub(m), c4[idx], s4m[idx], sub(rot), sub(ref)


def _rotation(axis, angle: float) -> np.ndarray:
    """Rotation matrix about unit ``axis`` by ``angle`` [rad] (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def decompositions(G: Geometry, q) -> list[tuple[float, ...]]:
    """Every configuration with the same arm pose as ``q`` from the other solution of each three-axis group.

    The shoulder rotation ``Rot(b1, q1) Rot(b2, q2) Rot(b3, q3)`` and the
    distal one ``Rot(b5, q5) Rot(b6, q6) Rot(b7, q7)`` (product-of-exponentials
    axes at ``q = 0``) each have two angle triples (:func:`_euler`); this
    returns ``q`` itself first, then the combinations with the other triple
    of either or both groups whose angles, wrapped into their ranges, are
    inside the joint limits (within :data:`TIE_TOLERANCE`). At a singular
    group both triples describe the same rotation and are kept only if they
    differ.

    Args:
        G: The arm's closed-form constants (:func:`armik_pin.solvers.closed_form.swivel.geometry`).
        q: Configuration [rad] (7,).

    Returns:
        One to four configurations [rad] (tuples of 7 floats).
    """
    q = tuple(float(x) for x in q)
    lo, hi, wide = G.lower, G.upper, G.wide
    b = [np.asarray(x, dtype=float) for x in G.b]
    groups = []
    for off, axes, euler in ((0, b[0:3], G.shoulder_euler), (4, b[4:7], None)):
        r = _rotation(axes[0], q[off]) @ _rotation(axes[1], q[off + 1]) @ _rotation(axes[2], q[off + 2])
        if euler is None:  # distal group: its axes are given in the elbow basis
            basis = np.asarray(G.basis, dtype=float)
            r = basis.T @ r @ basis
            euler = G.distal_euler
        a1 = np.asarray(euler.a1, dtype=float)
        a3 = np.asarray(euler.a3, dtype=float)
        u, x = r @ a3, r.T @ a1
        options = [q[off : off + 3]]
        for sol in _euler(SCALAR, euler, *u.tolist(), *x.tolist())[:2]:
            reps, viol = [], 0.0
            for j in range(3):
                rj, vj = _wrap(SCALAR, sol[j], lo[off + j], hi[off + j], wide[off + j], q[off + j])
                reps.append(rj)
                viol += vj
            d = max(abs((a - c + _PI) % _TWO_PI - _PI) for a, c in zip(reps, q[off : off + 3]))
            if viol <= TIE_TOLERANCE and d > 1e-6:
                options.append(tuple(reps))
                break  # one is q's own triple (to rounding), the other is the alternative
        groups.append(options)
    return [(*s, q[3], *d) for s in groups[0] for d in groups[1]]


# ------------------------------------------------------------- streaming state
class _Options:
    def __init__(self, swivel_tolerance: float = SWIVEL_TOLERANCE, singular_tolerance: float = SINGULAR_TOLERANCE):
        for name, val in (("swivel_tolerance", swivel_tolerance), ("singular_tolerance", singular_tolerance)):
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0.0):
                raise InputError(f"{name} must be a finite non-negative number, got {val!r}")
        self.swivel_tolerance = float(swivel_tolerance)
        self.singular_tolerance = float(singular_tolerance)


def _ref_elbow(arm, q) -> tuple[float, float, float]:
    """Elbow point of configuration ``q`` minus the shoulder centre (base frame) [m]."""
    e = arm.elbow_position(q) - np.asarray(arm.shoulder_position, dtype=float)
    return (float(e[0]), float(e[1]), float(e[2]))


class _Sample:
    """Everything one sample computes (scalars)."""

    __slots__ = ("q", "status", "flags", "elbow", "m", "cands", "branch", "swivel", "psi", "height", "wrist", "circ",
                 "acc")


def _solution_flags(sol) -> int:
    """The status flags a scalar solution (:func:`_solve_scalar`'s tuple) carries: singular groups, a missed rotation."""
    return ((FLAG_SHOULDER_SINGULAR if sol[4] else 0) | (FLAG_DISTAL_SINGULAR if sol[5] else 0)
            | (FLAG_ROTATION if sol[6] > 0.0 else 0))  # fmt: skip


def _status(flags: int) -> str:
    if flags & FLAG_MISSING:
        return "missing"
    if flags & (FLAG_REACH | FLAG_ROTATION):
        return "reach_clamped"
    if flags & FLAG_UNOBSERVABLE:
        return "swivel_unobservable"
    if flags & FLAG_HEIGHT:
        return "height_clamped"
    if flags & (FLAG_SHOULDER_SINGULAR | FLAG_DISTAL_SINGULAR):
        return "euler_singular"
    return "ok"


#: :func:`_status` of every combination of the flag bits (the streaming step's lookup).
_STATUS_OF_FLAGS = tuple(_status(f) for f in range(128))

#: :data:`_STATUS_OF_FLAGS` as an array (the batch's lookup).
_STATUS_ARRAY = np.array(_STATUS_OF_FLAGS)


#: Chosen elbows at most this many samples old are extrapolated (across missing samples).
HISTORY_SPAN = 10


def _min_step(hist) -> float:
    """The elbow's motion per sample [m]: the smaller of the last two steps of ``hist``."""
    steps = []
    for (ta, a), (tb, b) in zip(hist[:-1], hist[1:]):
        steps.append(_sq(*a, *b) ** 0.5 / (tb - ta))
    return min(steps[-2:])


def _nearest_candidate(e0, e1, prev_e, hist, k) -> int:
    """Index of the candidate that continues the motion at sample index ``k``.

    The elbow is predicted by polynomial extrapolation (Lagrange, in sample
    index) of the chosen elbows of the last observable samples in ``hist``
    (``(index, elbow)``, oldest first; quadratic with three, linear with
    two), else taken as the previous elbow; the candidate nearest the
    prediction wins. So a pass through the top or bottom of the circle,
    where the two candidates meet, is followed, also across missing samples.

    The extrapolation is used only where it can matter: when the two
    candidates' distances to the previous elbow differ by less than twice
    the elbow's motion per sample (the smaller of the last two steps). Where
    they differ by more, the candidate nearest the previous elbow is taken:
    the elbow cannot jump to the far side of the circle between two samples,
    and an extrapolation through one wrong choice (which would swing the
    prediction across the circle and make the choice oscillate) is not
    trusted. For a smooth history both rules pick the same candidate.
    """
    if len(hist) >= 2:
        t = float(k)
        if len(hist) == 3:
            (t1, a), (t2, b), (t3, c) = hist
            if t3 == k - 1 and t1 == k - 3:
                w1, w2, w3 = 1.0, -3.0, 3.0  # consecutive samples (what the formula gives exactly)
            else:
                w1 = (t - t2) * (t - t3) / ((t1 - t2) * (t1 - t3))
                w2 = (t - t1) * (t - t3) / ((t2 - t1) * (t2 - t3))
                w3 = (t - t1) * (t - t2) / ((t3 - t1) * (t3 - t2))
            px = w1 * a[0] + w2 * b[0] + w3 * c[0]
            py = w1 * a[1] + w2 * b[1] + w3 * c[1]
            pz = w1 * a[2] + w2 * b[2] + w3 * c[2]
        else:
            (t1, a), (t2, b) = hist
            w1 = (t - t2) / (t1 - t2)
            w2 = (t - t1) / (t2 - t1)
            px, py, pz = w1 * a[0] + w2 * b[0], w1 * a[1] + w2 * b[1], w1 * a[2] + w2 * b[2]
    else:
        px, py, pz = prev_e
    a0, a1, a2 = e0[0] - px, e0[1] - py, e0[2] - pz
    b0, b1, b2 = e1[0] - px, e1[1] - py, e1[2] - pz
    lab = 0 if a0 * a0 + a1 * a1 + a2 * a2 <= b0 * b0 + b1 * b1 + b2 * b2 else 1
    if len(hist) < 2:
        return lab
    qx, qy, qz = prev_e
    a0, a1, a2 = e0[0] - qx, e0[1] - qy, e0[2] - qz
    b0, b1, b2 = e1[0] - qx, e1[1] - qy, e1[2] - qz
    s0 = a0 * a0 + a1 * a1 + a2 * a2
    s1 = b0 * b0 + b1 * b1 + b2 * b2
    near = 0 if s0 <= s1 else 1
    if near == lab:  # both rules agree (the common case): no need for the motion scale
        return lab
    return near if abs(s0**0.5 - s1**0.5) > 2.0 * _min_step(hist) else lab


def _height_scalar(ca, cb, fa, fb):
    """Elbow height above the shoulder [m] from the two readings (:func:`elbow_height`, plain floats)."""
    return ca[0] * fa[0] + ca[1] * fa[1] + ca[2] * fa[2] + cb[0] * fb[0] + cb[1] * fb[1] + cb[2] * fb[2]


def _sample_circle(xp, G, p, rot, h):
    """Wrist centre, swivel circle and both elbow candidates of one sample (backend ``xp``).

    ``p`` and ``rot`` (row-major) are the hand pose in the base frame, ``h``
    the elbow height [m].

    Returns:
        (wrist (3), circle, cos psi, sin psi, m0, m1, height clamped, psi)
        (see :func:`armik_pin.solvers.closed_form.swivel.candidates_kernel`).
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    wh = G.wrist_in_hand
    wx = p[0] + r00 * wh[0] + r01 * wh[1] + r02 * wh[2]
    wy = p[1] + r10 * wh[0] + r11 * wh[1] + r12 * wh[2]
    wz = p[2] + r20 * wh[0] + r21 * wh[1] + r22 * wh[2]
    circ = circle_kernel(xp, G, wx, wy, wz)
    cp, sp, m0, m1, hclamp = candidates_kernel(xp, circ, h)
    return (wx, wy, wz), circ, cp, sp, m0, m1, hclamp, xp.atan2(sp, cp)


def _step_scalar(G, opts, ca, cb, p, rot, fa, fb, prev_e, hist, k, prev_m, ref, ref_elbow, ref_point=None,
                 hold=None):  # fmt: skip
    """One sample of the estimator (plain floats). See :class:`AnalyticEstimator`.

    ``ref``: the reference angles [rad] of the discrete choices (the previous
    estimate, or its prediction :func:`_predicted`); ``hold``: those the free
    angle of a singular group keeps (default ``ref``).
    """
    h = _height_scalar(ca, cb, fa, fb)
    wrist, circ, _, _, m0, m1, hclamp, psi0 = _sample_circle(SCALAR, G, p, rot, h)
    return _finish_scalar(
        G, opts, circ, psi0, m0, m1, hclamp, rot, prev_e, hist, k, prev_m, ref, ref_elbow, h, wrist, ref_point, hold
    )


def _sequence_reference(hist, k: int, first):
    """The references of sample ``k``'s discrete choices in a sequence: ``(ref, hold)`` [rad] (7 floats each).

    ``hist``: ``(sample index, q)`` of the last (up to three) estimates,
    oldest first; ``first``: the hint of a first sample. ``hold`` (what the
    free angle of a singular group keeps) is the previous estimate; ``ref``
    (what the choices between solutions are nearest to) is its extrapolation
    to sample ``k`` — quadratic in sample index from three consecutive
    estimates ``a, b, c`` (newest first): ``3a - 3b + c``, linear from two:
    ``2a - b`` (differences wrapped to [-π, π)), else the previous estimate.
    Where the two solutions of a non-orthogonal three-axis group meet
    (``q2`` crossing ``gamma``, :func:`_euler`) they are equally near the
    previous estimate; the motion's continuation tells which one the arm
    moves on to (as the elbow's extrapolation does for the two candidates).
    """
    if not hist:
        return first, first
    ka, a = hist[-1]
    if ka != k - 1 or len(hist) < 2 or hist[-2][0] != k - 2:
        return a, a
    b = hist[-2][1]
    two_pi, pi = _TWO_PI, _PI
    if len(hist) < 3 or hist[-3][0] != k - 3:
        return tuple(x + ((x - y + pi) % two_pi - pi) for x, y in zip(a, b)), a
    c = hist[-3][1]
    out = []
    for x, y, z in zip(a, b, c):
        d1 = (x - y + pi) % two_pi - pi
        out.append(x + 2.0 * d1 - ((y - z + pi) % two_pi - pi))
    return tuple(out), a


def _finish_scalar(G, opts, circ, psi0, m0, m1, hclamp, rot, prev_e, hist, k, prev_m, ref, ref_elbow, h, wrist,
                   ref_point=None, hold=None):  # fmt: skip
    cx, cy, cz = circ["c"]
    rho = circ["rho"]
    n = circ["n"]
    c4, s4m = circ["c4"], circ["s4"]
    tol = opts.singular_tolerance
    flags = FLAG_REACH if circ["reach"] else 0
    if hclamp:
        flags |= FLAG_HEIGHT
    e0 = (cx + rho * m0[0], cy + rho * m0[1], cz + rho * m0[2])
    e1 = (cx + rho * m1[0], cy + rho * m1[1], cz + rho * m1[2])
    if circ["hr"] < opts.swivel_tolerance:
        flags |= FLAG_UNOBSERVABLE
        src = prev_m if prev_m is not None else (ref_elbow() if callable(ref_elbow) else ref_elbow)
        m = transport_kernel(SCALAR, circ, *src)
        branch = -1
        sol = _solve_scalar(G, n, m, c4, s4m, rot, ref, tol, False, hold)
    elif prev_e is not None:
        branch = _nearest_candidate(e0, e1, prev_e, hist, k)
        m = m0 if branch == 0 else m1
        sol = _solve_scalar(G, n, m, c4, s4m, rot, ref, tol, False, hold)
    else:
        sol = None
        if ref_point is not None:
            # Solve first the candidate nearer the reference's elbow point; the other
            # one cannot win when this one is inside the limits and nearer ``ref``
            # than any configuration with the other elbow can be: the elbow moves at
            # most l_u |δ| per shoulder angle change δ, so a configuration with elbow
            # e is at squared angle distance >= |e - e_ref|² / (3 l_u²) from ref.
            # (Same choice as solving both, at the cost of one.)
            px, py, pz = ref_point
            dx, dy, dz = e0[0] - px, e0[1] - py, e0[2] - pz
            d0 = dx * dx + dy * dy + dz * dz  # _sq, written out
            dx, dy, dz = e1[0] - px, e1[1] - py, e1[2] - pz
            d1 = dx * dx + dy * dy + dz * dz
            first = 0 if d0 <= d1 else 1
            sf = _solve_scalar(G, n, m1 if first else m0, c4, s4m, rot, ref, tol)
            bound = (d0 if first else d1) / (3.0 * G.l_u * G.l_u)
            if sf[1] <= 0.0 and sf[2] < bound:
                branch, sol, m = first, sf, (m1 if first else m0)
            elif first:
                sa, sb = _solve_scalar(G, n, m0, c4, s4m, rot, ref, tol), sf
            else:
                sa, sb = sf, _solve_scalar(G, n, m1, c4, s4m, rot, ref, tol)
        else:
            sa = _solve_scalar(G, n, m0, c4, s4m, rot, ref, tol)
            sb = _solve_scalar(G, n, m1, c4, s4m, rot, ref, tol)
        if sol is None:
            tie = abs(sa[1] - sb[1]) <= TIE_TOLERANCE
            branch = (1 if sb[2] < sa[2] else 0) if tie else (1 if sb[1] < sa[1] else 0)
            sol, m = (sb, m1) if branch else (sa, m0)
    flags |= _solution_flags(sol)
    out = _Sample()
    out.q = sol[0]
    out.flags = flags
    out.status = _STATUS_OF_FLAGS[flags]
    out.m = m
    out.elbow = (cx + rho * m[0], cy + rho * m[1], cz + rho * m[2])
    out.cands = (e0, e1)
    out.branch = branch
    xu, yu = circ["xu"], circ["yu"]
    if branch < 0:
        out.swivel = math.atan2(m[0] * yu[0] + m[1] * yu[1] + m[2] * yu[2], m[0] * xu[0] + m[1] * xu[1] + m[2] * xu[2])
        out.psi = None
    else:
        out.swivel = out.psi = -psi0 if branch else psi0
    out.height = h
    out.wrist = wrist
    out.circ = circ
    return out


def hand_pose_floats(hand_pose):
    """(position 3-tuple [m], rotation 9-tuple row-major) of a hand pose in the base frame.

    Args:
        hand_pose: A ``pinocchio.SE3`` or ``(position (3,) [m], quaternion
            (4,) x, y, z, w)``; a visibly non-unit quaternion is normalised,
            a non-finite one or one whose squared norm is outside
            :data:`QUATERNION_NORM` gives a NaN rotation (a missing sample).

    Raises:
        InputError: Not a pose, wrong lengths, or a zero quaternion.
    """
    if isinstance(hand_pose, pin.SE3):
        r0, r1, r2, _ = hand_pose.homogeneous.tolist()
        return (r0[3], r1[3], r2[3]), (r0[0], r0[1], r0[2], r1[0], r1[1], r1[2], r2[0], r2[1], r2[2])
    try:
        pos, quat = hand_pose
        p = [float(v) for v in pos]
        x, y, z, w = (float(v) for v in quat)
    except (TypeError, ValueError):
        raise InputError(
            "hand_pose must be a pinocchio.SE3 or (position (3,) [m], quaternion (4,) x, y, z, w) in the base frame"
        ) from None
    if len(p) != 3:
        raise InputError(f"hand position must have 3 components [m], got {len(p)}")
    nrm2 = x * x + y * y + z * z + w * w
    if nrm2 != 0.0 and not QUATERNION_NORM[0] <= nrm2 <= QUATERNION_NORM[1]:
        # non-finite, absurd (±1e100: normalising would give an arbitrary axis) or
        # overflowing (±1e300: x/inf = 0 would give the identity): no usable rotation,
        # a missing sample
        return p, (math.nan,) * 9
    if nrm2 == 0.0:
        raise InputError("hand quaternion is zero; it must be a unit quaternion (x, y, z, w)")
    if abs(nrm2 - 1.0) > 1e-9 and nrm2 > 0.0:
        # Normalise only a visibly non-unit quaternion, so a unit one gives
        # exactly Recording.hand_rotation()'s matrix.
        nrm = math.sqrt(nrm2)
        x, y, z, w = x / nrm, y / nrm, z / nrm, w / nrm
    return p, (
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    )  # fmt: skip


#: Largest plausible magnitude of one specific-force component [m/s²]
#: (1000 g): no accelerometer strapped to a human arm reads more (shock-rated
#: MEMS sensors saturate at a few hundred g); a larger reading is a corrupted
#: sample, treated like a non-finite one (an outlier, never used).
MAX_SPECIFIC_FORCE = 1.0e4

#: Largest plausible distance [m] of the hand from the shoulder centre along
#: any base axis (a kilometre: far beyond any laboratory, small enough that
#: squared distances stay exact in double precision); farther is a corrupted sample.
MAX_HAND_DISTANCE = 1.0e3


#: Range of the squared norm of a hand quaternion that is a rotation (norm
#: 0.5 to 2; within it a non-unit quaternion is normalised): outside, the
#: sample is corrupted (a tracker reports unit quaternions).
QUATERNION_NORM = (0.25, 4.0)


def plausible_sample(p, rot, fa, fb, shoulder) -> bool:
    """Whether one sample's values are finite and physically possible (plain floats).

    Args:
        p: Hand position in the base frame [m] (3 floats).
        rot: Hand rotation, row-major (9 floats).
        fa: Specific force of sensor A [m/s²] (3 floats).
        fb: Specific force of sensor B [m/s²] (3 floats).
        shoulder: Shoulder centre in the base frame [m] (3 floats).

    Returns:
        ``False`` when a value is NaN or infinite, a specific-force
        component exceeds :data:`MAX_SPECIFIC_FORCE` in magnitude, or the
        hand is more than :data:`MAX_HAND_DISTANCE` from the shoulder along
        an axis (a quaternion whose squared norm is outside
        :data:`QUATERNION_NORM` has a NaN rotation, see
        :func:`hand_pose_floats`): the estimators treat such a sample as
        missing (an outlier).
    """
    f = fa + fb
    fm, dm = MAX_SPECIFIC_FORCE, MAX_HAND_DISTANCE
    # (plausible_acc and plausible_position inlined: the streaming step's hot path)
    return (
        math.isfinite(sum(p) + sum(rot) + sum(f))
        and max(f) <= fm
        and min(f) >= -fm
        and abs(p[0] - shoulder[0]) <= dm
        and abs(p[1] - shoulder[1]) <= dm
        and abs(p[2] - shoulder[2]) <= dm
    )


def plausible_acc(fa, fb) -> bool:
    """Whether finite specific forces ``fa``, ``fb`` [m/s²] (3 floats each) are within :data:`MAX_SPECIFIC_FORCE`."""
    f = fa + fb
    return max(f) <= MAX_SPECIFIC_FORCE and min(f) >= -MAX_SPECIFIC_FORCE


def plausible_position(p, shoulder) -> bool:
    """Whether a finite hand position ``p`` [m] is within :data:`MAX_HAND_DISTANCE` of ``shoulder`` on every axis."""
    dm = MAX_HAND_DISTANCE
    return abs(p[0] - shoulder[0]) <= dm and abs(p[1] - shoulder[1]) <= dm and abs(p[2] - shoulder[2]) <= dm


def plausible_rows(recording: Recording, shoulder) -> np.ndarray:
    """:func:`plausible_sample` of every row of a recording, (N,) bool (vectorised)."""
    fm, dm = MAX_SPECIFIC_FORCE, MAX_HAND_DISTANCE
    ok = _valid_rows(recording)
    with np.errstate(invalid="ignore"):
        for a in (recording.acc_a, recording.acc_b):
            ok &= np.all(np.abs(a) <= fm, axis=1)
        ok &= np.all(np.abs(recording.hand_position - np.asarray(shoulder, dtype=float)) <= dm, axis=1)
        with np.errstate(over="ignore"):
            n2 = np.sum(recording.hand_quaternion**2, axis=1)  # see hand_pose_floats
        ok &= (n2 >= QUATERNION_NORM[0]) & (n2 <= QUATERNION_NORM[1])
    return ok


def acc_floats(a, name: str) -> list[float]:
    """The 3 components [m/s²] of specific force ``a`` (sensor frame) as floats; ``name`` for the message."""
    try:
        if isinstance(a, np.ndarray) and a.ndim == 1 and a.dtype.kind == "f":
            v = a.tolist()  # the hot path
        else:
            v = [float(x) for x in np.asarray(a, dtype=object).reshape(-1)]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be 3 specific-force components [m/s²] in the sensor frame") from None
    if len(v) != 3:
        raise InputError(f"{name} must have 3 components [m/s²], got {len(v)}")
    return v


def _check_initial(arm, initial, n: int | None = None) -> np.ndarray | None:
    if initial is None:
        return None
    q = np.asarray(initial, dtype=float)
    if q.shape == (7,):
        return arm.check_q(q, "initial")
    if n is not None and q.shape == (n, 7):
        if not np.all(np.isfinite(q)):
            raise InputError("initial (per-sample hints) must be finite")
        return q
    want = "(7,)" if n is None else f"(7,) or ({n}, 7)"
    raise InputError(f"initial must have shape {want} [rad], got {q.shape}")


class AnalyticEstimator:
    """Streaming closed-form estimator: one sample at a time, with state.

    Args:
        arm: The arm model.
        initial: Optional configuration hint [rad], shape (7,): chooses the
            elbow branch and the free choices of the first sample (and after
            :meth:`reset`).
        swivel_tolerance: Half vertical range of the swivel circle [m] below
            which the swivel is held (status ``swivel_unobservable``).
        singular_tolerance: Sine of the angle between the first and third
            axes of a three-axis group below which it is singular.
        jit: Run the hinted solve (``step(..., hint=...)``, the filters' hot
            path) as machine code (:mod:`armik_pin.solvers.closed_form.hinted`, the same
            kernels compiled once per arm, about 0.5 s at the first hinted
            step or at :meth:`compile_hinted`): ``None`` when a C compiler is on the ``PATH`` (else the
            Python kernels, the same numbers to rounding), ``True``
            required, ``False`` never.

    Attributes:
        elbow: Elbow point of the last valid sample in the base frame [m] (3-tuple).
        candidates: The two elbow candidates of the last valid sample [m].
        branch: Index of the chosen candidate (-1: swivel held).
        swivel: Swivel angle of the last valid sample [rad] (0: elbow lowest on the circle).
        height: Last measured elbow height above the shoulder [m].
        last: The intermediates of the last sample (its swivel circle
            ``last.circ``, chosen elbow ``last.elbow`` [m], swivel angle
            ``last.swivel`` [rad], ...; ``None`` after a missing sample), as
            the filters use them.

    Raises:
        SensorGeometryError: The accelerometers are at the same distance from the shoulder.
    """

    def __init__(
        self,
        arm,
        initial: npt.ArrayLike | None = None,
        swivel_tolerance: float = SWIVEL_TOLERANCE,
        singular_tolerance: float = SINGULAR_TOLERANCE,
        jit: bool | None = None,
    ) -> None:
        self.arm = arm
        self._g = geometry(arm)
        self._jit = jit
        self._kernel = None  # the compiled hinted solve (None: not built yet; False: none, see compile_hinted)
        self._opts = _Options(swivel_tolerance, singular_tolerance)
        self._ca, self._cb = _height_coefficients(arm)
        init = _check_initial(arm, initial)
        self._initial = None if init is None else tuple(float(x) for x in init)
        self._hint = self._initial if self._initial is not None else self._g.centre
        self._hint_elbow = _ref_elbow(arm, np.array(self._hint))
        self._nan = (math.nan,) * 7
        # Elbow minus shoulder centre at q = 0 (base frame) [m]: the elbow of a
        # hint is Rot(b1, q1) Rot(b2, q2) Rot(b3, q3) of it (the three shoulder
        # axes pass through the shoulder centre).
        self._elbow0 = _ref_elbow(arm, np.zeros(7))
        # Forearm (wrist minus elbow) at q = 0 with the elbow bent to the middle of
        # its range (base frame) [m]: with it a hint's elbow side is defined even
        # when the hint's arm is straight (see _hint_side).
        bent = np.zeros(7)
        bent[3] = self._g.centre[3]
        fb = arm.wrist_position(bent) - arm.elbow_position(bent)
        self._forearm_bent = (float(fb[0]), float(fb[1]), float(fb[2]))
        self.reset()

    def reset(self) -> None:
        """Forget the previous samples (the next one uses ``initial`` or the limits)."""
        self._prev_e = None
        self._hist = []
        self._count = 0
        self._prev_m = None
        self._prev_q = None
        self._q_hist = []  # (sample index, q) of the last three estimates, oldest first
        self.elbow = None
        self.candidates = None
        self.branch = -1
        self.swivel = math.nan
        self.height = math.nan
        self.last = None

    def hint_elbow(self, hint) -> tuple[float, float, float]:
        """Elbow point of configuration ``hint`` [rad] in the base frame [m] (plain floats).

        ``s + Rot(b1, q1) Rot(b2, q2) Rot(b3, q3) (e0 - s)`` with ``b_i`` the
        shoulder axes and ``e0`` the elbow at ``q = 0`` (equal to
        :meth:`armik_pin.model.arm.ArmModel.elbow_position` to rounding).
        """
        b = self._g.b
        cos, sin = math.cos, math.sin
        q1, q2, q3 = hint[0], hint[1], hint[2]
        vx, vy, vz = self._elbow0
        # _rodrigues three times, written out (the same arithmetic)
        for (kx, ky, kz), q in ((b[2], q3), (b[1], q2), (b[0], q1)):
            c, sn = cos(q), sin(q)
            d = (kx * vx + ky * vy + kz * vz) * (1.0 - c)
            vx, vy, vz = (
                vx * c + (ky * vz - kz * vy) * sn + kx * d,
                vy * c + (kz * vx - kx * vz) * sn + ky * d,
                vz * c + (kx * vy - ky * vx) * sn + kz * d,
            )
        s = self._g.s
        return (s[0] + vx, s[1] + vy, s[2] + vz)

    def _hint_side(self, hint) -> tuple[float, float, float]:
        """Direction from the shoulder-wrist line to the elbow of ``hint`` with its elbow bent to mid-range.

        The held swivel of a hinted sample (``swivel_unobservable``, or a
        straight arm, where the hint's own elbow lies on the shoulder-wrist
        line) is carried over from this direction: it is the hint's elbow
        side in its bending plane, defined for any hint (the upper arm's
        rotation about its own axis), unlike the hint's elbow point.
        """
        b = self._g.b
        q1, q2, q3 = hint[0], hint[1], hint[2]
        c1, s1, c2, s2, c3, s3 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2), math.cos(q3), math.sin(q3)
        u = _rodrigues(b[0], _rodrigues(b[1], _rodrigues(b[2], self._elbow0, c3, s3), c2, s2), c1, s1)
        f = _rodrigues(b[0], _rodrigues(b[1], _rodrigues(b[2], self._forearm_bent, c3, s3), c2, s2), c1, s1)
        wx, wy, wz = u[0] + f[0], u[1] + f[1], u[2] + f[2]
        k = (u[0] * wx + u[1] * wy + u[2] * wz) / (wx * wx + wy * wy + wz * wz)
        return (u[0] - k * wx, u[1] - k * wy, u[2] - k * wz)

    def step(self, hand_pose, acc_a: npt.ArrayLike, acc_b: npt.ArrayLike, hint=None) -> tuple[np.ndarray, str]:
        """Estimate one sample.

        Args:
            hand_pose: Hand pose in the base frame: a ``pinocchio.SE3`` or
                ``(position (3,) [m], quaternion (4,) x, y, z, w)``.
            acc_a: Specific force of accelerometer A in its frame [m/s²], (3,).
            acc_b: Specific force of accelerometer B in its frame [m/s²], (3,).
            hint: Optional configuration hint [rad] (7,) for this sample
                only, e.g. a filter's prediction: the sample is solved as a
                first sample with ``initial=hint`` would be, without
                constructing an estimator — the elbow candidate whose full
                solution has the smaller limit violation, then is nearest
                the hint (sum of squared angle differences), is taken
                instead of the one continuing the previous samples; a held
                swivel is carried over from the hint's elbow side (its
                upper arm's rotation about its axis, defined also for a
                straight hint), and the free
                choices (elbow bend and Euler branches on a limit tie, the
                free angle at a singularity, the 2π representative of a
                joint range wider than a turn) refer to the hint. The state
                is updated as without a hint, so later samples continue
                from this one.

        Returns:
            (q [rad] shape (7,), status). A non-finite or implausible input
            (:func:`plausible_sample`) gives NaN angles
            and ``"missing"`` and leaves the state unchanged.

        Samples are taken as equally spaced in time: every call, a missing
        sample too, is one step of the elbow prediction that picks the branch.
        """
        q, status = self._step(hand_pose, acc_a, acc_b, hint)
        return np.array(q), status

    def _step(self, hand_pose, acc_a, acc_b, hint, hold=None):
        """:meth:`step` with the angles as a tuple of floats (the filters' hot path).

        ``hold`` (7 floats [rad], with ``hint``): a held swivel is carried over
        from this configuration's elbow side instead of the hint's.
        """
        p, rot = hand_pose_floats(hand_pose)
        fa = acc_floats(acc_a, "acc_a")
        fb = acc_floats(acc_b, "acc_b")
        k = self._count
        self._count = k + 1
        if not plausible_sample(p, rot, fa, fb, self._g.s):
            self.last = None
            return self._nan, "missing"
        hist = self._hist
        if hist and k - hist[0][0] > HISTORY_SPAN:
            hist = [h for h in hist if k - h[0] <= HISTORY_SPAN]
        if hint is None:
            ref, hold = _sequence_reference(self._q_hist, k, self._hint)
            out = _step_scalar(
                self._g, self._opts, self._ca, self._cb, p, rot, fa, fb, self._prev_e, hist, k, self._prev_m,
                ref, self._hint_elbow, hold=hold,
            )  # fmt: skip
        else:
            try:
                ref = tuple(map(float, hint))
            except (TypeError, ValueError):
                ref = ()
            if len(ref) != 7 or not math.isfinite(sum(ref)):
                raise InputError(f"hint must be 7 finite joint angles [rad], got {hint!r}")
            out = self._hinted_compiled(p, rot, fa, fb, ref) if self.compile_hinted() else None
            if out is None:
                held = ref if hold is None else hold
                out = _step_scalar(
                    self._g, self._opts, self._ca, self._cb, p, rot, fa, fb, None, [], k, None, ref,
                    lambda: self._hint_side(held), self.hint_elbow(ref),
                )  # fmt: skip
        out.acc = (fa, fb)
        self._hist = [] if out.branch < 0 else (hist + [(k, out.elbow)])[-3:]
        self._prev_e = out.elbow
        self._prev_m = out.m
        self._prev_q = out.q
        self._q_hist = (self._q_hist + [(k, out.q)])[-3:]
        self.elbow = out.elbow
        self.candidates = out.cands
        self.branch = out.branch
        self.swivel = out.swivel
        self.height = out.height
        self.last = out
        return out.q, out.status

    def mirror_last(self, hand_pose, hint) -> tuple[tuple[float, ...], str]:
        """Solve the last sample again with its other elbow candidate, and continue from it.

        For a filter whose branch test (:mod:`armik_pin.solvers.filters.mirror`)
        found that the readings favour the mirror candidate: the same
        circle, the other candidate, the seven angles chosen as in
        :meth:`step` with ``hint`` (limit violation, then distance to the
        hint); the state (:attr:`last`, the elbow history) then continues
        from the mirror.

        Args:
            hand_pose: The last sample's hand pose (as given to :meth:`step`).
            hint: Configuration hint [rad] (7 floats) for the free choices.

        Returns:
            ``(q, status)``: the angles [rad] (tuple of 7 floats) and status.

        Raises:
            InputError: The last sample has no chosen candidate (missing, or its swivel held).
        """
        last = self.last
        if last is None or last.branch < 0:
            raise InputError("the last sample has no elbow candidate to mirror (missing, or its swivel was held)")
        _, rot = hand_pose_floats(hand_pose)
        other = 1 - last.branch
        circ = last.circ
        cx, cy, cz = circ["c"]
        rho = circ["rho"]
        e = last.cands[other]
        m = ((e[0] - cx) / rho, (e[1] - cy) / rho, (e[2] - cz) / rho)
        ref = tuple(float(x) for x in hint)
        sol = _solve_scalar(self._g, circ["n"], m, circ["c4"], circ["s4"], rot, ref, self._opts.singular_tolerance)
        flags = last.flags & (FLAG_REACH | FLAG_HEIGHT)
        flags |= _solution_flags(sol)
        out = _Sample()
        out.q = tuple(sol[0])
        out.flags = flags
        out.status = _STATUS_OF_FLAGS[flags]
        out.m = m
        out.elbow = e
        out.cands = last.cands
        out.branch = other
        out.swivel = out.psi = -last.psi
        out.height = last.height
        out.wrist = last.wrist
        out.circ = circ
        out.acc = last.acc
        if self._hist:
            self._hist = self._hist[:-1] + [(self._hist[-1][0], e)]
        self._prev_e = e
        self._prev_m = m
        self._prev_q = out.q
        if self._q_hist:
            self._q_hist = self._q_hist[:-1] + [(self._q_hist[-1][0], out.q)]
        self.elbow = e
        self.branch = other
        self.swivel = out.swivel
        self.last = out
        return out.q, out.status

    def compile_hinted(self) -> bool:
        """Build the compiled hinted solve now rather than at the first hinted step.

        Compiling takes about 0.5 s once per arm and process (later estimators
        of the arm reuse it); a control loop calls this before its first
        sample (:class:`~armik_pin.solvers.filters.kalman.KalmanEstimator` and
        :class:`~armik_pin.solvers.filters.ekf.EKFEstimator` do it when constructed).

        Returns:
            Whether hinted steps run as machine code (``False``: ``jit=False``,
            or no C compiler with ``jit=None``).

        Raises:
            SolverError: ``jit=True`` and the compilation failed.
        """
        if self._kernel is None:
            if self._jit is False:
                self._kernel = False
            else:
                from .hinted import HintedKernel

                kern = HintedKernel(self._g, self._jit)
                self._kernel = kern if kern.compiled else False
        return self._kernel is not False

    def _hinted_compiled(self, p, rot, fa, fb, ref) -> _Sample | None:
        """The hinted sample by the compiled kernel (``None``: a case it leaves to the Python kernels)."""
        h = _height_scalar(self._ca, self._cb, fa, fb)
        opts = self._opts
        o = self._kernel.solve(p, rot, h, ref, opts.singular_tolerance, opts.swivel_tolerance)
        if o[9]:  # held swivel or a singular group: the Python kernels
            return None
        out = _Sample()
        out.q = tuple(o[0:7])
        branch = 1 if o[7] else 0
        reach = bool(o[10])
        flags = (FLAG_REACH if reach else 0) | (FLAG_HEIGHT if o[11] else 0) | (FLAG_ROTATION if o[43] else 0)
        out.flags = flags
        out.status = _STATUS_OF_FLAGS[flags]
        out.m = tuple(o[18:21])
        e0, e1 = tuple(o[12:15]), tuple(o[15:18])
        out.elbow = e1 if branch else e0
        out.cands = (e0, e1)
        out.branch = branch
        out.swivel = out.psi = -o[8] if branch else o[8]
        out.height = h
        out.wrist = tuple(o[40:43])
        out.circ = {
            "n": tuple(o[21:24]), "d": o[24], "c": tuple(o[25:28]), "rho": o[28], "x": o[29], "c4": o[30],
            "s4": o[31], "nu": o[32], "hr": o[33], "xu": tuple(o[34:37]), "yu": tuple(o[37:40]), "reach": reach,
        }  # fmt: skip
        return out


# ----------------------------------------------------------------------- batch
def _sq(ax, ay, az, bx, by, bz):
    dx, dy, dz = ax - bx, ay - by, az - bz
    return dx * dx + dy * dy + dz * dz


def _circ_at(circ: dict, j: int) -> dict:
    """Scalar view of sample ``j`` of a vectorised circle."""
    out = {}
    for k, v in circ.items():
        out[k] = tuple(float(c[j]) for c in v) if isinstance(v, tuple) else (bool(v[j]) if k == "reach" else float(v[j]))
    return out


class _Batch:
    """Output arrays of the batch estimator, filled chunk by chunk."""

    def __init__(self, n: int, missing: np.ndarray) -> None:
        self.q = np.empty((n, 7))
        self.flags = np.empty(n, dtype=np.int64)
        self.cands = np.empty((n, 2, 3))
        self.elbow = np.empty((n, 3))
        self.m = np.empty((n, 3))
        self.branch = np.empty(n, dtype=np.int64)
        self.swivel = np.empty(n)
        self.centre = np.empty((n, 3))
        self.normal = np.empty((n, 3))
        self.radius = np.empty(n)
        if missing.any():
            for a in (self.q, self.cands, self.elbow, self.m, self.swivel, self.centre, self.normal, self.radius):
                a[missing] = np.nan
            self.flags[missing] = FLAG_MISSING
            self.branch[missing] = -1

    def put_scalar(self, i: int, out: _Sample) -> None:
        self.q[i] = out.q
        self.flags[i] = out.flags
        self.elbow[i] = out.elbow
        self.m[i] = out.m
        self.branch[i] = out.branch
        self.swivel[i] = out.swivel


#: Options of :func:`estimate` and their defaults.
ESTIMATE_OPTIONS = {
    "swivel_tolerance": SWIVEL_TOLERANCE,
    "singular_tolerance": SINGULAR_TOLERANCE,
    "independent": False,
    "chunk_size": 8192,
}


def estimate(arm, recording: Recording, initial: npt.ArrayLike | None = None, **options) -> Estimate:
    """Closed-form joint angles of a whole recording (vectorised over samples).

    Gives the same numbers as feeding the samples in order to
    :class:`AnalyticEstimator` (to rounding).

    Args:
        arm: The arm model.
        recording: Hand poses (base frame) and accelerometer readings (sensor frames).
        initial: Configuration hint [rad]: shape (7,) for the first sample
            (then each sample continues from the previous one), or (N, 7)
            to estimate every sample on its own with its own hint.
        **options: ``swivel_tolerance`` [m] and ``singular_tolerance`` (see
            :class:`AnalyticEstimator`); ``independent`` (bool: every sample
            on its own, each with ``initial`` or the limits' centre as hint);
            ``chunk_size`` (samples per vectorised block, default 8192).

    Raises:
        InputError: Bad recording, ``initial`` or option.
        SensorGeometryError: Both accelerometers at the same distance from the shoulder.

    Returns:
        The estimate, with ``elbow_height`` [m] and in ``extra``:
        ``elbow_candidates`` (N, 2, 3) [m], ``branch`` (N,) (index of the
        chosen candidate, -1 where the swivel was held or missing),
        ``swivel_angle`` (N,) [rad] (0 with the elbow lowest on the circle,
        positive about the shoulder→wrist normal), ``elbow`` and ``wrist``
        (N, 3) [m], ``circle_centre``/``circle_normal`` (N, 3),
        ``circle_radius`` (N,) [m] and ``flags`` (N,) (bits, see the module).
    """
    t_start = time.perf_counter()
    unknown = sorted(set(options) - set(ESTIMATE_OPTIONS))
    if unknown:
        raise InputError(f"unknown option(s) {unknown} of method 'analytic'; valid: {sorted(ESTIMATE_OPTIONS)}")
    opt = {**ESTIMATE_OPTIONS, **options}
    swivel_tolerance, singular_tolerance = opt["swivel_tolerance"], opt["singular_tolerance"]
    independent, chunk_size = bool(opt["independent"]), opt["chunk_size"]
    if not isinstance(recording, Recording):
        raise InputError(f"recording must be an armik_pin.Recording, got {type(recording).__name__}")
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise InputError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    n = len(recording)
    G = geometry(arm)
    opts = _Options(swivel_tolerance, singular_tolerance)
    ca, cb = _height_coefficients(arm)
    init = _check_initial(arm, initial, n)
    if independent and (init is None or init.ndim == 1):
        init = np.broadcast_to(np.array(G.centre) if init is None else init, (n, 7))
    per_sample = init is not None and init.ndim == 2
    valid = plausible_rows(recording, G.s)
    rot_all = recording.hand_rotation()
    pos = recording.hand_position
    fa, fb = recording.acc_a, recording.acc_b
    # Same operations in the same order as the streaming step (bitwise equal results).
    height = ca[0] * fa[:, 0] + ca[1] * fa[:, 1] + ca[2] * fa[:, 2] + cb[0] * fb[:, 0] + cb[1] * fb[:, 1] + cb[2] * fb[:, 2]
    wh = G.wrist_in_hand
    wrist = np.empty((n, 3))
    for k in range(3):
        wrist[:, k] = pos[:, k] + rot_all[:, k, 0] * wh[0] + rot_all[:, k, 1] * wh[1] + rot_all[:, k, 2] * wh[2]
    height[~valid] = np.nan
    wrist[~valid] = np.nan
    out = _Batch(n, ~valid)
    idx = np.flatnonzero(valid)
    hint = tuple(init) if (init is not None and not per_sample) else G.centre
    hint = tuple(float(x) for x in hint)
    hint_elbow = _ref_elbow(arm, np.array(hint))
    state = {"e": None, "hist": [], "m": None, "q": None, "last": None, "q_hist": []}
    for start in range(0, idx.size, chunk_size):
        ci = idx[start : start + chunk_size]
        if per_sample:
            _chunk_independent(arm, G, opts, ca, cb, recording, rot_all, height, wrist, init, ci, out)
        else:
            _chunk_sequential(G, opts, ca, cb, recording, rot_all, height, wrist, ci, out, state, hint, hint_elbow)
    status = _STATUS_ARRAY[out.flags]
    elapsed = time.perf_counter() - t_start
    return Estimate(
        t=recording.t.copy(),
        q=out.q,
        status=status,
        joint_names=tuple(arm.joint_names),
        method="analytic",
        elbow_height=height,
        timing={"total": elapsed, "per_sample": elapsed / max(n, 1)},
        extra={
            "elbow_candidates": out.cands,
            "branch": out.branch,
            "swivel_angle": out.swivel,
            "elbow": out.elbow,
            "wrist": wrist,
            "circle_centre": out.centre,
            "circle_normal": out.normal,
            "circle_radius": out.radius,
            "flags": out.flags,
        },
    )


def _sel(ci: np.ndarray):
    """A slice for a contiguous block of indices (faster indexing), else the indices."""
    return slice(int(ci[0]), int(ci[-1]) + 1) if int(ci[-1]) - int(ci[0]) + 1 == ci.size else ci


def _valid_rows(recording: Recording) -> np.ndarray:
    """``~recording.missing``, faster: a row with any NaN/inf has a non-finite column sum."""
    cols = [recording.hand_position, recording.hand_quaternion, recording.acc_a, recording.acc_b]
    total = np.zeros(len(recording))
    for a in cols:
        for j in range(a.shape[1]):
            total += a[:, j]
    return np.isfinite(total)


def _chunk_inputs(G, recording, rot_all, height, wrist, ci):
    ci = _sel(ci)
    rot = rot_all[ci].reshape(-1, 9).T.copy()
    rot = tuple(rot[k] for k in range(9))
    w = wrist[ci].T.copy()
    circ = circle_kernel(VECTOR, G, w[0], w[1], w[2])
    cp, sp, m0, m1, hcl = candidates_kernel(VECTOR, circ, height[ci])
    return rot, circ, cp, sp, m0, m1, hcl


def _store_geometry(out: _Batch, ci, circ, m0, m1) -> None:
    ci = _sel(ci)
    cx, cy, cz = circ["c"]
    rho = circ["rho"]
    for k, (c, a, b) in enumerate(zip((cx, cy, cz), m0, m1)):
        out.cands[ci, 0, k] = c + rho * a
        out.cands[ci, 1, k] = c + rho * b
        out.centre[ci, k] = c
        out.normal[ci, k] = circ["n"][k]
    out.radius[ci] = rho


def _base_flags(circ, hcl, unobs):
    return (
        np.where(circ["reach"], FLAG_REACH, 0)
        | np.where(hcl, FLAG_HEIGHT, 0)
        | np.where(unobs, FLAG_UNOBSERVABLE, 0)
    )


#: The flags a sample's solution (not its circle) sets.
_GROUP_FLAGS = FLAG_SHOULDER_SINGULAR | FLAG_DISTAL_SINGULAR | FLAG_ROTATION


def _group_flags(ss, ds, miss) -> np.ndarray:
    """Flags of vectorised solutions: singular groups, rotation out of reach."""
    return np.where(ss, FLAG_SHOULDER_SINGULAR, 0) | np.where(ds, FLAG_DISTAL_SINGULAR, 0) | np.where(miss > 0.0, FLAG_ROTATION, 0)


def _group_flags_scalar(sol) -> int:
    """:func:`_group_flags` of one solution of :func:`_solve_scalar`."""
    return (FLAG_SHOULDER_SINGULAR if sol[4] else 0) | (FLAG_DISTAL_SINGULAR if sol[5] else 0) | (FLAG_ROTATION if sol[6] > 0.0 else 0)


def _swivel(circ, mx, my, mz):
    xu, yu = circ["xu"], circ["yu"]
    return np.arctan2(mx * yu[0] + my * yu[1] + mz * yu[2], mx * xu[0] + my * xu[1] + mz * xu[2])


def _sample_inputs(recording, rot_all, i):
    p = recording.hand_position[i].tolist()
    r = rot_all[i].tolist()
    return p, (*r[0], *r[1], *r[2]), recording.acc_a[i].tolist(), recording.acc_b[i].tolist()


def _chunk_sequential(G, opts, ca, cb, recording, rot_all, height, wrist, ci, out, state, hint, hint_elbow) -> None:
    """One block of samples in order, continuing from ``state`` (updated), as the streaming estimator would."""
    rot, circ, cp, sp, m0, m1, hcl = _chunk_inputs(G, recording, rot_all, height, wrist, ci)
    _store_geometry(out, ci, circ, m0, m1)
    nc = ci.size
    unobs = circ["hr"] < opts.swivel_tolerance
    cx, cy, cz = circ["c"]
    rho = circ["rho"]
    e0 = (cx + rho * m0[0], cy + rho * m0[1], cz + rho * m0[2])
    e1 = (cx + rho * m1[0], cy + rho * m1[1], cz + rho * m1[2])
    last = state["last"]
    prev_idx = np.concatenate(([ci[0] - 1 if last is None else last], ci[:-1]))
    gap = (ci - prev_idx) > 1
    psi0 = np.arctan2(sp, cp)
    # Robust samples: whichever branch the three previous samples had (the same
    # one), the prediction keeps it; they need no sequential work.
    robust = np.zeros(nc, dtype=bool)
    if nc > 3:
        ok = ~gap[3:] & ~gap[2:-1] & ~gap[1:-2] & ~unobs[3:] & ~unobs[2:-1] & ~unobs[1:-2] & ~unobs[:-3]
        c0 = tuple(c[3:] for c in e0)
        c1 = tuple(c[3:] for c in e1)
        for lab, eb in ((0, e0), (1, e1)):
            # The rule of _nearest_candidate for a history on branch ``lab``.
            pred = tuple(1.0 * c[:-3] + -3.0 * c[1:-2] + 3.0 * c[2:-1] for c in eb)
            pick0 = _sq(*c0, *pred) <= _sq(*c1, *pred)
            prev = tuple(c[2:-1] for c in eb)
            s0 = _sq(*c0, *prev)
            s1 = _sq(*c1, *prev)
            near0 = s0 <= s1
            dis = np.flatnonzero(near0 != pick0)  # only where the two rules disagree
            if dis.size:
                e3, e2, e1_ = (tuple(c[sl][dis] for c in eb) for sl in (slice(2, -1), slice(1, -2), slice(None, -3)))
                step = np.minimum(np.sqrt(_sq(*e3, *e2)), np.sqrt(_sq(*e2, *e1_)))
                far = np.abs(np.sqrt(s0[dis]) - np.sqrt(s1[dis])) > 2.0 * step
                pick0[dis] = np.where(far, near0[dis], pick0[dis])
            ok &= pick0 if lab == 0 else ~pick0
        robust[3:] = ok
    # Sequential pass over the non-robust samples only (plain floats, as the streaming step).
    label = np.full(nc, -1, dtype=np.int64)
    ch = np.empty((3, nc))
    mm = np.empty((3, nc))
    sp_idx, sp_lab, sp_m, sp_e = [], [], [], []  # results of the sequential samples
    special = np.zeros(nc, dtype=bool)  # angles redone by the scalar kernel afterwards
    prev_e, prev_m, hist = state["e"], state["m"], list(state["hist"])
    nonrobust = np.flatnonzero(~robust).tolist()
    robust_l = robust.tolist()
    unobs_l = unobs.tolist()
    cil = ci.tolist()
    ptr = 0
    k = 0
    force = False
    lab_1 = lab_2 = -1  # labels of the two previous samples
    while k < nc:
        if force or not robust_l[k]:
            now = cil[k]
            if hist and now - hist[0][0] > HISTORY_SPAN:
                hist = [h for h in hist if now - h[0] <= HISTORY_SPAN]
            if unobs_l[k]:
                cj = _circ_at(circ, k)
                m = transport_kernel(SCALAR, cj, *(prev_m if prev_m is not None else hint_elbow))
                lab = -1
                special[k] = True
            else:
                if prev_e is None:
                    p, r, fa, fb = _sample_inputs(recording, rot_all, now)
                    lab = _step_scalar(G, opts, ca, cb, p, r, fa, fb, None, [], now, None, hint, hint_elbow).branch
                    special[k] = True
                else:
                    a0 = (float(e0[0][k]), float(e0[1][k]), float(e0[2][k]))
                    a1 = (float(e1[0][k]), float(e1[1][k]), float(e1[2][k]))
                    lab = _nearest_candidate(a0, a1, prev_e, hist, now)
                src = m1 if lab else m0
                m = (float(src[0][k]), float(src[1][k]), float(src[2][k]))
            rk = float(rho[k])
            prev_e = (float(cx[k]) + rk * m[0], float(cy[k]) + rk * m[1], float(cz[k]) + rk * m[2])
            prev_m = m
            sp_idx.append(k)
            sp_lab.append(lab)
            sp_m.append(m)
            sp_e.append(prev_e)
            hist = [] if lab < 0 else (hist + [(now, prev_e)])[-3:]
            force = lab == -1 or k < 2 or not (lab == lab_1 == lab_2)
            lab_2, lab_1 = lab_1, lab
            k += 1
            continue
        while ptr < len(nonrobust) and nonrobust[ptr] <= k:
            ptr += 1
        stop = nonrobust[ptr] if ptr < len(nonrobust) else nc
        lab = lab_1
        label[k:stop] = lab
        src_m, src_e = (m1, e1) if lab else (m0, e0)
        for d in range(3):
            mm[d, k:stop] = src_m[d][k:stop]
            ch[d, k:stop] = src_e[d][k:stop]
        last = stop - 1
        prev_e = (float(src_e[0][last]), float(src_e[1][last]), float(src_e[2][last]))
        prev_m = (float(src_m[0][last]), float(src_m[1][last]), float(src_m[2][last]))
        tail = [
            (cil[j], (float(src_e[0][j]), float(src_e[1][j]), float(src_e[2][j]))) for j in range(max(k, stop - 3), stop)
        ]
        hist = (hist + tail)[-3:]
        lab_2 = lab_1 = lab
        k = stop
    if sp_idx:
        label[sp_idx] = sp_lab
        mm[:, sp_idx] = np.array(sp_m).T
        ch[:, sp_idx] = np.array(sp_e).T
    psi = np.where(label >= 0, np.where(label == 1, -psi0, psi0), np.nan)
    mx, my, mz = mm[0], mm[1], mm[2]
    q, viol, dist, tie, ss, ds, miss = _solve_vector(
        G, circ["n"], (mx, my, mz), circ["c4"], circ["s4"], rot, G.centre, opts.singular_tolerance, need_dist=False
    )
    flags = _base_flags(circ, hcl, unobs) | _group_flags(ss, ds, miss)
    sel = _sel(ci)
    out.q[sel] = np.column_stack(q)
    out.flags[sel] = flags
    out.elbow[sel] = ch.T
    out.m[sel] = mm.T
    out.branch[sel] = label
    held = np.flatnonzero(label < 0)
    if held.size:
        circ_h = {"xu": tuple(c[held] for c in circ["xu"]), "yu": tuple(c[held] for c in circ["yu"])}
        psi[held] = _swivel(circ_h, mx[held], my[held], mz[held])
    out.swivel[sel] = psi
    # Samples whose angles depend on the previous estimate: redo them in order
    # with the scalar kernel (same elbow choice, the previous q as reference).
    # (The reference of the choices is the previous estimate's prediction, as in the streaming step.)
    for j in np.flatnonzero(special | tie):
        i = int(ci[j])
        past = [(int(ci[b]), tuple(out.q[int(ci[b])].tolist())) for b in range(max(j - 3, 0), j)]
        ref, hold = _sequence_reference((state["q_hist"] + past)[-3:], i, hint)
        sol = _solve_scalar(
            G, _circ_at(circ, j)["n"], tuple(mm[:, j].tolist()), float(circ["c4"][j]), float(circ["s4"][j]),
            tuple(float(c[j]) for c in rot), ref, opts.singular_tolerance, True, hold,
        )  # fmt: skip
        out.q[i] = sol[0]
        out.flags[i] = (int(out.flags[i]) & ~_GROUP_FLAGS) | _group_flags_scalar(sol)
    tail = [(int(ci[b]), tuple(out.q[int(ci[b])].tolist())) for b in range(max(nc - 3, 0), nc)]
    state["q_hist"] = (state["q_hist"] + tail)[-3:]
    state.update(e=prev_e, hist=hist, m=prev_m, q=tuple(out.q[int(ci[-1])].tolist()))
    state["last"] = int(ci[-1])


def _chunk_independent(arm, G, opts, ca, cb, recording, rot_all, height, wrist, init, ci, out) -> None:
    """One block of samples, each on its own with its own hint ``init[i]``."""
    rot, circ, cp, sp, m0, m1, hcl = _chunk_inputs(G, recording, rot_all, height, wrist, ci)
    _store_geometry(out, ci, circ, m0, m1)
    unobs = circ["hr"] < opts.swivel_tolerance
    psi0 = np.arctan2(sp, cp)
    ref = tuple(np.ascontiguousarray(init[ci, k]) for k in range(7))
    tol = opts.singular_tolerance
    a = _solve_vector(G, circ["n"], m0, circ["c4"], circ["s4"], rot, ref, tol)
    b = _solve_vector(G, circ["n"], m1, circ["c4"], circ["s4"], rot, ref, tol)
    tie = np.abs(a[1] - b[1]) <= TIE_TOLERANCE
    take_b = np.where(tie, b[2] < a[2], b[1] < a[1])
    q = np.where(take_b[:, None], np.column_stack(b[0]), np.column_stack(a[0]))
    ss = np.where(take_b, b[4], a[4])
    ds = np.where(take_b, b[5], a[5])
    miss = np.where(take_b, b[6], a[6])
    mx, my, mz = (np.where(take_b, y, x) for x, y in zip(m0, m1))
    cx, cy, cz = circ["c"]
    rho = circ["rho"]
    sel = _sel(ci)
    out.q[sel] = q
    out.flags[sel] = _base_flags(circ, hcl, unobs) | _group_flags(ss, ds, miss)
    out.elbow[sel] = np.column_stack((cx + rho * mx, cy + rho * my, cz + rho * mz))
    out.m[sel] = np.column_stack((mx, my, mz))
    out.branch[sel] = take_b.astype(np.int64)
    out.swivel[sel] = np.where(take_b, -psi0, psi0)
    special = unobs | a[4] | a[5] | b[4] | b[5]
    if any(G.wide):
        special[:] = True
    for j in np.flatnonzero(special):
        i = int(ci[j])
        h = tuple(float(x) for x in init[i])
        p, r, fa, fb = _sample_inputs(recording, rot_all, i)
        res = _step_scalar(G, opts, ca, cb, p, r, fa, fb, None, [], i, None, h, _ref_elbow(arm, np.array(h)))
        out.put_scalar(i, res)


# ------------------------------------------------------- known elbow position
def angles_from_elbow(
    arm,
    elbow: npt.ArrayLike,
    wrist: npt.ArrayLike,
    hand_rotation: npt.ArrayLike,
    previous: npt.ArrayLike | None = None,
    singular_tolerance: float = SINGULAR_TOLERANCE,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form joint angles when the elbow position is known (e.g. from markers).

    Only the elbow's swivel direction is used: the elbow is projected onto
    the swivel circle of the wrist (so a marker a little off the joint
    centre, or segment lengths a little off, still give a consistent
    configuration). The hand position enters through ``wrist``.

    Args:
        arm: The arm model.
        elbow: Elbow points in the base frame [m], shape (N, 3).
        wrist: Wrist centres in the base frame [m], shape (N, 3).
        hand_rotation: Hand orientation base ← hand, shape (N, 3, 3).
        previous: Reference configuration [rad] for the free choices
            (elbow bend, Euler branch on a limit tie, free angle at a
            singularity): (7,) for the first sample (then each sample
            refers to the one before), (N, 7) per sample, or ``None`` (the
            limits' centre first).
        singular_tolerance: See :class:`AnalyticEstimator`.

    Returns:
        (q [rad] shape (N, 7), status (N,)): ``missing`` (non-finite input,
        NaN out), ``reach_clamped``, ``swivel_unobservable`` (elbow on the
        shoulder-wrist line: no swivel direction; the circle's lowest point
        is used), ``euler_singular`` or ``ok``.
    """
    e = as_points(elbow, "elbow")
    return _angles_from_direction(arm, e - np.asarray(geometry(arm).s), wrist, hand_rotation, previous,
                                  singular_tolerance, "elbow")  # fmt: skip


def angles_from_swivel(
    arm,
    wrist: npt.ArrayLike,
    direction: npt.ArrayLike,
    hand_rotation: npt.ArrayLike,
    previous: npt.ArrayLike | None = None,
    singular_tolerance: float = SINGULAR_TOLERANCE,
    limit_slack: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form joint angles for a given swivel direction of the elbow.

    The same solution as :func:`angles_from_elbow`, with the elbow given by
    its direction from the swivel circle's centre instead of a point, so it
    stays defined for a straight arm (circle of radius 0), where the
    direction still fixes the upper arm's roll about the shoulder-wrist line.

    Args:
        arm: The arm model.
        wrist: Wrist centres in the base frame [m], shape (N, 3).
        direction: Elbow directions in the base frame, shape (N, 3) (any
            length; the component along the shoulder-wrist line is ignored).
        hand_rotation: Hand orientation base ← hand, shape (N, 3, 3).
        previous: As in :func:`angles_from_elbow`.
        singular_tolerance: See :class:`AnalyticEstimator`.
        limit_slack: Violations of the joint limits by less than this [rad]
            count as none in the discrete choices (so the solution nearest
            ``previous`` wins over one that is inside the limits only because
            the other overshoots a little); each range stays under a full turn.

    Returns:
        (q [rad] shape (N, 7), status (N,)) as in :func:`angles_from_elbow`.
    """
    if not (isinstance(limit_slack, (int, float)) and math.isfinite(limit_slack) and limit_slack >= 0.0):
        raise InputError(f"limit_slack must be a finite non-negative angle [rad], got {limit_slack!r}")
    return _angles_from_direction(arm, as_points(direction, "direction"), wrist, hand_rotation, previous,
                                  singular_tolerance, "direction", float(limit_slack))  # fmt: skip


def _angles_from_direction(arm, d_all, wrist, hand_rotation, previous, singular_tolerance, name, slack=0.0):
    """Common body of :func:`angles_from_elbow` and :func:`angles_from_swivel` (``d_all``: (N, 3))."""
    w = as_points(wrist, "wrist")
    n = d_all.shape[0]
    if w.shape[0] != n:
        raise InputError(f"wrist has {w.shape[0]} samples, {name} has {n}")
    r_all = _as_rotations(hand_rotation, n)
    G = geometry(arm, slack)
    _Options(SWIVEL_TOLERANCE, singular_tolerance)  # validates singular_tolerance
    prev = None
    if previous is not None:
        prev = np.asarray(previous, dtype=float)
        if prev.shape not in ((7,), (n, 7)) or not np.all(np.isfinite(prev)):
            raise InputError(f"previous must be finite with shape (7,) or ({n}, 7) [rad], got {prev.shape}")
    per_sample = prev is not None and prev.ndim == 2
    valid = np.all(np.isfinite(d_all), axis=1) & np.all(np.isfinite(w), axis=1) & np.all(np.isfinite(r_all), axis=(1, 2))
    q_out = np.full((n, 7), np.nan)
    flags = np.full(n, FLAG_MISSING, dtype=np.int64)
    ci = np.flatnonzero(valid)
    if ci.size:
        rot = r_all[ci].reshape(-1, 9).T.copy()
        rot = tuple(rot[k] for k in range(9))
        wt = w[ci].T.copy()
        circ = circle_kernel(VECTOR, G, wt[0], wt[1], wt[2])
        d = d_all[ci].T.copy()
        nx, ny, nz = circ["n"]
        dn = d[0] * nx + d[1] * ny + d[2] * nz
        px, py, pz = d[0] - dn * nx, d[1] - dn * ny, d[2] - dn * nz
        on_line = np.sqrt(px * px + py * py + pz * pz) <= 1e-9
        m = transport_kernel(VECTOR, circ, d[0], d[1], d[2])
        ref = tuple(np.ascontiguousarray(prev[ci, k]) for k in range(7)) if per_sample else G.centre
        q, viol, dist, tie, ss, ds, miss = _solve_vector(G, circ["n"], m, circ["c4"], circ["s4"], rot, ref, singular_tolerance)
        q_out[ci] = np.column_stack(q)
        flags[ci] = np.where(circ["reach"], FLAG_REACH, 0) | np.where(on_line, FLAG_UNOBSERVABLE, 0) | _group_flags(ss, ds, miss)
        redo = ss | ds if per_sample else (ss | ds | tie)
        if any(G.wide):
            redo[:] = True
        first_ref = tuple(float(x) for x in prev) if (prev is not None and not per_sample) else G.centre
        for j in np.flatnonzero(redo):
            i = int(ci[j])
            if per_sample:
                r_ = tuple(float(x) for x in prev[i])
            elif j > 0:
                r_ = tuple(q_out[int(ci[j - 1])].tolist())
            else:
                r_ = first_ref
            sol = _solve_scalar(
                G, _circ_at(circ, j)["n"], tuple(float(c[j]) for c in m), float(circ["c4"][j]),
                float(circ["s4"][j]), tuple(float(c[j]) for c in rot), r_, singular_tolerance,
            )  # fmt: skip
            q_out[i] = sol[0]
            flags[i] = (flags[i] & ~_GROUP_FLAGS) | _group_flags_scalar(sol)
    status = _STATUS_ARRAY[flags]
    return q_out, status


def solve_swivel_sample(G: Geometry, circ: dict, direction, rot, ref, singular_tolerance: float = SINGULAR_TOLERANCE):
    """Closed-form angles of one sample for a given elbow direction (plain floats, streaming use).

    The scalar twin of :func:`angles_from_swivel` (the same kernels and choices).

    Args:
        G: The arm's constants (:func:`~armik_pin.solvers.closed_form.swivel.geometry`).
        circ: The sample's swivel circle (``circle_kernel(SCALAR, G, *wrist)``, base frame).
        direction: Elbow direction (3 floats, base frame; projected on the circle's plane).
        rot: Hand rotation base ← hand, 9 floats row-major.
        ref: Reference angles [rad] (7 floats) for the free choices (the previous sample's).
        singular_tolerance: See :class:`AnalyticEstimator`.

    Returns:
        (q: 7-tuple [rad], shoulder singular: bool, distal singular: bool).
    """
    m = transport_kernel(SCALAR, circ, *direction)
    sol = _solve_scalar(G, circ["n"], m, circ["c4"], circ["s4"], rot, ref, singular_tolerance)
    return sol[0], bool(sol[4]), bool(sol[5])
