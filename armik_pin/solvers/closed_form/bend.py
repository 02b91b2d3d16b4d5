"""The seven angles for one elbow direction and elbow bend (the closed form's kernel, backend-generic).

Product-of-exponentials form of the URDF, ``R(q) = Rot(b1, q1) ... Rot(b7, q7) R(0)``
with ``b_i`` the joint axes at ``q = 0`` in the base frame: the elbow angle
from the law of cosines on ``|w - s|`` (two bends ``±``), the shoulder
rotation ``S`` as the rotation taking the ``q = 0`` triad (shoulder→wrist,
shoulder-wrist line→elbow) onto the measured one, ``q1..q3`` from ``S`` and
``q5..q7`` from ``Rot(b4, -q4) S^T R_hand R_hand(0)^T`` by the three-axis
decomposition of :mod:`~armik_pin.solvers.closed_form.euler`.

- :func:`solve_bend`: one bend (backend ``xp``: plain floats, numpy arrays,
  CasADi expressions), its named result :class:`BendSolution`.
- :func:`solve_best_bend` (plain floats) and :func:`solve_best_bend_vector`
  (numpy): both bends where the elbow's limits do not decide, the better one.
- :func:`local_triad`, :func:`shoulder_rotation_for`, :func:`elbow_bend`,
  :func:`elbow_violation`: pieces the ``robust`` method also uses.

Angles in radians; vectors in the base frame unless said otherwise.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ...angles import limit_representative, turn_distance_sq
from .branch import TIE_TOLERANCE, pick_solution, prefer_second
from .euler import euler_solutions, singular_third
from ..backends import SCALAR, VECTOR
from .swivel import Geometry

__all__ = [
    "SINGULAR_TOLERANCE",
    "BendSolution",
    "elbow_bend",
    "elbow_violation",
    "local_triad",
    "shoulder_rotation_for",
    "solve_bend",
    "solve_best_bend",
    "solve_best_bend_vector",
]

#: Default of ``singular_tolerance``: sine of the angle between the first and
#: third axis of a three-axis group below which the group is singular.
SINGULAR_TOLERANCE = 1e-6


class BendSolution(NamedTuple):
    """The seven angles of one elbow direction and bend, and what the choices need.

    Attributes:
        q: The angles [rad] (7; floats, arrays or expressions of the backend).
        violation: Distance of the angles outside their limits plus the missed
            rotation [rad] (an exact solution wins over an inexact one).
        distance: Squared distance to the reference [rad²] (0 where not computed).
        tie: A choice inside was a tie (or a singular group, or a range wider
            than a turn): the reference decided, so a batch redoes it in order.
        shoulder_singular: The shoulder group is singular.
        distal_singular: The distal group is singular.
        missed: Rotation a non-orthogonal group cannot reach [rad] (0: met).
    """

    q: tuple
    violation: object
    distance: object
    tie: object
    shoulder_singular: object
    distal_singular: object
    missed: object



def local_triad(xp, G: Geometry, c4, s4m, sigma):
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
    dinv = xp.inv(xp.sqrt(px * px + qq * qq))
    # Local triad in the elbow basis (columns of L): n0, m0, k0 = (0, zh, -yh).
    n0 = (px * dinv, qq * yh * dinv, qq * zh * dinv)
    m0 = (qq * dinv, -px * yh * dinv, -px * zh * dinv)
    k0 = (0.0, zh, -yh)
    return s4, yh, zh, n0, m0, k0


def shoulder_rotation_for(xp, G: Geometry, n, m, c4, s4m, sigma):
    """The upper arm's rotation (from ``q = 0``, base frame) for a wrist direction, elbow direction and bend.

    ``S = W Lᵀ Eᵀ`` with ``W = [n, m, n × m]`` (measured), ``L`` the same
    triad at ``q = 0`` in the elbow basis (:func:`local_triad`) and ``E``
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
    _, _, _, n0, m0, k0 = local_triad(xp, G, c4, s4m, sigma)
    nx, ny, nz = n
    mx, my, mz = m
    k = (ny * mz - nz * my, nz * mx - nx * mz, nx * my - ny * mx)
    w = (n, m, k)
    mm = [[w[0][i] * n0[j] + w[1][i] * m0[j] + w[2][i] * k0[j] for j in range(3)] for i in range(3)]
    e = G.basis_rows
    return tuple(mm[i][0] * e[j][0] + mm[i][1] * e[j][1] + mm[i][2] * e[j][2] for i in range(3) for j in range(3))


