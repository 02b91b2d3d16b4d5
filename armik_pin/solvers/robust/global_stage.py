"""The global stage of method ``robust``: every swivel angle in play, blocks linked by Viterbi.

``bins`` angles on the circle are scored at every sample with the full
measurement model of both accelerometers and a heavy-tailed (Student-t)
likelihood, plus a soft joint-limit prior (:func:`limit_log_prior`, the
closed form at :data:`~armik_pin.solvers.robust.options.LIMIT_BINS` angles
by :func:`swivel_angles`); samples are grouped in blocks. A random-walk
motion model with a small probability of a jump (:func:`transition_band`,
:func:`max_product_step`) links the blocks, and the most likely sequence is
found by Viterbi (:func:`global_path` runs the whole stage).
The streaming estimator runs the forward half of the same recursion.
"""

from __future__ import annotations

import functools
import math
import threading
import weakref

import numpy as np

from ..closed_form.analytic import SINGULAR_TOLERANCE, angles_from_swivel
from ..closed_form.swivel import geometry
from .compiled import ClosedBatch
from .grid import grid_basis
from .options import JUMP_PROBABILITY, LIMIT_BINS, LIMIT_PERIOD, LIMIT_STD, STUDENT_NU, SWIVEL_RATE, RobustOptions, combine_with_prior
from .track import Track

