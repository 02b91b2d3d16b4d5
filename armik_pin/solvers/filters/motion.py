"""The filters' motion prior and time base.

**Motion prior** (:func:`motion_psd`): the white process that drives
the motion model gets the energy of a minimum-jerk movement (Flash &
Hogan, "The coordination of arm movements", J. Neurosci. 5, 1985: human
point-to-point arm movements minimise the integrated squared jerk). A
minimum-jerk movement of amplitude ``A`` in time ``T`` has
``∫ jerk² dt = 720 A²/T⁵`` and ``∫ acc² dt = (120/7) A²/T³``; spread over
its bandwidth ``~1/T`` that is a white-jerk density ``s = 720 A²/T⁵``
[rad²/s⁵] (white-acceleration density ``(120/7) A²/T³`` [rad²/s³] for the
constant-velocity model). Defaults ``A = 1 rad`` (≈ 57°), ``T = 1 s``: a
brisk reaching movement (shoulder and elbow travel 50–60° in about a
second in forward reaching). The filter's bandwidth then follows from the
ratio to the measurement noise: the steady-state filter of an ``n``-fold
integrator has Butterworth poles at ``ω_c = (s f_s / r)^(1/(2n))``, i.e.
each joint is smoothed as much as its own noise warrants (a few Hz for
the swivel-driven joints, much more for the elbow, which the hand pose
fixes).

:func:`white_jerk_matrices` gives the transition and process covariance of
the integrator chain (white jerk: angle, rate, acceleration; constant
velocity: angle, rate), :func:`prior_horizon` the time over which the prior
alone says nothing about the angle (a filter restarts after a gap that
long), :func:`check_dt` checks a streaming step's time step (a sampling rate:
:func:`armik_pin.checks.check_rate`).
"""

from __future__ import annotations

import math

import numpy as np

from ...exceptions import InputError
from .noise_model import MAX_VARIANCE

#: Motion models: name → number of states per joint.
MOTION_MODELS = {"constant_velocity": 2, "white_jerk": 3}

#: Amplitude [rad] and duration [s] of the minimum-jerk movement that sets
#: the default motion prior (see the module docstring).
MOVEMENT_AMPLITUDE = 1.0
MOVEMENT_DURATION = 1.0
#: Prior standard deviation of the initial joint velocity [rad/s] and
#: acceleration [rad/s²] (the filters start at rest with this uncertainty;
#: voluntary arm movements stay within a few rad/s and tens of rad/s²).
INITIAL_VELOCITY_STD = 2.0
INITIAL_ACCELERATION_STD = 20.0

def motion_psd(
    amplitude: float = MOVEMENT_AMPLITUDE, duration: float = MOVEMENT_DURATION, order: int = 3
) -> float:
    """White-noise density of the motion prior, from a minimum-jerk movement.

    Args:
        amplitude: Joint excursion of a typical movement [rad].
        duration: Its duration [s].
        order: 3 (white jerk, density in rad²/s⁵) or 2 (white acceleration,
            rad²/s³).

    Returns:
        ``720 A²/T⁵`` (order 3) or ``(120/7) A²/T³`` (order 2): the integrated
        squared jerk (acceleration) of the minimum-jerk movement.
    """
    a, t = float(amplitude), float(duration)
    if not (math.isfinite(a) and a > 0.0 and math.isfinite(t) and t > 0.0):
        raise InputError(f"amplitude [rad] and duration [s] must be positive, got {amplitude!r}, {duration!r}")
    if order == 3:
        return 720.0 * a * a / t**5
    if order == 2:
        return 120.0 / 7.0 * a * a / t**3
    raise InputError(f"order must be 2 or 3, got {order!r}")


def white_jerk_matrices(dt: float, order: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Transition and unit-density process covariance of an integrator chain.

    The state is the angle and its first ``order - 1`` derivatives; the last
    is driven by white noise of unit density. ``F_ij = t^(j-i) / (j-i)!``
    (``j ≥ i``) and ``Q1_ij = t^(2n-1-i-j) / ((n-1-i)! (n-1-j)! (2n-1-i-j))``.

    Args:
        dt: Time step [s].
        order: 3 (q, q̇, q̈ with white jerk) or 2 (q, q̇ with white acceleration).

    Returns:
        ``(F, Q1)``, each (order, order); the process covariance of a joint is
        ``s * Q1``.
    """
    if order not in (2, 3):
        raise InputError(f"order must be 2 or 3, got {order!r}")
    t, n = float(dt), order
    f = np.zeros((n, n))
    q1 = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            if j >= i:
                f[i, j] = t ** (j - i) / math.factorial(j - i)
            k = 2 * n - 1 - i - j
            q1[i, j] = t**k / (math.factorial(n - 1 - i) * math.factorial(n - 1 - j) * k)
    return f, q1


def prior_horizon(psd: float, order: int) -> float:
    """Time [s] over which the motion prior alone spreads the predicted angle to :data:`MAX_VARIANCE`.

    Over a gap ``Δ`` without an update the prior adds the angle variance
    ``s Q1_00(Δ)``: ``s Δ⁵/20`` (white jerk) or ``s Δ³/3`` (constant
    velocity); once it reaches :data:`MAX_VARIANCE` (a 1 rad std) the
    prediction says nothing about the angle, nor about the elbow branch it
    would hint at (defaults: 0.49 s, white jerk).

    Args:
        psd: The largest joint density of the prior.
        order: 3 (white jerk) or 2 (constant velocity).
    """
    k = 2 * order - 1
    c = math.factorial(order - 1) ** 2 * k  # Q1_00 = Δ^k / c
    return (c * MAX_VARIANCE / float(psd)) ** (1.0 / k)


def check_dt(dt, index: int) -> float:
    """A time step [s] given to a streaming ``step``: positive and finite, else :class:`InputError`.

    Args:
        dt: The time step since the previous sample [s].
        index: The sample's index since the estimator's last reset (for the message).

    Returns:
        ``dt`` as a float.
    """
    try:
        t = float(dt)
    except (TypeError, ValueError):
        t = math.nan
    if not (t > 0.0 and t < math.inf):
        raise InputError(
            f"sample {index} (counting from 0 since the last reset): dt must be a positive finite time step [s], "
            f"got {dt!r}; the estimator's state is unchanged"
        )
    return t


