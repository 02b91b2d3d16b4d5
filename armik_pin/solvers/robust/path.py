"""Gauss-Newton on the whole swivel trajectory, with the swivel's own motion in the model (method ``robust``).

The local stage of :mod:`armik_pin.solvers.robust.offline` (:mod:`~armik_pin.solvers.robust.smoothing`) measures ``psi`` sample by
sample with the sensor accelerations of a *constant* swivel. During fast
motion the swivel itself moves, and the accelerometers see
``2 psi' dv/dpsi/dt + psi'' dv/dpsi + psi'² d²v/dpsi²`` more
(:func:`~armik_pin.solvers.robust.grid.moving_terms`). Feeding a previous
path's rate back into the model does not converge (the map from a path to
the next is not a contraction: tried, the residual grew from pass to pass);
so here ``psi'`` and ``psi''`` are linear functions of the unknown
trajectory itself (local polynomial fits over ``h`` samples each
side, :data:`HALF_TIME`) and the whole trajectory is solved by Gauss-Newton:

    minimise  sum_t w_t |r_t(psi)|² / sigma²  +  sum_t (psi_{t+1} - 2 psi_t + psi_{t-1})² / tau

with ``r_t`` the six accelerometer residuals of sample ``t`` (both sensors,
base frame), ``w_t`` Student-t weights (iteratively re-weighted) and
``tau = 2/3 psd dt³`` the white-acceleration prior of the smoother. Each
residual depends on ``2 h + 1`` neighbouring angles, so the normal
matrix is banded (half-bandwidth ``2 h``) and each step is one banded
Cholesky solve.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded

from .grid import derivative_coefficients

__all__ = ["refine_path"]

#: Half width of the polynomial fits that give the swivel's rate and acceleration: this long [s],
#: at least :data:`HALF_MIN` and at most :data:`HALF_MAX` samples (the normal matrix's bandwidth).
HALF_TIME = 0.07
HALF_MIN = 2
HALF_MAX = 10

#: Largest change of the angle per Gauss-Newton step [rad], and in all [rad] (the constant-swivel
#: estimate it starts from is within a few degrees; a larger change is a divergence, not a correction).
MAX_STEP = 0.2
MAX_CHANGE = 0.35

#: The iterations stop when no angle moves by more than this [rad] in a step (the steps shrink
#: about fourfold per iteration as the Student-t weights settle: what is left is below 0.02°).
TOLERANCE = 1e-3

#: The distinct entries (p <= q) of a symmetric 3 x 3 matrix, and where each of the nine comes from.
PAIRS = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
SYM = np.array([0, 1, 2, 1, 3, 4, 2, 4, 5])

#: Runs shorter than this many samples or seconds are left as they are.
MIN_RUN_SAMPLES = 25
MIN_RUN_TIME = 0.25


def _stencils(runs, n: int, half: int):
    """Start index and first/second-derivative weights [1/sample, 1/sample²] of every sample, (N,), (N, W), (N, W)."""
    w = 2 * half + 1
    start = np.zeros(n, dtype=np.int64)
    c1 = np.zeros((n, w))
    c2 = np.zeros((n, w))
    for a, b in runs:
        m = b - a
        if m < w:
            continue
        idx = np.arange(a, b)
        st = np.clip(idx - half, a, b - w)
        start[a:b] = st
        pos = idx - st
        for p in np.unique(pos):
            sel = idx[pos == p]
            c1[sel] = derivative_coefficients(w, 2, int(p), 1)
            c2[sel] = derivative_coefficients(w, 2, int(p), 2)
    return start, c1, c2


def _long_runs(runs, n: int, dt: float) -> np.ndarray:
    """Samples in a run of at least :data:`MIN_RUN_SAMPLES` samples and :data:`MIN_RUN_TIME` seconds, (N,) bool.

    Short runs (between marker gaps, say) keep the constant-swivel estimate:
    their edges make the rate and acceleration fits ill-determined.
    """
    in_run = np.zeros(n, dtype=bool)
    for a, b in runs:
        if b - a >= max(MIN_RUN_SAMPLES, int(MIN_RUN_TIME / dt)):
            in_run[a:b] = True
    return in_run


class _Stencils:
    """Each sample's window of ``2 half + 1`` angles and the weights that give its angle, rate and acceleration.

    Attributes:
        c1, c2: First and second derivative weights [1/s, 1/s²], (N, W).
        cols: The window's sample indices, (N, W) (kept in range outside the runs).
        cmat: ``[own; c1; c2]`` per sample, (N, 3, W).
        edge: Samples whose window is not centred on them (near the ends of a run).
        outer6: ``Cᵀ G C`` of the interior stencil, upper triangle, per distinct entry of
            the symmetric 3 × 3 ``G``, (6, W(W+1)/2).
        ku, lu: Upper-triangle indices of a W × W block; bw: the normal matrix's half-bandwidth.
    """

    def __init__(self, runs, n: int, half: int, dt: float) -> None:
        w = 2 * half + 1
        start, c1, c2 = _stencils(runs, n, half)
        self.c1 = c1 / dt
        self.c2 = c2 / (dt * dt)
        # (samples outside a long enough run are not solved; their columns are only kept in range)
        self.cols = np.minimum(start[:, None] + np.arange(w)[None, :], n - 1)
        own = (np.arange(n) - start)[:, None] == np.arange(w)[None, :]
        self.ku, self.lu = np.triu_indices(w)
        centred = np.arange(n) - start == half
        c_mid = np.stack([(np.arange(w) == half).astype(float), derivative_coefficients(w, 2, half, 1) / dt,
                          derivative_coefficients(w, 2, half, 2) / (dt * dt)])  # fmt: skip
        self.cmat = np.stack([own.astype(float), self.c1, self.c2], axis=1)  # (N, 3, W)
        self.edge = np.flatnonzero(~centred)
        ku, lu = self.ku, self.lu
        # C^T G C of the interior stencil, upper triangle, by the six distinct entries of the symmetric G
        self.outer6 = np.stack([c_mid[p_, ku] * c_mid[q_, lu] + (c_mid[q_, ku] * c_mid[p_, lu] if p_ != q_ else 0.0)
                                for p_, q_ in PAIRS])  # fmt: skip
        self.bw = 2 * half

    def scatter(self, runs, in_run: np.ndarray) -> dict:
        """Per solved run: where each sample's block goes in the banded normal matrix, its columns, the prior's bands.

        Upper banded storage ``ab[bw + i - j, j] = H[i, j]`` (``i <= j``): the
        pairs ``k <= l`` of each sample's columns; the prior's ``DᵀD`` (second
        differences) has three upper bands.
        """
        bw, ku, lu = self.bw, self.ku, self.lu
        out = {}
        for ri, (a, b) in enumerate(runs):
            if not in_run[a]:
                continue
            m = b - a
            ca = self.cols[a:b] - a
            flat = ((bw + ca[:, ku] - ca[:, lu]) * m + ca[:, lu]).ravel()
            band = np.zeros((3, m))
            band[2] = 6.0
            band[2, [0, -1]] = 1.0
            band[2, [1, -2]] = 5.0
            band[1, 1:] = -4.0
            band[1, [1, -1]] = -2.0
            band[0, 2:] = 1.0
            out[ri] = (flat, ca, band)
        return out

    def normal_blocks(self, vecs, rr: np.ndarray, wts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every sample's upper-triangle block of the normal matrix and its gradient, (N, W(W+1)/2), (N, W).

        Each sample's Jacobian row over its window is ``C_tᵀ [A; B; D]`` with
        ``C_t = [own; c1; c2]`` (3 × W) and A, B, D the residual's derivatives by
        the angle, its rate and its acceleration (6 each): the normal matrix is
        ``Cᵀ G C`` and the gradient ``Cᵀ g``, with the 3 × 3 Gram matrix G and g
        of (A, B, D) (weighted), so nothing of size W × 6 is formed. Interior
        samples share one C (one (N, 6) × (6, W(W+1)/2) product); the samples
        near the ends of a run their own.
        """
        gram6 = np.stack([wts * np.einsum("ij,ij->j", vecs[p_], vecs[q_]) for p_, q_ in PAIRS], axis=1)
        gvec3 = np.stack([wts * np.einsum("ij,ij->j", v, rr) for v in vecs], axis=1)
        vals = gram6 @ self.outer6
        edge, cmat = self.edge, self.cmat
        if edge.size:
            ge = gram6[edge][:, SYM].reshape(-1, 3, 3)
            vals[edge] = np.einsum("tpk,tpq,tql->tkl", cmat[edge], ge, cmat[edge])[:, self.ku, self.lu]
        return vals, np.einsum("tpk,tp->tk", cmat, gvec3)


