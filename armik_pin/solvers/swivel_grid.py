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
frame), written in the base frame, is
``r = Rot(n, psi) z - (a - g)`` with ``z = S0 R(0) f``. Two cases are used:

* **Constant swivel** (the global grid, :func:`grid_terms`): ``a`` is the
  second time derivative of ``v(psi)`` at constant ``psi``, i.e. the same
  combination of the second derivatives of ``u``, ``n × u`` and
  ``(n·u) n``. Then ``r = C alpha + S beta + gamma`` (``C = cos psi``,
  ``S = sin psi``) and ``|r|²`` summed over both sensors is a quadratic
  form in ``(C, S, 1)`` with six coefficients per sample: the squared
  residual of every grid angle is one ``(N, 6) @ (6, K)`` product.
* **A known path** (the local refinement, :func:`path_terms`): ``a`` is the
  sensor acceleration along the current estimate of ``psi(t)``. Then
  ``|r|² = c0 - 2 (A cos psi + B sin psi)``: the minimum over ``psi`` is
  ``atan2(B, A)``, with curvature ``2 sqrt(A² + B²)``.

Everything is in the base frame, in SI units, angles in radians. Arrays of
samples have the sample index first.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.signal import savgol_coeffs

__all__ = [
    "cross",
    "derivative_coefficients",
    "dot",
    "grid_terms",
    "path_terms",
    "poe_poses",
    "rotate_about",
    "second_derivative",
    "shoulder_rotations",
    "transport_reference",
]


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (..., 3) arrays."""
    return np.einsum("...i,...i->...", a, b)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays."""
    return np.cross(a, b)


def rotate_about(n: np.ndarray, v: np.ndarray, c, s) -> np.ndarray:
    """``Rot(n, psi) v`` (Rodrigues) with ``c = cos psi``, ``s = sin psi``; arrays broadcast, last axis 3."""
    c = np.asarray(c)[..., None]
    s = np.asarray(s)[..., None]
    return c * v + s * np.cross(n, v) + (1.0 - c) * dot(n, v)[..., None] * n


