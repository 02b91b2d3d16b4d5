"""Kalman filter on the closed-form angles (method ``kalman``) — the paper's filter.

The closed-form estimator (:mod:`armik_pin.solvers.closed_form.analytic`) gives noisy
angles, sample by sample. This module filters them with one linear Kalman
filter per joint (:class:`~armik_pin.solvers.filters.joint_kf.JointKalmanFilter`,
a compiled kernel of the seven joints), with either motion model

* ``"white_jerk"`` (default): state (q, q̇, q̈) per joint, the jerk is white
  noise of spectral density ``s`` [rad²/s⁵];
* ``"constant_velocity"``: state (q, q̇), the acceleration is white noise of
  density ``s`` [rad²/s³].

The measurement is the closed-form angle, solved with the filter's
prediction as configuration hint (see :class:`KalmanEstimator`); the
innovation is wrapped to (-π, π] and the output angle to the joint's limit
range (centre ± π), so there are no 2π jumps. A ``missing`` sample is a
prediction step only (the filtered angle stays finite and ``std`` grows);
every other sample, degenerate ones included, is a measurement weighted by
its propagated covariance, in which what the sample does not observe gets
:data:`~armik_pin.solvers.filters.noise_model.MAX_VARIANCE` (see :data:`UPDATE_STATUSES`). Where the closed form
holds the swivel (``swivel_unobservable``, a straight arm), the hold is the
paper's assumption "the swivel does not move", taken as a zero-rate
pseudo-measurement along the unobservable directions
(:meth:`KalmanEstimator._hold_variance`). After each update the angles are
projected onto the joint limits. The output status is the closed-form status.

The noise levels are derived, not tuned, and every one can be set by the user:
the sensor noise and the closed form's own angle covariance per sample
(:mod:`armik_pin.solvers.filters.noise_model`), the motion prior of a
minimum-jerk movement (:mod:`armik_pin.solvers.filters.motion`), and the
process noise adapted to the whiteness of each joint's innovations
(``adapt_time``, default :data:`~armik_pin.solvers.filters.joint_kf.ADAPT_TIME`;
``None``: the prior alone; see
:func:`~armik_pin.solvers.filters.joint_kf._adapt_joint`). The RTS smoother
runs backwards over the same per-step process noise, so it is the exact
smoother of the model the forward pass used.


**Elbow branch.** The closed form leaves two elbow candidates (mirror
images across the vertical plane through the shoulder-wrist line) and the
filter keeps the one its prediction hints at. Where they merge (top or
bottom of the swivel circle, a clamped height) the prediction cannot tell
them apart, and the filter could leave on the mirror side and stay there
while the arm rests (reach_forward with the default presets: 9.7° mean
joint RMS against the closed form's 3.6°). A sequential test on the other
axes of the same two accelerometers (:mod:`armik_pin.solvers.filters.mirror`;
the height still comes from the radial axes only, as in the paper) checks
the filter's candidate against its mirror at every sample; when the
readings favour the mirror persistently the filter restarts there
(``Estimate.extra["mirror_switch"]``, :attr:`KalmanEstimator.branch_switches`;
``mirror_test=False`` gives the filter without it).

**Reported angles.** Where the closed form's error varies slowly and then
fast (sensors off the upper-arm axis, a height just past the top of the
swivel circle) the filter follows it a few samples late, and its
innovations keep their sign. The angles :meth:`KalmanEstimator.step`
reports then move towards the closed form's, in proportion to the
innovations' lag-one autocorrelation (:mod:`armik_pin.solvers.filters.lag_guard`;
``lag_guard=None``: the filter's own angles). The filter's state, its
``std`` and the smoother's input are the paper's filter's either way.

**Gaps and time steps.** A time step must be positive and finite
(:meth:`KalmanEstimator.step` raises :class:`~armik_pin.exceptions.InputError`
naming the sample, and the state is unchanged). After a gap without an
update longer than :func:`restart_gap` (a time jump, or a run of missing
samples) the motion prior predicts nothing, and the filter restarts from
the next usable sample's closed form (``Estimate.extra["restart"]``).

The same motion prior (``s`` per joint) is used by the EKF
(:mod:`armik_pin.solvers.filters.ekf`); the RTS smoother
(:mod:`armik_pin.solvers.filters.smoother`) runs backwards over this filter.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ...checks import check_rate
from ...exceptions import InputError
from ...io.recording import Recording
from ...model.arm import ArmModel
from ...result import Estimate
from ...solvers.options import option_names
from ..closed_form.analytic import AnalyticEstimator
from ..backends import SCALAR
from ..closed_form.swivel import circle_kernel, geometry
from .joint_kf import ADAPT_TIME, JointKalmanFilter
from .lag_guard import LAG_GUARD_TIME, LagGuard
from .mirror import MirrorTest
from .motion import MOTION_MODELS, MOVEMENT_AMPLITUDE, MOVEMENT_DURATION, check_dt, motion_psd
from .motion import prior_horizon, white_jerk_matrices
from .noise_model import CovarianceModel, SensorNoise, VarianceCache, measurement_variance

#: Closed-form statuses that are a measurement update: every status but
#: ``missing``. A degenerate sample still fixes most of the configuration:
#: ``height_clamped`` (the clamped elbow, top or bottom of the circle, is
#: the best estimate for a height just outside the circle's range; its
#: variance is the extremum formula of :func:`closed_form_covariance`),
#: ``reach_clamped`` (the straight arm nearest the measured wrist),
#: ``swivel_unobservable`` and ``euler_singular`` (the free swivel or Euler
#: angle is the filter's own prediction, the hint). Each is weighted by its
#: propagated covariance, in which the directions the sample does not
#: observe to first order (the swivel on a vertical shoulder-wrist line, the
#: null directions of a rank-deficient hand Jacobian at a straight arm or an
#: Euler singularity) get :data:`MAX_VARIANCE`. (Skipping them, as a first
#: version did, lets the white-jerk prediction run away over long stretches:
#: on the Vicon trial of ``armik-pin import-c3d`` the arm is straight for
#: 0.65 s and the predicted elbow went 150° past its limit.)
UPDATE_STATUSES = ("ok", "height_clamped", "reach_clamped", "swivel_unobservable", "euler_singular")


@dataclass
class FilterSettings:
    """Resolved noise levels of the joint filter (see the module docstring).

    Attributes:
        variance: Nominal (initial) measurement variance per joint [rad²], (7,).
        psd: Process noise density per joint, (7,).
        order: 3 (white jerk) or 2 (constant velocity).
        rate: Sampling rate [Hz].
        noise: The sensor noise used.
        per_sample: Whether each sample's variance is propagated from the
            sensor noise at its own closed-form angles (else ``variance``).
    """

    variance: np.ndarray
    psd: np.ndarray
    order: int
    rate: float
    noise: SensorNoise
    per_sample: bool = True

    def sample_variance(self, arm: ArmModel, data: pin.Data, q: np.ndarray) -> np.ndarray | None:
        """Measurement variance [rad²] (7,) of closed-form angles ``q`` (``None``: use :attr:`variance`)."""
        if not self.per_sample:
            return None
        return np.diagonal(self.covariance_model(arm).covariance(data, q)).copy()

    def covariance_model(self, arm: ArmModel) -> CovarianceModel:
        """The (cached) closed-form covariance model of ``arm`` at this noise."""
        model = self.__dict__.get("_cov_model")
        if model is None or model.arm is not arm:
            model = CovarianceModel(arm, self.noise)
            self.__dict__["_cov_model"] = model
        return model

    @property
    def bandwidth(self) -> np.ndarray:
        """Steady-state bandwidth of each joint's filter [Hz]: ``(s f_s / r)^(1/(2n)) / 2π``."""
        return (self.psd * self.rate / self.variance) ** (1.0 / (2 * self.order)) / (2.0 * math.pi)