def _fixed_terms(terms, z, nc, gravity) -> tuple[np.ndarray, ...]:
    """The parts of the residual and its derivatives that do not depend on the path, (6, N) each.

    Stacked over the six axes (two sensors × three base-frame components):
    ``(a0, b0, g0, nu1, pmu, du1, nu0)`` with
    ``alpha = a0 - 2 rate nu1 - accel nu0 - rate² pmu``,
    ``beta = b0 - 2 rate du1 - accel pmu + rate² nu0``,
    ``r = cos(psi) alpha + sin(psi) beta + g0``.
    """
    nx, ny, nz = nc
    a0, b0, g0, nu1_, pmu_, du1_, nu0_ = ([] for _ in range(7))
    for ((u, nu_, pu), (u1, nu1, pu1), (uu, nu2, pu2)), zi in zip(terms, z):
        dz = nx * zi[0] + ny * zi[1] + nz * zi[2]
        nzv = (ny * zi[2] - nz * zi[1], nz * zi[0] - nx * zi[2], nx * zi[1] - ny * zi[0])
        for k in range(3):
            pzk = dz * nc[k]
            a0.append(zi[k] - uu[k] - pzk + pu2[k])
            b0.append(nzv[k] - nu2[k])
            g0.append(pzk - pu2[k] + gravity[k])
            nu1_.append(nu1[k])
            pmu_.append(pu[k] - u[k])
            du1_.append(pu1[k] - u1[k])
            nu0_.append(nu_[k])
    return tuple(np.array(v) for v in (a0, b0, g0, nu1_, pmu_, du1_, nu0_))


