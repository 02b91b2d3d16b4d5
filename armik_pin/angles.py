"""Angles on the circle: wrapping and joint-limit representatives (one copy, every solver uses it).

All angles are in radians.

- :func:`wrap`: the representative of an angle in ``[centre - π, centre + π)``
  (floats or numpy arrays).
- :func:`limit_representative`: the representative of a joint angle in its
  joint range and its distance outside the range (the closed form's discrete
  choices), written for a backend ``xp`` (plain floats, numpy arrays or
  CasADi expressions: see :mod:`armik_pin.solvers.closed_form.swivel`), with
  :func:`shift_into` and :func:`turn_distance_sq` beneath it.
- :func:`clip_to_limits`: a filter state (angle and its derivatives) projected
  onto a joint range.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

__all__ = ["TWO_PI", "clip_to_limits", "limit_representative", "shift_into", "turn_distance_sq", "wrap"]

#: A full turn [rad].
TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / TWO_PI
_PI = math.pi


def wrap(x: npt.ArrayLike | float, centre: npt.ArrayLike | float = 0.0):
    """Angle(s) ``x`` [rad] wrapped into ``[centre - π, centre + π)``.

    Plain floats stay floats (the streaming hot paths); anything else gives a
    numpy array.
    """
    if isinstance(x, float) and isinstance(centre, float):
        return (x - centre + _PI) % TWO_PI - _PI + centre
    x = np.asarray(x, dtype=float)
    return (x - centre + _PI) % TWO_PI - _PI + centre


def shift_into(xp, x, c0):
    """``x`` plus a multiple of 2π, in ``[c0, c0 + 2π)`` (to rounding) [rad] (backend ``xp``)."""
    return x - TWO_PI * xp.floor((x - c0) * _INV_TWO_PI)


def limit_representative(xp, x, lo, hi, wide, ref):
    """Representative of angle ``x`` in the joint range ``[lo, hi]`` and its limit violation [rad].

    For a range narrower than 2π: the representative nearest the range (the
    cut is the middle of the excluded arc, ``centre ± π``); for a wider one
    (``wide``): the representative nearest ``ref`` inside the range.

    Args:
        xp: Backend (``SCALAR``, ``VECTOR`` or ``CASADI``).
        x: Angle [rad].
        lo, hi: Joint range [rad] (floats).
        wide: Whether the range spans a full turn or more.
        ref: Reference angle [rad] (used for a wide range only).

    Returns:
        (representative [rad], distance outside ``[lo, hi]`` [rad], 0 inside).
    """
    mid = 0.5 * (lo + hi)
    if wide:
        r = shift_into(xp, x, ref - _PI)
        r = xp.where(r > hi, r - TWO_PI, r)
        r = xp.where(r < lo, r + TWO_PI, r)
    else:
        c0 = mid - _PI
        r = x - TWO_PI * xp.floor((x - c0) * _INV_TWO_PI)
    v = xp.abs(r - mid) - 0.5 * (hi - lo)
    return r, (v if v > 0.0 else 0.0) if not xp.vector else xp.maximum(v, 0.0)


def turn_distance_sq(xp, a, ref):
    """Squared angular distance [rad²] of ``a`` from ``ref`` (the nearer way round)."""
    d = shift_into(xp, a, ref - _PI) - ref
    return d * d


def clip_to_limits(state: list[float], lo: float, hi: float, wrapped: float) -> float:
    """Project a joint's filter state onto its range (in place); the overshoot [rad].

    Args:
        state: ``[angle, derivatives...]`` [rad, rad/s, ...]; changed in place
            where ``wrapped`` is outside ``[lo, hi]``: the angle is set to the
            bound and the derivatives that point further out are zeroed.
        lo, hi: Joint range [rad].
        wrapped: The state's angle wrapped to the range's turn [rad].

    Returns:
        How far ``wrapped`` was outside the range [rad] (0 inside, state unchanged).
    """
    if lo <= wrapped <= hi:
        return 0.0
    below = wrapped < lo
    state[0] = lo if below else hi
    for i in range(1, len(state)):
        if (state[i] < 0.0) if below else (state[i] > 0.0):
            state[i] = 0.0
    return lo - wrapped if below else wrapped - hi
