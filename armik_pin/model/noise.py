"""Measurement noise models of the accelerometers and of the hand-pose source.

Two frozen dataclasses in SI units:

* :class:`AccelerometerNoise` — white noise (density and bandwidth), bias,
  scale error, misalignment of the sensing axes, error of the placement on
  the arm, saturation and sampling rate. The per-run constants (bias, scale,
  misalignment, placement) are drawn once per sensor and run by
  :meth:`AccelerometerNoise.draw`; :meth:`AccelerometerNoise.apply` then
  corrupts a specific-force signal.
* :class:`PoseNoise` — white position and orientation noise of the measured
  hand pose (orientation noise on SO(3)) and its sampling rate.

Presets: :data:`ADXL202` (with :data:`ADXL202_WHITE`, its white noise
only), :data:`NOISELESS_ACC`, :data:`OPTICAL_TRACKER`,
:data:`ROBOT_ENCODERS`, :data:`NOISELESS_POSE`; by name for the CLI in
:data:`ACCELEROMETER_NOISE` and :data:`POSE_NOISE`.

Sampling rate: a sensor with its own ``rate`` is sampled at
``t0 + k / rate`` and each sample is held (zero-order hold) until the next
one: a recording sample at time ``t`` carries the latest sensor sample at or
before ``t`` (:func:`held_index`). A sensor faster than the recording is
thereby decimated, a slower one repeats values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..checks import check_rate
from ..constants import STANDARD_GRAVITY
from ..exceptions import InputError



def _vec3(value, name: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape == (1,):
        arr = np.repeat(arr, 3)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be a finite scalar or 3-vector, got {value!r}")
    return tuple(float(x) for x in arr)


def _nonneg(value, name: str, allow_inf: bool = False) -> float:
    v = float(value)
    if math.isnan(v) or v < 0.0 or (math.isinf(v) and not allow_inf):
        raise InputError(f"{name} must be a non-negative {'number' if allow_inf else 'finite number'}, got {value!r}")
    return v


def _check_rate(rate) -> float | None:
    """A sampling rate [Hz] (:func:`armik_pin.checks.check_rate`) or ``None``."""
    return None if rate is None else check_rate(rate)


def exp_so3(w: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices ``exp([w]×)`` of rotation vectors (Rodrigues), (N, 3) → (N, 3, 3).

    Args:
        w: Rotation vectors [rad] (axis times angle), shape (N, 3) or (3,).

    Returns:
        Rotation matrices, shape (N, 3, 3) (or (3, 3) for one vector).
    """
    w = np.asarray(w, dtype=float)
    single = w.ndim == 1
    w = np.atleast_2d(w)
    th = np.linalg.norm(w, axis=1)
    small = th < 1e-8
    safe = np.where(small, 1.0, th)
    # sin(θ)/θ and (1 − cos θ)/θ² with their Taylor series near zero.
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(th) / safe)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(th)) / safe**2)
    k = np.zeros((w.shape[0], 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    r = np.eye(3) + a[:, None, None] * k + b[:, None, None] * (k @ k)
    return r[0] if single else r


def sensor_times(t: npt.ArrayLike, rate: float | None) -> np.ndarray:
    """Sample times [s] of a sensor running at ``rate`` over the span of ``t``.

    Args:
        t: Recording times [s], shape (N,), increasing.
        rate: Sensor rate [Hz]; ``None`` means the recording's own times.

    Returns:
        ``t`` itself for ``rate=None``, else ``t[0] + k / rate`` for
        ``k = 0 .. floor((t[-1] - t[0]) * rate)``.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    if rate is None:
        return t
    rate = _check_rate(rate)
    n = int(math.floor((t[-1] - t[0]) * rate + 1e-9)) + 1
    return t[0] + np.arange(n) / rate


def held_index(t: npt.ArrayLike, t_sensor: npt.ArrayLike) -> np.ndarray:
    """Zero-order hold: index of the latest sensor sample at or before each time.

    Args:
        t: Recording times [s], shape (N,).
        t_sensor: Sensor sample times [s], shape (M,), increasing, with
            ``t_sensor[0] <= t[0]``.

    Returns:
        Integer indices into ``t_sensor``, shape (N,).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    ts = np.asarray(t_sensor, dtype=float).reshape(-1)
    # A tolerance of 1e-9 s absorbs the rounding of k / rate.
    idx = np.searchsorted(ts, t + 1e-9, side="right") - 1
    if np.any(idx < 0):
        raise InputError("the sensor starts after the recording")
    return idx


@dataclass(frozen=True)
class AccelerometerErrors:
    """Per-run constant errors of one accelerometer (drawn by :meth:`AccelerometerNoise.draw`).

    Attributes:
        bias: Offset added to each axis [m/s²], shape (3,).
        scale: Scale-factor error of each axis (fraction; reading ×(1 + scale)), shape (3,).
        rotation: Orientation of the true sensing axes in the modelled sensor
            frame (modelled ← true), shape (3, 3).
        placement: True sensor origin minus modelled origin, in the modelled
            sensor frame [m], shape (3,).
    """

    bias: np.ndarray
    scale: np.ndarray
    rotation: np.ndarray
    placement: np.ndarray


@dataclass(frozen=True)
class AccelerometerNoise:
    """Error model of a 3-axis accelerometer (all SI).

    A reading is built from the exact specific force ``f`` (acceleration of
    the TRUE sensor origin minus gravity, in the modelled sensor frame) as::

        y = clip((1 + s) ∘ (Rᵀ f) + b + n, −saturation, +saturation)

    with ``R`` the misalignment rotation, ``s`` the scale errors, ``b`` the
    bias and ``n`` white noise of standard deviation per sample
    ``σ = density · sqrt(bandwidth)`` (independent between samples and
    axes). ``bandwidth`` is the noise-equivalent bandwidth of the sensor's
    output filter: for a single-pole RC filter with −3 dB frequency ``f_c``
    it is ``π/2 · f_c`` (≈ 1.6 f_c, the factor the ADXL202E datasheet uses:
    rms noise = density × sqrt(1.6 × BW)).

    Attributes:
        density: White-noise spectral density [m/s²/√Hz].
        bandwidth: Noise-equivalent bandwidth [Hz] (see above).
        bias: Fixed bias of each axis [m/s²], (3,).
        bias_std: Standard deviation of an extra bias drawn per axis, per
            sensor and per run [m/s²] (residual offset after calibration).
        scale_error: Fixed scale-factor error of each axis (fraction), (3,).
        scale_error_std: Standard deviation of an extra scale error drawn per
            axis, sensor and run (fraction).
        misalignment: Fixed small rotation of the sensing axes relative to
            the modelled sensor frame, as a rotation vector [rad], (3,).
        misalignment_std: Standard deviation of each component of an extra
            misalignment rotation vector drawn per sensor and run [rad].
        placement_error: Fixed displacement of the true sensor origin from
            the modelled one, in the modelled sensor frame [m], (3,). The
            estimator does not know it.
        placement_std: Standard deviation of an extra displacement drawn per
            axis, sensor and run [m].
        saturation: Measurement range: readings are clipped to
            ``[-saturation, saturation]`` per axis [m/s²] (``inf``: none).
        rate: Sampling rate [Hz], or ``None`` for the recording's rate; a
            different rate is sampled and held (see the module doc).
    """

    density: float = 0.0
    bandwidth: float = 50.0
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias_std: float = 0.0
    scale_error: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale_error_std: float = 0.0
    misalignment: tuple[float, float, float] = (0.0, 0.0, 0.0)
    misalignment_std: float = 0.0
    placement_error: tuple[float, float, float] = (0.0, 0.0, 0.0)
    placement_std: float = 0.0
    saturation: float = math.inf
    rate: float | None = None

    def __post_init__(self) -> None:
        for name in ("density", "bias_std", "scale_error_std", "misalignment_std", "placement_std"):
            object.__setattr__(self, name, _nonneg(getattr(self, name), name))
        bw = float(self.bandwidth)
        if not (math.isfinite(bw) and bw > 0.0):
            raise InputError(f"bandwidth must be a positive number of Hz, got {self.bandwidth!r}")
        object.__setattr__(self, "bandwidth", bw)
        for name in ("bias", "scale_error", "misalignment", "placement_error"):
            object.__setattr__(self, name, _vec3(getattr(self, name), name))
        sat = _nonneg(self.saturation, "saturation", allow_inf=True)
        if sat == 0.0:
            raise InputError("saturation must be positive (inf for none)")
        object.__setattr__(self, "saturation", sat)
        object.__setattr__(self, "rate", _check_rate(self.rate))

    @property
    def white_std(self) -> float:
        """Standard deviation of the white noise per sample and axis [m/s²]: density·sqrt(bandwidth)."""
        return self.density * math.sqrt(self.bandwidth)

    def per_run_var(self, along_sq: float, across_sq: float) -> float:
        """Variance of one axis' per-run error [m²/s⁴] for a specific force of given components.

        The per-run errors of :meth:`draw` as :meth:`apply` applies them
        (first order in the scale and misalignment), on the axis of a reading
        of the specific force ``f``: the bias ``b``, the scale error ``s f_i``
        and the misalignment ``-(w × f)_i``. With the random parts independent
        and the fixed parts averaged over the three axes::

            σ_b² + |b|²/3 + (σ_s² + |s|²/3) f_along² + (σ_w² + |w|²/3) f_across²

        (``f_along``: the component of ``f`` along the axis, ``f_across``: its
        magnitude across it; the misalignment's fixed part averaged over the
        direction of ``f_across`` too). The placement error is not included:
        it changes the specific force only by the small dynamic terms
        (:meth:`apply`). :meth:`per_run_var_mean` and :meth:`per_run_var_bound`
        are the two choices of ``f`` the estimators use.

        Args:
            along_sq: Squared component of the specific force along the axis [m²/s⁴].
            across_sq: Squared magnitude of its component across the axis [m²/s⁴].
        """
        return (
            self.bias_std**2
            + float(np.mean(np.square(self.bias)))
            + along_sq * (self.scale_error_std**2 + float(np.mean(np.square(self.scale_error))))
            + across_sq * (self.misalignment_std**2 + float(np.mean(np.square(self.misalignment))))
        )

    def per_run_var_mean(self) -> float:
        """:meth:`per_run_var` averaged over the directions of a specific force of magnitude ``g`` [m²/s⁴].

        ``f_along² = g²/3`` and ``f_across² = 2g²/3`` (``g``: standard
        gravity, about the specific force's magnitude of a slow motion): the
        expected per-axis variance of the reading error of a sensor in an
        unknown, varying orientation, what a filter adds to its white
        measurement noise.
        """
        g2 = STANDARD_GRAVITY**2
        return self.per_run_var(g2 / 3.0, 2.0 * g2 / 3.0)

    def per_run_var_bound(self) -> float:
        """An upper bound of :meth:`per_run_var` over the directions of a specific force of magnitude ``g`` [m²/s⁴].

        ``f_along² = f_across² = g²``: the scale term with the whole force
        along the axis and the misalignment term with it across (they cannot
        both hold, so the bound is not reached; above :meth:`per_run_var_mean`
        by ``2g²/3 (σ_s² + |s|²/3) + g²/3 (σ_w² + |w|²/3)``): the conservative
        level of the robust method's calibration prior, whatever the pose.
        """
        g2 = STANDARD_GRAVITY**2
        return self.per_run_var(g2, g2)

    def draw(self, rng: np.random.Generator) -> AccelerometerErrors:
        """Draw the per-run constant errors of one sensor.

        Args:
            rng: Seeded random generator.

        Returns:
            The sensor's bias, scale, misalignment and placement errors.
        """
        bias = np.array(self.bias) + self.bias_std * rng.standard_normal(3)
        scale = np.array(self.scale_error) + self.scale_error_std * rng.standard_normal(3)
        rotvec = np.array(self.misalignment) + self.misalignment_std * rng.standard_normal(3)
        placement = np.array(self.placement_error) + self.placement_std * rng.standard_normal(3)
        return AccelerometerErrors(bias=bias, scale=scale, rotation=exp_so3(rotvec), placement=placement)

    def apply(
        self, specific_force: npt.ArrayLike, errors: AccelerometerErrors, rng: np.random.Generator
    ) -> np.ndarray:
        """Corrupt exact specific forces into readings (misalignment, scale, bias, noise, clip).

        The placement error is not applied here: it changes the specific
        force itself and needs the motion (the simulator evaluates ``f`` at
        the displaced origin, :func:`armik_pin.sim.simulate.simulate_motion`).

        Args:
            specific_force: Exact specific force in the modelled sensor frame
                [m/s²], shape (N, 3) (NaN rows stay NaN).
            errors: The sensor's constant errors (:meth:`draw`).
            rng: Seeded random generator for the white noise.

        Returns:
            Readings along the true sensing axes [m/s²], shape (N, 3).
        """
        f = np.asarray(specific_force, dtype=float)
        if f.ndim != 2 or f.shape[1] != 3:
            raise InputError(f"specific force must have shape (N, 3) [m/s²], got {f.shape}")
        y = (f @ errors.rotation) * (1.0 + errors.scale) + errors.bias
        y = y + self.white_std * rng.standard_normal(f.shape)
        return np.clip(y, -self.saturation, self.saturation)


def remove_bias_scale(readings: npt.ArrayLike, bias: npt.ArrayLike, scale: npt.ArrayLike) -> np.ndarray:
    """Readings with a known per-axis bias and scale factor removed: ``(y − b) / (1 + s)``.

    The inverse of those two errors of :meth:`AccelerometerNoise.apply`
    (e.g. as estimated by :func:`armik_pin.calibrate`).

    Args:
        readings: Readings in the sensor frame [m/s²], shape (N, 3).
        bias: Bias per axis [m/s²], shape (3,).
        scale: Scale-factor error per axis [1], shape (3,), each above -1.

    Returns:
        The corrected readings [m/s²], shape (N, 3) (NaN rows stay NaN).
    """
    y = np.asarray(readings, dtype=float)
    return (y - np.asarray(bias, dtype=float)) / (1.0 + np.asarray(scale, dtype=float))


@dataclass(frozen=True)
class PoseNoise:
    """White noise of a hand-pose measurement (all SI).

    The measured pose is ``p + n_p`` and ``R · exp([n_r]×)`` (the rotation
    noise is a rotation vector in the hand frame, right-multiplied, so the
    orientation stays a rotation and its quaternion unit), with ``n_p`` and
    ``n_r`` independent Gaussian per sample and axis.

    Attributes:
        position_std: Standard deviation of each position coordinate [m].
        orientation_std: Standard deviation of each component of the
            rotation-vector noise [rad] (RMS rotation angle ``sqrt(3)`` times it).
        rate: Sampling rate [Hz], or ``None`` for the recording's rate; a
            different rate is sampled and held.
    """

    position_std: float = 0.0
    orientation_std: float = 0.0
    rate: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_std", _nonneg(self.position_std, "position_std"))
        object.__setattr__(self, "orientation_std", _nonneg(self.orientation_std, "orientation_std"))
        object.__setattr__(self, "rate", _check_rate(self.rate))

    def apply(
        self, position: npt.ArrayLike, rotation: npt.ArrayLike, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Noisy hand poses.

        Args:
            position: Exact hand positions in the base frame [m], shape (N, 3).
            rotation: Exact orientations base←hand, shape (N, 3, 3).
            rng: Seeded random generator.

        Returns:
            ``(position, rotation)`` with noise, same shapes.
        """
        p = np.asarray(position, dtype=float)
        r = np.asarray(rotation, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or r.shape != (p.shape[0], 3, 3):
            raise InputError(f"positions (N, 3) and rotations (N, 3, 3) expected, got {p.shape} and {r.shape}")
        dp = self.position_std * rng.standard_normal(p.shape)
        dr = self.orientation_std * rng.standard_normal(p.shape)
        return p + dp, r @ exp_so3(dr)


#: The paper's sensor, Analog Devices ADXL202E (Analog Devices, "ADXL202E:
#: Low-Cost ±2 g Dual-Axis Accelerometer with Duty Cycle Output", data
#: sheet Rev. A). White noise: density 200 µg/√Hz (typ.); the output filter
#: is the internal 32 kΩ with an external capacitor, f_−3dB = 1/(2π·32 kΩ·C),
#: here 50 Hz (C = 0.1 µF); the datasheet's rms noise is
#: density × sqrt(1.6 × BW) (its "2 mg resolution at 60 Hz" is
#: 200 µg × sqrt(96 Hz)), so the noise bandwidth is 1.6 × 50 Hz = 80 Hz and
#: σ ≈ 1.8 mg = 0.0175 m/s² per sample. Range ±2 g (saturation). The
#: datasheet's initial zero-g offset and sensitivity tolerances (min–max
#: ranges of the 0 g duty cycle and of the duty cycle per g) are far larger
#: than what is left after the static calibration every user performs; what
#: remains during a session is modelled, per sensor and run: the 0 g offset
#: drift with temperature (of the order of 2 mg/°C) over a few °C, bias
#: σ = 5 mg per axis; sensitivity drift and calibration error, scale σ =
#: 0.5 %; the package alignment error (±1°), σ = 0.5° per axis; and the
#: strap placement error on the arm, σ = 2 mm per axis. The ADXL202E has two
#: axes; the simulator gives the third the same model. Rate: the recording's.
ADXL202 = AccelerometerNoise(
    density=200e-6 * STANDARD_GRAVITY,
    bandwidth=1.6 * 50.0,
    bias_std=0.005 * STANDARD_GRAVITY,
    scale_error_std=0.005,
    misalignment_std=math.radians(0.5),
    placement_std=0.002,
    saturation=2.0 * STANDARD_GRAVITY,
)

#: The ADXL202E's white noise and range only (no calibration or placement errors).
ADXL202_WHITE = AccelerometerNoise(
    density=ADXL202.density, bandwidth=ADXL202.bandwidth, saturation=ADXL202.saturation
)

#: Exact accelerometer readings.
NOISELESS_ACC = AccelerometerNoise()

#: An optical motion-capture system tracking a hand marker cluster (e.g.
#: NDI Optotrak 3020: 0.1–0.15 mm RMS per marker; Vicon: 0.1–0.5 mm): 0.2 mm
#: per axis (0.35 mm RMS in 3-D) and 0.3° per axis (about 0.5° RMS) for the
#: orientation fitted to markers a few cm apart.
OPTICAL_TRACKER = PoseNoise(position_std=0.2e-3, orientation_std=math.radians(0.3))

#: A noisy hand tracker: 1 mm per axis (1.7 mm RMS in 3-D) and 0.5° per axis
#: (about 0.9° RMS), e.g. a hand marker cluster with soft-tissue artefact, a
#: consumer VR / inertial-optical tracker, or a low-cost camera setup. The
#: robustness benchmark's "1 mm / 0.5°" condition.
NOISY_TRACKER = PoseNoise(position_std=1e-3, orientation_std=math.radians(0.5))

#: A robot or haptic device holding the hand, pose from joint encoders:
#: 0.03 mm and 0.03° per axis (about 0.05 mm and 0.05° RMS).
ROBOT_ENCODERS = PoseNoise(position_std=0.03e-3, orientation_std=math.radians(0.03))

#: Exact hand poses.
NOISELESS_POSE = PoseNoise()

#: Accelerometer presets by CLI name.
ACCELEROMETER_NOISE = {"adxl202": ADXL202, "adxl202-white": ADXL202_WHITE, "none": NOISELESS_ACC}

#: Hand-pose presets by CLI name.
POSE_NOISE = {"encoders": ROBOT_ENCODERS, "optical": OPTICAL_TRACKER, "noisy-tracker": NOISY_TRACKER, "none": NOISELESS_POSE}


def _preset(spec, presets: dict, cls: type, name: str):
    if isinstance(spec, cls):
        return spec
    if isinstance(spec, str):
        key = spec.strip().lower()
        if key in presets:
            return presets[key]
        raise InputError(f"{name}={spec!r} is not a preset; valid names are {sorted(presets)} (or pass a {cls.__name__} instance)")
    raise InputError(
        f"{name} must be a {cls.__name__} or a preset name {sorted(presets)}, got {type(spec).__name__} {spec!r}"
    )


def as_accelerometer_noise(spec, name: str = "accel_noise") -> AccelerometerNoise:
    """An accelerometer error model from itself or a preset name of :data:`ACCELEROMETER_NOISE`.

    Args:
        spec: An :class:`AccelerometerNoise` or a name (``"adxl202"``, ...).
        name: The argument's name, for messages.

    Raises:
        InputError: Neither (the message lists the preset names).
    """
    return _preset(spec, ACCELEROMETER_NOISE, AccelerometerNoise, name)


def as_pose_noise(spec, name: str = "pose_noise") -> PoseNoise:
    """A hand-pose error model from itself or a preset name of :data:`POSE_NOISE`.

    Args:
        spec: A :class:`PoseNoise` or a name (``"encoders"``, ``"optical"``, ``"none"``).
        name: The argument's name, for messages.

    Raises:
        InputError: Neither (the message lists the preset names).
    """
    return _preset(spec, POSE_NOISE, PoseNoise, name)
