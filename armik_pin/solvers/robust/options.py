"""Options and tuning constants of the default method ``robust`` (offline and streaming).

:class:`RobustOptions` validates the method's options; the presets it takes
(``accel_noise``, ``pose_noise``) only enter as priors worth
:data:`PRIOR_WEIGHT` samples (:func:`combine_with_prior`). The constants are
the method's fixed choices, each with its unit and why; the modules of
:mod:`armik_pin.solvers.robust` import them from here.
"""

from __future__ import annotations

import math

import numpy as np

from ...exceptions import InputError
from ...constants import STANDARD_GRAVITY
from ...model.noise import ADXL202, AccelerometerNoise, PoseNoise, as_accelerometer_noise, as_pose_noise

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

#: Longest hole [s] of missing samples (from the valid sample before it to the one after) that
#: does not break the track into runs: its hand pose is interpolated for the derivative windows
#: (:mod:`~armik_pin.solvers.robust.holes`), its samples stay ``missing``.
HOLE_TIME = 0.1
#: Valid samples on either side of a hole that its interpolation fits.
HOLE_NEIGHBOURS = 4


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


def _accel_prior(noise) -> float | None:
    """Per-axis standard deviation [m/s²] a preset implies: white noise and per-run errors at their bound.

    The per-run errors at :meth:`~armik_pin.model.noise.AccelerometerNoise.per_run_var_bound`
    (the scale term with the whole of gravity along the axis, the misalignment
    term with it across), not their average over the sensor's orientation
    (:meth:`~armik_pin.model.noise.AccelerometerNoise.per_run_var_mean`, what
    the Kalman filters add): a prior on the residual level that does not
    depend on the pose.
    """
    if noise is None:
        return None
    noise = as_accelerometer_noise(noise)
    return math.sqrt(noise.density**2 * noise.bandwidth + noise.per_run_var_bound())


def _calibration_var(noise) -> float:
    """Variance [rad²] of the swivel from the accelerometers' calibration errors (constant over a session).

    A per-axis bias, scale or misalignment error ``e`` [m/s²] tilts the
    measured gravity by about ``e / g`` [rad]; the two sensors' errors are
    independent, so their mean halves the variance. These errors shift the
    whole estimate and leave no trace in the residuals, so they come from the
    preset (default :data:`~armik_pin.model.noise.ADXL202`, the method's reference sensor),
    at their bound over the orientations
    (:meth:`~armik_pin.model.noise.AccelerometerNoise.per_run_var_bound`, as :func:`_accel_prior`).
    """
    noise = ADXL202 if noise is None else as_accelerometer_noise(noise)
    return noise.per_run_var_bound() / STANDARD_GRAVITY**2 / 2.0


def _pose_prior(noise) -> float | None:
    """Position standard deviation [m] a hand-pose preset implies."""
    return None if noise is None else float(as_pose_noise(noise).position_std)


def combine_with_prior(data_var: float, n_data: int, prior_std: float | None) -> float:
    """Variance from the data, with a preset as a prior worth :data:`PRIOR_WEIGHT` samples."""
    if prior_std is None:
        return data_var
    return (n_data * data_var + PRIOR_WEIGHT * prior_std**2) / (n_data + PRIOR_WEIGHT)