def _residual(x: np.ndarray, st: _Stencils, fixed) -> tuple[np.ndarray, tuple]:
    """The six residuals of every sample at path ``x`` [rad], (6, N) [m/s²], and their derivatives by
    (psi, rate, accel), three (6, N)."""
    a0, b0, g0, nu1_, pmu_, du1_, nu0_ = fixed
    xs = x[st.cols]
    rate = np.sum(st.c1 * xs, axis=1)
    accel = np.sum(st.c2 * xs, axis=1)
    c, s = np.cos(x), np.sin(x)
    r2 = rate * rate
    alpha = a0 - (2.0 * rate) * nu1_ - accel * nu0_ - r2 * pmu_
    beta = b0 - (2.0 * rate) * du1_ - accel * pmu_ + r2 * nu0_
    rr = c * alpha + s * beta + g0  # (6, N)
    da = -2.0 * (nu1_ + rate * pmu_)
    db = -2.0 * (du1_ - rate * nu0_)
    return rr, (c * beta - s * alpha, c * da + s * db, -(c * nu0_ + s * pmu_))


def _step(x: np.ndarray, runs, scatter: dict, vals: np.ndarray, grad_t: np.ndarray, psd: list, dt: float,
          bw: int) -> tuple[np.ndarray, float]:
    """One Gauss-Newton step of every solved run (a banded Cholesky solve each, the prior added): (new path, largest step)."""
    new = x.copy()
    largest = 0.0
    for ri, (a, b) in enumerate(runs):
        if ri not in scatter:
            continue
        m = b - a
        tau_p = 2.0 / 3.0 * psd[ri] * dt**3
        flat, ca, prior_band = scatter[ri]
        ab = np.bincount(flat, weights=vals[a:b].ravel(), minlength=(bw + 1) * m).reshape(bw + 1, m)
        gvec = np.bincount(ca.ravel(), weights=grad_t[a:b].ravel(), minlength=m)
        # prior: second differences
        xr = x[a:b]
        d2 = xr[:-2] - 2.0 * xr[1:-1] + xr[2:]
        gp = np.zeros(m)
        gp[:-2] += d2
        gp[1:-1] -= 2.0 * d2
        gp[2:] += d2
        gvec += gp / tau_p
        ab[bw - 2:] += prior_band / tau_p
        ab[bw] += 1e-9
        try:
            step = cho_solve_banded((cholesky_banded(ab), False), -gvec)
        except np.linalg.LinAlgError:
            continue
        new[a:b] = xr + np.clip(step, -MAX_STEP, MAX_STEP)
        largest = max(largest, float(np.max(np.abs(step))))
    return new, largest


