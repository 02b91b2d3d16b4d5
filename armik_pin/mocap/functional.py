"""Functional joint centres: least-squares sphere fit and SCoRE.

The shoulder (gleno-humeral) centre is estimated functionally over a trial
(Ehrig et al., J. Biomech. 39 (2006) 2798–2809, compare both families):

* :func:`fit_sphere` — the centre of the sphere on which the elbow centre
  moves relative to the thorax: the algebraic least-squares solution of
  ``|p|² = 2 p·c + (r² − |c|²)`` (linear in c and r² − |c|²), refined by
  Gauss–Newton on the geometric residual ``|p − c| − r``; for points
  exactly on a sphere both are exact. Assumes a centre fixed in the thorax.
* :func:`fit_score` — SCoRE: the point fixed both in the thorax and in a
  rigid upper-arm marker cluster; it also gives the centre in every frame
  (carried by the cluster), i.e. the shoulder's translation relative to the
  thorax.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..exceptions import InputError

#: Smallest ratio of the smallest to the largest principal spread of the
#: points for the fit to be trusted (points nearly on a line or a plane
#: through a great circle leave the centre poorly determined).
MIN_SPREAD_RATIO = 0.02


@dataclass
class SphereFit:
    """Result of :func:`fit_sphere`.

    Attributes:
        centre: Sphere centre in the frame of the points [m], shape (3,).
        radius: Sphere radius [m].
        rms: RMS geometric residual ``|p − c| − r`` [m].
        n_used: Points used (non-finite ones are skipped).
        spread: Principal standard deviations of the points [m], shape (3,), descending.
    """

    centre: np.ndarray
    radius: float
    rms: float
    n_used: int
    spread: np.ndarray


def fit_sphere(points: npt.ArrayLike, iterations: int = 20, tol: float = 1e-12) -> SphereFit:
    """Least-squares sphere through points.

    Args:
        points: Points [m], shape (N, 3); rows with a NaN are skipped.
        iterations: Most Gauss–Newton refinement steps.
        tol: Stop when a step is shorter than this [m].

    Returns:
        The fit.

    Raises:
        InputError: Fewer than 10 finite points, or points that do not span
            enough of a sphere to locate its centre.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points must have shape (N, 3) [m], got {p.shape}")
    p = p[np.all(np.isfinite(p), axis=1)]
    n = p.shape[0]
    if n < 10:
        raise InputError(f"a sphere fit needs at least 10 finite points, got {n}")
    mean = p.mean(axis=0)
    spread = np.linalg.svd(p - mean, compute_uv=False) / np.sqrt(n)
    if spread[0] <= 0 or spread[-1] / spread[0] < MIN_SPREAD_RATIO:
        raise InputError(
            f"the points span too little of a sphere for a functional centre (principal spreads "
            f"{np.round(spread * 1000, 2).tolist()} mm; the smallest must be at least "
            f"{MIN_SPREAD_RATIO} of the largest): the elbow must move in more than one plane"
        )
    q = p - mean  # centred for conditioning
    a = np.column_stack([2.0 * q, np.ones(n)])
    b = np.sum(q * q, axis=1)
    sol = np.linalg.lstsq(a, b, rcond=None)[0]
    c = sol[:3]
    for _ in range(iterations):
        d = q - c
        dist = np.linalg.norm(d, axis=1)
        r = dist.mean()
        jac = np.column_stack([-d / dist[:, None], -np.ones(n)])
        res = dist - r
        step = np.linalg.lstsq(jac, -res, rcond=None)[0]
        c = c + step[:3]
        if np.linalg.norm(step[:3]) < tol:
            break
    dist = np.linalg.norm(q - c, axis=1)
    r = float(dist.mean())
    return SphereFit(
        centre=c + mean,
        radius=r,
        rms=float(np.sqrt(np.mean((dist - r) ** 2))),
        n_used=n,
        spread=spread,
    )


@dataclass
class ScoreFit:
    """Result of :func:`fit_score`.

    Attributes:
        centre_parent: Joint centre in the parent frame (here the thorax frame) [m], (3,).
        centre_child: Joint centre in the child segment's cluster frame [m], (3,).
        rms: RMS distance between the two per-frame estimates of the centre [m].
        n_used: Frames used.
    """

    centre_parent: np.ndarray
    centre_child: np.ndarray
    rms: float
    n_used: int

    def trajectory(self, rotations: npt.ArrayLike, origins: npt.ArrayLike) -> np.ndarray:
        """Per-frame centre carried by the child segment, in the parent frame [m], (N, 3)."""
        r = np.asarray(rotations, dtype=float)
        o = np.asarray(origins, dtype=float)
        return np.einsum("nij,j->ni", r, self.centre_child) + o


def fit_score(rotations: npt.ArrayLike, origins: npt.ArrayLike) -> ScoreFit:
    """Symmetrical centre of rotation estimation (SCoRE).

    Ehrig, Taylor, Duda & Heller, "A survey of formal methods for
    determining the centre of rotation of ball joints", J. Biomech. 39
    (2006) 2798–2809: the centre is a point fixed in both segments, so with
    the child segment's pose ``(R_k, o_k)`` in the parent frame it solves,
    in the least-squares sense, ``c_parent = R_k c_child + o_k`` for every
    frame k (linear in both unknowns).

    Args:
        rotations: Parent←child rotations, (N, 3, 3); frames with a NaN are skipped.
        origins: Child frame origins in the parent frame [m], (N, 3).

    Returns:
        The fit.

    Raises:
        InputError: Fewer than 10 usable frames, or rotations that do not
            span enough directions (the centre is then undetermined).
    """
    r = np.asarray(rotations, dtype=float)
    o = np.asarray(origins, dtype=float)
    if r.ndim != 3 or r.shape[1:] != (3, 3) or o.shape != (r.shape[0], 3):
        raise InputError(f"rotations must be (N, 3, 3) and origins (N, 3), got {r.shape} and {o.shape}")
    ok = np.all(np.isfinite(r.reshape(-1, 9)), axis=1) & np.all(np.isfinite(o), axis=1)
    r, o = r[ok], o[ok]
    n = r.shape[0]
    if n < 10:
        raise InputError(f"SCoRE needs at least 10 frames with the segment's pose, got {n}")
    a = np.concatenate([np.broadcast_to(np.eye(3), (n, 3, 3)), -r], axis=2).reshape(3 * n, 6)
    b = o.reshape(3 * n)
    sv = np.linalg.svd(a, compute_uv=False)
    if sv[-1] < MIN_SPREAD_RATIO * sv[0]:
        raise InputError(
            "the segment rotates too little (or about one axis only) for a SCoRE centre: "
            f"singular values {np.round(sv, 4).tolist()}"
        )
    x = np.linalg.lstsq(a, b, rcond=None)[0]
    res = (a @ x - b).reshape(n, 3)
    return ScoreFit(
        centre_parent=x[:3], centre_child=x[3:], rms=float(np.sqrt(np.mean(np.sum(res**2, axis=1)))), n_used=n
    )
