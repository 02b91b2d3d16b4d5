"""The motion prior of the filters and their time base.

- :func:`check_rate`, :func:`check_dt`: a sampling rate [Hz] and a streaming
  step's time step [s], checked (:class:`~armik_pin.exceptions.InputError`
  naming the sample).
"""

from __future__ import annotations

import math

import numpy as np

from ...exceptions import InputError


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


def check_rate(rate: float) -> float:
    """A sampling rate [Hz]: a positive finite number, else :class:`InputError`; as a float."""
    if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)):
        raise InputError(f"rate must be a positive sampling rate [Hz] (a number), got {type(rate).__name__} {rate!r}")
    rate = float(rate)
    if not (math.isfinite(rate) and rate > 0.0):
        raise InputError(f"rate must be a positive sampling rate [Hz], got {rate!r}")
    return rate
