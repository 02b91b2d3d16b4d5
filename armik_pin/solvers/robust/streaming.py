"""Streaming form of the default method: :class:`RobustEstimator`, one sample at a time.

The same measurement model and global search as :func:`armik_pin.solvers.robust.offline.estimate`
(see that module), causal:

* every sample, the squared accelerometer residual of every grid angle is
  accumulated (:func:`~armik_pin.solvers.robust.grid.quadratic_form`, constant
  swivel). The motion terms come from a polynomial fit over the last
  :data:`STREAM_WINDOW` or 0.14 seconds (:data:`STREAM_WINDOWS`) evaluated at
  its centre, where the fit's derivatives are accurate (at the newest sample
  they lag and are noisier: on the throws and reaches of the benchmark, 0.9°
  mean joint RMS against 1.8° with 0.5 mm hand-pose noise); so the
  measurement refers to the sample half a window back. The window is chosen
  by the readings' residual, as the offline method chooses it (the long one
  where the hand pose is noisy, the short one in fast motion): on the 292
  sessions of ``benchmarks/bench_robustness.py`` without presets 1.17° mean
  joint RMS against 1.32° with the short window alone (1 mm hand-pose noise:
  1.75° against 2.21°; the three real trials 3.1°/0.61°/0.77° against
  3.4°/0.70°/0.92°);
* at the end of each block the grid's max-product scores are advanced
  (:func:`~armik_pin.solvers.robust.global_stage.max_product_step`: the forward half of
  the offline Viterbi), with the soft joint-limit prior refreshed every
  :data:`LIMIT_REFRESH` seconds;
* a Kalman filter on ``(psi, psi')`` (white-acceleration prior) is updated
  every sample with the local minimum of that sample's residual near its
  prediction (:func:`~armik_pin.solvers.robust.grid.local_minimum`,
  :class:`~armik_pin.solvers.robust.swivel_filter.SwivelFilter`), and the
  output is its state extrapolated to the current sample (``psi + d psi'``,
  ``d`` [s] the half window) on the current sample's circle, so the angles
  reproduce the current hand pose and carry no delay. Feeding the filter's
  own rate into the motion terms (as the offline trajectory solve does) was
  tried and made the filter unstable (the rate ran away to 10 rad/s on a fast
  reach); so was, with a lag, the rate of a second filter of the
  constant-swivel measurements (no feedback), smoothed over the lag: 0.72°
  against 0.75° mean on the benchmark's sessions, but the worst session
  3.7° against 3.2° and 0.16 % of samples far off against 0.10 %;
* **switching**: when the grid's best angle stays more than
  :data:`SWITCH_ANGLE` from the filter's, with a score better by
  :data:`SWITCH_MARGIN`, for :data:`SWITCH_TIME`, the filter
  is restarted there (``switches`` counts it) — a filter that followed a wrong
  solution is pulled back by the global scores instead of staying lost;
* a gap longer than :data:`RESTART_GAP` (missing samples or a time step)
  restarts the track (re-acquisition from the grid); across a shorter one the
  derivative windows are time spans: each fit is over the samples within its
  window at their own times, while enough remain (:data:`FIT_ROWS`, two on either
  side of the centre), and gives no measurement otherwise. (The fits used to
  take the samples around a gap as evenly spaced. On the real Vicon trial, 49
  samples missing in runs of 2 to 32: 1.99° mean joint RMS causal against
  3.06°, 1.30° with a 0.25 s lag against 1.52°. With dropouts of 1 to 4 samples
  every 8 to 15 on four simulated recordings, the other samples' error is
  0.99-1.35 times that without dropouts (with the online bandwidth choice;
  1.49 before it), against 1.15-7.6 times. Restarting
  the windows after each gap instead gave 1.80° on the Vicon trial, but no
  measurement at all where dropouts come more often than a window: 8-127
  times the error on those recordings.)
* **saturation**: a reading at the sensor's range (the preset's ``saturation``,
  or, without one, an axis beyond 1.5 g repeating its last value exactly, as a
  clipped axis does) is censored: neither the grid nor the filter uses that
  sensor's reading at that sample (``censored`` counts the samples). On the
  benchmark's throws (ADXL202, clipping at 2 g for about 0.1 s) the clipped
  readings had pulled the filter up to 58° off; censored, the session mean
  goes from 4.9° to 4.5° without a lag and the filter coasts through.
  Without a lag, the other sensor's reading, when it is not clipped, is still
  a measurement (three axes): on the 12 throws at 50, 100 and 1000 Hz, 3.8°
  against 4.9° when both sensors' readings were dropped; on the 292 sessions
  without presets 1.10° mean joint RMS, worst session 5.2°, 0.64 % of samples
  more than 20° off, against 1.17°, 5.8° and 0.70 %. With a lag both are
  dropped: the filter assumes the fastest modelled motion through a censored
  stretch (:data:`CENSORED_PSD`), and the smoother lets the readings after it
  decide, better than a reading taken while the swivel turns fastest, which the
  constant-swivel model misses (that sensor's reading kept: 0.96° mean and a
  worst session of 17.6° against 0.67° and 2.7°);
* **fixed lag** (option ``lag``): the output is the sample ``lag`` seconds
  back, its swivel smoothed by the measurements since (a fixed-lag smoother
  on the filter's state, :mod:`armik_pin.solvers.robust.swivel_filter`), so
  a gap in the measurements (a clipped stretch) is bridged from both sides.

The accelerometer residual level is estimated online (exponential average
of the residuals, time constant :data:`NOISE_TIME`, a preset as its start),
and so is the swivel's bandwidth: the filter's process noise density is
chosen among :data:`STREAM_PSDS` by the likelihood of each one's
innovations (:class:`~armik_pin.solvers.robust.swivel_filter.ProcessNoiseChoice`);
the estimate is causal, so it is noisier than the offline one, which solves
the whole trajectory with the swivel's own motion modelled.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import numpy.typing as npt

from ...exceptions import InputError
from ...inputs import acc_floats, hand_pose_floats
from ...model.noise import as_accelerometer_noise
from ..closed_form.analytic import SINGULAR_TOLERANCE, elbow_bend, shoulder_rotation_for, solve_swivel_sample
from .global_stage import band_key, limit_log_prior, limit_prior_from_angles, max_product_step, transition_band
from .compiled import RobustKernels
from .swivel_filter import ProcessNoiseChoice, SwivelFilter
from .kernel_io import CLOSED_OUT, FRONT_OUT, MEASURE_OUT
from .options import (
    LIMIT_BINS,
    LIMIT_SLACK,
    LOCAL_NEWTON,
    LOCAL_SPAN,
    LOCAL_STEP,
    PROCESS_PSD,
    SELECT_SPAN,
    STUDENT_NU,
    RobustOptions,
)
from .track import sensor_geometry
from ...angles import wrap
from ..backends import SCALAR
from ..closed_form.swivel import circle_kernel, geometry
from .grid import (
    derivative_coefficients,
    fit_weights,
    grid_basis,
    local_minimum,
    quadratic_form,
    sensor_terms,
    transport_step,
)

__all__ = ["RobustEstimator"]

#: The filter is restarted at the grid's best angle after it disagrees by this much [rad] ...
SWITCH_ANGLE = math.radians(20.0)
#: ... for this long [s].
SWITCH_TIME = 0.3
#: ... while its score beats the filter's angle by this much (log-likelihood).
SWITCH_MARGIN = 20.0
#: A gap longer than this [s] restarts the track.
RESTART_GAP = 0.5
#: Time constant [s] of the online residual level.
NOISE_TIME = 2.0
#: Refresh period [s] of the joint-limit prior of the grid.
LIMIT_REFRESH = 0.25
#: Process noise density of the swivel's acceleration [rad²/s³] of the streaming filter. Measured
#: over 30, 10, 3, 1 and 0.3 (the estimator without presets): 3 gave the lowest mean joint RMS on the
#: 292 sessions of ``benchmarks/bench_robustness.py`` (1.41° against 1.65° with the former 30; the
#: worst session, an overhead throw, 6.7° against 7.5°), 1.30° against 1.51° on 42 sessions of other seeds and
#: conditions, and 3.4°/0.69°/0.89° against 13.2°/1.16°/1.36° on the three real trials of
#: ``shared/data`` (lower values smooth the slow trials more and let the throws run off further;
#: an interacting-multiple-model bank over 1, 30 and 1000 was worse: 2.1° on the sessions, its
#: fast model taking the hand-pose noise for motion).
STREAM_PSD = 3.0
#: Candidate process noise densities [rad²/s³] of the online bandwidth choice (:class:`~armik_pin.solvers.robust.swivel_filter.ProcessNoiseChoice`:
#: the likelihood of each one's innovations, forgotten over :data:`BANDWIDTH_FORGET`, the best by
#: :data:`BANDWIDTH_MARGIN`), starting at :data:`STREAM_PSD`. None above it: the likelihood takes the
#: measurements' correlated errors for motion, which a causal filter then passes on unsmoothed. The
#: offline method's choice by the same likelihood (its largest run, per recording) given to the causal
#: filter: 1.17° mean joint RMS on the 292 sessions of ``benchmarks/bench_robustness.py`` without presets,
#: worst session 24.7°, against 1.10° and 5.2° at :data:`STREAM_PSD`, and the Vicon trial (30 chosen)
#: 5.5° against 2.0°. With 0.3 as well: 1.07° (1 mm hand-pose noise 1.57° against 1.68°), the two
#: bioptim trials 0.55°/0.67° against 0.61°/0.77°, the throws and the Vicon trial unchanged. A reading at
#: the sensor's range chooses the largest at once (the arm accelerates hard).
STREAM_PSDS = (0.3, STREAM_PSD)
#: Time constant [s] of the bandwidth scores' forgetting (2 and 10 gave the same to 0.02° on the real trials).
BANDWIDTH_FORGET = 5.0
#: Log-likelihood margin [nats] by which another density must win to be chosen.
BANDWIDTH_MARGIN = 2.0
#: Process noise density [rad²/s³] through a censored sample (a reading at the sensor's range: the arm
#: accelerates hard) when a lag lets the smoother bridge the stretch: the fastest motion the method
#: models, the largest of the offline grid (:data:`~armik_pin.solvers.robust.options.PROCESS_PSD`), so
#: the readings after the stretch decide where the swivel went. Measured without presets, lag 0.25 s, on
#: the 292 sessions of ``benchmarks/bench_robustness.py``: 0.67° mean joint RMS, worst session 2.7°, 0.03 %
#: of samples more than 20° off, against 0.75°, 3.2° and 0.10 % at :data:`STREAM_PSD` (on 8 throws: 300
#: gave 1.9° against 1.6°, 30 000 3.8°, the track lost to another local minimum). Without a lag the filter
#: keeps :data:`STREAM_PSD`: a wide prior there hands the track to the first readings after the stretch,
#: the worst modelled ones (the swivel turning fastest, the model's swivel constant): 1.37° mean against
#: 1.32°, a 1 kHz throw 8.4° against 5.1°.
CENSORED_PSD = PROCESS_PSD[-1]
#: Derivative window [s] of the motion terms (causal fit).
STREAM_WINDOW = 0.07
#: Candidate derivative windows [s], each measured at its own centre (see :meth:`RobustEstimator._choose`).
STREAM_WINDOWS = (STREAM_WINDOW, 0.14)
#: Share of a derivative window's samples its fit needs when samples are missing (see
#: :meth:`RobustEstimator._uneven_fits`).
FIT_ROWS = 0.6
#: The derivative window in use changes when another's averaged log-residual is lower by this much.
SELECT_HYSTERESIS = 0.1
#: :meth:`RobustEstimator._clipped` of a sample whose two sensors' readings are at their range.
BOTH_CLIPPED = 3
#: Residual level [m/s² per axis] assumed before any data (without a preset).
START_LEVEL = 0.3


def _saturation(accel_noise) -> float:
    """The preset's measurement range per axis [m/s²] (``inf`` without a preset or a range)."""
    if accel_noise is None:
        return math.inf
    return float(as_accelerometer_noise(accel_noise).saturation)


