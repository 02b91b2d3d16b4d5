"""Extended Kalman filter on the full Pinocchio model (method ``ekf``).

State: ``x = (q, q̇, q̈)`` of the seven joints (21 values: [rad], [rad/s],
[rad/s²]) with a white-jerk motion model per joint (the same motion prior as
:mod:`armik_pin.solvers.filters.kalman`, see :func:`~armik_pin.solvers.filters.motion.motion_psd`).
The measurement (hand pose on SE(3) and all six accelerometer axes) and its
analytic Jacobians are the model's own (:mod:`armik_pin.solvers.filters.ekf_model`);
the measurement noise, adapted to the data, is
:class:`~armik_pin.solvers.filters.ekf_noise.MeasurementNoise`.

Why an EKF (and not an error-state filter or a UKF):
    The state lives in a vector space (seven bounded revolute angles, no
    rotation in the state), so an error-state formulation would add nothing:
    the only manifold is the hand pose *measurement*, handled by the SE(3)
    log-map residual with its exact Jacobian (``Jlog3``). The measurement
    function is smooth and, at 100 Hz, nearly linear over the one-sample
    uncertainty (about a milliradian), so the linearisation error is far
    below the sensor noise. A UKF would need 43 sigma points, each a full
    forward-kinematics pass with velocities and accelerations (about 10 µs
    each from Python, i.e. > 400 µs per sample), beyond the 300 µs budget;
    the EKF needs one derivative pass.

Accelerometer errors: the per-run bias, scale and misalignment errors of
the sensor model are treated as white noise of the same variance
(:meth:`~armik_pin.solvers.filters.noise_model.SensorNoise.from_models`). Adding the six
offsets to the state (27 states) was tried: over 8-10 s sessions the
offsets and the swivel angle are hard to separate while the arm moves
little, and the angles got worse on four of the five benchmark tasks (e.g.
``reach_forward`` with a 0.3 m/s² offset injected on sensor A: 0.35° mean
RMS without the offset states, 0.83° with them), so the state stays
(q, q̇, q̈).


Adaptive measurement noise (``adaptive_noise``, default on, time constant
:data:`~armik_pin.solvers.filters.ekf_noise.ADAPTIVE_TIME`): each measurement group
uses the larger of its preset variance and the level its innovations show,
with the preset rejected where the data's own white-noise level exceeds it
(:mod:`armik_pin.solvers.filters.ekf_noise`). ``Estimate.extra["noise_std"]``
and :attr:`EKFEstimator.noise_std` give the level used; :func:`estimate`
reports a level well above the preset
(:data:`~armik_pin.solvers.filters.ekf_noise.NOISE_WARNING_RATIO`).

Initialisation: from the closed-form solution
(:class:`~armik_pin.solvers.closed_form.analytic.AnalyticEstimator`) at the first
complete sample, zero velocity and acceleration; the angle covariance is the
closed form's own at that sample, propagated from the sensor noise
(:func:`~armik_pin.solvers.filters.noise_model.closed_form_covariance`, a full 7×7 matrix
mostly along the swivel direction), the velocity and acceleration variances
``σ_v0²``, ``σ_a0²``. An explicit ``initial_state`` replaces all that; it
is the state at the first sample, which is an update without a prediction
(a prediction over ``dt`` first let the velocity absorb the initial angles'
mismatch with the first measurement divided by ``dt``: a 5° elbow offset
became a 3 rad/s elbow velocity).

Per-sample status (``Estimate.status``):

* ``"ok"``: full update (the first sample carries the closed-form status
  of the initialisation instead).
* ``"missing"``: some measurement is not finite; prediction only (the
  estimate stays finite and its ``std`` grows).
* ``"gated"`` (this module's; listed in :data:`armik_pin.estimate.STATUSES`):
  the hand-pose block or the accelerometer block failed the innovation gate
  and was not used for this sample (the other block was). The gate is a chi-square test of the
  block's normalised innovation squared ``yᵀ S⁻¹ y`` with 6 degrees of
  freedom at ``gate_probability`` (default 0.9999, threshold 27.86: a
  correct measurement is rejected once in 10,000 samples). After
  ``max_gated`` consecutive rejections of a block the block is accepted
  unconditionally until one of its samples passes the gate again, so a real
  jump (or a persistent model mismatch) cannot lock the filter out. (A
  first version accepted only the one next sample and then gated again:
  on the Vicon trial of ``armik-pin import-c3d``, whose hand pose the
  fixed-shoulder model cannot follow to the encoder preset's 0.03 mm, it
  rejected 447 of 580 samples and drifted to 74° mean joint RMS.)
  ``Estimate.extra["gated_pose"]`` and ``["gated_accel"]`` tell which block.
  A block rejected on more than :data:`GATED_WARNING_SHARE` of the samples
  means the noise model does not fit the data: :func:`estimate` warns
  (:class:`~armik_pin.exceptions.NoiseModelWarning`, with the preset to try).

Divergence (``reacquire``, default on): the normalised innovations squared
of both blocks are summed over windows of :data:`~armik_pin.solvers.filters.ekf_reacquire.CONSISTENCY_WINDOW`; a
window far above its chi-square band (:data:`~armik_pin.solvers.filters.ekf_reacquire.CONSISTENCY_PROBABILITY`)
means the filter may have lost the solution (the mirror elbow, after a
wrong preset let it drift), and the closed form's discrete hypotheses at
that sample are scored against the accelerometers
(:meth:`~armik_pin.solvers.filters.ekf_reacquire.Reacquisition.best_hypothesis`); when one fits clearly better than
the state, the filter restarts there (zero rates, the closed form's
covariance, the adaptive noise forgotten) — at the first sample from then on
where the arm's acceleration field seen by the sensors (``|α| + |ω|²``) is
within the restart's prior (``σ_a0 + σ_v0²``), not in the middle of a throw. ``Estimate.extra["reinit"]``
marks those samples, :attr:`EKFEstimator.reinitialisations` counts them.

Outliers: a sample with a non-finite value is ``"missing"`` (prediction
only); a finite block no sensor can produce (a specific-force component
above :data:`~armik_pin.inputs.MAX_SPECIFIC_FORCE`, a hand farther
than :data:`~armik_pin.inputs.MAX_HAND_DISTANCE` from the
shoulder) is left out like a gated one (status ``"gated"``), and an update
that fails numerically leaves the prediction as the state (both blocks
gated): the state never turns NaN.

Time steps: ``dt`` must be positive and finite (:meth:`EKFEstimator.step`
raises :class:`~armik_pin.exceptions.InputError` naming the sample, the
state unchanged).

Gaps: after more than ``max_gated`` missing samples in a row, or a gap
without an update longer than :attr:`EKFEstimator.restart_gap` (the time
over which the white-jerk prior's angle variance reaches 1 rad²), the filter
restarts from the closed form at the next complete sample (hinted by its
last estimate), as at the start: the white-jerk extrapolation over such a
gap is no better than a lost lock (on the Vicon trial of ``armik-pin
import-c3d`` a 0.3 s marker gap left the prediction tens of degrees off, and
the gate then rejected both blocks).

Joint limits: after each update a state outside the limits is projected
back (angle set to the limit, velocity and acceleration components pointing
further out set to zero), in the metric of the updated covariance, so the
correlated joints move with the constrained one (:meth:`EKFEstimator._project`;
clipping the one joint left a state whose hand pose the next measurements
contradicted, and the gate rejected them while the elbow ran 35° off).
"""

