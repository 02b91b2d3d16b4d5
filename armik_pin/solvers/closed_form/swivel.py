"""The swivel circle of an S-R-S arm and the elbow on it at a measured height.

With the shoulder centre ``s`` and the wrist centre ``w`` known, the elbow
point ``e`` lies where the sphere ``|e - s| = l_u`` meets the sphere
``|e - w| = l_f``: a circle whose normal is ``n = (w - s) / |w - s|``, whose
centre is ``c = s + x n`` with ``x = (D² + l_u² - l_f²) / (2 D)``,
``D = |w - s|``, and whose radius is ``rho = sqrt(l_u² - x²)`` (paper
eq. 6-9, derived again). Everything here is in the model's base frame and
nothing assumes the paper's axes: "up" is ``arm.up``.

Swivel angle: on the circle, ``x_u`` is the unit vector from the centre to
the circle's lowest point (``-up`` projected on the circle's plane) and
``y_u = n × x_u``; the elbow is ``e = c + rho (cos psi x_u + sin psi y_u)``.
Its height above the shoulder along "up" is
``h = x (n·up) - rho |up_perp| cos psi`` (``|up_perp| = sqrt(1 - (n·up)²)``),
so a measured height fixes ``cos psi`` and leaves TWO elbow candidates,
``+psi`` (index 0, ``sin psi >= 0``) and ``-psi`` (index 1). ``H = rho
|up_perp|`` is half the circle's vertical range: when it is ~0 (arm straight
or shoulder-wrist line vertical) the height carries no swivel information.

Reach: the elbow joint can only make ``D`` between ``D_min`` and ``D_max``
(``sqrt((l_u ∓ r_f)² + a²)``, ``a`` the elbow's axial offset and
``r_f = sqrt(l_f² - a²)``); a wrist outside is clamped along ``n``.

The geometry kernels are written on components (x, y, z separately) with a
backend ``xp`` (:mod:`armik_pin.solvers.backends`: ``SCALAR``, plain floats,
for the streaming estimator; ``VECTOR``, numpy arrays of shape (N,); ``CASADI``
for the compiled kernels), so the batch, streaming and compiled estimators
run the very same formulas.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ...exceptions import InputError, ModelError
from ...inputs import as_rotations
from ..backends import VECTOR

#: Guard against division by zero in the kernels (values below it are
#: treated as zero by the callers' tests).
TINY = 1e-300

#: The wrist counts as out of reach when more than this [m] outside
#: ``[D_min, D_max]``; the measured height counts as outside the circle's
#: vertical range when more than this [m] beyond it.
CLAMP_TOLERANCE = 1e-9

#: Default of ``swivel_tolerance``: half vertical range of the swivel circle
#: [m] below which the height carries no swivel information.
SWIVEL_TOLERANCE = 1e-3


def _f3(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


class Geometry:
    """Constants of the closed-form solution derived from an arm model.

    All vectors are in the base frame at ``q = 0`` unless said otherwise
    (the product-of-exponentials form: the hand rotation is
    ``R(q) = Rot(b1, q1) ... Rot(b7, q7) R(0)`` with ``b_i`` the joint axes
    at ``q = 0``). Built once per arm by :func:`geometry`.
    """

    def __init__(self, arm, slack: float = 0.0) -> None:
        q0 = np.zeros(7)
        _, axes = arm.joint_axes(q0)
        s = np.asarray(arm.shoulder_position, dtype=float)
        e0 = arm.elbow_position(q0)
        w0 = arm.wrist_position(q0)
        r_h0 = arm.hand_pose(q0).rotation
        self.l_u = float(arm.upper_arm_length)
        self.l_f = float(arm.forearm_length)
        b4 = axes[3] / np.linalg.norm(axes[3])
        f0 = w0 - e0
        self.a = float(b4 @ f0)
        v0 = f0 - self.a * b4
        self.r_f = float(np.linalg.norm(v0))
        if self.r_f < 1e-6:
            raise ModelError(f"the wrist centre is on the elbow axis of joint {arm.joint_names[3]!r}")
        e1 = (e0 - s) / np.linalg.norm(e0 - s)
        e2 = np.cross(b4, e1)
        basis = np.column_stack([e1, e2, b4])  # world(q=0) <- elbow basis
        self.basis = basis
        self.phi0 = math.atan2(float(v0 @ e2), float(v0 @ e1))
        self.d_min = math.sqrt((self.l_u - self.r_f) ** 2 + self.a**2)
        self.d_max = math.sqrt((self.l_u + self.r_f) ** 2 + self.a**2)
        self.planar = abs(self.a) < 1e-12
        self.s = _f3(s)
        up = np.asarray(arm.up, dtype=float)
        self.up = _f3(up)
        self.g = float(np.linalg.norm(arm.gravity))
        # A unit vector perpendicular to up (fallback direction of x_u).
        trial = np.eye(3)[int(np.argmin(np.abs(up)))]
        perp = trial - (trial @ up) * up
        self.perp = _f3(perp / np.linalg.norm(perp))
        self.axes = np.array(axes, dtype=float)
        self.b = [_f3(ax / np.linalg.norm(ax)) for ax in axes]
        self.b_basis = [_f3(basis.T @ np.asarray(b)) for b in self.b]
        self.basis_rows = tuple(_f3(basis[i]) for i in range(3))
        self.r_h0 = tuple(_f3(r_h0[i]) for i in range(3))
        # E^T R_H0 (elbow basis <- hand frame at q = 0), and b7 in the hand frame.
        eh = basis.T @ r_h0
        self.basis_from_hand0 = tuple(_f3(eh[i]) for i in range(3))
        self.h7 = _f3(r_h0.T @ np.asarray(self.b[6]))
        self.wrist_in_hand = _f3(arm.wrist_in_hand)
        self.shoulder_euler = EulerAxes(*self.b[0:3])
        # Distal Euler axes in the elbow basis (the distal target is built there).
        self.distal_euler = EulerAxes(*self.b_basis[4:7])
        # ``slack`` [rad] widens every range (each kept under a full turn) for the discrete choices
        widen = [min(slack, max(0.0, (2.0 * math.pi - 1e-6 - (hi - lo)) / 2.0)) for lo, hi in zip(arm.lower, arm.upper)]
        self.lower = tuple(float(x) - w for x, w in zip(arm.lower, widen))
        self.upper = tuple(float(x) + w for x, w in zip(arm.upper, widen))
        self.centre = tuple(0.5 * (lo + hi) for lo, hi in zip(self.lower, self.upper))
        self.wide = tuple(hi - lo >= 2.0 * math.pi - 1e-12 for lo, hi in zip(self.lower, self.upper))
        self.any_wide = any(self.wide)
        self.e0 = _f3(e0)
        self.u0 = _f3(e0 - s)


class EulerAxes:
    """Constants of ``R = Rot(a1, q1) Rot(a2, q2) Rot(a3, q3)`` for three unit axes.

    ``a1·Rot(a2, q2) a3 = A cos q2 + B sin q2 + K`` with
    ``A = a1·a3 - (a1·a2)(a2·a3)``, ``B = a1·(a2 × a3)``,
    ``K = (a1·a2)(a2·a3)``; so ``q2 = gamma ± acos((a1·R a3 - K) / r)``
    with ``r = sqrt(A² + B²)``, ``gamma = atan2(B, A)``.
    """

    def __init__(self, a1, a2, a3) -> None:
        a1, a2, a3 = (np.asarray(a, dtype=float) for a in (a1, a2, a3))
        self.a1, self.a2, self.a3 = _f3(a1), _f3(a2), _f3(a3)
        self.k = float((a1 @ a2) * (a2 @ a3))
        big_a = float(a1 @ a3) - self.k
        big_b = float(a1 @ np.cross(a2, a3))
        self.r = math.hypot(big_a, big_b)
        if self.r < 1e-9:
            raise ModelError("three consecutive joint axes with a1 ∥ a2 or a2 ∥ a3 have no Euler decomposition")
        self.gamma = math.atan2(big_b, big_a)
        self.cg, self.sg = math.cos(self.gamma), math.sin(self.gamma)
        # Middle axis perpendicular to both others: then sin(q2 - gamma) = |a1 × R a3| exactly.
        self.orthogonal = abs(self.k) < 1e-12 and abs(self.r - 1.0) < 1e-12
        self.a2xa3 = _f3(np.cross(a2, a3))
        self.a2xa1 = _f3(np.cross(a2, a1))
        p3 = float(a2 @ a3) * a2
        p1 = float(a2 @ a1) * a2
        self.p3 = _f3(p3)
        self.p1 = _f3(p1)
        # Rot(a2, q2) a3 = (a3 - p3) cos q2 + (a2 × a3) sin q2 + p3, and
        # Rot(a2, -q2) a1 = (a1 - p1) cos q2 - (a2 × a1) sin q2 + p1
        self.v_c = _f3(a3 - p3)
        self.v_s = self.a2xa3
        self.y_c = _f3(a1 - p1)
        self.y_s = _f3(-np.cross(a2, a1))
        # A unit vector perpendicular to a3 (for the singular case).
        trial = np.eye(3)[int(np.argmin(np.abs(a3)))]
        perp = trial - (trial @ a3) * a3
        self.perp3 = _f3(perp / np.linalg.norm(perp))


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def geometry(arm, slack: float = 0.0) -> Geometry:
    """The closed-form constants of ``arm`` (computed once per model object and ``slack``).

    Args:
        arm: The arm model.
        slack: Widening [rad] of every joint range for the closed form's
            discrete choices (0: the model's limits); a range is never widened
            to a full turn.
    """
    per_arm = _CACHE.get(arm)
    if per_arm is None:
        per_arm = _CACHE[arm] = {}
    g = per_arm.get(slack)
    if g is None:
        g = per_arm[slack] = Geometry(arm, slack)
    return g


# --------------------------------------------------------------------- kernels
def wrist_kernel(G: Geometry, p, rot):
    """Wrist centre from the hand pose (components, base frame): ``p + R w_h`` [m].

    ``p``: hand position (3 components [m]); ``rot``: rotation base ← hand
    (9 components, row-major); floats, arrays or expressions.
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    wh = G.wrist_in_hand
    wx = p[0] + r00 * wh[0] + r01 * wh[1] + r02 * wh[2]
    wy = p[1] + r10 * wh[0] + r11 * wh[1] + r12 * wh[2]
    wz = p[2] + r20 * wh[0] + r21 * wh[1] + r22 * wh[2]
    return wx, wy, wz


def circle_kernel(xp, G: Geometry, wx, wy, wz):
    """Swivel circle from the wrist centre (components, base frame).

    Returns:
        dict with ``n`` (3), ``d`` (clamped |w - s|), ``c`` (3, centre),
        ``rho``, ``x`` (centre distance from s along n), ``c4``/``s4``
        (cos/|sin| of the in-plane forearm angle ``phi0 + q4``), ``nu``
        (n·up), ``hr`` (half vertical range ``rho |up_perp|``), ``xu``/``yu``
        (3 each, circle basis), ``reach`` (bool: clamped).
    """
    sx, sy, sz = G.s
    dx, dy, dz = wx - sx, wy - sy, wz - sz
    d = xp.sqrt(dx * dx + dy * dy + dz * dz)
    ok = d > 1e-12
    inv = xp.inv(xp.maximum(d, 1e-12))
    ux, uy, uz = G.up
    nx, ny, nz = xp.where3(ok, (dx * inv, dy * inv, dz * inv), (-ux, -uy, -uz))
    dc = xp.clip(d, G.d_min, G.d_max)
    reach = xp.abs(dc - d) > CLAMP_TOLERANCE
    lu, lf, rf = G.l_u, G.l_f, G.r_f
    c4 = xp.clip((dc * dc - lu * lu - lf * lf) / (2.0 * lu * rf), -1.0, 1.0)
    s4 = xp.sqrt(xp.maximum(1.0 - c4 * c4, 0.0))
    px = lu + rf * c4
    qq = xp.sqrt(rf * rf * s4 * s4 + G.a * G.a)
    x = lu * px / dc
    rho = lu * qq / dc
    cx, cy, cz = sx + x * nx, sy + x * ny, sz + x * nz
    nu = nx * ux + ny * uy + nz * uz
    tx, ty, tz = ux - nu * nx, uy - nu * ny, uz - nu * nz
    tn = xp.sqrt(tx * tx + ty * ty + tz * tz)
    tok = tn > 1e-12
    tinv = xp.inv(xp.maximum(tn, 1e-12))
    fx, fy, fz = G.perp
    fd = fx * nx + fy * ny + fz * nz
    gx, gy, gz = fx - fd * nx, fy - fd * ny, fz - fd * nz
    ginv = xp.inv(xp.maximum(xp.sqrt(gx * gx + gy * gy + gz * gz), 1e-12))
    xux, xuy, xuz = xp.where3(tok, (-tx * tinv, -ty * tinv, -tz * tinv), (gx * ginv, gy * ginv, gz * ginv))
    yux, yuy, yuz = ny * xuz - nz * xuy, nz * xux - nx * xuz, nx * xuy - ny * xux
    return {
        "n": (nx, ny, nz),
        "d": dc,
        "c": (cx, cy, cz),
        "rho": rho,
        "x": x,
        "c4": c4,
        "s4": s4,
        "nu": nu,
        "hr": rho * tn,
        "xu": (xux, xuy, xuz),
        "yu": (yux, yuy, yuz),
        "reach": reach,
    }


def candidates_kernel(xp, circ: dict, h):
    """The two elbow directions on the circle at height ``h`` [m] above the shoulder.

    Returns:
        (cos_psi, sin_psi, m0 (3), m1 (3), clamped) with ``m0``/``m1`` the
        unit directions from the centre to candidates 0 (``+psi``) and 1
        (``-psi``) and ``clamped`` True where the height was outside the
        circle's vertical range.
    """
    hr = circ["hr"]
    num = circ["x"] * circ["nu"] - h
    clamped = xp.abs(num) > hr + CLAMP_TOLERANCE
    cp = xp.clip(num / xp.maximum(hr, TINY), -1.0, 1.0)
    sp = xp.sqrt(xp.maximum(1.0 - cp * cp, 0.0))
    xux, xuy, xuz = circ["xu"]
    yux, yuy, yuz = circ["yu"]
    ax, ay, az = cp * xux, cp * xuy, cp * xuz
    bx, by, bz = sp * yux, sp * yuy, sp * yuz
    return cp, sp, (ax + bx, ay + by, az + bz), (ax - bx, ay - by, az - bz), clamped


def transport_kernel(xp, circ: dict, mx, my, mz, tolerance: float = 1e-9):
    """A previous elbow direction moved onto the current circle (held swivel).

    The direction is projected on the circle's plane and normalised; if its
    projection is shorter than ``tolerance`` (along the normal), the circle's
    ``x_u`` is used. Only ``circ["n"]`` and ``circ["xu"]`` are read.
    """
    nx, ny, nz = circ["n"]
    dn = mx * nx + my * ny + mz * nz
    px, py, pz = mx - dn * nx, my - dn * ny, mz - dn * nz
    pn = xp.sqrt(px * px + py * py + pz * pz)
    ok = pn > tolerance
    inv = xp.inv(xp.maximum(pn, tolerance))
    xux, xuy, xuz = circ["xu"]
    return xp.where(ok, px * inv, xux), xp.where(ok, py * inv, xuy), xp.where(ok, pz * inv, xuz)


def circle_at(circ: dict, j: int) -> dict:
    """Sample ``j`` of a vectorised circle (:func:`circle_kernel` on arrays) as plain floats."""
    out = {}
    for k, v in circ.items():
        out[k] = tuple(float(c[j]) for c in v) if isinstance(v, tuple) else (bool(v[j]) if k == "reach" else float(v[j]))
    return out


# ------------------------------------------------------------------ public API
@dataclass
class SwivelCircle:
    """The circle the elbow can lie on, for N wrist positions (base frame).

    Attributes:
        centre: Circle centre [m], shape (N, 3).
        normal: Unit normal, shoulder → wrist, shape (N, 3).
        radius: Radius [m], shape (N,) (0 for a straight planar arm).
        status: ``"reach_clamped"`` where the wrist was out of the elbow's
            reach (the circle is that of the wrist clamped along the
            normal), else ``"ok"``; shape (N,).
        lowest: Unit vector from the centre to the circle's lowest point
            (``x_u``, the swivel angle's zero), shape (N, 3).
        half_height: Half the circle's vertical range along "up"
            (``radius * |up_perp|``) [m], shape (N,).
    """

    centre: np.ndarray
    normal: np.ndarray
    radius: np.ndarray
    status: np.ndarray
    lowest: np.ndarray
    half_height: np.ndarray


def as_points(x: npt.ArrayLike, name: str) -> np.ndarray:
    """Validate an (N, 3) array of points or vectors (one (3,) is promoted)."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{name} must have shape (N, 3) [m, base frame], got {np.shape(x)}")
    return a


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
    r = as_rotations(hand_rotation, p.shape[0])
    return np.column_stack(wrist_kernel(geometry(arm), p.T, r.reshape(-1, 9).T))


def _rows(a: np.ndarray):
    t = np.ascontiguousarray(a.T)
    return tuple(t[i] for i in range(t.shape[0]))


def _stack(*cols) -> np.ndarray:
    return np.column_stack(cols)


def swivel_circle(arm, wrist: npt.ArrayLike) -> SwivelCircle:
    """The swivel circle of the elbow for given wrist centres.

    Args:
        arm: The arm model.
        wrist: Wrist centres in the base frame [m], shape (N, 3).

    Returns:
        The circles (see :class:`SwivelCircle`); non-finite wrists give NaN
        rows with status ``"missing"``.
    """
    w = as_points(wrist, "wrist")
    G = geometry(arm)
    bad = ~np.all(np.isfinite(w), axis=1)
    circ = circle_kernel(VECTOR, G, *_rows(np.where(bad[:, None], 0.0, w)))
    status = np.where(circ["reach"], "reach_clamped", "ok").astype(object)
    status[bad] = "missing"
    out = SwivelCircle(
        centre=_stack(*circ["c"]),
        normal=_stack(*circ["n"]),
        radius=np.array(circ["rho"], dtype=float),
        status=status.astype(str),
        lowest=_stack(*circ["xu"]),
        half_height=np.array(circ["hr"], dtype=float),
    )
    for arr in (out.centre, out.normal, out.radius, out.lowest, out.half_height):
        arr[bad] = np.nan
    return out


def elbow_candidates(
    arm, wrist: npt.ArrayLike, height: npt.ArrayLike, swivel_tolerance: float = SWIVEL_TOLERANCE
) -> tuple[np.ndarray, np.ndarray]:
    """The two elbow points on the swivel circle at a measured height.

    Args:
        arm: The arm model.
        wrist: Wrist centres in the base frame [m], shape (N, 3).
        height: Elbow heights above the shoulder centre along ``arm.up`` [m], shape (N,).
        swivel_tolerance: Half vertical range of the circle [m] below which
            the status is ``"swivel_unobservable"``.

    Returns:
        (candidates, status): elbow points [m] in the base frame, shape
        (N, 2, 3) (index 0 at swivel angle ``+psi``, 1 at ``-psi``; equal
        where the height is clamped), and one status per sample, shape (N,):
        ``missing``, ``reach_clamped``, ``swivel_unobservable``,
        ``height_clamped`` or ``ok`` (first that applies).
    """
    w = as_points(wrist, "wrist")
    h = np.asarray(height, dtype=float).reshape(-1)
    if h.shape[0] != w.shape[0]:
        raise InputError(f"height has {h.shape[0]} samples, wrist has {w.shape[0]}")
    G = geometry(arm)
    bad = ~(np.all(np.isfinite(w), axis=1) & np.isfinite(h))
    circ = circle_kernel(VECTOR, G, *_rows(np.where(bad[:, None], 0.0, w)))
    _, _, m0, m1, clamped = candidates_kernel(VECTOR, circ, np.where(bad, 0.0, h))
    rho = circ["rho"]
    out = np.empty((w.shape[0], 2, 3))
    for k in range(3):
        out[:, 0, k] = circ["c"][k] + rho * m0[k]
        out[:, 1, k] = circ["c"][k] + rho * m1[k]
    status = np.full(w.shape[0], "ok", dtype=object)
    status[clamped] = "height_clamped"
    status[circ["hr"] < swivel_tolerance] = "swivel_unobservable"
    status[circ["reach"]] = "reach_clamped"
    status[bad] = "missing"
    out[bad] = np.nan
    return out, status.astype(str)
