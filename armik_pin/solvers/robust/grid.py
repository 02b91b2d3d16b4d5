"""Kernels of the swivel-angle filter (method ``robust``): the accelerometers for every swivel angle.

Given the hand pose, an S-R-S arm has one free parameter: the swivel angle
``psi`` of the elbow about the shoulder-wrist line ``n`` (unit, base frame).
Turning the elbow by ``psi`` about that line turns the whole upper arm
rigidly about it (the wrist stays where it is), so with ``S0`` the shoulder
rotation at ``psi = 0`` the shoulder rotation is ``S(psi) = Rot(n, psi) S0``.
For a sensor whose origin is ``d`` from the shoulder centre at ``q = 0`` and
whose frame is ``R(0)`` (base frame), with ``u = S0 d``:

* its position relative to the shoulder is
  ``v(psi) = cos psi u + sin psi (n × u) + (1 - cos psi) (n·u) n``;
* its frame is ``Rot(n, psi) S0 R(0)``.

``psi`` is measured from a reference direction ``x_ref`` on the circle's
plane that is carried from sample to sample by parallel transport
(:func:`transport_reference`), so a constant ``psi`` is a constant physical
swivel and the angle never jumps where the shoulder-wrist line passes the
vertical (the lowest point of the circle, the paper's zero, is undefined
there).

The residual of one accelerometer (measured specific force ``f`` in the
sensor frame, sensor acceleration ``a`` and gravity ``g`` in the base
frame), written in the base frame, is ``r = Rot(n, psi) z - (a - g)`` with
``z = S0 R(0) f``. At constant swivel, ``a`` is the same combination of the
second time derivatives of ``u``, ``n × u`` and ``(n·u) n`` as ``v`` is of
them, so ``r = C alpha + S beta + gamma`` (``C = cos psi``, ``S = sin psi``)
and ``|r|²`` is a quadratic form in ``(C, S, 1)`` with six coefficients per
sample (:func:`quadratic_form`): the squared residual of every grid angle
is one ``(N, 6) @ (6, K)`` product (:func:`grid_basis`), and its local
minimum is a few Newton steps (:func:`local_minimum`). An acceleration that
does not depend on the angle (``extra``: e.g. the swivel's own motion along
a path) enters ``gamma``.

The kernels work on components with a backend ``xp`` —
:data:`~armik_pin.solvers.closed_form.swivel.SCALAR` (floats, the streaming estimator)
or :data:`~armik_pin.solvers.closed_form.swivel.VECTOR` (numpy arrays over samples, the
batch estimator) — as :mod:`armik_pin.solvers.closed_form.swivel` does, so both run the
same formulas. Vectors are 3-tuples and matrices 9-tuples (row-major) of
components. Everything is in the base frame, SI units, angles in radians.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.ndimage import correlate1d
from scipy.signal import savgol_coeffs

#: Shortest projection [unit] of the carried reference direction on a circle's plane (else the lowest point).
TRANSPORT_TOLERANCE = 1e-6

__all__ = [
    "derivative_coefficients",
    "fit_weights",
    "grid_basis",
    "local_minimum",
    "moving_terms",
    "poe_poses",
    "quadratic_form",
    "rotate_about",
    "second_derivative",
    "sensor_terms",
    "shoulder_rotation",
    "transport_reference",
]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _mat_vec(m, v):
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])  # fmt: skip


def _mat_mat(a, b):
    return tuple(
        a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j] for i in range(3) for j in range(3)
    )


def axis_rotation(b, c, s):
    """``Rot(b, angle)`` as 9 components, ``b`` a constant unit axis, ``c``/``s`` its angle's cos/sin."""
    x, y, z = b
    t = 1.0 - c
    return (c + t * x * x, t * x * y - s * z, t * x * z + s * y,
            t * x * y + s * z, c + t * y * y, t * y * z - s * x,
            t * x * z - s * y, t * y * z + s * x, c + t * z * z)  # fmt: skip


def shoulder_rotation(xp, axes, q1, q2, q3):
    """Upper-arm rotation ``Rot(b1, q1) Rot(b2, q2) Rot(b3, q3)`` (9 components, base frame).

    Args:
        xp: Backend.
        axes: The first three joint axes at ``q = 0`` (3 unit 3-tuples, base frame).
        q1, q2, q3: Shoulder angles [rad].
    """
    r = None
    for b, q in zip(axes, (q1, q2, q3)):
        rk = axis_rotation(b, xp.cos(q), xp.sin(q))
        r = rk if r is None else _mat_mat(r, rk)
    return r