from __future__ import annotations

import math
import time

import numpy as np
import numpy.typing as npt
from scipy.linalg.lapack import dposv as _dposv
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dtrtrs as _dtrtrs

from ...checks import check_rate
from ...exceptions import InputError
from ...io.recording import Recording
from ...model.arm import ArmModel
from ...result import Estimate
from ...solvers.options import option_names
from ...inputs import acc_floats, hand_pose_floats, plausible_acc, plausible_position
from ..closed_form.analytic import AnalyticEstimator
from .ekf_model import ANGLES, BLOCKS, MEASUREMENT_SIZE, RATES, STATE_SIZE, chi2_quantile_6dof, residual
from .ekf_noise import ADAPTIVE_TIME, GATED_WARNING_SHARE, NOISE_WARNING_RATIO, MeasurementNoise, warn_noise_model
from .ekf_reacquire import Reacquisition
from .mirror import MirrorTest
from .motion import (
    INITIAL_ACCELERATION_STD,
    INITIAL_VELOCITY_STD,
    MOVEMENT_AMPLITUDE,
    MOVEMENT_DURATION,
    check_dt,
    motion_psd,
    prior_horizon,
    white_jerk_matrices,
)
from .noise_model import SensorNoise, closed_form_covariance, measurement_variance

__all__ = ["GATED", "GATED_WARNING_SHARE", "NOISE_WARNING_RATIO", "ESTIMATE_OPTIONS", "EKFEstimator", "estimate",
           "chi2_quantile_6dof"]  # fmt: skip