def filter_settings(
    arm: ArmModel,
    rate: float,
    *,
    noise: SensorNoise | None = None,
    motion: str = "white_jerk",
    movement_amplitude: float = MOVEMENT_AMPLITUDE,
    movement_duration: float = MOVEMENT_DURATION,
    measurement_std: npt.ArrayLike | None = None,
    process_psd: npt.ArrayLike | None = None,
) -> FilterSettings:
    """Derive (or take from the user) the joint filter's noise levels.

    Args:
        arm: The arm model.
        rate: Sampling rate [Hz].
        motion: ``"white_jerk"`` or ``"constant_velocity"``.
        movement_amplitude: Amplitude [rad] of the minimum-jerk movement of
            the motion prior (:func:`motion_psd`).
        movement_duration: Its duration [s].
        noise: Sensor noise (default: :meth:`SensorNoise.from_models`).
        measurement_std: Constant per-joint closed-form angle noise [rad]
            (scalar or (7,)); default: propagated per sample (nominal value
            ``√`` :func:`measurement_variance`).
        process_psd: Per-joint process noise density (scalar or (7,));
            default: :func:`motion_psd` for every joint.

    Returns:
        The settings.
    """
    rate = check_rate(rate)
    if motion not in MOTION_MODELS:
        raise InputError(f"motion {motion!r} not in {sorted(MOTION_MODELS)}")
    order = MOTION_MODELS[motion]
    noise = SensorNoise.from_models() if noise is None else noise
    if measurement_std is None:
        variance = measurement_variance(arm, noise)
    else:
        std = np.broadcast_to(np.asarray(measurement_std, dtype=float), (7,))
        if not np.all(np.isfinite(std) & (std > 0.0)):
            raise InputError(f"measurement_std must be positive and finite [rad], got {measurement_std!r}")
        variance = std**2
    if process_psd is None:
        psd = np.full(7, motion_psd(movement_amplitude, movement_duration, order))
    else:
        psd = np.broadcast_to(np.asarray(process_psd, dtype=float), (7,)).copy()
    return FilterSettings(
        np.array(variance, dtype=float), np.array(psd, dtype=float), order, rate, noise, measurement_std is None
    )