def rotate_about(n, v, c, s):
    """``Rot(n, psi) v`` (Rodrigues) with ``c = cos psi``, ``s = sin psi`` (components)."""
    k = _cross(n, v)
    p = (1.0 - c) * _dot(n, v)
    return (c * v[0] + s * k[0] + p * n[0], c * v[1] + s * k[1] + p * n[1], c * v[2] + s * k[2] + p * n[2])


def sensor_terms(s0, n, d, r0f):
    """A sensor's vectors at ``psi = 0`` (base frame).

    Args:
        s0: Shoulder rotation at ``psi = 0`` (9 components).
        n: Unit shoulder-wrist direction.
        d: Sensor origin minus shoulder centre at ``q = 0`` [m] (constant 3-tuple).
        r0f: ``R(0) f``, the measured specific force turned by the sensor's frame at ``q = 0`` [m/s²].

    Returns:
        ``(u, n × u, (n·u) n, z)`` [m, m, m, m/s²], each 3 components.
    """
    u = _mat_vec(s0, d)
    nu = _cross(n, u)
    dn = _dot(n, u)
    return u, nu, (dn * n[0], dn * n[1], dn * n[2]), _mat_vec(s0, r0f)


def quadratic_form(z, uu, nu2, pu2, n, gravity, extra=None):
    """Coefficients of one sensor's constant-swivel squared residual.

    Args:
        z: ``S0 R(0) f`` [m/s²] (see :func:`sensor_terms`).
        uu, nu2, pu2: Second time derivatives of ``u``, ``n × u``, ``(n·u) n`` [m/s²].
        n: Unit shoulder-wrist direction.
        gravity: Gravity [m/s²] (constant 3-tuple).
        extra: Optional acceleration [m/s²] added whatever the angle.

    Returns:
        6 coefficients ``w`` [m²/s⁴]: the squared residual at angle ``psi`` is
        ``w · [C², S², 1, 2CS, 2C, 2S]``.
    """
    nz = _cross(n, z)
    dz = _dot(n, z)
    pz = (dz * n[0], dz * n[1], dz * n[2])
    alpha = tuple(z[i] - uu[i] - pz[i] + pu2[i] for i in range(3))
    beta = tuple(nz[i] - nu2[i] for i in range(3))
    gamma = tuple(pz[i] - pu2[i] + gravity[i] for i in range(3))
    if extra is not None:
        gamma = tuple(gamma[i] - extra[i] for i in range(3))
    return (_dot(alpha, alpha), _dot(beta, beta), _dot(gamma, gamma), _dot(alpha, beta), _dot(alpha, gamma),
            _dot(beta, gamma))  # fmt: skip


def moving_terms(uu, nu2, u, nu, pu, u1, nu1, pu1, rate, accel):
    """Second derivatives that make :func:`quadratic_form` model a swivel moving at ``rate`` and ``accel``.

    Along ``psi(t)``, ``d²v/dt²`` adds to the constant-swivel acceleration
    ``2 psi' dv/dpsi/dt + psi'' dv/dpsi + psi'² d²v/dpsi²`` with
    ``n × v = C n×u + S ((n·u) n - u)`` and ``n × (n × v) = C ((n·u) n - u) - S n×u``
    (``n`` held at the sample's value); all are again of the form ``C (.) + S (.)``,
    so the residual stays a quadratic form in ``(C, S, 1)``.

    Args:
        uu, nu2: Second time derivatives of ``u`` and ``n × u`` [m/s²].
        u, nu, pu: ``u``, ``n × u``, ``(n·u) n`` [m].
        u1, nu1, pu1: Their first time derivatives [m/s].
        rate: Swivel rate ``psi'`` [rad/s].
        accel: Swivel acceleration ``psi''`` [rad/s²].

    Returns:
        The replacements of ``uu`` and ``nu2`` (``pu2`` is unchanged).
    """
    r2 = rate * rate
    uu_m = tuple(uu[i] + 2.0 * rate * nu1[i] + accel * nu[i] + r2 * (pu[i] - u[i]) for i in range(3))
    nu_m = tuple(nu2[i] + 2.0 * rate * (pu1[i] - u1[i]) + accel * (pu[i] - u[i]) - r2 * nu[i] for i in range(3))
    return uu_m, nu_m