class RobustEstimator:
    """The default method, streaming (see the module docstring).

    Args:
        arm: The arm model.
        rate: Nominal sampling rate [Hz] (``step``'s default time step is ``1 / rate``).
        initial: Optional configuration [rad], (7,): the reference for the closed form's discrete choices.
        bins: Grid size of the global search.
        block: Block length of the grid update [s].
        accel_noise: Optional accelerometer preset (object or name): the residual level's starting value,
            and its measurement range (``saturation``): a reading at it is censored.
        pose_noise: Accepted for symmetry with the offline method (the derivative window is chosen
            from the readings' residuals, :meth:`_choose`).
        jit: Run the step's arithmetic as machine code (:mod:`armik_pin.solvers.robust.compiled`:
            the same kernels compiled once per arm and process, about 1.5 s at the first
            estimator of an arm): ``None`` when a C compiler is on the ``PATH`` (else the
            Python kernels, the same numbers to 1e-12), ``True`` to require it, ``False`` for
            the Python kernels.
        lag: Fixed lag [s] (rounded to samples): ``step`` returns the sample this far back,
            smoothed with the measurements since (a fixed-lag Rauch-Tung-Striebel smoother,
            :class:`~armik_pin.solvers.robust.swivel_filter.SwivelFilter`), and may use a longer
            derivative window. ``0`` (default): causal, the current sample.

    Raises:
        InputError: A rate or lag that is not a positive (non-negative) finite number, or another
            malformed option.
        SolverError: ``jit=True`` and the compilation failed (the compiler's message kept).

    Attributes:
        lag: The fixed lag [samples].
        switches: How many times the filter was restarted at the grid's best angle.
        censored: How many samples had a reading at the sensor's range (that sensor's reading is not
            used, nor, with a lag, the other's; the swivel is predicted through them and smoothed
            with a lag).
        compiled: Whether the step's arithmetic runs as machine code.
        swivel: Swivel [rad] of the sample last returned (from the transported reference direction), or NaN.
        noise_std: Current residual level per accelerometer axis [m/s²].
        process_noise: The filter's process noise density now [rad²/s³] (the swivel's bandwidth,
            chosen online).
    """

    def __init__(self, arm, rate: float, initial: npt.ArrayLike | None = None, bins: int = 72, block: float = 0.08,
                 accel_noise=None, pose_noise=None, jit: bool | None = None, lag: float = 0.0) -> None:
        if not (isinstance(rate, (int, float)) and not isinstance(rate, bool) and math.isfinite(rate) and rate > 0):
            raise InputError(f"rate must be a positive number [Hz], got {rate!r}")
        if not (isinstance(lag, (int, float)) and not isinstance(lag, bool) and math.isfinite(lag) and lag >= 0):
            raise InputError(f"lag must be a non-negative number of seconds, got {lag!r}")
        opts = RobustOptions(bins, block, 1, accel_noise, pose_noise)
        self.arm = arm
        self.rate = float(rate)
        self._G = geometry(arm)
        self._G_slack = geometry(arm, LIMIT_SLACK)
        self._init = None if initial is None else tuple(float(x) for x in arm.check_q(initial, "initial"))
        self._k = opts.bins
        self._grid = np.arange(self._k) * (2.0 * math.pi / self._k)
        self._basis = grid_basis(self._grid)
        self._bin = 2.0 * math.pi / self._k
        self._per = max(1, int(round(opts.block * self.rate)))
        self._level0 = (opts.accel_prior if opts.accel_prior is not None else START_LEVEL) ** 2
        self.lag = int(round(lag * self.rate))
        cands = [max(5, int(round(span * self.rate)) | 1) for span in STREAM_WINDOWS]
        # a longer window only where the lag lets its centre be measured without extrapolating the output
        self._windows = sorted(set(cands))
        self._window = self._windows[-1]  # the ring buffer's length
        # where each window's fit is evaluated [samples back from the newest]: with a lag that covers
        # the longest half window, all at its centre (one sample, compared like for like); else each at its own
        common = self.lag >= self._window // 2
        self._centres = [self._window // 2 if common else w // 2 for w in self._windows]
        # measurement times the smoother keeps: the output is lag samples back, the newest measurement
        # at least half the shortest window
        short = min(self._centres)
        self._depth = self.lag - short + 2 if self.lag > short else 0
        self._saturation = _saturation(accel_noise)
        self._censored_psd = CENSORED_PSD if self._depth else STREAM_PSD
        # every window's fit evaluated at its centre, oldest sample first
        coeff = np.zeros((len(self._windows), self._window))
        for i, (w, c) in enumerate(zip(self._windows, self._centres)):
            end = self._window - c + w // 2  # one past the fit's newest sample
            coeff[i, end - w:end] = derivative_coefficients(w, 3, w // 2)
        coeff *= self.rate**2
        # ring buffer: row ptr is the newest, so the oldest is ptr + 1
        self._coeffs = [np.roll(coeff, p + 1, axis=1) for p in range(self._window)]
        self._sensors_raw = sensor_geometry(arm)
        self._sensors = [(d, tuple(float(x) for x in r0.ravel())) for d, r0 in self._sensors_raw]
        self._gravity = tuple(float(x) for x in arm.gravity)
        self._g = float(np.linalg.norm(arm.gravity))
        self._floor = (self._g * self._bin) ** 2
        if jit is not None and not isinstance(jit, bool):
            raise InputError(f"jit must be True, False or None, got {jit!r}")
        self._kern = None
        if jit is not False:
            kern = RobustKernels(arm, self._sensors_raw, LIMIT_SLACK, (LOCAL_SPAN, LOCAL_STEP, LOCAL_NEWTON), jit)
            self._kern = kern if kern.compiled else None
        self.compiled = self._kern is not None
        lo, hi = np.asarray(arm.lower, dtype=float), np.asarray(arm.upper, dtype=float)
        self._limits = (lo, hi)
        kl = LIMIT_BINS if self._k % LIMIT_BINS == 0 else self._k
        ang = np.arange(kl) * (2.0 * math.pi / kl)
        self._limit_dirs = list(zip(np.cos(ang).tolist(), np.sin(ang).tolist()))
        self.switches = 0
        self.censored = 0
        self._pending = deque()  # samples not yet returned (with a lag), each with the filter that tracks it
        # the swivel's bandwidth, a property of the motion: kept across restarts of the track
        self._bandwidth = ProcessNoiseChoice(STREAM_PSDS, BANDWIDTH_FORGET, BANDWIDTH_MARGIN,
                                             STREAM_PSDS.index(STREAM_PSD))
        self.reset()

    def reset(self) -> None:
        """Forget the track (the next sample starts afresh; samples still pending keep their track)."""
        self._x_ref = None
        self._q_prev = self._init if self._init is not None else self._G.centre
        self._buf = np.zeros((self._window, 18))
        self._hist = [None] * self._window
        self._times = np.full(self._window, -math.inf)  # each ring row's clock [s]
        self._ptr = -1
        self._nbuf = 0
        self._delta = None
        self._acc_ll = np.zeros(self._k)
        self._in_block = 0
        self._block_gap = 0.0
        self._limit = np.zeros(self._k)
        self._limit_age = math.inf
        self._sf = SwivelFilter(self._depth)
        self._select = [0.0] * len(self._windows)
        self._active = 0
        self._blind = False
        self._disagree = 0.0
        self._gap = 0.0
        self._clock = 0.0
        self._level = self._level0
        self._last_f = None
        self.swivel = float("nan")

    @property
    def process_noise(self) -> float:
        """The filter's process noise density [rad²/s³] now (the swivel's bandwidth, chosen online from :data:`STREAM_PSDS`)."""
        return self._bandwidth.psd

    @property
    def noise_std(self) -> float:
        """Current residual level per accelerometer axis [m/s²]."""
        return math.sqrt(self._level)

    def step(self, hand_pose, acc_a: npt.ArrayLike, acc_b: npt.ArrayLike, dt: float | None = None) -> tuple[np.ndarray, str]:
        """One sample.

        Args:
            hand_pose: Hand pose in the base frame (``pin.SE3`` or ``(position [m], quaternion x, y, z, w)``).
            acc_a: Specific force of sensor A in its frame [m/s²], (3,).
            acc_b: Specific force of sensor B in its frame [m/s²], (3,).
            dt: Time since the previous sample [s] (default ``1 / rate``); positive and finite. After
                samples a stream lost, pass the real step: the derivative fits take the samples' times.

        Returns:
            ``(q, status)`` of the sample ``lag`` samples back (this one without a lag): angles
            [rad] (NaN when ``status`` is ``"missing"`` or ``"pending"``) and ``ok``,
            ``reach_clamped``, ``euler_singular``, ``missing``, or ``pending`` for each of the
            first ``lag`` calls (no sample that far back yet; :meth:`flush` gives the last ones).

        Raises:
            InputError: A malformed pose or reading, or a time step that is not positive and finite.
        """
        h = 1.0 / self.rate if dt is None else dt
        if not (isinstance(h, (int, float, np.floating)) and math.isfinite(h) and h > 0):
            raise InputError(f"dt must be a positive, finite time step [s], got {dt!r}")
        h = float(h)
        pos, rot = hand_pose_floats(hand_pose)
        fa, fb = acc_floats(acc_a, "acc_a"), acc_floats(acc_b, "acc_b")
        vals = list(pos) + list(rot) + fa + fb
        self._gap += h
        # (a NaN or an infinity makes the sum non-finite; the bounds catch absurd finite values)
        if not (math.isfinite(sum(vals)) and max(vals) < 1e12 and min(vals) > -1e12):
            self._block_gap += h
            return self._emit(None)
        if self._gap > RESTART_GAP and self._x_ref is not None:
            self.reset()
        gap, self._gap = self._gap, 0.0
        self._clock += gap
        wrist, circ, n, reach, x_ref, row, z = self._front(pos, rot, fa, fb)
        self._x_ref = x_ref
        clipped = self._clipped(fa, fb)
        self.censored += clipped != 0
        if clipped:
            # a reading at the sensor's range: the arm accelerates hard, evidence of the fastest motion
            # (a throw after a slow wind-up: without this the first throw kept 0.3, 12 % worse)
            self._bandwidth.choose_fastest()
        if clipped and self._depth:
            # with a lag, the readings after the stretch bridge it better than the other sensor's reading,
            # taken in the fastest swivel motion the constant-swivel model misses (see CENSORED_PSD)
            clipped = BOTH_CLIPPED
        meas = self._choose(self._buffer(row, z, n, clipped), h)
        sf = self._sf
        if meas is not None:
            clock_m, clipped, wq, local = meas
            censored = clipped == BOTH_CLIPPED
            # the filter's prediction to the measurement sample (the local search started there)
            h_m = 0.0
            if sf.x is not None:
                h_m = clock_m - sf.time
                sf.predict(h_m, self._censored_psd if censored else self._bandwidth.psd)
            if censored:
                self._advance_scores(None, h, wrist, n, x_ref, rot)
                if sf.x is None:
                    self._blind_start(clock_m)
                sf.skip()
            else:
                self._advance_scores(wq, h, wrist, n, x_ref, rot, 3.0 if clipped else 6.0)
                self._filter(wq, local, clock_m, h_m, clipped)
        else:
            # no measurement this sample (the window filling, or just after a change to a longer one):
            # the grid's block still counts it and its time
            self._advance_scores(None, h, wrist, n, x_ref, rot)
            if sf.x is None:
                self._blind_start(self._clock)
        return self._emit((sf, self._clock, wrist, circ, n, reach, x_ref, rot))

    def flush(self) -> list[tuple[np.ndarray, str]]:
        """The samples still pending (the last ``lag`` ones), in order, as ``step`` returns them; then none is."""
        out = [self._output(e) for e in self._pending]
        self._pending.clear()
        return out

    def _emit(self, entry) -> tuple[np.ndarray, str]:
        """Queue a sample (``None``: missing) and give the one ``lag`` samples back (``pending`` while there is none)."""
        if not self.lag:
            return self._output(entry)
        self._pending.append(entry)
        if len(self._pending) <= self.lag:
            return np.full(7, np.nan), "pending"
        return self._output(self._pending.popleft())

    def _output(self, entry) -> tuple[np.ndarray, str]:
        """The angles of a queued sample: its swivel from the filter that tracked it, on its own circle."""
        if entry is None:
            return np.full(7, np.nan), "missing"
        sf, clock, wrist, circ, n, reach, x_ref, rot = entry
        psi = sf.at(clock)
        self.swivel = psi
        direction = self._direction(n, x_ref, math.cos(psi), math.sin(psi))
        q, singular = self._closed(wrist, circ, direction, rot, self._q_prev, limits=False)
        self._q_prev = q
        status = "reach_clamped" if reach else ("euler_singular" if singular else "ok")
        return np.array(q), status

    def _clipped(self, fa, fb) -> int:
        """Which sensors' readings are at their range: bit 0 sensor A, bit 1 sensor B (:data:`BOTH_CLIPPED`).

        A reading is at the range when an axis is at the preset's ``saturation``, or beyond 1.5 g
        and repeating its last value exactly: a clipped axis repeats the range's value; a live
        one, noisy, does not.
        """
        last, self._last_f = self._last_f, (fa, fb)
        sat = self._saturation
        mask = 0
        for i, f in enumerate((fa, fb)):
            for j in range(3):
                v = abs(f[j])
                if v >= sat or (last is not None and v > 1.5 * self._g and f[j] == last[i][j]):
                    mask |= 1 << i
                    break
        return mask

    # ------------------------------------------------------------------ steps
    def _front(self, pos, rot, fa, fb):
        """The sample's circle, reference direction and sensor terms: ``(wrist, circ, n, reach, x_ref, row, z)``.

        ``circ`` is the Python circle kernel's output (``None`` from the compiled kernel);
        ``row`` the 18 components of ``u, n × u, (n·u) n`` of both sensors, ``z`` both
        sensors' ``S0 R(0) f`` [m/s²] (base frame).
        """
        kern = self._kern
        if kern is None:
            wrist, circ, x_ref, row, z = self._front_python(pos, rot, fa, fb)
            return wrist, circ, circ["n"], circ["reach"], x_ref, row, z
        o = kern.front((*pos, *rot, *fa, *fb, *(self._x_ref or (0.0, 0.0, 0.0)),
                        0.0 if self._x_ref is None else 1.0, self._q_prev[3]))  # fmt: skip
        return (o[FRONT_OUT.wrist], None, o[FRONT_OUT.n], o[FRONT_OUT.reach] > 0.5, tuple(o[FRONT_OUT.x_ref]),
                o[FRONT_OUT.row], (o[FRONT_OUT.z_a], o[FRONT_OUT.z_b]))  # fmt: skip

    def _buffer(self, row, z, n, clipped: int) -> list:
        """Push the sample into the ring buffer; the candidate measurements ``(z, n, clock, clipped, d2)``.

        One per derivative window (:data:`STREAM_WINDOWS`), each at its window's centre
        (with a lag of at least the longest half window, all at the longest's centre),
        where the polynomial fit's derivatives ``d2`` (18, base frame [m/s²]) are accurate
        (the output is extrapolated from there to its own sample). While the buffer
        fills, the first ``half`` samples of the shortest window are candidates as they
        come, without motion terms, and the next ones none (so the measurement times only
        move forward). Once it is full, steps that are not even (missing samples, a
        longer ``dt``) take the fits at the samples' own times (:meth:`_uneven_fits`; a
        window with too few samples gives ``None`` in its place). ``clipped``: which
        sensors' readings were at their range (:meth:`_clipped`).
        """
        W = self._window
        self._ptr = (self._ptr + 1) % W
        self._buf[self._ptr] = row
        self._hist[self._ptr] = (z, n, self._clock, clipped)
        self._times[self._ptr] = self._clock
        self._nbuf = min(self._nbuf + 1, W)
        if self._nbuf == W and abs((self._clock - self._times[(self._ptr + 1) % W]) * self.rate - (W - 1)) < 0.5:
            # even steps (the ring spans W - 1 of them): the precomputed fits
            d2s = (self._coeffs[self._ptr] @ self._buf).tolist()
            return [(*self._hist[(self._ptr - c) % W], d2) for c, d2 in zip(self._centres, d2s)]
        if self._nbuf <= self._windows[0] // 2:
            return [(z, n, self._clock, clipped, [0.0] * 18)]
        return self._uneven_fits() if self._nbuf == W else []

    def _uneven_fits(self) -> list:
        """The candidate measurements of :meth:`_buffer` when the ring's steps are not even (missing samples).

        Each window is a time span (its samples' count of steps): its centre is the sample
        nearest the time it would have with even steps (within half a step), and the
        polynomial fit is over the samples within the span, at their own times. A window
        with fewer than :data:`FIT_ROWS` of its samples, or fewer than two on either side
        of the centre, gives none (no derivative across a long gap; the filter and the grid
        carry on through it).
        """
        W, rate = self._window, self.rate
        order = (self._ptr + 1 + np.arange(W)) % W  # oldest first
        t = self._times[order]
        newest = t[-1]
        out = []
        for w, c in zip(self._windows, self._centres):
            out.append(None)
            k = int(np.argmin(np.abs(t - (newest - c / rate))))
            tau = (t - t[k]) * rate  # [steps] from the centre
            if abs(tau[-1] - c) > 0.5:
                continue
            use = np.abs(tau) <= w // 2 + 0.5
            before, after = int(np.sum(use[:k])), int(np.sum(use[k + 1:]))
            if before < 2 or after < 2 or before + after + 1 < FIT_ROWS * w:
                continue
            coef = rate**2 * fit_weights(tau[use], 0.0, 3, 2)  # the cubic's second derivative at the centre
            out[-1] = (*self._hist[order[k]], (coef @ self._buf[order[use]]).tolist())
        return out if any(x is not None for x in out) else []

    def _choose(self, cands: list, h: float):
        """The measurement of the derivative window that explains the readings best: ``(clock, clipped, wq, local)``.

        The causal form of the offline choice (:func:`~armik_pin.solvers.robust.track.select_window`):
        each window's local minimum near the filter's prediction at the window's centre
        (:meth:`_measure`), its log-residual averaged with time constant ``SELECT_SPAN / 2``
        [s], and the window in use changes to the best when it is better by
        :data:`SELECT_HYSTERESIS`. A long window trades the hand pose's noise for a bias in
        fast motion and a later measurement. ``None`` when there is none, or when the
        window's centre is not after the filter's last measurement (just after a change to
        a longer window). ``wq`` and ``local`` as :meth:`_measure` returns them, of the
        sensors not clipped (``None`` when both are, :data:`BOTH_CLIPPED`); a window's
        log-residual is averaged only where neither is. ``h``: the time step [s].
        """
        if not cands:
            return None
        sf = self._sf

        def start(clock):
            return 0.0 if sf.x is None else sf.x[0] + (clock - sf.time) * sf.x[1]

        done = {}
        if len(cands) > 1:
            a = min(1.0, h / (0.5 * SELECT_SPAN))
            sel = self._select
            for i, cand in enumerate(cands):
                if cand is None:
                    continue
                zi, ni, ci, clipped, d2 = cand
                if not clipped:
                    done[i] = self._measure(zi, ni, d2, start(ci))
                    sel[i] += a * (math.log(max(done[i][1][1], 1e-300)) - sel[i])
            best = min(range(len(sel)), key=sel.__getitem__)
            if sel[best] < sel[self._active] - SELECT_HYSTERESIS:
                self._active = best
        i = self._active if len(cands) > 1 else 0
        if cands[i] is None:  # (missing samples: this window has too few)
            i = next(j for j, cand in enumerate(cands) if cand is not None)
        zm, nm, clock_m, clipped, d2 = cands[i]
        if sf.x is not None and clock_m <= sf.time:
            return None
        if clipped == BOTH_CLIPPED:
            return clock_m, clipped, None, None
        wq, local = done[i] if i in done else self._measure(zm, nm, d2, start(clock_m), clipped)
        return clock_m, clipped, wq, local

    def _measure(self, zm, nm, d2, start: float, clipped: int = 0):
        """The sensors' quadratic form at the measurement sample and its local minimum near ``start`` [rad].

        Both sensors, or the one not ``clipped`` (:meth:`_clipped`; by the Python kernels, a rare sample).

        Returns:
            (the form's six coefficients [m²/s⁴], ``(psi [rad], residual [m²/s⁴], half curvature)``).
        """
        if self._kern is not None and not clipped:
            o = self._kern.measure((*zm[0], *zm[1], *nm, *d2, start))
            return o[MEASURE_OUT.wq], (o[MEASURE_OUT.psi], o[MEASURE_OUT.res], o[MEASURE_OUT.radius])
        wq = [0.0] * 6
        for i in range(2):
            if clipped >> i & 1:
                continue
            b = 9 * i
            wi = quadratic_form(zm[i], d2[b:b + 3], d2[b + 3:b + 6], d2[b + 6:b + 9], nm, self._gravity)
            wq = [a + c for a, c in zip(wq, wi)]
        return wq, local_minimum(SCALAR, wq, start, LOCAL_SPAN, LOCAL_STEP, LOCAL_NEWTON)

    def _advance_scores(self, wq, h: float, wrist, n, x_ref, rot, axes: float = 6.0) -> None:
        """Accumulate the grid's log-likelihood of this sample; at a block's end, one max-product step.

        The joint-limit prior is refreshed every :data:`LIMIT_REFRESH` seconds. ``wq``: the
        sample's quadratic form (:meth:`_measure`) over ``axes`` accelerometer axes (6, or 3 when
        one sensor is clipped), ``None`` for none (the block still advances).
        """
        if wq is not None:  # (None: a reading at the sensor's range, no likelihood)
            sq = np.maximum(np.array(wq) @ self._basis, 0.0)
            self._acc_ll -= 0.5 * (STUDENT_NU + axes) * np.log1p(sq / (STUDENT_NU * (self._level + self._floor)))
        self._limit_age += h
        if self._limit_age >= LIMIT_REFRESH or self._delta is None:
            self._limit = self._limit_prior(wrist, n, x_ref, rot)
            self._limit_age = 0.0
        self._in_block += 1
        self._block_gap += h
        if self._delta is None:
            self._delta = self._acc_ll + self._limit
        elif self._in_block >= self._per:
            band = transition_band(self._k, band_key(self._block_gap, self._bin), self._bin)
            pred, _ = max_product_step(self._delta, band, self._k)
            self._delta = pred + self._acc_ll + self._limit * self._in_block
        else:
            return
        self._delta -= self._delta.max()
        self._acc_ll[:] = 0.0
        self._in_block = 0
        self._block_gap = 0.0

    def _filter(self, wq, local, clock: float, h: float, clipped: int = 0) -> None:
        """The local filter at the measurement sample (time ``clock`` [s], ``h`` [s] after the previous one).

        Started (or, after a start without a reading, started again), restarted at the grid's best angle, or updated.
        """
        j = int(np.argmax(self._delta))
        best = float(self._grid[j])
        sf = self._sf
        if sf.x is None or self._blind:
            self._start(wq, best, clock)
            return
        diff = abs(wrap(sf.x[0] - best))
        here = int(round(sf.x[0] / self._bin)) % self._k
        far = diff > SWITCH_ANGLE and float(self._delta[j] - self._delta[here]) > SWITCH_MARGIN
        self._disagree = self._disagree + h if far else 0.0
        if self._disagree >= SWITCH_TIME:
            self._start(wq, best, clock)
            self.switches += 1
        else:
            self._update(*local, clipped)

    # ------------------------------------------------------------------ kernels
    def _front_python(self, pos, rot, fa, fb):
        """The step's front piece by the Python kernels (see :mod:`armik_pin.solvers.robust.compiled`)."""
        G = self._G
        wh = G.wrist_in_hand
        wrist = tuple(pos[i] + rot[3 * i] * wh[0] + rot[3 * i + 1] * wh[1] + rot[3 * i + 2] * wh[2] for i in range(3))
        circ = circle_kernel(SCALAR, G, *wrist)
        n = circ["n"]
        x_ref = transport_step(self._x_ref, n, circ["xu"])
        sigma = elbow_bend(SCALAR, self._G_slack, circ["c4"], circ["s4"], self._q_prev[3])
        s0 = shoulder_rotation_for(SCALAR, G, n, x_ref, circ["c4"], circ["s4"], sigma)
        row, z = [], []
        for (d, r0), f in zip(self._sensors, (fa, fb)):
            r0f = (r0[0] * f[0] + r0[1] * f[1] + r0[2] * f[2], r0[3] * f[0] + r0[4] * f[1] + r0[5] * f[2],
                   r0[6] * f[0] + r0[7] * f[1] + r0[8] * f[2])  # fmt: skip
            u, nu, pu, zi = sensor_terms(s0, n, d, r0f)
            row += [*u, *nu, *pu]
            z.append(zi)
        return wrist, circ, x_ref, row, z

    @staticmethod
    def _direction(n, x_ref, c: float, s: float):
        """The elbow direction at swivel ``(cos, sin)`` from the reference ``x_ref`` about ``n`` (base frame)."""
        y = (n[1] * x_ref[2] - n[2] * x_ref[1], n[2] * x_ref[0] - n[0] * x_ref[2], n[0] * x_ref[1] - n[1] * x_ref[0])
        return (c * x_ref[0] + s * y[0], c * x_ref[1] + s * y[1], c * x_ref[2] + s * y[2])

    def _closed(self, wrist, circ, direction, rot, ref, limits: bool):
        """Closed-form angles for an elbow direction: (q 7-tuple [rad], singular).

        ``limits``: the closed form of the joint-limit prior (the model's limits, no slack)
        instead of the step's (with :data:`LIMIT_SLACK`). The compiled kernel leaves an Euler
        singularity of either elbow bend to the Python kernels.
        """
        G = self._G if limits else self._G_slack
        if self._kern is not None:
            f = self._kern.closed_limits if limits else self._kern.closed
            o = f((*wrist, *direction, *rot, *ref, SINGULAR_TOLERANCE))
            if o[CLOSED_OUT.singular] < 0.5:
                return tuple(o[CLOSED_OUT.q]), False
        if circ is None:
            circ = circle_kernel(SCALAR, self._G, *wrist)
        q, ss, ds = solve_swivel_sample(G, circ, direction, rot, ref, SINGULAR_TOLERANCE)
        return q, ss or ds

    def _limit_prior(self, wrist, n, x_ref, rot) -> np.ndarray:
        """The grid's joint-limit log-prior at this sample (:func:`~armik_pin.solvers.robust.global_stage.limit_log_prior`)."""
        if self._kern is not None:
            centre = self._G.centre
            qs = []
            for c, s in self._limit_dirs:
                o = self._kern.closed_limits((*wrist, *self._direction(n, x_ref, c, s), *rot, *centre, SINGULAR_TOLERANCE))
                if o[CLOSED_OUT.singular] > 0.5:
                    break
                qs.append(o[CLOSED_OUT.q])
            else:
                return limit_prior_from_angles(np.array(qs)[None], *self._limits, self._k)[0]
        y = self._direction(n, x_ref, 0.0, 1.0)  # n × x_ref
        return limit_log_prior(self.arm, np.array([wrist]), np.array([x_ref]), np.array([y]),
                               np.array(rot).reshape(1, 3, 3), self._k, None if self.compiled else False)[0]  # fmt: skip

    # ------------------------------------------------------------------ pieces
    def _start(self, wq, best: float, clock: float) -> None:
        """(Re)start the filter at the local minimum near the grid's best angle ``best`` [rad]."""
        z, _, _ = local_minimum(SCALAR, wq, best, LOCAL_SPAN, LOCAL_STEP, LOCAL_NEWTON)
        # (the guesses kept from a start without a reading are dropped: the first reading replaces them)
        self._sf.start(float(z), clock, (2.0 * self._bin) ** 2, 4.0, forget=self._blind)
        x = self._sf.x
        self._bandwidth.restart(x[0], clock, x[2], x[4])  # at the filter's own start
        self._disagree = 0.0
        self._blind = False

    def _blind_start(self, clock: float) -> None:
        """Start without a reading (the first ones at the sensor's range): anywhere on the circle, until one comes."""
        self._sf.start(0.0, clock, math.pi**2, 4.0)
        self._blind = True

    def _update(self, z: float, res: float, radius: float, clipped: int = 0) -> None:
        """The filter's update with the local minimum ``z`` [rad] near its prediction (residual, half curvature).

        ``clipped``: one sensor's reading was at its range, so ``z`` is of the other's three axes,
        and the residual level is not updated from it.
        """
        level = self._level
        weight = (STUDENT_NU + (3.0 if clipped else 6.0)) / (STUDENT_NU + res / level)
        if not clipped:
            # online residual level (robust: a residual counts at most 9 levels)
            alpha = min(1.0, (1.0 / self.rate) / NOISE_TIME)
            self._level = (1 - alpha) * level + alpha * min(res / 6.0 / 0.891, 9.0 * level)
        if radius <= 0.0:
            self._sf.skip()
            return
        self._bandwidth.update(z, level / (weight * radius), self._sf.time)
        self._sf.update(z, level / (weight * radius))
