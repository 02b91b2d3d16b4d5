"""The default estimator (method ``robust``): the swivel angle tracked on the whole circle.

Given the hand pose, an S-R-S arm has one free parameter, the swivel angle
``psi`` of the elbow about the shoulder-wrist line. This method estimates
``psi`` and gets the seven angles from the closed form
(:func:`~armik_pin.solvers.closed_form.analytic.angles_from_swivel`), so the estimate
reproduces the measured hand pose by construction (up to a wrist out of the
elbow's reach, status ``reach_clamped``); ``Estimate.extra`` reports the
hand-pose residual either way.

Why the whole circle: the paper's information (the elbow height from the
two radial accelerations) leaves two elbows, mirror images on the circle;
the closed form and the paper's filters keep one by continuity and, once
they hold the wrong one, stay on it. All three axes of both accelerometers
tell the two apart at almost every pose (they see the upper arm's roll, not
only its elevation; see ``shared/reference/mirror-observability.md``), and
the joint limits rule out the mirror in most poses. So:

1. **Global stage (every swivel angle in play).** ``bins`` angles on the
   circle (default 72, 5°) are scored at every sample with the full
   measurement model of both accelerometers at their real placement
   (gravity and the motion of the upper arm at constant swivel, see
   :mod:`armik_pin.solvers.robust.grid`) with a heavy-tailed (Student-t)
   likelihood, plus a soft joint-limit prior (:func:`limit_log_prior`);
   samples are grouped in blocks of ``block`` seconds. A random-walk motion
   model with a small probability of a jump links the blocks (a hidden
   Markov model on the circle), and the most likely sequence is found by
   Viterbi. Both elbow candidates of the paper and every other angle are
   hypotheses here; a wrong stretch cannot persist when the data disagree,
   and after a gap the jump term re-acquires.
2. **Local stage (precision).** Near that sequence each sample's squared
   residual (a quadratic form in ``cos psi``, ``sin psi``) is minimised by a
   few Newton steps, giving a measurement of ``psi`` and its variance; a
   smoother with a white-acceleration prior smooths them, its process noise
   chosen by maximum (restricted) likelihood with the measurements
   de-weighted by their correlation time. The derivative window of the
   motion terms is chosen by the residual. Then the whole trajectory is
   solved by Gauss-Newton with the swivel's own motion in the model
   (:mod:`armik_pin.solvers.robust.path`), and a last
   Rauch-Tung-Striebel pass gives the variance.
3. **Discrete choices of the closed form** (each three-axis group's two
   decompositions, the elbow bend): the one with the smaller limit
   violation, on a tie (both inside the limits) the one nearest the
   previous sample's angles, so the estimate stays continuous through the
   shoulder's decomposition singularity (e.g. near 90° abduction for a
   Z-X-Y shoulder).

Noise levels come from the data: the hand position's noise from its
fourth differences, the accelerometer residual level (sensor noise plus
everything the model does not capture) from the residuals themselves
(robust scale, re-estimated at each pass), and the swivel's motion
bandwidth by maximum likelihood over a grid of process noises
(:data:`PROCESS_PSD`). A preset
(``accel_noise``, ``pose_noise``), when given, only enters as a prior
worth :data:`PRIOR_WEIGHT` samples: a wrong one cannot make the estimate
diverge.

Statuses: those of the closed form (``ok``, ``reach_clamped``,
``euler_singular``), ``missing`` (non-finite input: NaN out; the swivel
track continues through the gap) and ``gated`` (an accelerometer reading
beyond :data:`ACC_LIMIT` or far off the model, :data:`GATE`: the sample's
angles come from its hand pose and the swivel track, without its
accelerometers). ``Estimate.extra``: ``"swivel"``
[rad] (from the transported reference direction), ``"swivel_std"`` [rad],
``"hand_residual_mm"`` and ``"hand_residual_deg"`` (FK of the estimate vs
the measured hand pose), ``"noise_std"`` (estimated accelerometer residual
level per axis [m/s²] and hand position noise [m], shape (2,)).
"""

from __future__ import annotations

import functools
import math
import threading
import time
import weakref

import numpy as np
import numpy.typing as npt
from scipy.linalg import cho_solve_banded, cholesky_banded
from threadpoolctl import ThreadpoolController

