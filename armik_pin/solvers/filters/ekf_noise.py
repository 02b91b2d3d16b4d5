"""The EKF's measurement noise: the presets, adapted to the data, and the report when they disagree.

:class:`MeasurementNoise` holds the variance of each of the 12 measurement
components (:mod:`armik_pin.solvers.filters.ekf_model`'s layout) the filter
uses; :func:`warn_noise_model` reports a noise model the data disagree with.

Adaptive measurement noise (``adaptive_noise``, default on, time constant
:data:`ADAPTIVE_TIME`): the noise presets can be optimistic for the data (a
hand pose from markers filtered with the robot-encoder preset, a subject
whose segment lengths vary by millimetres). Each measurement group (hand
position, hand orientation, accelerometers) then uses the larger of its
preset variance and the level its innovations show, ``mean(y² - (H P
Hᵀ)_ii)`` over about a second (covariance matching, Mehra 1972). With
consistent data the innovations stay within ``H P Hᵀ + R`` and nothing
changes (the simulated benchmark is identical with and without); with an
over-confident preset the filter follows the data's own level instead of
gating most samples and wandering: on the Vicon trial of ``armik-pin
import-c3d`` with the encoder preset the mean joint RMS was 5–30° depending
on rounding-level perturbations of the input, and was 1.6° with the
adaptation (2.3° with the optical preset; now 2.0° and 2.2°: the markers'
white noise, about 0.065 mm, also rejects the encoder preset, see below). ``Estimate.extra["noise_std"]``
and :attr:`armik_pin.solvers.filters.ekf.EKFEstimator.noise_std` give the level used; :func:`armik_pin.solvers.filters.ekf.estimate`
reports a level well above the preset (:data:`NOISE_WARNING_RATIO`).

The innovations alone do not reveal a preset that is far too confident:
with a tiny ``R`` the state follows the hand-pose noise, ``H P Hᵀ`` grows
with the noisy rates it then estimates and absorbs the innovations, while
the noisy joint accelerations spoil the accelerometer prediction, so the
covariance matching raised the *accelerometers'* level and the filter, left
with the hand pose, followed a wrong swivel for seconds (human.urdf, random
reaches, 0.5 mm / 0.3° data with the encoder preset: 8–14× the matched
preset's error on four of six seeds; the benchmark's reach_forward seed 0:
3.9×). So the measurements' own white-noise level is estimated besides, from
their fourth differences, independently of the filter
(:class:`~armik_pin.solvers.filters.noise_level.NoiseLevel`, a median over the last
0.5 s): where it exceeds a group's preset variance by
:data:`~armik_pin.solvers.filters.noise_level.NOISE_REJECT_RATIO` (possible from the
tenth sample on; with a right preset practically never), the data reject the
preset and that group's floor is the data's level from then on; the
covariance, computed so far with the rejected noise, is scaled by the same
ratio (the measured directions were that much less certain). With a right
preset nothing changes.

"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ...exceptions import NoiseModelWarning
from ...model.noise import OPTICAL_TRACKER
from .ekf_model import GROUPS, MEASUREMENT_SIZE, noise_variances
from .noise_model import SensorNoise
from .noise_level import NOISE_REJECT_RATIO, NoiseLevel

#: Default time constant [s] of the adaptive measurement noise: each group's
#: variance is the larger of the preset's and the innovations' own, averaged
#: over about this long (covariance matching, R. Mehra, "Approaches to
#: adaptive filtering", IEEE TAC 17(5), 1972). When the preset is right it
#: stays at the preset; when the data are noisier (a marker-based hand pose
#: filtered with the encoder preset, a subject the model does not fit) the
#: filter follows the data's own level instead of gating most samples.
ADAPTIVE_TIME = 1.0

#: Cap of one innovation's contribution to the adaptive noise, in units of its
#: predicted variance ``S_ii`` (a 3σ glitch moves the mean by at most
#: ``9 dt / ADAPTIVE_TIME`` of ``S_ii``).
ADAPTIVE_CAP = 9.0

#: One component of each group (position, orientation, accelerometers).
GROUP_FIRST = np.array([g.start for g in GROUPS])
#: Group → components (12, 3) and components → group mean (3, 12).
_GROUP_SPREAD = np.array([[float(g.start <= i < g.stop) for g in GROUPS] for i in range(MEASUREMENT_SIZE)])
_GROUP_MEAN = _GROUP_SPREAD.T / _GROUP_SPREAD.sum(axis=0)[:, None]


class MeasurementNoise:
    """Variance of each measurement component the EKF uses (see the module docstring).

    Args:
        noise: The preset's per-axis sensor noise.
        rate: Sampling rate [Hz] (of the data-level estimate).
        adaptive_time: Time constant [s] of the covariance matching
            (:data:`ADAPTIVE_TIME`); ``None``: the preset as given.

    Attributes:
        preset: The preset's variance per component (12,) (position [m²],
            orientation [rad²], specific force [(m/s²)²]), floored at
            :data:`~armik_pin.solvers.filters.ekf_model.VARIANCE_FLOOR`.
        effective: The variance in use (12,): the larger of the floor (the
            preset, or the data's level where it rejected the preset) and the
            innovations' excess.
    """

    def __init__(self, noise: SensorNoise, rate: float, adaptive_time: float | None) -> None:
        self.preset = noise_variances(noise.position_std, noise.orientation_std, noise.accel_std)
        self.adaptive_time = adaptive_time
        self._level = NoiseLevel(rate)
        self._groups = self.preset[GROUP_FIRST]  # the preset's variance per group
        self._reject_level = NOISE_REJECT_RATIO * self._groups
        self.reset()

    def reset(self) -> None:
        """Back to the preset (a new recording)."""
        self.effective = self.preset.copy()
        self._rejected = np.zeros(3, dtype=bool)
        self._floor = self.preset.copy()  # the preset, or the data's level where it rejects the preset
        self._excess = np.zeros(3)  # EWMA of the innovation power beyond H P Hᵀ, per group
        self._level.reset()

    def forget(self) -> None:
        """Forget the innovations' excess (after a re-initialisation: it came from the lost solution)."""
        self._excess[:] = 0.0
        self.effective = self._floor.copy()

    @property
    def std(self) -> np.ndarray:
        """Standard deviation in use per group (3,): hand position [m], orientation [rad], specific force [m/s²]."""
        return np.sqrt(self.effective[GROUP_FIRST])

    @property
    def preset_std(self) -> np.ndarray:
        """The preset's standard deviation per group (3,), units as :attr:`std`."""
        return np.sqrt(self.preset[GROUP_FIRST])

    def adapt(self, res: np.ndarray, hph: np.ndarray, s_diag: np.ndarray, dt: float) -> None:
        """Covariance matching of the measurement noise (see :data:`ADAPTIVE_TIME`).

        ``res``: prior innovation (12,); ``hph``: diagonal of H P Hᵀ; ``s_diag``:
        diagonal of S with the current noise; ``dt`` the time step [s]. Each group (position,
        orientation, accelerometers) keeps an exponentially weighted mean of
        ``y² - (H P Hᵀ)_ii`` over every complete sample, gated ones included
        (each term capped at ``ADAPTIVE_CAP · S_ii``, so a glitch moves it
        little); its effective variance is the larger of that mean and the
        floor: the preset's, or the data's own level where it rejected the preset
        (:meth:`observe`). (Leaving the gated samples out was tried: with an
        over-confident preset nearly every sample is gated, so the level was
        never learnt, 0.91° against 0.82° mean RMS on eight sessions.)
        """
        beta = min(1.0, dt / self.adaptive_time)
        y2 = np.minimum(res * res, ADAPTIVE_CAP * s_diag) - hph
        excess = self._excess
        excess += beta * (_GROUP_MEAN @ y2 - excess)
        np.maximum(self._floor, _GROUP_SPREAD @ excess, out=self.effective)

    def observe(self, pos: np.ndarray, rot: np.ndarray, acc: np.ndarray, bad: tuple[bool, bool]) -> float:
        """Feed one complete sample to the data's own white-noise level
        (:class:`~armik_pin.solvers.filters.noise_level.NoiseLevel`); where it rejects the
        preset of a group (:data:`~armik_pin.solvers.filters.noise_level.NOISE_REJECT_RATIO`),
        it is that group's noise floor from then on.

        Args:
            pos: Hand position [m] (3,); rot: hand rotation (3, 3); acc: specific forces [m/s²] (6,).
            bad: Whether the hand-pose and accelerometer blocks are outliers (the
                differences restart).

        Returns:
            The factor (≥ 1) by which the filter's covariance is to be scaled: it was
            computed with the noise the data have just rejected (too small), so the
            measured directions are that much less certain (P of a
            measurement-dominated update scales with R); 1.0 otherwise.
        """
        level = self._level
        if bad[0] or bad[1]:
            level.interrupt()
            return 1.0
        level.update(pos, rot, acc)
        v = level.variance
        new = (v > self._reject_level) & ~self._rejected  # NaN (too few samples yet) compares False
        factor = 1.0
        if new.any():
            factor = max(1.0, float(np.max(v[new] / self.effective[GROUP_FIRST][new])))
            self._rejected |= new
        if self._rejected.any():
            preset = self._groups
            self._floor = _GROUP_SPREAD @ np.where(self._rejected, np.maximum(v, preset), preset)
            np.maximum(self._floor, _GROUP_SPREAD @ self._excess, out=self.effective)
        return factor

    def interrupt(self) -> None:
        """A sample with a missing measurement: the differences of the data level restart."""
        self._level.interrupt()


#: Share of the samples with measurements above which a block rejected by
#: the gate is reported (:class:`armik_pin.exceptions.NoiseModelWarning`):
#: with the noise model right, the gate (probability 0.9999) rejects about
#: one sample in 10,000.
GATED_WARNING_SHARE = 0.05

#: Ratio of the data's noise level (median over the samples of the adaptive
#: standard deviation) to the preset's above which it is reported.
NOISE_WARNING_RATIO = 3.0

#: Assumed hand-position [m] and accelerometer [m/s²] noise below which the
#: warning treats the noise model as "noiseless" (the presets' 1e-12 scale).
NOISELESS_STD = (1e-6, 1e-6)


def warn_noise_model(n: SensorNoise, preset: np.ndarray, gated_pose: np.ndarray, gated_accel: np.ndarray,
                     noise_std: np.ndarray, total: int, source) -> None:  # fmt: skip
    """Warn about each block that the gate rejected on more than :data:`GATED_WARNING_SHARE` of
    the samples, or whose noise level in the data exceeds the preset's by more than
    :data:`NOISE_WARNING_RATIO` (:class:`~armik_pin.exceptions.NoiseModelWarning`, for the
    caller of :func:`armik_pin.estimate`).

    Args:
        n: The sensor noise the filter assumed.
        preset: Its standard deviation per group (3,) (:attr:`MeasurementNoise.preset_std`).
        gated_pose: Whether the gate rejected the hand pose, per sample (N,).
        gated_accel: Likewise the accelerometers (N,).
        noise_std: The noise level the filter used per sample and group (N, 3).
        total: Number of samples with measurements.
        source: The recording's source (for the message), or ``None``.
    """
    optical = SensorNoise.from_models(pose_noise=OPTICAL_TRACKER)
    adxl = SensorNoise.from_models()  # the ADXL202 preset
    finite = np.all(np.isfinite(noise_std), axis=1)
    data = np.median(noise_std[finite], axis=0) if finite.any() else preset
    check = "check the arm model (segment lengths, frames, joint limits) against the data"
    exact = ("with a noiseless model the gate and the adaptive noise react to the filter's own "
             "linearisation error: for exact (simulated) data pass gate_probability=None, adaptive_noise=None")  # fmt: skip
    where = f"{source}: " if source else ""
    for block, mask, groups, hint in (
        ("hand pose", gated_pose, (0, 1),
         exact if n.position_std < NOISELESS_STD[0] else
         "for a hand pose from motion capture use pose_noise=OPTICAL_TRACKER (CLI: --pose-noise optical)"
         if n.position_std < optical.position_std else check),
        ("accelerometers", gated_accel, (2,),
         exact if n.accel_std < NOISELESS_STD[1] else
         "for ADXL202-class sensors use accel_noise=ADXL202 (CLI: --noise adxl202)"
         if n.accel_std < adxl.accel_std else check + "; the method assumes a fixed shoulder"),
    ):  # fmt: skip
        count = int(np.sum(mask))
        ratio = max(float(data[g] / preset[g]) for g in groups)
        if not total or (count <= GATED_WARNING_SHARE * total and not ratio > NOISE_WARNING_RATIO):
            continue
        first = np.flatnonzero(mask)[:10].tolist()
        units = [(1e3, "mm"), (180.0 / math.pi, "deg"), (1.0, "m/s^2")]
        level = " and ".join(f"{units[g][0] * data[g]:.3g} {units[g][1]}" for g in groups)
        assumed = " and ".join(f"{units[g][0] * preset[g]:.3g} {units[g][1]}" for g in groups)
        message = (
            f"{where}ekf: the {block} {'disagrees' if block == 'hand pose' else 'disagree'} with the assumed "
            f"noise: the innovations show {level} per axis "
            f"(median; assumed {assumed}); the gate rejected it on {count} of {total} samples "
            f"({100.0 * count / total:.0f} %, status 'gated'; first samples {first}); {hint}"
        )
        warning = NoiseModelWarning(message, block=block, count=count, total=total, samples=first,
                                    assumed_std=preset[list(groups)], data_std=data[list(groups)])  # fmt: skip
        warnings.warn(warning, stacklevel=4)  # stacklevel: the caller of armik_pin.estimate()
