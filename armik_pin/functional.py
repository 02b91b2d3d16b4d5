"""Functional joint centre: least-squares sphere fit.

The shoulder (gleno-humeral) centre is estimated functionally as the centre
of the sphere on which the elbow centre moves relative to the thorax over a
trial (the "sphere fit" family of functional methods; see Ehrig et al.,
J. Biomech. 39 (2006) 2798–2809, for a comparison with SCoRE). The fit is
the algebraic least-squares solution of ``|p|² = 2 p·c + (r² − |c|²)``
(linear in c and r² − |c|²), refined by Gauss–Newton on the geometric
residual ``|p − c| − r``; for points exactly on a sphere both are exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .exceptions import InputError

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