def restart_gap(settings: FilterSettings) -> float:
    """Time [s] without an update after which :class:`KalmanEstimator` restarts from the closed form:
    the prior's horizon (:func:`~armik_pin.solvers.filters.motion.prior_horizon`) at the largest
    joint density (defaults: 0.49 s, white jerk)."""
    return prior_horizon(float(np.max(settings.psd)), settings.order)


class _AnglesSample:
    """The parts of a closed-form sample that :class:`~armik_pin.solvers.filters.noise_model.VarianceCache`
    reads, computed from angles."""

    __slots__ = ("circ", "elbow")


class KalmanEstimator:
    """Streaming closed form + joint Kalman filter, one sample at a time.

    Once the filter runs, each sample's closed form is solved on its own with
    the filter's predicted angles as its configuration hint
    (``AnalyticEstimator.step(..., hint=prediction)``, no estimator built per
    sample), so the elbow branch and the free Euler angle follow the filter's
    motion model rather than the previous noisy sample: near the bottom of
    the swivel circle the two elbow candidates nearly meet and the closed
    form's own continuity rule (nearest the previous noisy elbow) picks
    either, then keeps the mirror branch. (Checking the branch first and
    re-solving only on disagreement was tried: it keeps most of those
    mirror-branch errors, 9.4° against 3.4° mean RMS on ten sessions. Taking
    simply the candidate nearest the prediction's elbow, one solve instead
    of up to two, was tried too: 29° against 15° mean joint RMS on the Vicon
    trial.) A held swivel is carried over from the previous estimate. The
    hinted solve runs compiled (:mod:`armik_pin.solvers.closed_form.hinted`: 26–39 µs
    a sample in Python, about 9 µs compiled), and so do the joint filters
    (:mod:`armik_pin.solvers.filters.joint_kf`).

    Args:
        arm: The arm model.
        initial: Configuration hint [rad] for the closed form before the
            filter starts.
        rate: Sampling rate [Hz] (time step of :meth:`step` when ``dt`` is not given).
        motion: ``"white_jerk"`` or ``"constant_velocity"``.
        movement_amplitude: Amplitude [rad] of the motion prior's movement.
        movement_duration: Its duration [s].
        noise: Sensor noise (:class:`SensorNoise`).
        measurement_std: Constant per-joint closed-form angle noise [rad]
            (default: propagated per sample).
        process_psd: Per-joint process noise density.
        initial_state: Start the filter at these angles [rad] (7,) at rest
            instead of at the first usable closed-form sample.
        initial_std: Angle std [rad] of ``initial_state``.
        settings: Pre-computed :class:`FilterSettings` (overrides the noise
            arguments).
        accel_noise: Accelerometer error model
            (:class:`armik_pin.model.noise.AccelerometerNoise`) to derive ``noise``
            from when ``noise`` is not given (default ``ADXL202``).
        pose_noise: Hand-pose error model (:class:`armik_pin.model.noise.PoseNoise`),
            likewise (default ``ROBOT_ENCODERS``).
        jit: Run the hinted closed form and the joint filters compiled (see
            :class:`armik_pin.solvers.closed_form.analytic.AnalyticEstimator`; ``None``:
            when a C compiler is on the ``PATH``).
        mirror_test: Check the elbow branch against its mirror with the
            accelerometers' transverse axes and switch when they disagree
            persistently (:mod:`armik_pin.solvers.filters.mirror`); ``False``: the
            prediction alone keeps the branch.
        adapt_time: Time constant [s] of the process-noise adaptation
            (:func:`~armik_pin.solvers.filters.joint_kf._adapt_joint`; it relaxes back to the prior
            over ``movement_duration``); ``None``: the prior's density throughout.
        lag_guard: Time constant [s] of the lag guard
            (:mod:`armik_pin.solvers.filters.lag_guard`: the reported angles move
            towards the closed form while the filter's innovations stay
            correlated; the filter's state is not changed); ``None``: the
            filter's angles as they are.

    Attributes:
        closed_form: Closed-form angles [rad] of the last sample (7,).
        prediction: ``(mean, cov)`` of the last prediction step, or ``None``.
        event: What the last :meth:`step` did besides a filter update:
            ``"start"`` (first filtered sample), ``"restart"`` (after a gap
            longer than :attr:`restart_gap`), ``"mirror"`` (switched to the
            mirror elbow and restarted there), or ``None``.
        branch_switches: Number of switches to the mirror elbow since the last reset.
        lag_weight: The lag guard's blend weight per joint of the last
            sample (7 floats in [0, 1]; 0 without the guard, and at a sample
            without an update or where the filter (re)started).
        restarts: Number of restarts after a gap since the last reset.
        restart_gap: Time [s] without an update after which the filter
            restarts (:func:`restart_gap`).
    """

    def __init__(
        self,
        arm: ArmModel,
        initial: npt.ArrayLike | None = None,
        rate: float = 100.0,
        motion: str = "white_jerk",
        movement_amplitude: float = MOVEMENT_AMPLITUDE,
        movement_duration: float = MOVEMENT_DURATION,
        noise: SensorNoise | None = None,
        measurement_std: npt.ArrayLike | None = None,
        process_psd: npt.ArrayLike | None = None,
        initial_state: npt.ArrayLike | None = None,
        initial_std: float = 0.5,
        settings: FilterSettings | None = None,
        accel_noise=None,
        pose_noise=None,
        jit: bool | None = None,
        mirror_test: bool = True,
        adapt_time: float | None = ADAPT_TIME,
        lag_guard: float | None = LAG_GUARD_TIME,
    ) -> None:
        self.arm = arm
        self.rate = check_rate(rate)
        if settings is None:
            if noise is None:
                noise = SensorNoise.from_models(accel_noise, pose_noise)
            settings = filter_settings(arm, self.rate, noise=noise, motion=motion, movement_amplitude=movement_amplitude,
                                       movement_duration=movement_duration, measurement_std=measurement_std,
                                       process_psd=process_psd)  # fmt: skip
        self.settings = settings
        self._jit = jit
        center = 0.5 * (arm.lower + arm.upper)
        self.filter = JointKalmanFilter(
            settings.variance, settings.psd, settings.order, center, lower=arm.lower, upper=arm.upper,
            adapt_time=adapt_time, release_time=float(movement_duration), jit=jit,
        )
        self._data = arm.model.createData()
        self._initial = initial
        self._initial_state = None if initial_state is None else arm.check_q(initial_state, "initial_state")
        self._initial_std = float(initial_std)
        if not (math.isfinite(self._initial_std) and self._initial_std > 0.0):
            raise InputError(f"initial_std must be a positive angle [rad], got {initial_std!r}")
        if not isinstance(mirror_test, bool):
            raise InputError(f"mirror_test must be True or False, got {mirror_test!r}")
        self._mirror = MirrorTest(arm, settings.noise.accel_std) if mirror_test else None
        self._guard = None if lag_guard is None else LagGuard(lag_guard, *self.filter.limits)
        self._nominal_variance = settings.variance.tolist()  # the guard's R without the per-sample model
        self.restart_gap = restart_gap(settings)
        self.reset()

    def reset(self) -> None:
        """Forget all state (closed form and filter)."""
        self._analytic = AnalyticEstimator(self.arm, initial=self._initial, jit=self._jit)
        self._analytic.compile_hinted()  # now, not at the first sample of a control loop
        if self._mirror is not None:
            self._mirror.reset()
        self._count = 0
        self._gap = 0.0
        self.branch_switches = 0
        self.restarts = 0
        self.event = None
        self._cache = None
        if self.settings.per_sample:
            self._cache = VarianceCache(self.settings.covariance_model(self.arm), self._data)
        self.filter.reset()
        if self._guard is not None:
            self._guard.reset()
        self._z = (math.nan,) * 7
        self.prediction = None
        self.record = False
        if self._initial_state is not None:
            self.filter.initialise(self._initial_state, self._initial_std**2)

    @property
    def lag_weight(self) -> list[float]:
        """See the class's attributes (a copy)."""
        return [0.0] * 7 if self._guard is None else list(self._guard.weight)

    def _report(self, filtered, z, predicted, predicted_var, variance, dt: float):
        """The angles reported for an updated sample: the filter's, through the lag guard (if any)."""
        if self._guard is None:
            return np.array(filtered)
        if variance is None:
            variance = self._nominal_variance
        return np.array(self._guard.blend(filtered, z, predicted, predicted_var, variance, dt))

    def _restarted(self) -> None:
        """The filter (re)started: the lag guard's innovations belong to the state before."""
        if self._guard is not None:
            self._guard.reset()

    @property
    def closed_form(self) -> np.ndarray:
        """Closed-form angles [rad] of the last sample (7,)."""
        return np.array(self._z, dtype=float)

    def _hold_variance(self, dt: float) -> float:
        """Variance [(rad/s)²] of the zero swivel rate of a held swivel (the paper's rule).

        The closed form holds the swivel of the previous estimate (status
        ``swivel_unobservable``, or a straight arm, ``reach_clamped``): the
        paper assumes the swivel does not move while it cannot be seen. The
        filter takes that as a pseudo-measurement "rate zero" along the
        unobservable directions, as certain as one step of its own motion
        prior makes a rate: ``s dt³/3`` (white jerk: the rate variance one
        step adds) or ``s dt`` (constant velocity), with ``s`` the largest
        joint density. It stops the prediction from carrying the rate of the
        last observed samples through the stretch (on the Vicon trial the
        straight arm, 0.65 s, drove shoulder rotation and pronation to their
        limits) without claiming to know the held angle itself: its std keeps
        growing with the motion prior.
        """
        if dt != self.__dict__.get("_hold_dt"):
            s = float(np.max(self.settings.psd))
            self._hold = s * float(white_jerk_matrices(dt, self.settings.order)[1][1, 1])
            self._hold_dt = dt
        return self._hold

    def _variance(self, z, sample, predicted=None):
        """Measurement variance of closed-form angles ``z`` (``None``: the constant one); with
        ``predicted`` (7 floats [rad]) the height sensitivity is taken at its elbow."""
        if self._cache is None:
            return None
        if sample is None:  # no analytic intermediates (update()): the circle of z itself
            sample = self._circle_of(z)
        return self._cache.variance(z, sample, None, predicted)

    def _circle_of(self, z) -> _AnglesSample:
        """The swivel circle and elbow of configuration ``z`` [rad] (base frame), as the
        variance cache reads them from a closed-form sample (:meth:`update`'s path)."""
        cm = self._cache.model
        data = self._data
        pin.forwardKinematics(self.arm.model, data, np.asarray(z, dtype=float))
        out = _AnglesSample()
        out.elbow = tuple(data.oMi[cm.j3].act(cm.elbow_local).tolist())
        out.circ = circle_kernel(SCALAR, geometry(self.arm), *data.oMi[cm.j7].act(cm.wrist_local).tolist())
        return out

    def _start(self, z, status: str, sample) -> bool:
        if status not in UPDATE_STATUSES:
            return False
        self.filter.initialise(z, self._variance(z, sample))
        self._restarted()
        return True

    def update(self, q_meas: npt.ArrayLike, status: str, dt: float | None = None) -> tuple[np.ndarray, str]:
        """Filter one closed-form sample computed elsewhere (no branch feedback).

        The measurement variance is the per-sample model of :meth:`step`
        (the cached slowly varying factors, the exact circle factors of the
        sample), its circle and elbow taken from ``q_meas`` by forward
        kinematics.

        Args:
            q_meas: Closed-form angles [rad], shape (7,) (NaN when missing).
            status: Their closed-form status.
            dt: Time since the previous sample [s] (default ``1 / rate``).

        Returns:
            ``(q, status)``: filtered angles [rad] and the status.
        """
        z = np.asarray(q_meas, dtype=float)
        if z.shape != (7,):
            raise InputError(f"q_meas must be 7 joint angles [rad], got shape {z.shape}")
        if status in UPDATE_STATUSES and not np.all(np.isfinite(z)):
            raise InputError(
                f"q_meas must be finite for status {status!r} (got {z.tolist()}); give NaN angles status 'missing'"
            )
        step = 1.0 / self.rate if dt is None else check_dt(dt, self._count)
        self._count += 1
        if self._guard is not None:
            self._guard.skip()
        self._z = tuple(z.tolist())
        f = self.filter
        if not f.started:
            return (f.angles, status) if self._start(z, status, None) else (z.copy(), status)
        predicted = f.predict(step)
        if self.record:
            self.prediction = (f.mean, f.cov)
        if status in UPDATE_STATUSES:
            pv = f.angle_variances() if self._guard is not None else None
            var = self._variance(z, None, predicted)
            return self._report(f.update(z, var), self._z, predicted, pv, var, step), status
        return f.angles, status

    def step(self, hand_pose, acc_a: npt.ArrayLike, acc_b: npt.ArrayLike, dt: float | None = None) -> tuple[np.ndarray, str]:
        """One sample: predict, closed form hinted by the prediction, update.

        Args:
            hand_pose: Hand pose in the base frame (``pin.SE3`` or
                ``(position [m], quaternion x, y, z, w)``).
            acc_a: Specific force of sensor A in its frame [m/s²], (3,).
            acc_b: Specific force of sensor B in its frame [m/s²], (3,).
            dt: Time since the previous sample [s] (default ``1 / rate``).

        Returns:
            ``(q, status)``: filtered angles [rad] and the closed-form status
            (``q`` is the closed form itself before the filter starts).

        Raises:
            InputError: ``dt`` is not a positive finite number (the message
                names the sample; the state is unchanged), or the sample is
                malformed.
        """
        f = self.filter
        k = self._count
        step = 1.0 / self.rate if dt is None else check_dt(dt, k)
        self._count = k + 1
        self.event = None
        if self._guard is not None:
            self._guard.skip()
        if f.started and self._gap + step > self.restart_gap:
            return self._restart(hand_pose, acc_a, acc_b, step)
        if not f.started:
            return self._first(hand_pose, acc_a, acc_b)
        an = self._analytic
        previous = f.angles_floats()
        predicted = f.predict(step)
        if self.record:
            self.prediction = (f.mean, f.cov)
        pv = f.angle_variances() if self._guard is not None else None
        # Closed form of this sample with the prediction as its hint (branch,
        # free Euler angle, 2π representative); a held swivel is held from the
        # previous estimate (see _hold_variance).
        z, status = an.step_floats(hand_pose, acc_a, acc_b, predicted, previous)
        self._z = z
        if status not in UPDATE_STATUSES:
            self._gap += step
            return np.array(predicted), status
        self._gap = 0.0
        sample = an.last
        if self._mirror is not None and sample.branch >= 0 and self._mirror.update(sample, *sample.acc, step):
            # The readings' transverse axes have favoured the mirror candidate for
            # a while (mirror.py): restart the filter there.
            z, status = an.mirror_last(hand_pose, predicted)
            self._z = z
            f.initialise(z, self._variance(z, an.last))
            self._restarted()
            self.branch_switches += 1
            self.event = "mirror"
            return f.angles, status
        cache = self._cache
        if cache is None:
            return self._report(f.update(z), z, predicted, pv, None, step), status
        if sample.branch < 0:  # a held swivel: its zero-rate pseudo-measurement too
            var, rate = cache.variance(z, sample, self._hold_variance(step))
            return self._report(f.update(z, var, rate), z, predicted, pv, var, step), status
        var = cache.variance(z, sample, None, predicted)
        return self._report(f.update(z, var), z, predicted, pv, var, step), status

    def _restart(self, hand_pose, acc_a, acc_b, step: float) -> tuple[np.ndarray, str]:
        """After a gap (in time, or of samples without an update) over which the motion prior
        predicts nothing: restart from this sample's closed form, hinted by the last estimate
        (where the arm was, not where it was heading)."""
        f = self.filter
        hint = f.angles_floats()
        z, status = self._analytic.step_floats(hand_pose, acc_a, acc_b, hint)
        self._z = z
        if status not in UPDATE_STATUSES:
            self._gap += step
            return np.array(hint), status
        self._gap = 0.0
        f.initialise(z, self._variance(z, self._analytic.last), keep_scale=True)
        self._restarted()
        self.restarts += 1
        self.event = "restart"
        return f.angles, status

    def _first(self, hand_pose, acc_a, acc_b) -> tuple[np.ndarray, str]:
        """Before the filter starts: the closed form on its own, until a sample it can start from."""
        an = self._analytic
        z, status = an.step_floats(hand_pose, acc_a, acc_b, None)
        self._z = z
        if self._start(z, status, an.last):
            self.event = "start"
            return self.filter.angles, status
        return np.array(z), status

    @property
    def analytic(self) -> AnalyticEstimator:
        """The streaming closed form the filter measures with (hinted by its prediction; replaced by :meth:`reset`)."""
        return self._analytic

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of the current angles [rad], (7,) (NaN before the filter starts)."""
        if not self.filter.started:
            return np.full(7, np.nan)
        return self.filter.std



#: Options of method ``kalman`` (and ``smoother``): the keyword arguments of
#: :class:`KalmanEstimator` (the rate is the recording's).
ESTIMATE_OPTIONS = option_names(KalmanEstimator, exclude=("arm", "initial", "rate"))


@dataclass
class FilterRun:
    """Every intermediate of a forward pass over a recording (for the smoother).

    Attributes:
        q: Filtered angles [rad], (N, 7).
        std: Their standard deviations [rad], (N, 7).
        status: Closed-form status per sample, (N,).
        closed_form: The closed-form angles that were filtered [rad], (N, 7).
        mean_pred: Predicted means (N, 7, n) (NaN before the filter starts).
        cov_pred: Predicted covariances (N, 7, n, n).
        mean_filt: Filtered means (N, 7, n).
        cov_filt: Filtered covariances (N, 7, n, n).
        dt: Time steps [s], (N,) (``dt[k]`` from sample k-1 to k; ``dt[0] = 0``).
        first: Index of the first filtered sample (N when never started).
        settings: The noise levels used.
        per_sample: Mean time of one :meth:`KalmanEstimator.step` [s].
        restart: Whether the filter (re)started at each sample, (N,): its
            first sample, a restart after a gap, a switch to the mirror
            elbow (the smoother does not smooth across them); ``None``: only at ``first``.
        mirror: Whether the filter switched to the mirror elbow at each sample, (N,).
        gap_restart: Whether it restarted after a gap at each sample, (N,).
        lag_weight: The lag guard's blend weight per sample and joint, (N, 7)
            (:attr:`KalmanEstimator.lag_weight`).
    """

    q: np.ndarray
    std: np.ndarray
    status: np.ndarray
    closed_form: np.ndarray
    mean_pred: np.ndarray
    cov_pred: np.ndarray
    mean_filt: np.ndarray
    cov_filt: np.ndarray
    dt: np.ndarray
    first: int
    settings: FilterSettings
    per_sample: float
    restart: np.ndarray | None = None
    mirror: np.ndarray | None = None
    gap_restart: np.ndarray | None = None
    lag_weight: np.ndarray | None = None


def run_filter(arm: ArmModel, recording: Recording, initial: npt.ArrayLike | None = None, **options) -> FilterRun:
    """Forward pass over a recording: :meth:`KalmanEstimator.step` on every sample.

    Args:
        arm: The arm model.
        recording: The recording.
        initial: Configuration hint [rad] for the closed form before the filter starts.
        **options: Keyword arguments of :class:`KalmanEstimator` (the rate is
            the recording's median rate; each step uses the actual time step).

    Returns:
        The forward pass with every intermediate.
    """
    n = len(recording)
    rate = recording.rate if n > 1 else 100.0
    kf = KalmanEstimator(arm, initial=initial, rate=rate, **options)
    order = kf.settings.order
    dt = np.zeros(n)
    dt[1:] = np.diff(recording.t)
    q = np.empty((n, 7))
    std = np.full((n, 7), np.nan)
    closed = np.empty((n, 7))
    status = np.empty(n, dtype=object)
    mp = np.full((n, 7, order), np.nan)
    cp = np.full((n, 7, order, order), np.nan)
    mf = np.full((n, 7, order), np.nan)
    cf = np.full((n, 7, order, order), np.nan)
    first = n
    events = np.full(n, "", dtype=object)
    weight = np.zeros((n, 7))
    pos, quat = recording.hand_position, recording.hand_quaternion
    t0 = time.perf_counter()
    kf.record = True
    for k in range(n):
        kf.prediction = None
        q[k], status[k] = kf.step((pos[k], quat[k]), recording.acc_a[k], recording.acc_b[k], dt[k] if k else None)
        closed[k] = kf.closed_form
        weight[k] = kf.lag_weight
        if kf.event is not None:
            events[k] = kf.event
        f = kf.filter
        if not f.started:
            continue
        if first == n:
            first = k
        if kf.prediction is None:  # the filter started here: prediction = initial state
            mp[k], cp[k] = f.mean, f.cov
        else:
            mp[k], cp[k] = kf.prediction
        mf[k], cf[k] = f.mean, f.cov
        std[k] = f.std
    per_sample = (time.perf_counter() - t0) / max(n, 1)
    return FilterRun(q, std, np.asarray(status, dtype=str), closed, mp, cp, mf, cf, dt, first, kf.settings, per_sample,
                     events != "", events == "mirror", events == "restart", weight)  # fmt: skip


def estimate(arm: ArmModel, recording: Recording, initial: npt.ArrayLike | None = None, **options) -> Estimate:
    """Closed form then a Kalman filter per joint (method ``kalman``).

    Args:
        arm: The arm model.
        recording: The recording (hand pose in the base frame, specific
            forces in the sensor frames).
        initial: Configuration hint [rad] for the closed form before the filter starts.
        **options: Keyword arguments of :class:`KalmanEstimator`
            (``motion``, ``movement_amplitude``, ``movement_duration``,
            ``noise`` or ``accel_noise``/``pose_noise``, ``measurement_std``,
            ``process_psd``, ``initial_state``, ``initial_std``, ``jit``,
            ``mirror_test``, ``adapt_time``, ``lag_guard``).

    Returns:
        The estimate with ``std`` [rad] per sample and joint; ``extra``
        holds ``"closed_form"`` (the closed-form angles that were filtered, (N, 7)),
        ``"mirror_switch"`` (bool (N,): the filter switched to the mirror elbow
        there), ``"restart"`` (bool (N,): it restarted after a gap there) and
        ``"lag_weight"`` ((N, 7): the lag guard's blend weight per joint,
        :mod:`armik_pin.solvers.filters.lag_guard`).
    """
    t0 = time.perf_counter()
    run = run_filter(arm, recording, initial=initial, **options)
    total = time.perf_counter() - t0
    return Estimate(
        t=recording.t.copy(),
        q=run.q,
        status=run.status,
        joint_names=arm.joint_names,
        method="kalman",
        std=run.std,
        timing={"total": total, "per_sample": run.per_sample},
        extra={"closed_form": run.closed_form, "mirror_switch": run.mirror, "restart": run.gap_restart,
               "lag_weight": run.lag_weight},  # fmt: skip
    )