from ...result import Estimate
from ...solvers.options import option_names
from ...exceptions import InputError
from ...model.noise import ADXL202, STANDARD_GRAVITY, AccelerometerNoise, PoseNoise, as_accelerometer_noise, as_pose_noise
from ...io.recording import Recording
from ...inputs import check_initial
from ..closed_form.bend import SINGULAR_TOLERANCE, elbow_bend, shoulder_rotation_for
from ..closed_form.known_elbow import angles_from_swivel
from ..closed_form.swivel import wrist_from_hand
from ..closed_form.swivel import VECTOR, circle_kernel, geometry
from .path import refine_path
from .grid import (
    grid_basis,
    local_minimum,
    moving_terms,
    poe_poses,
    quadratic_form,
    second_derivative,
    sensor_terms,
    transport_reference,
)

__all__ = ["estimate", "RobustOptions"]

#: Degrees of freedom of the Student-t likelihood of the six accelerometer axes.
STUDENT_NU = 4.0

#: Weight of a noise preset as a prior, in samples.
PRIOR_WEIGHT = 50.0

#: Soft joint-limit prior: standard deviation of a limit violation [rad].
LIMIT_STD = 0.1

#: Swivel angles at which the closed form's limit violation is evaluated (interpolated between).
LIMIT_BINS = 18

#: Period [s] of the limit prior's evaluation in the offline global stage.
LIMIT_PERIOD = 0.08

#: Gauss-Newton steps of the trajectory with the swivel's own motion (:mod:`~armik_pin.solvers.robust.path`).
PATH_ITERATIONS = 4

#: Longest lag [s] summed in the measurements' correlation time.
CORRELATION_SPAN = 0.1

#: Limit violations below this [rad] do not decide the closed form's discrete choices of the
#: estimate (continuity does): near a limit, a swivel error of a few degrees must not switch a
#: three-axis group to its other decomposition (seen on fast throws: 170° jumps of q1 and q3).
LIMIT_SLACK = math.radians(15.0)

#: Probability per block that the swivel jumps anywhere on the circle (re-acquisition).
JUMP_PROBABILITY = 1e-3

#: Typical fastest swivel rate of a human arm [rad/s] (random-walk width of the global stage).
SWIVEL_RATE = 4.0

#: Accelerometer error [m/s²] the derivative window may add (chosen from the hand position noise).
DERIVATIVE_NOISE = 0.1

#: Averaging span [s] of the log-residual that chooses each sample's derivative window.
SELECT_SPAN = 0.1
#: Newton steps of the local search that compares the windows (the residual level, not the angle, is wanted).
SELECT_NEWTON = 2

#: Candidate derivative windows [s].
WINDOWS = (0.05, 0.07, 0.1, 0.14, 0.2)

#: Process noise densities of the swivel's acceleration tried by the smoother [rad²/s³].
PROCESS_PSD = (0.3, 3.0, 30.0, 300.0, 3000.0)

#: The local stage's search: at most this far from the global path [rad], steps of at most
#: :data:`LOCAL_STEP` [rad], :data:`LOCAL_NEWTON` Newton steps.
LOCAL_SPAN = 0.3
LOCAL_STEP = 0.1
LOCAL_NEWTON = 4

#: Readings beyond this [m/s²] on any axis (about 1000 g) are taken as faulty: the sample keeps its
#: hand pose and gets no accelerometer information (status ``gated``).
ACC_LIMIT = 1e4

#: A sample whose squared accelerometer residual exceeds this many times the residual level is
#: reported ``gated`` (the chi-square quantile of 6 degrees of freedom at 1 - 1e-6); the
#: heavy-tailed likelihood already gives it almost no weight.
GATE = 40.1

#: A time step longer than this many median steps breaks the track into runs.
GAP_FACTOR = 3.0