def grid_basis(psi: np.ndarray) -> np.ndarray:
    """``[C², S², 1, 2CS, 2C, 2S]`` for the grid angles ``psi`` [rad], shape (6, K)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([c * c, s * s, np.ones_like(c), 2 * c * s, 2 * c, 2 * s])


def local_minimum(xp, w, psi, span: float, step: float, iterations: int):
    """Minimum of the quadratic form ``w`` near ``psi``: Newton steps, each at most ``step``, within ``span``.

    Where the curvature is not positive the step is a gradient step of
    length ``step``.

    Args:
        xp: Backend.
        w: The 6 coefficients of :func:`quadratic_form` (summed over the sensors).
        psi: Start [rad].
        span: Largest distance from the start [rad].
        step: Largest step [rad].
        iterations: Newton steps.

    Returns:
        (angle [rad], squared residual there [m²/s⁴], half its curvature [m²/s⁴/rad²]).
    """
    a1, a2, a3, a4, a5, a6 = w
    lo, hi = psi - span, psi + span
    x = psi
    for _ in range(iterations):
        c, s = xp.cos(x), xp.sin(x)
        cc, ss, cs = c * c, s * s, c * s
        d1 = 2.0 * ((a2 - a1) * cs + a4 * (cc - ss) - a5 * s + a6 * c)
        d2 = 2.0 * ((a2 - a1) * (cc - ss) - 4.0 * a4 * cs - a5 * c - a6 * s)
        newton = -d1 / xp.where(d2 > 0.0, d2, 1.0)
        descent = xp.where(d1 > 0.0, -step, step)
        x = xp.clip(x + xp.clip(xp.where(d2 > 0.0, newton, descent), -step, step), lo, hi)
    c, s = xp.cos(x), xp.sin(x)
    cc, ss, cs = c * c, s * s, c * s
    f = a1 * cc + a2 * ss + a3 + 2.0 * a4 * cs + 2.0 * a5 * c + 2.0 * a6 * s
    d2 = 2.0 * ((a2 - a1) * (cc - ss) - 4.0 * a4 * cs - a5 * c - a6 * s)
    return x, xp.maximum(f, 0.0), xp.maximum(0.5 * d2, 0.0)


def poe_poses(axes: np.ndarray, points: np.ndarray, q: np.ndarray, r0: np.ndarray,
              p0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frame poses by the product of exponentials of revolute joints, for many configurations.

    ``T(q) = exp(xi_1 q_1) ... exp(xi_m q_m) T(0)`` with ``xi_k`` the rotation
    about the axis ``axes[k]`` through ``points[k]`` (both at ``q = 0``, base frame).

    Args:
        axes: Unit joint axes at q = 0, shape (m, 3) (base frame).
        points: A point on each axis at q = 0 [m], shape (m, 3).
        q: Joint angles [rad], shape (N, m).
        r0: Frame rotation at q = 0, (3, 3).
        p0: Frame origin at q = 0 [m], (3,).

    Returns:
        (rotations (N, 3, 3), origins (N, 3)) in the base frame.
    """
    n = q.shape[0]
    rot = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    trans = np.zeros((n, 3))
    for k in range(axes.shape[0]):
        rk = np.array(axis_rotation(tuple(axes[k]), np.cos(q[:, k]), np.sin(q[:, k]))).T.reshape(n, 3, 3)
        tk = points[k] - rk @ points[k]
        trans = trans + np.einsum("nij,nj->ni", rot, tk)
        rot = rot @ rk
    return rot @ r0, trans + rot @ p0


