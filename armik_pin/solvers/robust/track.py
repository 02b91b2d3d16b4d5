"""The recording's swivel-independent terms and the derivative-window fits of method ``robust``.

:class:`Track` holds, per sample, what does not depend on the swivel angle
(base frame): the swivel circle's axis ``n`` and transported reference
``x_ref``, ``y_ref``, the upper arm's rotation at zero swivel and, per
sensor, the vectors ``u``, ``n × u``, ``(n·u) n`` and the rotated reading
``z`` (:func:`~armik_pin.solvers.robust.grid.sensor_terms`). Their time
derivatives come from local polynomial fits over a derivative window
(:func:`motion_terms`, :func:`rates`): the window is chosen from the hand position's noise
(:func:`derivative_window`) to start with, then per sample by the residual
(:func:`select_window`). :func:`form` gives the quadratic form of each
sample's squared accelerometer residual in ``(cos psi, sin psi)``, and
:func:`local_measurement` its minimum near a path.
"""

from __future__ import annotations

import math

import numpy as np

from ...io.recording import Recording, rotation_from_quaternion
from ..closed_form.analytic import elbow_bend, shoulder_rotation_for, wrist_from_hand
from ..backends import VECTOR
from ..closed_form.swivel import circle_kernel, geometry
from .holes import filled_pose, short_holes
from .grid import (
    derivative_coefficients,
    local_minimum,
    moving_terms,
    quadratic_form,
    second_derivative,
    sensor_terms,
    transport_reference,
)
from .options import (
    ACC_LIMIT,
    DERIVATIVE_NOISE,
    GAP_FACTOR,
    HOLE_TIME,
    LIMIT_SLACK,
    LOCAL_NEWTON,
    LOCAL_SPAN,
    LOCAL_STEP,
    SELECT_NEWTON,
    SELECT_SPAN,
    WINDOWS,
)

def _runs(valid: np.ndarray, t: np.ndarray, dt: float) -> list[tuple[int, int]]:
    """Index ranges of consecutive valid samples without a long time step."""
    runs = []
    start = None
    for i in range(valid.shape[0]):
        if not valid[i]:
            if start is not None:
                runs.append((start, i))
                start = None
            continue
        if start is None:
            start = i
        elif t[i] - t[i - 1] > GAP_FACTOR * dt:
            runs.append((start, i))
            start = i
    if start is not None:
        runs.append((start, valid.shape[0]))
    return runs


def position_noise(w: np.ndarray, runs) -> tuple[float, int]:
    """Noise std of the wrist positions [m] from fourth differences (robust), and the samples used."""
    parts = []
    for a, b in runs:
        if b - a >= 8:
            parts.append(np.diff(w[a:b], n=4, axis=0).ravel())
    if not parts:
        return 0.0, 0
    d4 = np.concatenate(parts)
    # fourth difference of white noise: variance 70 sigma²; MAD → sigma for a normal law
    return float(1.4826 * np.median(np.abs(d4)) / math.sqrt(70.0)), d4.size // 3


def derivative_window(rate: float, pos_std: float, lever: float) -> int:
    """Odd derivative window [samples]: the shortest whose noise stays under :data:`DERIVATIVE_NOISE`."""
    dt = 1.0 / rate
    best = None
    for span in WINDOWS:
        w = max(5, int(round(span * rate)) | 1)
        gain = float(np.linalg.norm(derivative_coefficients(w, 3))) / (dt * dt)
        best = w
        if pos_std * lever * gain <= DERIVATIVE_NOISE:
            break
    return best


def sensor_geometry(arm) -> list[tuple[tuple[float, float, float], np.ndarray]]:
    """Per sensor: origin minus shoulder centre at q = 0 [m] (3-tuple) and frame rotation at q = 0 (base frame)."""
    data = arm.forward(np.zeros(7))
    s = np.asarray(arm.shoulder_position, dtype=float)
    out = []
    for sensor in arm.accelerometers:
        placement = data.oMf[sensor.frame_id]
        out.append((tuple(float(x) for x in np.array(placement.translation) - s), np.array(placement.rotation)))
    return out


