"""Three-axis rotation groups: ``R = Rot(a1, q1) Rot(a2, q2) Rot(a3, q3)`` for arbitrary unit axes.

The shoulder (joints 1-3) and the wrist (joints 5-7) of an S-R-S arm are
such groups; their constants are :class:`~armik_pin.solvers.closed_form.swivel.EulerAxes`.

- :func:`euler_solutions`: both angle triples of a rotation (backend-generic:
  plain floats, numpy arrays or CasADi expressions), with the distance from
  a singularity and the rotation a non-orthogonal group cannot reach.
- :func:`singular_third`, :func:`rodrigues`, :func:`subproblem_angle`: the
  third angle at a singularity (plain floats).
- :func:`rotation_matrix`, :func:`decompositions`: the other configurations
  with the same arm pose (used by the EKF's branch check).

Angles in radians; vectors in the frame the group's axes are given in.
"""

from __future__ import annotations

import math

import numpy as np

from ...angles import limit_representative, wrap
from .branch import TIE_TOLERANCE
from ..backends import SCALAR
from .swivel import Geometry

__all__ = ["REACH_TOLERANCE", "decompositions", "euler_solutions", "rodrigues", "rotation_matrix", "singular_third",
           "subproblem_angle"]  # fmt: skip

_PI = math.pi

#: A rotation whose ``cos(q2 - gamma)`` of a non-orthogonal three-axis group
#: (see :func:`euler_solutions`) is outside ±1 by more than this is out of the group's
#: reach (rounding of an exact rotation stays below 1e-15; at the limit of
#: this tolerance the rotation is missed by at most ``sqrt(2e-12)`` ≈ 1.4e-6
#: rad, at a group's singularity, else by about 1e-12 rad).
REACH_TOLERANCE = 1e-12
_REACH_COS = 1.0 + REACH_TOLERANCE


def euler_solutions(xp, E, ux, uy, uz, xx, xy, xz):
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
    (p3x, p3y, p3z), (p1x, p1y, p1z) = E.p3, E.p1
    c0 = (p3x - au * a1x, p3y - au * a1y, p3z - au * a1z)
    h0 = (p1x - ax_ * a3x, p1y - ax_ * a3y, p1z - ax_ * a3z)
    n1c, n1s, n10 = _dots(E.v_c, E.v_s, c0, (gx, gy, gz))
    d1c, d1s, d10 = _dots(E.v_c, E.v_s, c0, (upx, upy, upz))
    n3c, n3s, n30 = _dots(E.y_c, E.y_s, h0, (hx, hy, hz))
    d3c, d3s, d30 = _dots(E.y_c, E.y_s, h0, (xpx, xpy, xpz))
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


def _dots(a, b, c, u):
    """The dot products ``(a·u, b·u, c·u)`` (components; floats, arrays or expressions)."""
    ux, uy, uz = u
    return (a[0] * ux + a[1] * uy + a[2] * uz, b[0] * ux + b[1] * uy + b[2] * uz, c[0] * ux + c[1] * uy + c[2] * uz)


def rodrigues(ax, v, c, s):
    """``Rot(ax, theta) v`` for unit ``ax`` with ``cos theta = c``, ``sin theta = s`` (scalars)."""
    kx, ky, kz = ax
    vx, vy, vz = v
    d = (kx * vx + ky * vy + kz * vz) * (1.0 - c)
    return (
        vx * c + (ky * vz - kz * vy) * s + kx * d,
        vy * c + (kz * vx - kx * vz) * s + ky * d,
        vz * c + (kx * vy - ky * vx) * s + kz * d,
    )


def subproblem_angle(ax, x, y):
    """Angle of the rotation about unit ``ax`` taking ``x`` to ``y`` (scalars)."""
    kx, ky, kz = ax
    cx, cy, cz = x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]
    kxv = kx * x[0] + ky * x[1] + kz * x[2]
    kyv = kx * y[0] + ky * y[1] + kz * y[2]
    return math.atan2(kx * cx + ky * cy + kz * cz, x[0] * y[0] + x[1] * y[1] + x[2] * y[2] - kxv * kyv)


def singular_third(E, q1, q2, target_p):
    """At a singularity, q3 given q1 and q2 from ``R p3`` (scalars): ``Rot(a3,q3) p3 = Rot(a2,-q2) Rot(a1,-q1) R p3``."""
    y = rodrigues(E.a1, target_p, math.cos(q1), -math.sin(q1))
    y = rodrigues(E.a2, y, math.cos(q2), -math.sin(q2))
    return subproblem_angle(E.a3, E.perp3, y)


def rotation_matrix(axis, angle: float) -> np.ndarray:
    """Rotation matrix about unit ``axis`` by ``angle`` [rad] (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def decompositions(G: Geometry, q) -> list[tuple[float, ...]]:
    """Every configuration with the same arm pose as ``q`` from the other solution of each three-axis group.

    The shoulder rotation ``Rot(b1, q1) Rot(b2, q2) Rot(b3, q3)`` and the
    distal one ``Rot(b5, q5) Rot(b6, q6) Rot(b7, q7)`` (product-of-exponentials
    axes at ``q = 0``) each have two angle triples (:func:`euler_solutions`); this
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
        r = rotation_matrix(axes[0], q[off]) @ rotation_matrix(axes[1], q[off + 1]) @ rotation_matrix(axes[2], q[off + 2])
        if euler is None:  # distal group: its axes are given in the elbow basis
            basis = np.asarray(G.basis, dtype=float)
            r = basis.T @ r @ basis
            euler = G.distal_euler
        a1 = np.asarray(euler.a1, dtype=float)
        a3 = np.asarray(euler.a3, dtype=float)
        u, x = r @ a3, r.T @ a1
        options = [q[off : off + 3]]
        for sol in euler_solutions(SCALAR, euler, *u.tolist(), *x.tolist())[:2]:
            reps, viol = [], 0.0
            for j in range(3):
                rj, vj = limit_representative(SCALAR, sol[j], lo[off + j], hi[off + j], wide[off + j], q[off + j])
                reps.append(rj)
                viol += vj
            d = max(abs(wrap(a - c)) for a, c in zip(reps, q[off : off + 3]))
            if viol <= TIE_TOLERANCE and d > 1e-6:
                options.append(tuple(reps))
                break  # one is q's own triple (to rounding), the other is the alternative
        groups.append(options)
    return [(*s, q[3], *d) for s in groups[0] for d in groups[1]]
