"""Angles on the circle: wrapping and joint-limit representatives (one copy, every solver uses it).

All angles are in radians.

- :func:`wrap`: the representative of an angle in ``[centre - π, centre + π)``
  (floats, numpy arrays, or a backend's expressions).
- :func:`limit_representative`: the representative of a joint angle in its
  joint range and its distance outside the range (the closed form's discrete
  choices), written for a backend ``xp`` (plain floats, numpy arrays or
  CasADi expressions: see :mod:`armik_pin.solvers.closed_form.swivel`), with
  :func:`shift_into` and :func:`turn_distance_sq` beneath it.
- :func:`project_state`: a filter state (angle and its derivatives) projected
  onto a joint range (backend ``xp``: the joint Kalman filter's kernel).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TWO_PI", "limit_representative", "project_state", "shift_into", "turn_distance_sq", "wrap"]

#: A full turn [rad].
TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / TWO_PI
_PI = math.pi


def wrap(x, centre=0.0, xp=None):
    """Angle(s) ``x`` [rad] wrapped into ``[centre - π, centre + π)``.

    Args:
        x: Angle(s) [rad]: a float, an array-like, or an expression of backend ``xp``.
        centre: Centre(s) of the interval [rad].
        xp: ``None`` (floats and numpy), or a backend of
            :mod:`armik_pin.solvers.backends` (its ``mod`` is Python's float
            ``%``), e.g. ``CASADI`` in the joint Kalman filter's kernel.

    Returns:
        Plain floats stay floats (the streaming hot paths); anything else
        without ``xp`` gives a numpy array.
    """
    if xp is not None:
        return xp.mod(x - centre + _PI, TWO_PI) - _PI + centre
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


def project_state(xp, m, over, c, lo, hi, bounded):
    """Estimate projection of one joint onto its limits ``[lo, hi]`` (where ``bounded``).

    An angle outside (wrapped about the range's centre ``c``) is set to the
    limit and the velocity and acceleration components pointing further out
    to zero — the joint is at its stop (D. Simon and T. Chia, "Kalman
    filtering with state equality constraints", IEEE TAES 38(1), 2002: the
    constrained estimate nearest the unconstrained one).

    Args:
        xp: Backend (:mod:`armik_pin.solvers.backends`).
        m: The joint's state ``[angle [rad], velocity [rad/s], (acceleration [rad/s²])]``.
        over: The largest distance [rad] beyond a limit seen so far.
        c: Centre of the joint's range [rad] (the angle is wrapped about it).
        lo, hi: The joint's limits [rad].
        bounded: Whether the range is narrower than a full turn (else nothing is projected).

    Returns:
        ``(m, over, w)``: the projected state, the updated overshoot [rad] and
        the projected angle wrapped about ``c`` [rad].
    """
    w = wrap(m[0], c, xp)
    below = xp.where(bounded, w < lo, 0.0)
    above = xp.where(bounded, w > hi, 0.0)
    d = xp.where(below, lo - w, xp.where(above, w - hi, 0.0))
    over = xp.where(d > over, d, over)
    out = [xp.where(below, lo, xp.where(above, hi, m[0]))]
    for x in m[1:]:
        out.append(xp.where(below, xp.where(x < 0.0, 0.0, x), xp.where(above, xp.where(x > 0.0, 0.0, x), x)))
    return out, over, wrap(out[0], c, xp)