def _cols(a: np.ndarray) -> tuple[np.ndarray, ...]:
    """The columns of an (N, m) array as contiguous (N,) arrays."""
    t = np.ascontiguousarray(a.T)
    return tuple(t[i] for i in range(t.shape[0]))


class Track:
    """Per-sample quantities of a recording that do not depend on the swivel angle (base frame).

    ``n``, ``x_ref``, ``y_ref`` (N, 3) and their components ``nc``; per sensor
    the components of ``u``, ``n × u``, ``(n·u) n`` (``terms``) and ``z``.
    ``missing``: samples with non-finite input; ``filled``: those of them in
    short holes, bridged with an interpolated hand pose
    (:mod:`~armik_pin.solvers.robust.holes`); ``valid``: the samples with a
    hand pose (measured or bridged), over which ``runs`` go; ``absurd``: the
    valid samples without accelerometer information (bridged, or readings
    beyond :data:`~armik_pin.solvers.robust.options.ACC_LIMIT`).
    """

    def __init__(self, arm, recording: Recording) -> None:
        G = geometry(arm)
        n = len(recording)
        self.t = recording.t
        self.missing = recording.missing
        # short holes are bridged: their hand pose interpolated, no accelerometer information, status missing
        self.filled = short_holes(self.missing, self.t, HOLE_TIME)
        position, quaternion = recording.hand_position, recording.hand_quaternion
        if self.filled.any():
            position, quaternion = filled_pose(position, quaternion, self.t, self.missing, self.filled)
        self.valid = ~self.missing | self.filled
        self.rot = rotation_from_quaternion(quaternion)
        self.wrist = wrist_from_hand(arm, np.where(self.valid[:, None], position, np.nan), self.rot)
        self.n = np.full((n, 3), np.nan)
        lowest = np.full((n, 3), np.nan)
        c4 = np.ones(n)
        s4 = np.zeros(n)
        ci = np.flatnonzero(self.valid)
        if ci.size:
            circ = circle_kernel(VECTOR, G, *_cols(self.wrist[ci]))
            self.n[ci] = np.column_stack(circ["n"])
            lowest[ci] = np.column_stack(circ["xu"])
            c4[ci], s4[ci] = circ["c4"], circ["s4"]
        self.x_ref = transport_reference(self.n, lowest)
        self.y_ref = np.cross(self.n, self.x_ref)
        # the upper arm's rotation at psi = 0, with the elbow bend the estimate's closed form picks
        sigma = elbow_bend(VECTOR, geometry(arm, LIMIT_SLACK), c4, s4, G.centre[3])
        s0 = shoulder_rotation_for(VECTOR, G, _cols(np.nan_to_num(self.n)), _cols(np.nan_to_num(self.x_ref)), c4, s4,
                                   sigma)  # fmt: skip
        self.gravity = tuple(float(x) for x in arm.gravity)
        self.nc = _cols(np.nan_to_num(self.n))
        # readings beyond any accelerometer's range carry no information (their samples keep the hand pose)
        self.absurd = self.valid & (self.filled | ~(np.all(np.abs(recording.acc_a) < ACC_LIMIT, axis=1)
                                                    & np.all(np.abs(recording.acc_b) < ACC_LIMIT, axis=1)))  # fmt: skip
        self.gated = self.absurd.copy()
        self.terms, self.z = [], []
        for (d, r0), f in zip(sensor_geometry(arm), (recording.acc_a, recording.acc_b)):
            f = np.where(self.absurd[:, None], 0.0, f)
            u, nu, pu, z = sensor_terms(s0, self.nc, d, _cols(f @ r0.T))
            self.terms.append((u, nu, pu))
            self.z.append(z)
        dt = float(np.median(np.diff(self.t))) if n > 1 else 0.01
        self.dt = dt
        self.rate = 1.0 / dt
        self.runs = _runs(self.valid, self.t, dt)
        self.pose_runs = _runs(~self.missing, self.t, dt)  # (measured hand poses only)
        self.psd: list[float | None] = [None] * len(self.runs)
        self.tau: list[float] = [1.0] * len(self.runs)