class RobustOptions:
    """Options of method ``robust`` (validated).

    Args:
        bins: Number of swivel angles of the global stage (≥ 12).
        block: Block length of the global stage [s].
        passes: Passes of the local stage (≥ 1).
        accel_noise: Optional accelerometer preset (object or name), a prior on the residual level.
        pose_noise: Optional hand-pose preset (object or name), a prior on the position noise.
        swivel_motion: Model the accelerations of the swivel's own motion by
            solving the whole trajectory (:mod:`~armik_pin.solvers.robust.path`);
            ``False`` keeps the constant-swivel local stage (faster; on the
            Vicon trial of ``import-c3d`` 1.6° mean joint RMS instead of 0.7°,
            on a simulated wheelchair push 1.5° instead of 0.4°).
        jit: Run the closed form of the joint-limit prior and of the standard deviations
            as machine code (:class:`~armik_pin.solvers.robust.compiled.ClosedBatch`, the same
            kernels, compiled once per arm): ``None`` when a C compiler is on the ``PATH``,
            ``True`` to require it, ``False`` for the numpy kernels (the same numbers to rounding).
    """

    def __init__(self, bins: int = 72, block: float = 0.08, passes: int = 3,
                 accel_noise: AccelerometerNoise | str | None = None,
                 pose_noise: PoseNoise | str | None = None, swivel_motion: bool = True,
                 jit: bool | None = None) -> None:
        if not isinstance(bins, (int, np.integer)) or isinstance(bins, bool) or bins < 12:
            raise InputError(f"bins must be an integer >= 12, got {bins!r}")
        if not (isinstance(block, (int, float)) and math.isfinite(block) and block > 0):
            raise InputError(f"block must be a positive duration [s], got {block!r}")
        if not isinstance(passes, (int, np.integer)) or isinstance(passes, bool) or passes < 1:
            raise InputError(f"passes must be an integer >= 1, got {passes!r}")
        self.bins = int(bins)
        self.block = float(block)
        self.passes = int(passes)
        self.accel_prior = _accel_prior(accel_noise)
        self.calibration_var = _calibration_var(accel_noise)
        self.pose_prior = _pose_prior(pose_noise)
        if not isinstance(swivel_motion, (bool, np.bool_)):
            raise InputError(f"swivel_motion must be True or False, got {swivel_motion!r}")
        self.swivel_motion = bool(swivel_motion)
        if jit is not None and not isinstance(jit, (bool, np.bool_)):
            raise InputError(f"jit must be True, False or None, got {jit!r}")
        self.jit = None if jit is None else bool(jit)


def _per_run_var(noise: AccelerometerNoise) -> float:
    """Per-axis variance [m²/s⁴] of an accelerometer's calibration errors (drawn once per run)."""
    g = STANDARD_GRAVITY
    var = noise.bias_std**2 + (noise.scale_error_std * g) ** 2 + (noise.misalignment_std * g) ** 2
    return var + float(np.mean(np.square(noise.bias))) + float(np.mean(np.square(noise.scale_error))) * g * g


def _accel_prior(noise) -> float | None:
    """Per-axis standard deviation [m/s²] a preset implies (white noise and per-run errors)."""
    if noise is None:
        return None
    noise = as_accelerometer_noise(noise)
    return math.sqrt(noise.density**2 * noise.bandwidth + _per_run_var(noise))


def _calibration_var(noise) -> float:
    """Variance [rad²] of the swivel from the accelerometers' calibration errors (constant over a session).

    A per-axis bias, scale or misalignment error ``e`` [m/s²] tilts the
    measured gravity by about ``e / g`` [rad]; the two sensors' errors are
    independent, so their mean halves the variance. These errors shift the
    whole estimate and leave no trace in the residuals, so they come from the
    preset (default :data:`~armik_pin.model.noise.ADXL202`, the method's reference sensor).
    """
    noise = ADXL202 if noise is None else as_accelerometer_noise(noise)
    return _per_run_var(noise) / STANDARD_GRAVITY**2 / 2.0


def _pose_prior(noise) -> float | None:
    """Position standard deviation [m] a hand-pose preset implies."""
    return None if noise is None else float(as_pose_noise(noise).position_std)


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


def _combine(data_var: float, n_data: int, prior_std: float | None) -> float:
    """Variance from the data, with a preset as a prior worth :data:`PRIOR_WEIGHT` samples."""
    if prior_std is None:
        return data_var
    return (n_data * data_var + PRIOR_WEIGHT * prior_std**2) / (n_data + PRIOR_WEIGHT)


def _position_noise(w: np.ndarray, runs) -> tuple[float, int]:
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


def _window(rate: float, pos_std: float, lever: float) -> int:
    """Odd derivative window [samples]: the shortest whose noise stays under :data:`DERIVATIVE_NOISE`."""
    from .grid import derivative_coefficients

    dt = 1.0 / rate
    best = None
    for span in WINDOWS:
        w = max(5, int(round(span * rate)) | 1)
        gain = float(np.linalg.norm(derivative_coefficients(w, 3))) / (dt * dt)
        best = w
        if pos_std * lever * gain <= DERIVATIVE_NOISE:
            break
    return best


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