#: Status of a sample where a measurement block was rejected by the innovation gate.
GATED = "gated"

_DIAG = np.diag_indices(MEASUREMENT_SIZE)
_EYE = np.eye(STATE_SIZE)
_ZERO = np.zeros((STATE_SIZE, STATE_SIZE))
_ALL = np.ones(MEASUREMENT_SIZE, dtype=bool)
_BLOCK_MASKS = tuple(np.isin(np.arange(MEASUREMENT_SIZE), np.arange(MEASUREMENT_SIZE)[b]) for b in BLOCKS)


def _as_vector(x: npt.ArrayLike, n: int, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise InputError(f"{name} must have shape ({n},), got {np.shape(x)}")
    return arr


def _jerk_density(jerk_density, amplitude: float, duration: float) -> np.ndarray:
    """Per-joint white-jerk density [rad²/s⁵] (7,): the user's, or the minimum-jerk movement's."""
    if jerk_density is None:
        return np.full(7, motion_psd(amplitude, duration, 3))
    out = np.broadcast_to(np.asarray(jerk_density, dtype=float), (7,)).copy()
    if not np.all(np.isfinite(out) & (out > 0)):
        raise InputError(f"jerk_density must be positive and finite, got {jerk_density!r}")
    return out


def _gate_threshold(gate_probability: float | None) -> float:
    """The gate's threshold of a block's normalised innovation squared (``inf``: no gate)."""
    if gate_probability is None:
        return math.inf
    if not (isinstance(gate_probability, (int, float)) and 0.0 < gate_probability < 1.0):
        raise InputError(f"gate_probability must be in (0, 1) or None, got {gate_probability!r}")
    return chi2_quantile_6dof(gate_probability)


def _check_int(value, low: int, name: str, what: str) -> int:
    if not (isinstance(value, int) and value >= low):
        raise InputError(f"{name} must be {what}, got {value!r}")
    return value


def _initial_state(initial_state) -> np.ndarray | None:
    """An explicit initial state (21,) from angles at rest (7,) or a full state, or ``None``."""
    if initial_state is None:
        return None
    s = np.asarray(initial_state, dtype=float).reshape(-1)
    if s.shape == (7,):
        s = np.concatenate([s, np.zeros(14)])
    s = _as_vector(s, STATE_SIZE, "initial_state")
    if not np.all(np.isfinite(s)):
        raise InputError("initial_state is not finite")
    return s


class _Sample:
    """One sample's measurements as the filter reads them (parsed and classified)."""

    __slots__ = ("pos", "rot", "acc", "complete", "bad", "good")

    def __init__(self, hand_pose, acc_a, acc_b, shoulder) -> None:
        p, r = hand_pose_floats(hand_pose)
        fa, fb = acc_floats(acc_a, "acc_a"), acc_floats(acc_b, "acc_b")
        self.pos, self.rot = np.array(p, dtype=float), np.array(r, dtype=float).reshape(3, 3)
        self.acc = np.array(fa + fb)
        complete = math.isfinite(sum(p) + sum(r) + sum(fa) + sum(fb))
        # A finite block no sensor can produce is an outlier: excluded like a gated one.
        self.bad = (complete and not plausible_position(p, shoulder), complete and not plausible_acc(fa, fb))
        #: some measurement is finite and plausible (else the sample is missing)
        self.complete = complete and not (self.bad[0] and self.bad[1])
        #: every block is finite and plausible
        self.good = self.complete and not (self.bad[0] or self.bad[1])


class EKFEstimator:
    """Streaming EKF on the Pinocchio model, one sample at a time.

    Args:
        arm: The arm model (its accelerometer frames are the true placements).
        initial: Configuration hint [rad] for the closed-form initialisation.
        rate: Sampling rate [Hz] (time step of :meth:`step` when ``dt`` is not given).
        movement_amplitude: Amplitude [rad] of the minimum-jerk movement of
            the white-jerk prior (:func:`~armik_pin.solvers.filters.motion.motion_psd`).
        movement_duration: Its duration [s].
        noise: Sensor noise (:class:`~armik_pin.solvers.filters.noise_model.SensorNoise`;
            default from ``accel_noise`` and ``pose_noise``).
        jerk_density: Per-joint white-jerk density [rad²/s⁵] (overrides the movement).
        gate_probability: Chi-square gate of each 6-dim measurement block
            (``None`` disables gating).
        max_gated: Consecutive rejections of a block after which it is
            accepted unconditionally until it passes the gate again.
        adaptive_noise: Time constant [s] of the adaptive measurement noise
            (see the module docstring), ``None`` for the presets as given.
        reacquire: Check the innovations' consistency and re-initialise
            from the most likely closed-form hypothesis when the filter is
            lost (see the module docstring).
        iterations: Most Gauss-Newton iterations of the update (iterated
            EKF); 1 is the plain EKF.
        relinearise: An update that moves an angle by more than this [rad]
            is relinearised at the new state and repeated (up to
            ``iterations``); ordinary steps (≪ 1 mrad) need one pass.
        initial_state: Start at this state instead of the closed form:
            angles (7,) [rad] at rest, or the full (21,) state.
        initial_std: Std [rad] of the initial angles when ``initial_state``
            is given (default: the typical closed-form std,
            :func:`~armik_pin.solvers.filters.noise_model.measurement_variance`).
        initial_velocity_std: Prior std of the initial velocity [rad/s].
        initial_acceleration_std: Prior std of the initial acceleration [rad/s²].
        accel_noise: Accelerometer error model
            (:class:`armik_pin.model.noise.AccelerometerNoise`) to derive ``noise``
            from when ``noise`` is not given (default ``ADXL202``).
        pose_noise: Hand-pose error model (:class:`armik_pin.model.noise.PoseNoise`),
            likewise (default ``ROBOT_ENCODERS``).
        jit: Compile the hinted closed form of the restarts (see
            :class:`armik_pin.solvers.closed_form.analytic.AnalyticEstimator`).

    Attributes:
        measurement_noise: The measurement noise in use
            (:class:`~armik_pin.solvers.filters.ekf_noise.MeasurementNoise`).
        x: State ``(q, q̇, q̈)`` (21,) [rad, rad/s, rad/s²] (``None`` before the first sample).
        P: Its covariance (21, 21).
        event: What the last :meth:`step` did besides an update: ``"start"``,
            ``"restart"`` (after a gap), ``"reinit"`` (re-initialised from a
            closed-form hypothesis, see ``reacquire``) or ``None``.
        reinitialisations: Number of re-initialisations since the last reset.
        restarts: Number of restarts after a gap since the last reset.
        restart_gap: Time [s] without an update after which the filter
            restarts (the white-jerk prior's angle variance reaches 1 rad²).
        last_gated: Whether the hand-pose and accelerometer blocks were left
            out at the last sample.
        last_nis: Their normalised innovations squared at the last sample
            (NaN where not computed).
    """

    def __init__(
        self,
        arm: ArmModel,
        initial: npt.ArrayLike | None = None,
        rate: float = 100.0,
        movement_amplitude: float = MOVEMENT_AMPLITUDE,
        movement_duration: float = MOVEMENT_DURATION,
        noise: SensorNoise | None = None,
        jerk_density: npt.ArrayLike | None = None,
        gate_probability: float | None = 0.9999,
        max_gated: int = 10,
        iterations: int = 5,
        relinearise: float = 1e-3,
        initial_state: npt.ArrayLike | None = None,
        initial_std: float | None = None,
        initial_velocity_std: float = INITIAL_VELOCITY_STD,
        initial_acceleration_std: float = INITIAL_ACCELERATION_STD,
        accel_noise=None,
        pose_noise=None,
        jit: bool | None = None,
        adaptive_noise: float | None = ADAPTIVE_TIME,
        reacquire: bool = True,
    ) -> None:
        self.arm = arm
        self.rate = check_rate(rate)
        self.noise = SensorNoise.from_models(accel_noise, pose_noise) if noise is None else noise
        self.q_variance = measurement_variance(arm, self.noise)
        self.jerk_density = _jerk_density(jerk_density, movement_amplitude, movement_duration)
        if adaptive_noise is not None and not (isinstance(adaptive_noise, (int, float)) and adaptive_noise > 0.0):
            raise InputError(f"adaptive_noise must be a positive time constant [s] or None, got {adaptive_noise!r}")
        self.adaptive_noise = None if adaptive_noise is None else float(adaptive_noise)
        self.measurement_noise = MeasurementNoise(self.noise, self.rate, self.adaptive_noise)
        self.gate = _gate_threshold(gate_probability)
        self.max_gated = _check_int(max_gated, 0, "max_gated", "a non-negative integer")
        self.iterations = _check_int(iterations, 1, "iterations", "a positive integer")
        self.relinearise = float(relinearise)
        if not isinstance(reacquire, bool):
            raise InputError(f"reacquire must be True or False, got {reacquire!r}")
        self.reacquire = reacquire
        self.restart_gap = prior_horizon(float(np.max(self.jerk_density)), 3)
        self._shoulder = tuple(float(v) for v in arm.shoulder_position)
        self._analytic = AnalyticEstimator(arm, initial=initial, jit=jit)
        # the acceleration field [1/s²] a restart at rest covers: |α| + |ω|² within the
        # prior's spread of the joint accelerations and squared rates
        calm = float(initial_acceleration_std) + float(initial_velocity_std) ** 2
        self._reacquisition = Reacquisition(arm, self._analytic, MirrorTest(arm, self.noise.accel_std), self.rate, calm)
        self._analytic.compile_hinted()  # restarts after a gap solve hinted: no stall in a loop
        self._data = arm.model.createData()
        self._prior = np.concatenate(
            [self.q_variance, np.full(7, initial_velocity_std**2), np.full(7, initial_acceleration_std**2)]
        )
        self._initial_state = _initial_state(initial_state)
        self._initial_std = initial_std
        self._dt = None
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget the state (the next complete sample re-initialises)."""
        self._analytic.reset()
        self.x = None
        self.P = None
        self._gated_run = [0, 0]
        self._missing_run = 0
        self._gap = 0.0
        self._count = 0
        self._reacquisition.reset()
        self.event = None
        self.reinitialisations = 0
        self.restarts = 0
        self.last_gated = (False, False)
        self.last_nis = [math.nan, math.nan]
        self.measurement_noise.reset()
        self._at_initial = False
        if self._initial_state is not None:
            p = self._prior.copy()
            if self._initial_std is not None:
                p[ANGLES] = float(self._initial_std) ** 2
            self.x = self._initial_state.copy()
            self.P = np.diag(p)
            self._project()
            self._at_initial = True

    def _matrices(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Transition ``F``, ``Fᵀ`` and process covariance ``Q`` of the state over ``dt`` [s] (cached)."""
        if dt != self._dt:
            f1, q1 = white_jerk_matrices(dt, 3)
            self._F = np.kron(f1, np.eye(7))
            self._FT = self._F.T.copy()
            self._Q = np.kron(q1, np.diag(self.jerk_density))
            self._dt = dt
        return self._F, self._FT, self._Q

    def _project(self, weighted: bool = False) -> None:
        """Bring the state back inside the joint limits.

        The angle of a joint beyond a limit is set to the limit, and its velocity and
        acceleration when they point further out are set to zero (so the prediction
        does not push it through the stop again). ``weighted`` (after an update, with
        its posterior ``P``): the angle constraints are imposed in the metric of ``P``
        (the conditional mean given the constraints, D. Simon and T. L. Chia,
        "Kalman filtering with state equality constraints", IEEE TAES 38(1), 2002),
        so the correlated joints move with the clipped one: clipping one joint of a
        correlated update (an elbow pinned at its stop, the update having spread
        the "beyond straight" hand pose over the shoulder and wrist) left a state
        whose hand pose the measurements then contradicted, and the gate rejected
        them while the estimate drifted. ``P`` is kept (conservative).
        """
        x = self.x
        lower, upper = self.arm.lower, self.arm.upper
        lo = x[ANGLES] < lower
        hi = x[ANGLES] > upper
        if not (lo.any() or hi.any()):
            return
        if weighted and self.P is not None:
            x0 = x.copy()
            fixed: dict[int, float] = {}
            for _ in range(7):
                for i in np.flatnonzero(lo | hi):
                    fixed.setdefault(int(i), float(lower[i] if lo[i] else upper[i]))
                idx = np.fromiter(fixed, dtype=int)
                target = np.fromiter(fixed.values(), dtype=float)
                pd = self.P[:, idx]
                try:
                    corr = np.linalg.solve(pd[idx], x0[idx] - target)
                except np.linalg.LinAlgError:
                    corr = np.linalg.lstsq(pd[idx], x0[idx] - target, rcond=None)[0]
                x[:] = x0 - pd @ corr
                x[idx] = target
                lo = x[ANGLES] < lower
                hi = x[ANGLES] > upper
                if not (lo.any() or hi.any()):  # the correlated joints may have crossed a limit too
                    break
            # the constrained joints (at their limits now) and any left beyond one
            for i, v in fixed.items():
                if v == lower[i]:
                    lo[i] = True
                else:
                    hi[i] = True
        x[ANGLES] = np.clip(x[ANGLES], lower, upper)
        for off in (7, 14):
            seg = x[off : off + 7]
            seg[lo & (seg < 0.0)] = 0.0
            seg[hi & (seg > 0.0)] = 0.0

    @property
    def q(self) -> np.ndarray:
        """Current angles [rad], (7,) (NaN before initialisation)."""
        return np.full(7, np.nan) if self.x is None else self.x[ANGLES].copy()

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of the current angles [rad], (7,)."""
        if self.P is None:
            return np.full(7, np.nan)
        # A variance below zero is rounding in a near-certain direction (the noiseless
        # presets, variances ~1e-24): it is zero, not NaN.
        return np.sqrt(np.maximum(np.diag(self.P)[ANGLES], 0.0))

    @property
    def noise_std(self) -> np.ndarray:
        """Measurement noise the filter uses now, per axis (3,): hand position [m] and
        orientation [rad] in the hand frame, specific force [m/s²] in the sensor frames —
        the preset's, or the data's own level where that is higher (``adaptive_noise``)."""
        return self.measurement_noise.std


    # ------------------------------------------------------------------ step
    def step(self, hand_pose, acc_a: npt.ArrayLike, acc_b: npt.ArrayLike, dt: float | None = None) -> tuple[np.ndarray, str]:
        """One sample: predict, then update with the hand pose and both accelerometers.

        Args:
            hand_pose: The hand's pose (``pin.SE3`` or ``(position [m], quaternion x, y, z, w)``),
                base frame.
            acc_a, acc_b: Specific forces of sensors A and B [m/s²], (3,) each, in their frames.
            dt: Time since the previous sample [s] (default ``1 / rate``).

        Returns:
            ``(q, status)``: angles [rad] and ``"ok"``, ``"missing"`` or ``"gated"``
            (or the closed-form status of an initialising sample).

        Raises:
            InputError: ``dt`` is not a positive finite number (the message
                names the sample; the state is unchanged), or the sample is
                malformed.
        """
        k = self._count
        step_dt = 1.0 / self.rate if dt is None else check_dt(dt, k)
        m = _Sample(hand_pose, acc_a, acc_b, self._shoulder)
        self._count = k + 1
        self.event = None
        self.last_gated = (False, False)
        self.last_nis = [math.nan, math.nan]
        restart = self.x is not None and m.good and (
            self._missing_run > self.max_gated or self._gap + step_dt > self.restart_gap
        )
        if self.x is None or restart:
            return self._initialise(hand_pose, acc_a, acc_b, m.good, restart)
        prior = self._predict(step_dt)
        if not m.complete:
            self.measurement_noise.interrupt()
            self._project()
            self._missing_run += 1
            self._gap += step_dt
            return self.x[ANGLES].copy(), "missing"
        self._missing_run = 0
        self._gap = 0.0
        noise = self.measurement_noise
        if self.adaptive_noise is not None:
            factor = noise.observe(m.pos, m.rot, m.acc, m.bad)
            if factor != 1.0:
                self.P *= factor
        res, h = residual(self.arm, self._data, self.x, m.pos, m.rot, m.acc)
        ph = self.P @ h.T
        s = h @ ph
        hph = s[_DIAG].copy()
        s[_DIAG] += noise.effective
        use, gated = self._gate(res, s, m.bad)
        if self.reacquire and m.good and self._reacquired(hand_pose, acc_a, acc_b, m.acc):
            return self.x[ANGLES].copy(), "ok"
        if self.adaptive_noise is not None and m.good:
            noise.adapt(res, hph, s[_DIAG], step_dt)
        if use.any() and not self._update(use, res, h, ph, s, m):
            # The update failed numerically (an absurd reading the gate let through
            # after max_gated rejections): the sample is an outlier, the state is
            # the prediction.
            f, ft, qn, x_prior, p_prior = prior
            self.x = f @ x_prior
            self.P = f @ p_prior @ ft + qn
            gated = [True, True]
        self.P = 0.5 * (self.P + self.P.T)
        self._project(weighted=True)
        self.last_gated = (gated[0], gated[1])
        return self.x[ANGLES].copy(), GATED if (gated[0] or gated[1]) else "ok"

    def _initialise(self, hand_pose, acc_a, acc_b, usable: bool, restart: bool) -> tuple[np.ndarray, str]:
        """(Re)start from this sample's closed form: the first sample, or after a gap (``restart``)."""
        if not usable:
            return np.full(7, np.nan), "missing"
        if restart:
            # After a gap of more than max_gated samples (or longer than restart_gap)
            # the white-jerk extrapolation is no better than a lost lock: restart
            # from the closed form, hinted by the last estimate (elbow branch, held
            # swivel).
            hint = np.clip(self.x[ANGLES], self.arm.lower, self.arm.upper)
            q0, status = self._analytic.step(hand_pose, acc_a, acc_b, hint=hint)
            self._gated_run = [0, 0]
            self.restarts += 1
            self.event = "restart"
        else:
            q0, status = self._analytic.step(hand_pose, acc_a, acc_b)
            self.event = "start"
        self._start(q0)
        return self.x[ANGLES].copy(), status

    def _predict(self, dt: float) -> tuple:
        """Propagate the state by ``dt`` [s]; returns ``(F, Fᵀ, Q, x, P)`` of the step (x, P before it)."""
        if self._at_initial:
            # An explicit initial state is the state at the first sample: no prediction
            # (a prediction over dt would let the velocity absorb the mismatch between
            # the initial angles and the first measurement, divided by dt).
            self._at_initial = False
            f, ft, qn = _EYE, _EYE, _ZERO
        else:
            f, ft, qn = self._matrices(dt)
        x_prior, p_prior = self.x, self.P
        self.x = f @ self.x
        self.P = f @ self.P @ ft + qn
        return f, ft, qn, x_prior, p_prior

    def _gate(self, res: np.ndarray, s: np.ndarray, bad: tuple[bool, bool]) -> tuple[np.ndarray, list[bool]]:
        """The innovation gate of each block (see the module docstring).

        Returns:
            ``(use, gated)``: the measurement components to update with (bool (12,))
            and whether each block (hand pose, accelerometers) was left out.
        """
        use = _ALL
        gated = [False, False]
        for b, sl in enumerate(BLOCKS):
            if bad[b]:
                gated[b] = True
                use = use & ~_BLOCK_MASKS[b]
                continue
            # Normalised innovation squared of the block: |L⁻¹ y|² with S_bb = L Lᵀ.
            chol, info = _dpotrf(s[sl, sl], lower=1)
            z, info2 = _dtrtrs(chol, res[sl], lower=1)
            d2 = float(z @ z) if info == 0 and info2 == 0 else math.inf
            self.last_nis[b] = d2
            if d2 <= self.gate:
                self._gated_run[b] = 0
            elif self._gated_run[b] < self.max_gated:
                gated[b] = True
                use = use & ~_BLOCK_MASKS[b]
                self._gated_run[b] += 1
            # else: the block has been rejected max_gated times in a row, so it is
            # no glitch: it is accepted (and the run is kept) until it passes the gate
            # again, so the filter re-acquires instead of rejecting 10 of every 11.
        return use, gated

    def _reacquired(self, hand_pose, acc_a, acc_b, acc: np.ndarray) -> bool:
        """The consistency check (``reacquire``): whether the filter re-initialised at this sample."""
        nis = self.last_nis[0] + self.last_nis[1]
        best = self._reacquisition.check(nis, self.x[ANGLES], hand_pose, acc_a, acc_b, acc)
        if best is None:
            return False
        # the innovations that raised the adaptive noise came from the lost solution
        self._start(np.asarray(best), forget_noise=True)
        self.reinitialisations += 1
        self.event = "reinit"
        return True

    def _update(self, use, res, h, ph, s, m: _Sample) -> bool:
        """Measurement update of the components in ``use``; whether it gave a finite state."""
        try:
            self._correct(use, res, h, ph, s, m.pos, m.rot, m.acc)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            self.x, self.P = None, None
        return self.x is not None and math.isfinite(float(self.x.sum()) + float(self.P.sum()))

    def _start(self, q0, forget_noise: bool = False) -> None:
        """(Re)start at angles ``q0`` [rad] at rest, with the closed form's covariance and a
        fresh consistency window (``forget_noise``: the adaptive noise too)."""
        self.x = np.concatenate([np.asarray(q0, dtype=float), np.zeros(14)])
        self._project()
        # Angle covariance: the closed form's own, propagated from the sensor
        # noise at q0 (mostly along the swivel direction), capped where singular.
        self.P = np.diag(self._prior)
        self.P[ANGLES, ANGLES] = closed_form_covariance(self.arm, self.x[ANGLES], self.noise, self._data)
        self._missing_run = 0
        self._gap = 0.0
        self._reacquisition.restart()
        if forget_noise:
            self.measurement_noise.forget()
            self._gated_run = [0, 0]

    def _correct(self, use, res, h, ph, s, pos, rot, acc) -> None:
        """Measurement update of the blocks in ``use``; iterated (Gauss-Newton) when the correction is large."""
        x_prior = self.x
        p_prior = self.P
        all_used = bool(use.all())
        for it in range(self.iterations):
            if all_used:
                su, phu, hu, ru = s, ph, h, res
            else:
                su, phu, hu, ru = s[np.ix_(use, use)], ph[:, use], h[use], res[use]
            # Kᵀ = S⁻¹ (P Hᵀ)ᵀ by Cholesky (S is symmetric positive definite).
            _, kt, info = _dposv(su, phu.T)
            if info != 0:
                # S not numerically positive definite (e.g. the noiseless presets, whose
                # variances are ~1e-24): the minimum-norm solution (pseudo-inverse).
                kt = np.linalg.lstsq(su, phu.T, rcond=None)[0]
            if it == 0:
                x_new = x_prior + kt.T @ ru
            else:  # iterated EKF: innovation of the model linearised at the current iterate
                x_new = x_prior + kt.T @ (ru - hu @ (x_prior - self.x))
            step = float(np.max(np.abs(x_new[ANGLES] - self.x[ANGLES])))
            self.x = x_new
            self.P = p_prior - kt.T @ phu.T
            if step < self.relinearise or it + 1 == self.iterations:
                break
            res, h = residual(self.arm, self._data, self.x, pos, rot, acc)
            ph = p_prior @ h.T
            s = h @ ph
            s[_DIAG] += self.measurement_noise.effective




#: Options of method ``ekf``: the keyword arguments of :class:`EKFEstimator`
#: (the rate is the recording's).
ESTIMATE_OPTIONS = option_names(EKFEstimator, exclude=("arm", "initial", "rate"))


def estimate(arm: ArmModel, recording: Recording, initial: npt.ArrayLike | None = None, **options) -> Estimate:
    """EKF over a recording (method ``ekf``); the same code as :meth:`EKFEstimator.step`.

    Args:
        arm: The arm model.
        recording: The recording (hand pose in the base frame, specific
            forces in the sensor frames).
        initial: Configuration hint [rad] for the closed-form initialisation.
        **options: Keyword arguments of :class:`EKFEstimator` (the rate is
            the recording's median rate; each step uses the actual time step).

    Returns:
        The estimate with ``std`` [rad]; ``extra`` holds ``"gated_pose"``,
        ``"gated_accel"`` (bool, (N,)), ``"velocity"`` [rad/s] (N, 7) and
        ``"noise_std"`` (N, 3): the measurement noise the filter used (see
        :attr:`EKFEstimator.noise_std`).

    Warns:
        NoiseModelWarning: The data disagree with the assumed sensor noise
            (many gated samples, or a noise level well above the preset's).
    """
    n = len(recording)
    rate = recording.rate if n > 1 else 100.0
    t0 = time.perf_counter()
    ekf = EKFEstimator(arm, initial=initial, rate=rate, **options)
    setup = time.perf_counter() - t0
    q = np.empty((n, 7))
    std = np.full((n, 7), np.nan)
    vel = np.full((n, 7), np.nan)
    noise_std = np.full((n, 3), np.nan)
    status = np.empty(n, dtype=object)
    gp = np.zeros(n, dtype=bool)
    ga = np.zeros(n, dtype=bool)
    events = np.full(n, "", dtype=object)
    t = recording.t
    t1 = time.perf_counter()
    for k in range(n):
        pose = (recording.hand_position[k], recording.hand_quaternion[k])
        q[k], status[k] = ekf.step(pose, recording.acc_a[k], recording.acc_b[k], None if k == 0 else t[k] - t[k - 1])
        if ekf.P is not None:
            std[k] = ekf.std
            vel[k] = ekf.x[RATES]
            noise_std[k] = ekf.noise_std
        gp[k], ga[k] = ekf.last_gated
        if ekf.event is not None:
            events[k] = ekf.event
    loop = time.perf_counter() - t1
    warn_noise_model(ekf.noise, ekf.measurement_noise.preset_std, gp, ga, noise_std, int(np.sum(~recording.missing)),
                     recording.source)  # fmt: skip
    return Estimate(
        t=t.copy(),
        q=q,
        status=np.asarray(status, dtype=str),
        joint_names=arm.joint_names,
        method="ekf",
        std=std,
        timing={"total": setup + loop, "setup": setup, "per_sample": loop / n},
        extra={"gated_pose": gp, "gated_accel": ga, "velocity": vel, "noise_std": noise_std,
               "reinit": events == "reinit", "restart": events == "restart"},  # fmt: skip
    )