def elbow_bend(xp, G: Geometry, c4, s4m, ref4):
    """The elbow bend (±1) the closed form picks: the smaller limit violation of the elbow angle, then nearer ``ref4``."""
    vp = elbow_violation(xp, G, c4, s4m, 1.0, ref4)
    vm = elbow_violation(xp, G, c4, s4m, -1.0, ref4)
    qp = xp.atan2(s4m, c4) - G.phi0
    qm = xp.atan2(-s4m, c4) - G.phi0
    take_minus, _ = prefer_second(xp, vp, xp.abs(qp - ref4), vm, xp.abs(qm - ref4))
    return xp.where(take_minus, -1.0, 1.0)

def solve_bend(xp, G: Geometry, n, m, c4, s4m, sigma, rot, ref, sing_tol, need_dist=True, hold=None,
               q4raw=None) -> BendSolution:
    """All seven angles for one elbow direction ``m`` and one elbow bend ``sigma`` (±1).

    Args:
        xp: Backend.
        G: The arm's constants.
        n: Unit shoulder → wrist direction (components).
        m: Unit elbow direction from the circle's centre (components).
        c4, s4m: Cosine and |sine| of the in-plane forearm angle (``circle_kernel``'s ``c4``, ``s4``).
        sigma: Elbow bend, ±1.
        rot: Hand rotation base ← hand, row-major (9 components).
        ref: Reference angles [rad] (7) of the discrete choices.
        sing_tol: Singular tolerance (sine).
        need_dist: Form the distances to ``ref`` (else only where a tie needs them; scalars).
        hold: (7 floats [rad], default ``ref``): the free first angle of a
            singular group keeps its value from it (scalars).
        q4raw: The elbow angle of bend ``sigma`` before wrapping [rad]
            (:func:`elbow_angle`), when the caller has it (else computed).

    Returns:
        The :class:`BendSolution`.
    """
    triad = local_triad(xp, G, c4, s4m, sigma)
    nx, ny, nz = n
    mx, my, mz = m
    w = (n, m, (ny * mz - nz * my, nz * mx - nx * mz, nx * my - ny * mx))
    sa, sb, ssing, smiss = euler_solutions(xp, G.shoulder_euler, *_shoulder_target(G, w, triad))
    # --- elbow
    s4 = triad[0]
    if q4raw is None:
        q4raw = elbow_angle(xp, G, c4, s4m, sigma)
    cphi, sphi = math.cos(G.phi0), math.sin(G.phi0)
    cq4 = c4 * cphi + s4 * sphi
    sq4 = s4 * cphi - c4 * sphi
    da, db, dsing, dmiss = euler_solutions(xp, G.distal_euler, *_distal_target(G, w, triad, cq4, sq4, rot))
    s_sing = ssing < sing_tol
    d_sing = dsing < sing_tol
    if not xp.vector and (s_sing or d_sing):
        # Singular group: the free first angle keeps its reference value (scalars only;
        # the batch redoes these samples here).
        free = ref if hold is None else hold
        if s_sing:
            sa = sb = _held_shoulder(G, w, triad, free[0], sa[1])
        if d_sing:
            da = db = _held_distal(G, w, triad, cq4, sq4, rot, free[4], da[1])
    # --- wrap every candidate angle into its range and pick the pairs
    qs, vs, ds, tie_s, qd, vd, dd, tie_d, q4, v4, d4 = _choose(xp, G, sa, sb, da, db, q4raw, ref, need_dist)
    q = (qs[0], qs[1], qs[2], q4, qd[0], qd[1], qd[2])
    tie = xp.logic_or(xp.logic_or(tie_s, tie_d), xp.logic_or(s_sing, d_sing))
    if G.any_wide:
        tie = xp.logic_or(tie, True)
    miss = smiss + dmiss
    return BendSolution(q, vs + v4 + vd + miss, ds + d4 + dd, tie, s_sing, d_sing, miss)