class _Track:
    """Per-sample quantities of a recording that do not depend on the swivel angle (base frame).

    ``n``, ``x_ref``, ``y_ref`` (N, 3) and their components ``nc``; per sensor
    the components of ``u``, ``n × u``, ``(n·u) n`` (``terms``) and ``z``.
    """

    def __init__(self, arm, recording: Recording) -> None:
        G = geometry(arm)
        n = len(recording)
        self.t = recording.t
        self.valid = ~recording.missing
        self.rot = recording.hand_rotation()
        self.wrist = wrist_from_hand(arm, np.where(self.valid[:, None], recording.hand_position, np.nan), self.rot)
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
        self.absurd = self.valid & ~(np.all(np.abs(recording.acc_a) < ACC_LIMIT, axis=1)
                                     & np.all(np.abs(recording.acc_b) < ACC_LIMIT, axis=1))  # fmt: skip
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
        self.psd: list[float | None] = [None] * len(self.runs)
        self.tau: list[float] = [1.0] * len(self.runs)


def _directions(tr: _Track, psi: np.ndarray) -> np.ndarray:
    """Elbow directions [base frame] at swivel ``psi`` [rad] from the transported reference, (N, 3)."""
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    return c * tr.x_ref + s * tr.y_ref


def estimate(arm, recording: Recording, initial: npt.ArrayLike | None = None, bins: int = 72,
             block: float = 0.08, passes: int = 3, accel_noise=None, pose_noise=None,
             swivel_motion: bool = True, jit: bool | None = None) -> Estimate:
    """Joint angles with the swivel tracked over the whole circle (method ``robust``, the default).

    Args:
        arm: The arm model.
        recording: Hand poses (base frame) and accelerometer readings (sensor frames).
        initial: Optional configuration [rad], shape (7,): the reference for
            the closed form's discrete choices at the first sample.
        bins: Swivel angles of the global stage (default 72: 5°).
        block: Block length of the global stage [s].
        passes: Passes of the local stage.
        accel_noise: Optional accelerometer preset (prior on the residual level).
        pose_noise: Optional hand-pose preset (prior on the position noise).
        swivel_motion: See :class:`RobustOptions`.
        jit: See :class:`RobustOptions`.

    Returns:
        The estimate (see the module docstring for ``std`` and ``extra``).
    """
    t_start = time.perf_counter()
    # One BLAS thread: the banded solves and small products here are far below the size where
    # threads pay, and OpenBLAS's threads spin against other work on a shared machine (a
    # 1000 x 21 banded Cholesky took 2-190 ms with two threads on a loaded 2-core machine,
    # 0.3 ms with one).
    with _blas_controller().limit(limits=1, user_api="blas"):
        opts = RobustOptions(bins, block, passes, accel_noise, pose_noise, swivel_motion, jit)
        return _estimate(arm, recording, initial, opts, t_start)


@functools.lru_cache(maxsize=1)
def _blas_controller() -> ThreadpoolController:
    """The process's thread pools, inspected once (finding them reads the loaded libraries: ~4 ms)."""
    return ThreadpoolController()