def directions(tr: Track, psi: np.ndarray) -> np.ndarray:
    """Elbow directions [base frame] at swivel ``psi`` [rad] from the transported reference, (N, 3)."""
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    return c * tr.x_ref + s * tr.y_ref


def _fit(tr: Track, x: np.ndarray, window, deriv: int = 2) -> np.ndarray:
    """Time derivative of signals ``x`` (N, M) by polynomial fits of ``window`` samples, or per sample a window.

    ``window`` is an odd number of samples, or ``(candidates, choice)``: each
    sample's derivative comes from the fit over ``candidates[choice[t]]`` samples
    (:func:`select_window`).
    """
    if isinstance(window, int):
        return second_derivative(x, tr.runs, window, tr.dt, deriv)
    cands, choice = window
    out = np.full(x.shape, np.nan)
    for i, w in enumerate(cands):
        rows = choice == i
        if np.any(rows):
            out[rows] = second_derivative(x, tr.runs, w, tr.dt, deriv)[rows]
    return out



def motion_terms(tr: Track, window) -> list[tuple[tuple, tuple, tuple]]:
    """Per sensor, second time derivatives of ``u``, ``n × u``, ``(n·u) n`` [m/s², base frame] (fits: see :func:`_fit`)."""
    out = []
    for u, nu, pu in tr.terms:
        d2 = _cols(_fit(tr, np.column_stack(u + nu + pu), window))
        out.append((d2[0:3], d2[3:6], d2[6:9]))
    return out



def rates(tr: Track, window) -> list[tuple[tuple, tuple, tuple]]:
    """Per sensor, first time derivatives of ``u``, ``n × u``, ``(n·u) n`` [m/s, base frame] (fits: see :func:`_fit`)."""
    out = []
    for u, nu, pu in tr.terms:
        d1 = _cols(_fit(tr, np.column_stack(u + nu + pu), window, deriv=1))
        out.append((d1[0:3], d1[3:6], d1[6:9]))
    return out



def moving(tr: Track, u2, psi: np.ndarray, window, rates=None):
    """Motion terms of :func:`motion_terms` with the swivel moving as ``psi(t)`` does (rate and acceleration of the path).

    The path's rate and acceleration come from the same polynomial fits as
    the motion terms, on the smoothed path; see
    :func:`~armik_pin.solvers.robust.grid.moving_terms`. ``rates``: :func:`rates`
    of the same window, when already computed.
    """
    both = _fit(tr, psi[:, None], window, deriv=1)[:, 0], _fit(tr, psi[:, None], window)[:, 0]
    d, dd = (np.nan_to_num(v) for v in both)
    out = []
    for (u, nu, pu), (uu, nu2, pu2), (u1, nu1, pu1) in zip(tr.terms, u2, rates or rates(tr, window)):
        uu_m, nu_m = moving_terms(uu, nu2, u, nu, pu, u1, nu1, pu1, d, dd)
        out.append((uu_m, nu_m, pu2))
    return out



def form(tr: Track, u2) -> np.ndarray:
    """Quadratic-form coefficients of both sensors' constant-swivel residual, (N, 6) [m²/s⁴] (0: no information)."""
    w = 0.0
    for z, (uu, nu2, pu2) in zip(tr.z, u2):
        wi = np.column_stack(quadratic_form(z, uu, nu2, pu2, tr.nc, tr.gravity))
        w = w + wi
    w[tr.absurd | ~np.all(np.isfinite(w), axis=1)] = 0.0
    return w