def _shoulder_target(G: Geometry, w, triad):
    """``u = S b3`` and ``x = S^T b1`` of the shoulder rotation ``S = W L^T E^T`` (the Euler inputs).

    ``w``: the measured triad ``(n, m, n × m)``; ``triad``: :func:`local_triad`.
    ``L^T v`` and ``L c`` (elbow basis) are written out; the planar elbow has
    ``n0_z = m0_z = 0`` and ``k0 = (0, 0, -sigma)``.
    """
    _, yh, zh, (n00, n01, n02), (m00, m01, m02), _ = triad
    (nx, ny, nz), (mx, my, mz), (kx, ky, kz) = w
    w0, w1, w2 = G.b_basis[2]
    if G.planar:
        l1, l2, l3 = n00 * w0 + n01 * w1, m00 * w0 + m01 * w1, -yh * w2
    else:
        l1, l2, l3 = n00 * w0 + n01 * w1 + n02 * w2, m00 * w0 + m01 * w1 + m02 * w2, zh * w1 - yh * w2
    ux, uy, uz = l1 * nx + l2 * mx + l3 * kx, l1 * ny + l2 * my + l3 * ky, l1 * nz + l2 * mz + l3 * kz
    b1x, b1y, b1z = G.b[0]
    c1, c2, c3 = nx * b1x + ny * b1y + nz * b1z, mx * b1x + my * b1y + mz * b1z, kx * b1x + ky * b1y + kz * b1z
    if G.planar:
        v0, v1, v2 = n00 * c1 + m00 * c2, n01 * c1 + m01 * c2, -yh * c3
    else:
        v0, v1, v2 = n00 * c1 + m00 * c2, n01 * c1 + m01 * c2 + zh * c3, n02 * c1 + m02 * c2 - yh * c3
    e0, e1, e2 = G.basis_rows
    xx = e0[0] * v0 + e0[1] * v1 + e0[2] * v2
    xy = e1[0] * v0 + e1[1] * v1 + e1[2] * v2
    xz = e2[0] * v0 + e2[1] * v1 + e2[2] * v2
    return ux, uy, uz, xx, xy, xz


def _distal_target(G: Geometry, w, triad, cq4, sq4, rot):
    """The Euler inputs of the distal rotation, in the elbow basis: ``Wr' = Rz(-q4) L W^T R_H R_H0^T E``."""
    _, yh, zh, (n00, n01, n02), (m00, m01, m02), _ = triad
    (nx, ny, nz), (mx, my, mz), (kx, ky, kz) = w
    planar = G.planar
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
    return dux, duy, duz, dxx, dxy, dxz


def _held_shoulder(G: Geometry, w, triad, q1, q2):
    """The shoulder triple at a singularity with the free first angle held at ``q1`` [rad] (scalars)."""
    _, _, _, n0, m0, k0 = triad
    (nx, ny, nz), (mx, my, mz), (kx, ky, kz) = w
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
    return (q1, q2, singular_third(G.shoulder_euler, q1, q2, sp))


def _held_distal(G: Geometry, w, triad, cq4, sq4, rot, q5, q6):
    """The distal triple at a singularity with the free first angle held at ``q5`` [rad] (scalars)."""
    _, _, _, n0, m0, k0 = triad
    (nx, ny, nz), (mx, my, mz), (kx, ky, kz) = w
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    e0, e1, e2 = G.basis_rows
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
    return (q5, q6, singular_third(G.distal_euler, q5, q6, wp))


def _choose(xp, G: Geometry, sa, sb, da, db, q4raw, ref, need_dist):
    """Every angle wrapped into its range, and the better triple of each group (backend ``xp``).

    Returns:
        (shoulder q, violation, distance, tie, distal q, violation, distance, tie, q4, its violation, its distance).
    """
    lo, hi, wide = G.lower, G.upper, G.wide
    sols = []
    for off, pair in ((0, (sa, sb)), (4, (da, db))):
        for cand in pair:
            reps, viol, dist = [], 0.0, 0.0
            for j in range(3):
                r, v = limit_representative(xp, cand[j], lo[off + j], hi[off + j], wide[off + j], ref[off + j])
                reps.append(r)
                viol = viol + v
                if need_dist:
                    dist = dist + turn_distance_sq(xp, r, ref[off + j])
            sols.append((reps, viol, dist))
    qs, vs, ds, tie_s = pick_solution(xp, *sols[0], *sols[1])
    qd, vd, dd, tie_d = pick_solution(xp, *sols[2], *sols[3])
    q4, v4 = limit_representative(xp, q4raw, lo[3], hi[3], wide[3], ref[3])
    d4 = turn_distance_sq(xp, q4, ref[3]) if need_dist else 0.0
    return qs, vs, ds, tie_s, qd, vd, dd, tie_d, q4, v4, d4


def elbow_angle(xp, G: Geometry, c4, s4m, sigma):
    """The elbow angle [rad] of bend ``sigma`` (±1), before wrapping into its range.

    ``atan2(sigma s4m, c4) - phi0``; ``atan2`` is odd in its first argument
    (bitwise, also at ±0), so ``-atan2(s4m, c4) - phi0`` is the same number
    for ``sigma = -1`` (what the batch uses: one ``atan2`` for both bends).
    """
    return xp.atan2(sigma * s4m, c4) - G.phi0


def elbow_violation(xp, G: Geometry, c4, s4m, sigma, ref3, q4raw=None):
    """Limit violation [rad] of the elbow angle for bend ``sigma`` (±1) (``q4raw``: that angle, if known)."""
    q = elbow_angle(xp, G, c4, s4m, sigma) if q4raw is None else q4raw
    r, v = limit_representative(xp, q, G.lower[3], G.upper[3], G.wide[3], ref3)
    return v