@functools.lru_cache(maxsize=256)
def transition_band(k: int, key: int, bin_width: float) -> tuple[np.ndarray, np.ndarray]:
    """Banded log transition of the global stage for a random-walk width of ``key / 4`` bins.

    Returns:
        (source index of every (target, offset), shape (k, offsets); the log
        probability of each offset, shape (offsets,)): a wrapped normal of that
        width, cut at three widths, mixed with a jump anywhere of probability
        :data:`JUMP_PROBABILITY` (the jump beyond the band is added by
        :func:`max_product_step`).
    """
    wk = max(key, 1) * 0.25 * bin_width
    half = min(k // 2, int(math.ceil(3.0 * wk / bin_width)))
    offs = np.arange(-half, half + 1)
    p = np.exp(-0.5 * (offs * bin_width / wk) ** 2)
    p = (1.0 - JUMP_PROBABILITY) * p / p.sum() + JUMP_PROBABILITY / k
    idx = (np.arange(k)[:, None] + offs[None, :]) % k
    idx.setflags(write=False)
    return idx, np.log(p)



def band_key(gap: float, bin_width: float) -> int:
    """Cache key of :func:`transition_band` for a time ``gap`` [s] between blocks."""
    return int(round(max(0.75 * bin_width, SWIVEL_RATE * gap) / (0.25 * bin_width)))



def max_product_step(delta: np.ndarray, band: tuple[np.ndarray, np.ndarray], k: int) -> tuple[np.ndarray, np.ndarray]:
    """One max-product step on the circle: best predecessor score and index of every grid angle.

    Args:
        delta: Log scores of the previous block, (k,).
        band: From :func:`transition_band`.
        k: Grid size.

    Returns:
        (scores before this block's likelihood (k,), predecessor index (k,)).
    """
    idx, logp = band
    cols = np.arange(k)
    scores = delta[idx] + logp
    o = np.argmax(scores, axis=1)
    best = scores[cols, o]
    src = idx[cols, o]
    j = int(np.argmax(delta))
    jump = delta[j] + math.log(JUMP_PROBABILITY / k)
    take = jump > best
    return np.where(take, jump, best), np.where(take, j, src)



def _viterbi(ll: np.ndarray, gaps: np.ndarray, k: int, bin_width: float) -> np.ndarray:
    """Most likely sequence of grid indices.

    Args:
        ll: Log-likelihood of every grid angle at every block, (blocks, k).
        gaps: Time from the previous block [s], (blocks,).
        k: Grid size.
        bin_width: Grid spacing [rad].

    Returns:
        Grid index per block, (blocks,). Motion model: see :func:`transition_band`.
    """
    nb = ll.shape[0]
    back = np.empty((nb, k), dtype=np.int64)
    delta = ll[0] - ll[0].max()
    keys = np.rint(np.maximum(0.75 * bin_width, SWIVEL_RATE * np.asarray(gaps)) / (0.25 * bin_width)).astype(int).tolist()
    for b in range(1, nb):
        pred, back[b] = max_product_step(delta, transition_band(k, keys[b], bin_width), k)
        delta = pred + ll[b]
        delta -= delta.max()
    path = np.empty(nb, dtype=np.int64)
    path[-1] = int(np.argmax(delta))
    for b in range(nb - 1, 0, -1):
        path[b - 1] = back[b, path[b]]
    return path


_BATCHES = threading.local()



def swivel_angles(arm, wrist: np.ndarray, direction: np.ndarray, rot: np.ndarray, ref: np.ndarray,
                   slack: float, jit: bool | None = None) -> np.ndarray:
    """:func:`~armik_pin.solvers.closed_form.analytic.angles_from_swivel` with a reference per sample, (N, 7) [rad].

    By the compiled closed form (:class:`~armik_pin.solvers.robust.compiled.ClosedBatch`,
    the same kernels; built once per arm, thread and slack) when a C compiler is
    there, the numpy kernels for the rows it leaves to them (an Euler
    singularity) and without a compiler (or with ``jit=False``). Inputs in the
    base frame as there; ``ref`` (N, 7) [rad].

    Raises:
        SolverError: ``jit=True`` and the compilation failed.
    """
    ref = np.broadcast_to(ref, (wrist.shape[0], 7))
    per = getattr(_BATCHES, "cache", None)
    if per is None:
        per = _BATCHES.cache = weakref.WeakKeyDictionary()
    batches = per.setdefault(arm, {})
    if jit is False:
        batch = None
    else:
        if (slack, jit) not in batches:
            made = ClosedBatch(arm, slack, jit)
            batches[(slack, jit)] = made if made.compiled else None
        batch = batches[(slack, jit)]
    if batch is None:
        return angles_from_swivel(arm, wrist, direction, rot, previous=ref, limit_slack=slack)[0]
    rows = np.flatnonzero(np.all(np.isfinite(wrist), axis=1) & np.all(np.isfinite(direction), axis=1)
                          & np.all(np.isfinite(rot), axis=(1, 2)))  # fmt: skip
    q = np.full((wrist.shape[0], 7), np.nan)
    if rows.size:
        q[rows], singular = batch(wrist[rows], direction[rows], rot[rows], ref[rows], SINGULAR_TOLERANCE)
        redo = rows[singular]
        if redo.size:
            q[redo] = angles_from_swivel(arm, wrist[redo], direction[redo], rot[redo], previous=ref[redo],
                                         limit_slack=slack)[0]  # fmt: skip
    return q



def limit_log_prior(arm, wrist: np.ndarray, x_ref: np.ndarray, y_ref: np.ndarray, rot: np.ndarray,
                    k: int, jit: bool | None = None) -> np.ndarray:
    """Soft joint-limit log-prior of ``k`` swivel angles at given samples.

    The closed form is evaluated at :data:`LIMIT_BINS` angles (or ``k`` when
    it does not divide it) and interpolated on the circle; the prior is
    ``-½ (violation / LIMIT_STD)²`` with the violation [rad] of the solution
    the closed form picks (the smaller one).

    Args:
        arm: The arm model.
        wrist: Wrist centres [m], (M, 3); x_ref, y_ref: swivel basis, (M, 3); rot: hand rotations, (M, 3, 3) (base frame).
        k: Grid size.
        jit: See :class:`RobustOptions`.

    Returns:
        Log-prior, shape (M, k) (0 where the closed form has no solution).
    """
    m = wrist.shape[0]
    kl = LIMIT_BINS if k % LIMIT_BINS == 0 else k
    coarse = np.arange(kl) * (2.0 * math.pi / kl)
    rows = np.repeat(np.arange(m), kl)
    ang = np.tile(coarse, m)
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    dirs = c * x_ref[rows] + s * y_ref[rows]
    centre = np.broadcast_to(np.asarray(geometry(arm).centre), (rows.size, 7))
    q = swivel_angles(arm, wrist[rows], dirs, rot[rows], centre, 0.0, jit)
    return limit_prior_from_angles(q.reshape(m, kl, 7), arm.lower, arm.upper, k)



def limit_prior_from_angles(q: np.ndarray, lower, upper, k: int) -> np.ndarray:
    """The log-prior of :func:`limit_log_prior` from the closed form's angles at its coarse angles.

    Args:
        q: Angles [rad] at the coarse swivel angles ``j 2 pi / kl``, (M, kl, 7) (NaN: no solution).
        lower, upper: Joint limits [rad], (7,).
        k: Grid size.

    Returns:
        Log-prior, (M, k).
    """
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    kl = q.shape[1]
    viol = np.sum(np.maximum(lo - q, 0.0) + np.maximum(q - hi, 0.0), axis=2)
    viol = np.where(np.isfinite(viol), viol, 0.0)
    lp = -0.5 * (viol / LIMIT_STD) ** 2
    if kl != k:
        fine = np.arange(k) * (kl / k)
        i0 = np.floor(fine).astype(int) % kl
        fr = fine - np.floor(fine)
        lp = (1 - fr) * lp[:, i0] + fr * lp[:, (i0 + 1) % kl]
    return lp


def _limit_prior(arm, tr: Track, starts: np.ndarray, per: int, k: int, jit: bool | None) -> np.ndarray:
    """Limit log-prior of every grid angle at every block (evaluated every LIMIT_PERIOD, nearest in time), (blocks, k)."""
    every = max(1, int(round(LIMIT_PERIOD / (per * tr.dt))))
    sub = starts[::every]
    idx = sub[tr.valid[sub]]
    out = np.zeros((starts.shape[0], k))
    if idx.size == 0:
        return out
    lp = limit_log_prior(arm, tr.wrist[idx], tr.x_ref[idx], tr.y_ref[idx], tr.rot[idx], k, jit)
    pos = np.searchsorted(idx, starts)
    left = np.clip(pos - 1, 0, idx.size - 1)
    right = np.clip(pos, 0, idx.size - 1)
    near = np.where(np.abs(idx[left] - starts) <= np.abs(idx[right] - starts), left, right)
    return lp[near] * per


def global_path(arm, tr: Track, wq: np.ndarray, opts: RobustOptions) -> tuple[np.ndarray, float]:
    """The global stage over a recording: the most likely grid angle of every block, per sample.

    Args:
        arm: The arm model.
        tr: The recording's swivel-independent terms.
        wq: Quadratic-form coefficients of every sample's residual, (N, 6)
            (:func:`~armik_pin.solvers.robust.track.form`).
        opts: The method's options (``bins``, ``block``, the presets' priors, ``jit``).

    Returns:
        (the swivel of every sample [rad], (N,), unwrapped over the blocks; the
        residual variance per axis [m²/s⁴] the likelihood used).
    """
    n = tr.t.shape[0]
    valid = tr.valid
    k = opts.bins
    grid = np.arange(k) * (2.0 * math.pi / k)
    bin_width = 2.0 * math.pi / k
    g = float(np.linalg.norm(tr.gravity))
    sq = np.maximum(wq @ grid_basis(grid), 0.0)
    ok = np.flatnonzero(valid & ~tr.absurd & np.all(np.isfinite(sq), axis=1))  # (absurd: no accelerometer information)
    best = np.min(sq[ok], axis=1) if ok.size else np.array([1.0])
    sigma2 = combine_with_prior(float(np.median(best)) / (6.0 * 0.891), ok.size, opts.accel_prior)
    floor = (g * bin_width) ** 2
    nll = 0.5 * (STUDENT_NU + 6.0) * np.log1p(sq / (STUDENT_NU * (sigma2 + floor)))
    nll[~np.isfinite(nll)] = 0.0
    nll[~valid] = 0.0
    # blocks
    per = max(1, int(round(opts.block * tr.rate)))
    starts = np.arange(0, n, per)
    block_ll = -np.add.reduceat(nll, starts, axis=0)
    block_ll += _limit_prior(arm, tr, starts, per, k, opts.jit)
    tb = tr.t[starts]
    gaps = np.concatenate([[0.0], np.diff(tb)])
    path = _viterbi(block_ll, gaps, k, bin_width)
    psi_blocks = np.unwrap(grid[path])
    return np.repeat(psi_blocks, per)[:n], sigma2
