"""Argument conversion with the project's errors (never a bare numpy TypeError/ValueError).

Public functions convert user arguments with these helpers, so that a string
where a number belongs, or an object where an array belongs, is reported as
:class:`~armik_pin.exceptions.InputError` (or the caller's error class)
naming the argument.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable

import numpy as np

from .exceptions import InputError


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def as_float_array(value, name: str, error: Callable[[str], Exception] = InputError) -> np.ndarray:
    """``value`` as a float array.

    Args:
        value: Numbers (any array-like).
        name: The argument's name, for messages.
        error: Builds the exception from a message (default :class:`InputError`).

    Raises:
        Exception: ``error(message)`` when ``value`` does not hold numbers.
    """
    if isinstance(value, (str, bytes)):
        raise error(f"{name} must be numbers, got {type(value).__name__} {_short(value)}")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error(f"{name} must be numbers, got {type(value).__name__} {_short(value)}") from None


def as_number(value, name: str, error: Callable[[str], Exception] = InputError) -> float:
    """``value`` as a float; ``bool`` and strings are refused.

    Raises:
        Exception: ``error(message)`` when ``value`` is not a real number.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise error(f"{name} must be a number, got {type(value).__name__} {_short(value)}")
    return float(value)


def check_rate(rate: float) -> float:
    """A sampling rate [Hz]: a positive finite number (not a bool), else :class:`InputError`; as a float."""
    if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)):
        raise InputError(f"rate must be a positive sampling rate [Hz] (a number), got {type(rate).__name__} {rate!r}")
    rate = float(rate)
    if not (math.isfinite(rate) and rate > 0.0):
        raise InputError(f"rate must be a positive sampling rate [Hz], got {rate!r}")
    return rate