def shoulder_rotations(axes: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation of the upper arm, ``Rot(b1, q1) Rot(b2, q2) Rot(b3, q3)``.

    Args:
        axes: The first three joint axes at ``q = 0`` in the base frame, (3, 3) rows, unit.
        q: Shoulder angles [rad], shape (N, 3).

    Returns:
        Rotations (base frame, about the shoulder centre), shape (N, 3, 3).
    """
    out = np.broadcast_to(np.eye(3), (q.shape[0], 3, 3)).copy()
    for k in range(3):
        b = axes[k]
        c, s = np.cos(q[:, k]), np.sin(q[:, k])
        bx = np.array([[0.0, -b[2], b[1]], [b[2], 0.0, -b[0]], [-b[1], b[0], 0.0]])
        rk = c[:, None, None] * np.eye(3) + s[:, None, None] * bx + (1.0 - c)[:, None, None] * np.outer(b, b)
        out = out @ rk
    return out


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
        b = axes[k]
        c, s = np.cos(q[:, k]), np.sin(q[:, k])
        bx = np.array([[0.0, -b[2], b[1]], [b[2], 0.0, -b[0]], [-b[1], b[0], 0.0]])
        rk = c[:, None, None] * np.eye(3) + s[:, None, None] * bx + (1.0 - c)[:, None, None] * np.outer(b, b)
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
    prev = None if start is None else np.asarray(start, dtype=float)
    nl = n.tolist()
    ll = lowest.tolist()
    for i in range(n.shape[0]):
        nx, ny, nz = nl[i]
        if not (math.isfinite(nx) and math.isfinite(ny) and math.isfinite(nz)):
            continue
        if prev is None:
            x = ll[i]
        else:
            px, py, pz = prev
            dn = px * nx + py * ny + pz * nz
            px, py, pz = px - dn * nx, py - dn * ny, pz - dn * nz
            norm = math.sqrt(px * px + py * py + pz * pz)
            x = [px / norm, py / norm, pz / norm] if norm > 1e-6 else ll[i]
        out[i] = x
        prev = x
    return out


@functools.lru_cache(maxsize=1024)
def derivative_coefficients(window: int, order: int, pos: int | None = None) -> np.ndarray:
    """Savitzky-Golay weights of the second derivative [1/sample²] at position ``pos`` of a window (read-only)."""
    c = savgol_coeffs(window, order, deriv=2, pos=pos, use="dot")
    c.setflags(write=False)
    return c


def second_derivative(x: np.ndarray, runs: list[tuple[int, int]], window: int, dt: float) -> np.ndarray:
    """Second time derivative of sampled signals by local polynomial fits, run by run.

    Args:
        x: Signals, shape (N, M), sampled every ``dt`` [s].
        runs: ``(start, stop)`` index ranges of gap-free samples.
        window: Odd fit window [samples] (shortened for short runs).
        dt: Sampling interval [s].

    Returns:
        ``d²x/dt²``, shape (N, M) (zero on runs shorter than 4 samples, NaN outside the runs).
    """
    out = np.full(x.shape, np.nan)
    inv = 1.0 / (dt * dt)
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
        # interior: one correlation per column with the centred weights
        cw = derivative_coefficients(w, order)
        if n > 2 * half:
            lo = half
            hi = n - half
            acc = np.zeros((hi - lo, seg.shape[1]))
            for j in range(w):
                acc += cw[j] * seg[j:j + hi - lo]
            res[lo:hi] = acc
        # edges: the same fit evaluated off-centre
        for i in list(range(min(half, n))) + list(range(max(n - half, half), n)):
            start = min(max(i - half, 0), n - w)
            coeffs = derivative_coefficients(w, order, pos=i - start)
            res[i] = coeffs @ seg[start:start + w]
        out[a:b] = res * inv
    return out


def grid_terms(z: list[np.ndarray], u2: list[tuple[np.ndarray, np.ndarray, np.ndarray]], n: np.ndarray,
               gravity: np.ndarray, extra: list[np.ndarray] | None = None) -> np.ndarray:
    """Coefficients of the constant-swivel squared residual of both sensors.

    Args:
        z: Per sensor, ``S0 R(0) f`` (measured specific force turned into the
            base frame as if ``psi = 0``) [m/s²], shape (N, 3).
        u2: Per sensor, the second time derivatives of ``u``, ``n × u`` and
            ``(n·u) n`` [m/s²], each (N, 3).
        n: Unit shoulder-wrist directions, shape (N, 3).
        gravity: Gravity in the base frame [m/s²], (3,).
        extra: Per sensor, an acceleration [m/s²] added to the constant-swivel
            one whatever the angle (e.g. the part due to the swivel's own
            motion along a path), each (N, 3); ``None``: none.

    Returns:
        ``W`` of shape (N, 6) such that the squared residual at angle
        ``psi`` is ``W @ [C², S², 1, 2CS, 2C, 2S]`` [m²/s⁴].
    """
    w = np.zeros((n.shape[0], 6))
    for i, (zi, (uu, nu, pu)) in enumerate(zip(z, u2)):
        nz = np.cross(n, zi)
        pz = dot(n, zi)[:, None] * n
        alpha = zi - uu - (pz - pu)
        beta = nz - nu
        gamma = pz - pu + gravity
        if extra is not None:
            gamma = gamma - extra[i]
        w[:, 0] += dot(alpha, alpha)
        w[:, 1] += dot(beta, beta)
        w[:, 2] += dot(gamma, gamma)
        w[:, 3] += dot(alpha, beta)
        w[:, 4] += dot(alpha, gamma)
        w[:, 5] += dot(beta, gamma)
    return w


def grid_basis(psi: np.ndarray) -> np.ndarray:
    """``[C², S², 1, 2CS, 2C, 2S]`` for the grid angles ``psi`` [rad], shape (6, K)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([c * c, s * s, np.ones_like(c), 2 * c * s, 2 * c, 2 * s])


def path_terms(z: list[np.ndarray], acc: list[np.ndarray], n: np.ndarray,
               gravity: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients of the squared residual of both sensors for given sensor accelerations.

    Args:
        z: Per sensor, ``S0 R(0) f`` [m/s²], shape (N, 3) (see :func:`grid_terms`).
        acc: Per sensor, its acceleration in the base frame [m/s²], shape (N, 3).
        n: Unit shoulder-wrist directions, shape (N, 3).
        gravity: Gravity in the base frame [m/s²], (3,).

    Returns:
        ``(c0, A, B)``, each (N,): the squared residual is
        ``c0 - 2 (A cos psi + B sin psi)`` [m²/s⁴].
    """
    c0 = np.zeros(n.shape[0])
    big_a = np.zeros(n.shape[0])
    big_b = np.zeros(n.shape[0])
    for zi, ai in zip(z, acc):
        x = ai - gravity
        nz_ = dot(n, zi)
        nx_ = dot(n, x)
        c0 += dot(zi, zi) + dot(x, x) - 2.0 * nz_ * nx_
        big_a += dot(zi, x) - nz_ * nx_
        big_b += dot(np.cross(n, zi), x)
    return c0, big_a, big_b