def refine_path(terms, z, nc, gravity, psi: np.ndarray, runs, dt: float, sigma2: float, psd: list,
                usable: np.ndarray, nu: float, iterations: int = 4) -> tuple[np.ndarray, float]:
    """The swivel trajectory by Gauss-Newton with the moving-swivel model (see the module docstring).

    Args:
        terms: Per sensor, ``(u, n × u, (n·u) n)``, their first and their second
            time derivatives: ``((u, nu, pu), (u1, nu1, pu1), (uu, nu2, pu2))``, components over samples (base frame).
        z: Per sensor, ``S0 R(0) f`` [m/s²], components.
        nc: Shoulder-wrist direction, components.
        gravity: Gravity [m/s²], 3 floats.
        psi: Starting trajectory [rad], (N,) (NaN outside the runs).
        runs: Gap-free index ranges; each is solved on its own.
        dt: Sampling interval [s].
        sigma2: Residual variance per axis [m²/s⁴] (the weights' scale).
        psd: Process noise density of each run [rad²/s³] (the prior).
        usable: Samples whose accelerometers may be used, (N,) bool.
        nu: Degrees of freedom of the Student-t weights.
        iterations: Largest number of Gauss-Newton steps (fewer when a step moves no angle by
            more than :data:`TOLERANCE`).

    Returns:
        (the trajectory [rad], the residual variance per axis at the end [m²/s⁴]).
    """
    n = psi.shape[0]
    half = int(min(HALF_MAX, max(HALF_MIN, round(HALF_TIME / dt))))
    st = _Stencils(runs, n, half, dt)
    x0 = np.where(np.isfinite(psi), psi, 0.0)
    x = x0.copy()
    in_run = _long_runs(runs, n, dt)
    use = usable & in_run
    scatter = st.scatter(runs, in_run)
    fixed = _fixed_terms(terms, z, nc, gravity)
    for it in range(iterations):
        rr, vecs = _residual(x, st, fixed)
        res = np.einsum("ij,ij->j", rr, rr)
        ok = use & np.isfinite(res)
        level = float(np.median(res[ok])) / (6.0 * 0.891) if np.any(ok) else sigma2
        sigma2 = max(min(sigma2, level) if it == 0 else level, 1e-12)
        wt = np.where(ok, (nu + 6.0) / (nu + np.where(ok, res, 0.0) / sigma2) / sigma2, 0.0)
        rr = np.where(ok[None, :], rr, 0.0)
        vals, grad_t = st.normal_blocks(vecs, rr, np.where(ok, wt, 0.0))
        new, largest = _step(x, runs, scatter, vals, grad_t, psd, dt, st.bw)
        x = np.clip(new, x0 - MAX_CHANGE, x0 + MAX_CHANGE)
        if largest < TOLERANCE:
            break
    out = np.where(np.isfinite(psi), x, np.nan)
    return out, sigma2