def _estimate(arm, recording, initial, opts: RobustOptions, t_start: float):
    """Body of :func:`estimate` (arguments as there, the options validated)."""
    init = check_initial(arm, initial)
    n = len(recording)
    tr = _Track(arm, recording)
    valid = tr.valid
    k = opts.bins
    grid = np.arange(k) * (2.0 * math.pi / k)
    bin_width = 2.0 * math.pi / k
    g = float(np.linalg.norm(tr.gravity))
    psi = np.full(n, np.nan)
    psi_var = np.full(n, np.nan)
    sigma2 = float("nan")
    pos_std = 0.0
    if tr.runs:
        # ---- noise of the hand position → derivative window
        pos_std, n_pos = _position_noise(tr.wrist, tr.runs)
        pos_std = math.sqrt(max(_combine(pos_std**2, n_pos, opts.pose_prior), 0.0))
        lever = max(math.hypot(*d) for d, _ in sensor_geometry(arm)) / max(geometry(arm).l_u, 1e-6)
        window = _window(tr.rate, pos_std, lever)
        # ---- global stage
        u2 = _motion_terms(tr, window)
        wq = _form(tr, u2)
        sq = np.maximum(wq @ grid_basis(grid), 0.0)
        ok = np.flatnonzero(valid & np.all(np.isfinite(sq), axis=1))
        best = np.min(sq[ok], axis=1) if ok.size else np.array([1.0])
        sigma2 = _combine(float(np.median(best)) / (6.0 * 0.891), ok.size, opts.accel_prior)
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
        psi = np.repeat(psi_blocks, per)[:n]
        # ---- local stage
        window, u2, wq = _select_window(tr, psi, window, u2, wq)
        for it in range(opts.passes - 1):
            psi, _, sigma2 = _local_pass(tr, psi, wq, opts, False)
        if opts.swivel_motion:
            d1s = _rates(tr, window)
            terms = [(t, d1, d2) for t, d1, d2 in zip(tr.terms, d1s, u2)]
            psi, sigma2 = refine_path(terms, tr.z, tr.nc, tr.gravity, psi, tr.runs, tr.dt, sigma2, tr.psd,
                                      tr.valid & ~tr.absurd, STUDENT_NU, PATH_ITERATIONS)  # fmt: skip
            wq = _form(tr, _moving(tr, u2, psi, window, d1s))
        # the variance (and the gated samples) from one last local pass at the final path
        psi_last, psi_var, sigma2 = _local_pass(tr, psi, wq, opts, True)
        if not opts.swivel_motion:
            psi = psi_last
    # ---- angles from the closed form
    direction = _directions(tr, np.where(np.isfinite(psi), psi, 0.0))
    wrist = np.where(valid[:, None], tr.wrist, np.nan)
    q, status = angles_from_swivel(arm, wrist, direction, tr.rot, previous=init, limit_slack=LIMIT_SLACK)
    status[tr.gated & (status == "ok")] = "gated"
    std = None
    if np.any(np.isfinite(psi_var)):
        eps = 1e-4
        ref = np.where(np.isfinite(q), q, 0.0)
        q_eps = _swivel_angles(arm, wrist, _directions(tr, np.where(np.isfinite(psi), psi + eps, 0.0)), tr.rot, ref,
                               LIMIT_SLACK, opts.jit)  # fmt: skip
        dq = np.angle(np.exp(1j * (q_eps - q))) / eps
        std = np.abs(dq) * np.sqrt(np.where(np.isfinite(psi_var), psi_var, np.nan))[:, None]
    res_mm, res_deg = _hand_residual(arm, q, recording)
    total = time.perf_counter() - t_start
    return Estimate(
        t=recording.t.copy(),
        q=q,
        status=status,
        joint_names=arm.joint_names,
        method="robust",
        std=std,
        timing={"total": total, "per_sample": total / max(n, 1)},
        extra={
            "swivel": psi,
            "swivel_std": np.sqrt(psi_var),
            "hand_residual_mm": res_mm,
            "hand_residual_deg": res_deg,
            "noise_std": np.array([math.sqrt(sigma2) if sigma2 == sigma2 else np.nan, pos_std]),
        },
    )