def local_measurement(wq: np.ndarray, psi: np.ndarray, iterations: int = LOCAL_NEWTON) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The local stage's search near ``psi`` on (N, 6) coefficients (see :func:`~armik_pin.solvers.robust.grid.local_minimum`)."""
    start = np.where(np.isfinite(psi), psi, 0.0)
    return local_minimum(VECTOR, _cols(wq), start, LOCAL_SPAN, LOCAL_STEP, iterations)



def select_window(tr: Track, psi: np.ndarray, window: int, u2, wq):
    """Per sample, the derivative window whose motion terms explain the accelerometers best nearby.

    The accelerometers see the upper arm's real motion; the hand pose may be
    filtered, or noisier than its fourth differences show, and a long window
    trades the noise for a bias in fast motion, so the window is chosen by the
    data: at each sample the candidate (:data:`WINDOWS` and the noise-based
    window of :func:`derivative_window`, which only starts the global stage) with the
    smallest residual near the global stage's path, the log-residual averaged
    over :data:`SELECT_SPAN` seconds. One window for the whole recording was
    chosen before: on a 1 kHz throw with 1 mm hand-pose noise the median
    residual chose 0.2 s, right for the slow phases and far too long for the
    throw itself (3.1°; 1.6° with the windows chosen where they are used).

    Returns:
        ``(window, u2, wq)``: ``window`` as :func:`_fit` takes it (an int when
        one window wins everywhere), the motion terms and quadratic forms with
        every sample's chosen window.
    """
    cands = sorted({window} | {max(5, int(round(span * tr.rate)) | 1) for span in WINDOWS})
    u2s, wqs, logres = [], [], []
    for w in cands:
        u2w = u2 if w == window else motion_terms(tr, w)
        wqw = wq if w == window else form(tr, u2w)
        _, res, _ = local_measurement(wqw, psi, SELECT_NEWTON)
        ok = tr.valid & np.isfinite(res) & ~tr.absurd
        logres.append(np.where(ok, np.log(np.maximum(res, 1e-300)), np.nan))
        u2s.append(u2w)
        wqs.append(wqw)
    score = np.stack(logres)  # (W, N)
    half = max(1, int(round(0.5 * SELECT_SPAN * tr.rate)))
    smooth = np.full(score.shape, np.nan)
    for a, b in tr.runs:
        seg = score[:, a:b]
        have = np.isfinite(seg)
        csum = np.concatenate([np.zeros((seg.shape[0], 1)), np.cumsum(np.where(have, seg, 0.0), axis=1)], axis=1)
        ccnt = np.concatenate([np.zeros((seg.shape[0], 1)), np.cumsum(have, axis=1)], axis=1)
        idx = np.arange(b - a)
        lo, hi = np.maximum(idx - half, 0), np.minimum(idx + half + 1, b - a)
        cnt = ccnt[:, hi] - ccnt[:, lo]
        smooth[:, a:b] = np.where(cnt > 0, (csum[:, hi] - csum[:, lo]) / np.maximum(cnt, 1), np.nan)
    # samples without a score anywhere near take the window of the recording's median residual
    overall = int(np.argmin([np.nanmedian(r) if np.any(np.isfinite(r)) else np.inf for r in logres]))
    choice = np.where(np.all(np.isfinite(smooth), axis=0), np.argmin(np.nan_to_num(smooth, nan=np.inf), axis=0), overall)
    used = np.unique(choice)
    if used.size == 1:
        i = int(used[0])
        return cands[i], u2s[i], wqs[i]
    pick = [choice == i for i in range(len(cands))]

    def select(arrays):
        return np.select(pick, arrays)

    u2_sel = [tuple(tuple(select([u2s[i][s_][g][c] for i in range(len(cands))]) for c in range(3)) for g in range(3))
              for s_ in range(len(tr.terms))]  # fmt: skip
    wq_sel = np.select([p[:, None] for p in pick], wqs)
    return (tuple(cands), choice), u2_sel, wq_sel