def transport_reference(n: np.ndarray, lowest: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """The swivel reference direction carried along the samples by parallel transport.

    Args:
        n: Unit shoulder-wrist directions, shape (N, 3) (NaN rows: gaps).
        lowest: Each circle's lowest-point direction (fallback), shape (N, 3).
        start: Direction to carry into the first sample (default: its lowest point).

    Returns:
        Unit directions perpendicular to ``n``, shape (N, 3) (NaN in gaps).
    """
    out = np.full(n.shape, np.nan)
    prev = None if start is None else tuple(float(x) for x in start)
    nl = n.tolist()
    ll = lowest.tolist()
    for i in range(n.shape[0]):
        prev = transport_step(prev, nl[i], ll[i])
        if prev is not None:
            out[i] = prev
    return out


def transport_step(prev, n, lowest):
    """One step of :func:`transport_reference` (floats): ``prev`` carried onto the plane normal to ``n``.

    Returns ``lowest`` when there is no previous direction or it is along
    ``n`` (projection shorter than :data:`TRANSPORT_TOLERANCE`); ``prev`` unchanged when ``n``
    is not finite (a gap). The arithmetic of :func:`~armik_pin.solvers.closed_form.swivel.transport_kernel`
    (which the compiled streaming step runs) in plain floats, inlined: this loop runs once per
    sample of a recording.
    """
    nx, ny, nz = n
    if not (math.isfinite(nx) and math.isfinite(ny) and math.isfinite(nz)):
        return prev
    if prev is None:
        return tuple(lowest)
    px, py, pz = prev
    dn = px * nx + py * ny + pz * nz
    px, py, pz = px - dn * nx, py - dn * ny, pz - dn * nz
    norm = math.sqrt(px * px + py * py + pz * pz)
    if not norm > TRANSPORT_TOLERANCE:
        return tuple(lowest)
    inv = 1.0 / norm
    return (px * inv, py * inv, pz * inv)


def fit_weights(tau: np.ndarray, at, degree: int, deriv: int = 0) -> np.ndarray:
    """Weights of a least-squares polynomial through samples at uneven times: ``w @ y`` is its ``deriv``-th derivative at ``at``.

    Args:
        tau: The samples' times, (m,) (any unit, e.g. [s] or sampling steps).
        at: Where to evaluate, in the unit of ``tau``: a number, or (k,).
        degree: Polynomial degree (at most ``m - 1``).
        deriv: Derivative order (0: the value).

    Returns:
        The weights, (m,) for a number ``at``, else (k, m) [1/unit^deriv]. The times are scaled
        to their span first, so the normal equations stay well conditioned whatever the unit.
    """
    at_v = np.atleast_1d(np.asarray(at, dtype=float))
    scale = max(float(np.max(np.abs(tau))), float(np.max(np.abs(at_v))), 1e-300)
    V = np.vander(np.asarray(tau, dtype=float) / scale, degree + 1, increasing=True)
    p = np.arange(degree + 1)
    falling = np.array([math.prod(range(k - deriv + 1, k + 1)) if k >= deriv else 0 for k in p], dtype=float)
    E = falling * (at_v[:, None] / scale) ** np.maximum(p - deriv, 0)
    W = E @ np.linalg.solve(V.T @ V, V.T) / scale**deriv
    return W[0] if np.ndim(at) == 0 else W


@functools.lru_cache(maxsize=1024)
def derivative_coefficients(window: int, order: int, pos: int | None = None, deriv: int = 2) -> np.ndarray:
    """Savitzky-Golay weights of the ``deriv``-th derivative [1/sample^deriv] at position ``pos`` of a window (read-only)."""
    c = savgol_coeffs(window, order, deriv=deriv, pos=pos, use="dot")
    c.setflags(write=False)
    return c


@functools.lru_cache(maxsize=256)
def _edge_coefficients(window: int, order: int, deriv: int) -> tuple[np.ndarray, np.ndarray]:
    """Fit weights at the first and the last ``window // 2`` positions of a window, (half, window) each (read-only)."""
    half = window // 2
    left = np.array([derivative_coefficients(window, order, p, deriv) for p in range(half)]).reshape(half, window)
    right = np.array([derivative_coefficients(window, order, window - half + p, deriv) for p in range(half)])
    right = right.reshape(half, window)
    for m in (left, right):
        m.setflags(write=False)
    return left, right


def second_derivative(x: np.ndarray, runs: list[tuple[int, int]], window: int, dt: float,
                      deriv: int = 2) -> np.ndarray:
    """Second (or ``deriv``-th) time derivative of sampled signals by local polynomial fits, run by run.

    Args:
        x: Signals, shape (N, M), sampled every ``dt`` [s].
        runs: ``(start, stop)`` index ranges of gap-free samples.
        window: Odd fit window [samples] (shortened for short runs).
        dt: Sampling interval [s].
        deriv: 1 or 2.

    Returns:
        The derivative, shape (N, M) (zero on runs shorter than 4 samples, NaN outside the runs).
    """
    out = np.full(x.shape, np.nan)
    inv = 1.0 / dt**deriv
    for a, b in runs:
        n = b - a
        if n < 4:
            out[a:b] = 0.0
            continue
        w = min(window, n if n % 2 else n - 1)
        order = 3 if w >= 5 else 2
        half = w // 2
        seg = x[a:b]
        res = np.empty_like(seg)
        cw = derivative_coefficients(w, order, None, deriv)
        # (w <= n): the interior by the centred fit, sum_j cw[j] seg[i - half + j] (a correlation),
        # the ends by off-centre fits over the first and the last w samples
        res[half:n - half] = correlate1d(seg, cw, axis=0, mode="nearest")[half:n - half]
        left, right = _edge_coefficients(w, order, deriv)
        res[:half] = left @ seg[:w]
        res[n - half:] = right @ seg[n - w:]
        out[a:b] = res * inv
    return out
