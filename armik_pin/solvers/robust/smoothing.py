"""The local stage of method ``robust``: per-sample swivel measurements near the path, smoothed.

Near the global stage's path each sample's squared residual (a quadratic
form in ``cos psi``, ``sin psi``) is minimised by a few Newton steps, giving
a measurement of ``psi`` and its variance (:func:`local_pass`); a smoother
with a white-acceleration prior smooths them (a pentadiagonal solve, and a
Rauch-Tung-Striebel pass for the variance), its process noise chosen by maximum
(restricted) likelihood with the measurements de-weighted by their
correlation time.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded

from .options import CORRELATION_SPAN, GATE, PROCESS_PSD, STUDENT_NU, RobustOptions, combine_with_prior
from .track import Track, local_measurement

def _banded_smooth(z: np.ndarray, weight: np.ndarray, dt: float, psd: float) -> tuple[np.ndarray, float]:
    """MAP angle under a white-acceleration prior, by a pentadiagonal solve (one run).

    Minimises ``sum w_i (psi_i - z_i)² + sum (psi_{i+1} - 2 psi_i + psi_{i-1})² / tau``
    with ``tau = 2/3 psd dt³`` (the variance of a second difference of the
    prior over uniform steps ``dt``).

    Returns:
        (the smoothed angles [rad], the restricted log-likelihood of ``z`` for
        this ``psd``, to compare process noises).
    """
    n = z.shape[0]
    tau = 2.0 / 3.0 * psd * dt**3
    w = np.where(np.isfinite(z) & (weight > 0), weight, 0.0)
    zz = np.where(w > 0, z, 0.0)
    if n < 3:
        return np.where(w > 0, zz, np.nan), 0.0
    # D^T D of the second difference, upper banded form (3, n)
    diag = np.full(n, 6.0)
    diag[[0, -1]] = 1.0
    diag[[1, -2]] = 5.0
    if n == 3:
        diag[:] = [1.0, 4.0, 1.0]
    off1 = np.full(n - 1, -4.0)
    off1[[0, -1]] = -2.0
    off2 = np.ones(n - 2)
    ab = np.zeros((3, n))
    ab[2] = diag / tau + w + 1e-12
    ab[1, 1:] = off1 / tau
    ab[0, 2:] = off2 / tau
    try:
        u = cholesky_banded(ab)
    except np.linalg.LinAlgError:
        return np.where(w > 0, zz, np.nan), -math.inf
    rhs = w * zz
    x = cho_solve_banded((u, False), rhs)
    loglik = 0.5 * float(rhs @ x) - float(np.sum(np.log(u[2]))) - 0.5 * (n - 2) * math.log(tau)
    loglik -= 0.5 * float(w @ (zz * zz))
    return x, loglik



def _rts(z: np.ndarray, var: np.ndarray, t: np.ndarray, psd: float, x0: float) -> tuple[np.ndarray, np.ndarray, float]:
    """RTS smoother of a scalar angle with a white-acceleration prior (one run).

    Args:
        z: Measurements [rad] (NaN: none), shape (n,).
        var: Their variances [rad²] (inf: none), shape (n,).
        t: Times [s], shape (n,).
        psd: Process noise density of the acceleration [rad²/s³].
        x0: Initial angle [rad] (its variance is large).

    Returns:
        (smoothed angle (n,), its variance (n,), log-likelihood of the innovations).
    """
    n = z.shape[0]
    zl, vl, tl = z.tolist(), var.tolist(), t.tolist()
    pf = [(0.0, 0.0, 0.0)] * n
    pp = [(0.0, 0.0, 0.0)] * n
    xs = [(0.0, 0.0)] * n
    xp_ = [(0.0, 0.0)] * n
    a, b = x0, 0.0
    p00, p01, p11 = 10.0, 0.0, 100.0
    loglik = 0.0
    log2pi = math.log(2.0 * math.pi)
    for i in range(n):
        if i:
            h = tl[i] - tl[i - 1]
            a = a + h * b
            q00, q01, q11 = psd * h**3 / 3.0, psd * h * h / 2.0, psd * h
            p00, p01, p11 = p00 + 2 * h * p01 + h * h * p11 + q00, p01 + h * p11 + q01, p11 + q11
        xp_[i] = (a, b)
        pp[i] = (p00, p01, p11)
        zi, ri = zl[i], vl[i]
        if zi == zi and ri < math.inf:
            s = p00 + ri
            y = zi - a
            k0, k1 = p00 / s, p01 / s
            a, b = a + k0 * y, b + k1 * y
            p00, p01, p11 = p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01
            loglik -= 0.5 * (log2pi + math.log(s) + y * y / s)
        xs[i] = (a, b)
        pf[i] = (p00, p01, p11)
    out = np.empty(n)
    out_v = np.empty(n)
    sa, sb = xs[-1]
    s00, s01, s11 = pf[-1]
    out[-1], out_v[-1] = sa, s00
    for i in range(n - 2, -1, -1):
        h = tl[i + 1] - tl[i]
        f00, f01, f11 = pf[i]
        q00, q01, q11 = pp[i + 1]
        det = q00 * q11 - q01 * q01
        if det <= 0.0:
            out[i], out_v[i] = xs[i][0], f00
            sa, sb, s00, s01, s11 = xs[i][0], xs[i][1], f00, f01, f11
            continue
        # C = P_f F^T P_p^-1, F = [[1, h], [0, 1]]
        m00, m01 = f00 + h * f01, f01
        m10, m11 = f01 + h * f11, f11
        i00, i01, i11 = q11 / det, -q01 / det, q00 / det
        c00, c01 = m00 * i00 + m01 * i01, m00 * i01 + m01 * i11
        c10, c11 = m10 * i00 + m11 * i01, m10 * i01 + m11 * i11
        pa, pb = xp_[i + 1]
        da, db = sa - pa, sb - pb
        xa, xb = xs[i][0] + c00 * da + c01 * db, xs[i][1] + c10 * da + c11 * db
        e00, e01, e11 = s00 - q00, s01 - q01, s11 - q11
        n00 = f00 + c00 * (c00 * e00 + c01 * e01) + c01 * (c00 * e01 + c01 * e11)
        n01 = f01 + c00 * (c10 * e00 + c11 * e01) + c01 * (c10 * e01 + c11 * e11)
        n11 = f11 + c10 * (c10 * e00 + c11 * e01) + c11 * (c10 * e01 + c11 * e11)
        sa, sb, s00, s01, s11 = xa, xb, n00, n01, n11
        out[i], out_v[i] = xa, max(n00, 0.0)
    return out, out_v, loglik


def local_pass(tr: Track, psi: np.ndarray, wq: np.ndarray, opts: RobustOptions, final: bool):
    """One pass of the local stage: a measurement of psi per sample near the path, then the smoother.

    Returns:
        (smoothed swivel [rad], its variance [rad²] (final pass; else NaN), residual variance [m²/s⁴]).
    """
    z, res, radius = local_measurement(wq, psi)
    ok = tr.valid & ~tr.absurd & np.isfinite(res) & np.isfinite(z)  # (absurd: no accelerometer information)
    data_var = float(np.median(res[ok])) / (6.0 * 0.891) if np.any(ok) else 1.0
    sigma2 = combine_with_prior(data_var, int(ok.sum()), opts.accel_prior)
    sigma2 = max(sigma2, 1e-10)
    weight = (STUDENT_NU + 6.0) / (STUDENT_NU + res / sigma2)
    if final:
        tr.gated = tr.absurd | (ok & (res > GATE * sigma2))
    var = np.where(ok & (radius > 0), sigma2 / np.maximum(weight * radius, 1e-300), np.inf)
    z = np.where(ok, z, np.nan)
    out = np.full(psi.shape, np.nan)
    out_v = np.full(psi.shape, np.nan)
    max_lag = int(min(200, max(10, CORRELATION_SPAN * tr.rate)))
    for r, (a, b) in enumerate(tr.runs):
        zr, vr = z[a:b], var[a:b]
        if tr.psd[r] is None:
            # The first pass: the process noise of most likelihood, then again with the measurements
            # de-weighted by their correlation time (errors correlated over tau samples carry about
            # 1/tau of the information white ones would; at 1 kHz the sensor's 80 Hz noise and the
            # motion model's errors are correlated over many samples, and a smoother that takes them
            # as white follows them).
            tau = 1.0
            for _ in range(2):
                wr = np.where(np.isfinite(vr), 1.0 / (vr * tau), 0.0)
                best = max(PROCESS_PSD, key=lambda q: _banded_smooth(zr, wr, tr.dt, q)[1])
                sm = _banded_smooth(zr, wr, tr.dt, best)[0]
                tau = _correlation_time(zr - sm, vr, max_lag)
            tr.psd[r], tr.tau[r] = best, tau
        tau = tr.tau[r]
        if final:
            out[a:b], out_v[a:b], _ = _rts(zr, vr * tau, tr.t[a:b], tr.psd[r], float(psi[a]))
            out_v[a:b] = out_v[a:b] + opts.calibration_var
        else:
            out[a:b] = _banded_smooth(zr, np.where(np.isfinite(vr), 1.0 / (vr * tau), 0.0), tr.dt, tr.psd[r])[0]
    return out, out_v, sigma2



def _correlation_time(res: np.ndarray, var: np.ndarray, max_lag: int = 50) -> float:
    """Integrated autocorrelation time [samples] of normalised residuals (1 for white ones).

    The smoother's variance assumes independent measurement errors; errors
    correlated over ``tau`` samples leave about ``tau`` times more variance
    (the usual inflation for correlated noise; lags summed while the
    autocorrelation stays above 0.05).
    """
    e = res / np.sqrt(var)
    e = e[np.isfinite(e)]
    if e.size < 10:
        return 1.0
    e = e - e.mean()
    den = float(e @ e)
    if den <= 0.0:
        return 1.0
    tau = 1.0
    for k in range(1, min(max_lag, e.size // 2)):
        rho = float(e[:-k] @ e[k:]) / den
        if rho < 0.05:
            break
        tau += 2.0 * rho
    return tau