def solve_best_bend(G: Geometry, n, m, c4, s4m, rot, ref, sing_tol, need_dist=True, hold=None):
    """Both elbow bends when needed; the better one (scalars).

    With ``need_dist=False`` the distances to ``ref`` are computed only
    when a tie needs them (same result, faster). ``hold``: see :func:`solve_bend`.

    Returns:
        The better :class:`BendSolution` (``tie`` also when the two bends tied).
    """
    vp = elbow_violation(SCALAR, G, c4, s4m, 1.0, ref[3])
    vm = elbow_violation(SCALAR, G, c4, s4m, -1.0, ref[3])
    if abs(vp - vm) > TIE_TOLERANCE:
        sol = solve_bend(SCALAR, G, n, m, c4, s4m, 1.0 if vp < vm else -1.0, rot, ref, sing_tol, need_dist, hold)
        if sol.tie and not need_dist:
            sol = solve_bend(SCALAR, G, n, m, c4, s4m, 1.0 if vp < vm else -1.0, rot, ref, sing_tol, True, hold)
        return sol
    a = solve_bend(SCALAR, G, n, m, c4, s4m, 1.0, rot, ref, sing_tol, True, hold)
    b = solve_bend(SCALAR, G, n, m, c4, s4m, -1.0, rot, ref, sing_tol, True, hold)
    take_b, tie = prefer_second(SCALAR, a.violation, a.distance, b.violation, b.distance)
    best = b if take_b else a
    return best._replace(tie=best.tie or tie)


def solve_best_bend_vector(G: Geometry, n, m, c4, s4m, rot, ref, sing_tol, need_dist=True):
    """Vectorised :func:`solve_best_bend` (same choices; ``ref`` floats or arrays).

    With ``need_dist=False`` the distances to ``ref`` are not computed (the
    caller redoes every tie). One ``atan2`` gives the elbow angle of both
    bends (:func:`elbow_angle`).

    Returns:
        A :class:`BendSolution` of (N,) arrays.
    """
    xp = VECTOR
    t4 = np.arctan2(s4m, c4)
    qp, qm = t4 - G.phi0, -t4 - G.phi0
    vp = elbow_violation(xp, G, c4, s4m, 1.0, ref[3], qp)
    vm = elbow_violation(xp, G, c4, s4m, -1.0, ref[3], qm)
    both = np.abs(vp - vm) <= TIE_TOLERANCE
    plus = (vp <= vm) | both
    sigma = np.where(plus, 1.0, -1.0)
    q4raw = np.where(plus, qp, qm)
    q, v, d, tie, ss, ds, miss = solve_bend(xp, G, n, m, c4, s4m, sigma, rot, ref, sing_tol, need_dist, q4raw=q4raw)
    shape = c4.shape
    v, d, miss, tie, ss, ds = (np.broadcast_to(x, shape) for x in (v, d, miss, tie, ss, ds))
    idx = np.flatnonzero(both)
    if idx.size:
        q = [np.array(np.broadcast_to(x, shape), dtype=float) for x in q]
        v, d, miss = (np.array(x, dtype=float) for x in (v, d, miss))
        tie, ss, ds = (np.array(x) for x in (tie, ss, ds))
        sub = _take(idx, n, m, c4, s4m, rot, ref)
        b = solve_bend(xp, G, *sub[:4], -1.0, sub[4], sub[5], sing_tol, need_dist, q4raw=qm[idx])
        bq = [np.broadcast_to(x, idx.shape) for x in b.q]
        take_b, t2 = prefer_second(xp, v[idx], d[idx], b.violation, b.distance)
        sel = idx[take_b]
        for j in range(7):
            q[j][sel] = bq[j][take_b]
        for mine, theirs in ((v, b.violation), (d, b.distance), (tie, b.tie), (ss, b.shoulder_singular),
                             (ds, b.distal_singular), (miss, b.missed)):  # fmt: skip
            mine[sel] = np.broadcast_to(theirs, idx.shape)[take_b]
        tie[idx] |= t2
    return BendSolution(tuple(q), v, d, tie, ss, ds, miss)


def _take(idx, n, m, c4, s4m, rot, ref):
    """The samples ``idx`` of the vectorised inputs (scalars stay scalars)."""

    def sub(t):
        return tuple(x[idx] if isinstance(x, np.ndarray) and x.ndim else x for x in t)

    return sub(n), sub(m), c4[idx], s4m[idx], sub(rot), sub(ref)
