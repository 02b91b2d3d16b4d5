"""The elbow height from the two upper-arm accelerometers and its noise gain (one copy).

For a sensor on the shoulder-elbow line at distance ``r`` from a fixed
shoulder, the specific force along its axis (unit elbow → shoulder) is
``f = g (up·axis) + r |omega_perp|²`` exactly, and ``up·axis = -h / l_u``
with ``h`` the elbow height above the shoulder along ``arm.up``. Two sensors
cancel the centripetal term: ``G = (r_b f_a - r_a f_b) / (r_b - r_a) = -g h / l_u``,
so ``h = -l_u G / g`` (:func:`elbow_height`; per sample on plain floats
:func:`height_from_readings` with the coefficients of
:func:`height_coefficients`). Independent reading noise ``sigma`` on both
sensors gives ``sigma_G = k sigma`` with ``k = sqrt(r_a² + r_b²) / |r_b - r_a|``
(:func:`height_noise_gain`), so the height's standard deviation is
``(l_u / g) k sigma`` (:func:`height_std`). Heights in metres, specific
forces in m/s² in each sensor's frame.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import numpy.typing as npt

from ...exceptions import InputError, SensorGeometryError, SensorGeometryWarning
from .swivel import as_points

__all__ = [
    "NOISE_GAIN_WARNING",
    "SAME_DISTANCE",
    "elbow_height",
    "height_coefficients",
    "height_from_readings",
    "height_noise_gain",
    "height_std",
]

#: The warning threshold on :func:`height_noise_gain`.
NOISE_GAIN_WARNING = 5.0

#: The two sensors count as at the same distance below this [m].
SAME_DISTANCE = 1e-6


def height_noise_gain(arm) -> float:
    """Noise amplification of the elbow-height gravity term.

    With independent noise ``sigma`` on each sensor's axial reading, the
    gravity term ``G`` has noise ``k sigma``, ``k = sqrt(r_a² + r_b²) /
    |r_b - r_a|`` (exact propagation of the linear combination).

    Raises:
        SensorGeometryError: Both sensors at the same distance from the shoulder.
    """
    ra, rb = (float(s.distance) for s in arm.accelerometers)
    if abs(rb - ra) < SAME_DISTANCE:
        names = [s.name for s in arm.accelerometers]
        raise SensorGeometryError(
            f"accelerometers {names} are both {ra:.6f} m from the shoulder along the upper arm; the "
            f"centripetal term cannot be cancelled (place them at different distances)"
        )
    return math.hypot(ra, rb) / abs(rb - ra)


def height_coefficients(arm) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``(c_a, c_b)``: the height [m] is ``c_a · f_a + c_b · f_b`` (readings in the sensor frames [m/s²]).

    ``c_a = -l_u r_b axis_a / (g (r_b - r_a))``, ``c_b = l_u r_a axis_b / (g (r_b - r_a))``.

    Raises:
        SensorGeometryError: Both sensors at the same distance from the shoulder.

    Warns:
        SensorGeometryWarning: The placement amplifies noise more than
            :data:`NOISE_GAIN_WARNING` times.
    """
    gain = height_noise_gain(arm)
    if gain > NOISE_GAIN_WARNING:
        ra, rb = (float(s.distance) for s in arm.accelerometers)
        warnings.warn(
            SensorGeometryWarning(
                f"accelerometers at {ra:.4f} m and {rb:.4f} m from the shoulder amplify reading noise "
                f"{gain:.1f}x in the elbow height (more than {NOISE_GAIN_WARNING:g}x); move them apart"
            ),
            stacklevel=3,
        )
    sa, sb = arm.accelerometers
    ra, rb = float(sa.distance), float(sb.distance)
    k = float(arm.upper_arm_length) / (float(np.linalg.norm(arm.gravity)) * (rb - ra))
    ca = tuple(float(x) for x in -k * rb * np.asarray(sa.axis, dtype=float))
    cb = tuple(float(x) for x in k * ra * np.asarray(sb.axis, dtype=float))
    return ca, cb


def elbow_height(arm, acc_a: npt.ArrayLike, acc_b: npt.ArrayLike) -> np.ndarray:
    """Elbow height above the shoulder centre along ``arm.up`` from two accelerometers.

    Args:
        arm: The arm model.
        acc_a: Specific force of accelerometer A in its frame [m/s²], shape (N, 3).
        acc_b: Specific force of accelerometer B in its frame [m/s²], shape (N, 3).

    Returns:
        Heights [m], shape (N,) (negative: elbow below the shoulder; NaN where
        an input is NaN).

    Raises:
        SensorGeometryError: The sensors are at the same distance from the shoulder.

    Warns:
        SensorGeometryWarning: Their placement amplifies noise more than 5x
            (see :func:`height_noise_gain`).
    """
    fa = as_points(acc_a, "acc_a")
    fb = as_points(acc_b, "acc_b")
    if fa.shape != fb.shape:
        raise InputError(f"acc_a has shape {fa.shape}, acc_b {fb.shape}")
    ca, cb = height_coefficients(arm)
    return height_from_readings(ca, cb, fa.T, fb.T)


def height_from_readings(ca, cb, fa, fb):
    """Elbow height above the shoulder [m] from the two readings.

    ``ca``, ``cb``: :func:`height_coefficients`; ``fa``, ``fb``: the three
    components [m/s²] of each reading (floats, or arrays of samples).
    """
    return ca[0] * fa[0] + ca[1] * fa[1] + ca[2] * fa[2] + cb[0] * fb[0] + cb[1] * fb[1] + cb[2] * fb[2]


def height_std(arm, accel_std: float) -> float:
    """Standard deviation of the closed-form elbow height [m] for reading noise ``accel_std`` [m/s²] per axis.

    ``σ_h = (l_u / |g|) k σ_f`` with ``k`` the :func:`height_noise_gain`.

    Raises:
        SensorGeometryError: Both sensors at the same distance from the shoulder.
    """
    g = float(np.linalg.norm(arm.gravity))
    return float(arm.upper_arm_length) / g * height_noise_gain(arm) * float(accel_std)