def _fit(tr: _Track, x: np.ndarray, window, deriv: int = 2) -> np.ndarray:
    """Time derivative of signals ``x`` (N, M) by polynomial fits of ``window`` samples, or per sample a window.

    ``window`` is an odd number of samples, or ``(candidates, choice)``: each
    sample's derivative comes from the fit over ``candidates[choice[t]]`` samples
    (:func:`_select_window`).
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


def _motion_terms(tr: _Track, window) -> list[tuple[tuple, tuple, tuple]]:
    """Per sensor, second time derivatives of ``u``, ``n × u``, ``(n·u) n`` [m/s², base frame] (fits: see :func:`_fit`)."""
    out = []
    for u, nu, pu in tr.terms:
        d2 = _cols(_fit(tr, np.column_stack(u + nu + pu), window))
        out.append((d2[0:3], d2[3:6], d2[6:9]))
    return out


def _rates(tr: _Track, window) -> list[tuple[tuple, tuple, tuple]]:
    """Per sensor, first time derivatives of ``u``, ``n × u``, ``(n·u) n`` [m/s, base frame] (fits: see :func:`_fit`)."""
    out = []
    for u, nu, pu in tr.terms:
        d1 = _cols(_fit(tr, np.column_stack(u + nu + pu), window, deriv=1))
        out.append((d1[0:3], d1[3:6], d1[6:9]))
    return out


def _moving(tr: _Track, u2, psi: np.ndarray, window, rates=None):
    """Motion terms of :func:`_motion_terms` with the swivel moving as ``psi(t)`` does (rate and acceleration of the path).

    The path's rate and acceleration come from the same polynomial fits as
    the motion terms, on the smoothed path; see
    :func:`~armik_pin.solvers.robust.grid.moving_terms`. ``rates``: :func:`_rates`
    of the same window, when already computed.
    """
    both = _fit(tr, psi[:, None], window, deriv=1)[:, 0], _fit(tr, psi[:, None], window)[:, 0]
    d, dd = (np.nan_to_num(v) for v in both)
    out = []
    for (u, nu, pu), (uu, nu2, pu2), (u1, nu1, pu1) in zip(tr.terms, u2, rates or _rates(tr, window)):
        uu_m, nu_m = moving_terms(uu, nu2, u, nu, pu, u1, nu1, pu1, d, dd)
        out.append((uu_m, nu_m, pu2))
    return out


def _form(tr: _Track, u2) -> np.ndarray:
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


def _select_window(tr: _Track, psi: np.ndarray, window: int, u2, wq):
    """Per sample, the derivative window whose motion terms explain the accelerometers best nearby.

    The accelerometers see the upper arm's real motion; the hand pose may be
    filtered, or noisier than its fourth differences show, and a long window
    trades the noise for a bias in fast motion, so the window is chosen by the
    data: at each sample the candidate (:data:`WINDOWS` and the noise-based
    window of :func:`_window`, which only starts the global stage) with the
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
        u2w = u2 if w == window else _motion_terms(tr, w)
        wqw = wq if w == window else _form(tr, u2w)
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


_BATCHES = threading.local()


def _swivel_angles(arm, wrist: np.ndarray, direction: np.ndarray, rot: np.ndarray, ref: np.ndarray,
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
            from .compiled import ClosedBatch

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
    q = _swivel_angles(arm, wrist[rows], dirs, rot[rows], centre, 0.0, jit)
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


def _limit_prior(arm, tr: _Track, starts: np.ndarray, per: int, k: int, jit: bool | None) -> np.ndarray:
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


def _local_pass(tr: _Track, psi: np.ndarray, wq: np.ndarray, opts: RobustOptions, final: bool):
    """One pass of the local stage: a measurement of psi per sample near the path, then the smoother.

    Returns:
        (smoothed swivel [rad], its variance [rad²] (final pass; else NaN), residual variance [m²/s⁴]).
    """
    z, res, radius = local_measurement(wq, psi)
    ok = tr.valid & np.isfinite(res) & np.isfinite(z)
    data_var = float(np.median(res[ok])) / (6.0 * 0.891) if np.any(ok) else 1.0
    sigma2 = _combine(data_var, int(ok.sum()), opts.accel_prior)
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


def _hand_residual(arm, q: np.ndarray, recording: Recording) -> tuple[np.ndarray, np.ndarray]:
    """Hand position [mm] and orientation [deg] error of FK(q) against the measured hand pose (base frame)."""
    axes, points, r0, p0 = _hand_chain(arm)
    ok = np.all(np.isfinite(q), axis=1)
    rot, pos = poe_poses(axes, points, np.where(ok[:, None], q, 0.0), r0, p0)
    mm = 1e3 * np.linalg.norm(pos - recording.hand_position, axis=1)
    err = np.einsum("nji,njk->nik", rot, recording.hand_rotation())
    cos = np.clip(0.5 * (np.trace(err, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    deg = np.degrees(np.arccos(cos))
    mm[~ok] = np.nan
    deg[~ok] = np.nan
    return mm, deg


def _hand_chain(arm):
    """Joint axes and axis points at q = 0, and the hand frame at q = 0 (base frame), from Pinocchio."""
    points, axes = arm.joint_axes(np.zeros(7))
    axes = np.array([a / np.linalg.norm(a) for a in axes])
    hand = arm.hand_pose(np.zeros(7))
    return axes, points, np.array(hand.rotation), np.array(hand.translation)


ESTIMATE_OPTIONS = option_names(estimate, exclude=("arm", "recording", "initial"))
