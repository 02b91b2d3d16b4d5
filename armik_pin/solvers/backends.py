"""The elementary operations the solvers' kernels are written against: one backend per number type.

Each formula of the closed form (:mod:`armik_pin.solvers.closed_form`), of the
robust method's kernels (:mod:`armik_pin.solvers.robust`) and of the joint
Kalman filter (:mod:`armik_pin.solvers.filters.joint_kf`) is written once, on
components, against a backend ``xp``; the backend decides what a number is:

* :data:`SCALAR`: plain Python floats and :mod:`math` (the streaming Python
  paths); a choice is an ``if``.
* :data:`VECTOR`: numpy arrays of shape (N,) (the batch estimators); a choice
  is :func:`numpy.where`.
* :data:`CASADI`: CasADi ``SX`` scalars (the expression graphs the JIT
  compiles, :mod:`armik_pin.solvers.jit`); a choice is an ``if_else``
  expression (``c ? a : b``, exactly the chosen operand), nothing branches on
  a value in Python. ``vector`` is true, as for numpy.

Every backend has the same operations (:data:`OPERATIONS`), with the same
numbers: ``mod(x, p)`` is Python's float ``%`` for ``p > 0`` (the sign of the
divisor), and ``inv(x)`` is the reciprocal ``1 / x`` a kernel multiplies by —
in CasADi ``fmin(1 / x, DBL_MAX)``, which its simplifier does not fold into a
division (``a * (1 / x)`` would become ``a / x``, a different rounding), so
the compiled kernels and the Python ones agree to 1e-12 rad.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["CASADI", "DBL_MAX", "OPERATIONS", "SCALAR", "VECTOR", "Backend"]

#: Largest finite double: ``|x| <= DBL_MAX`` is false for NaN and ±inf.
DBL_MAX = 1.7976931348623157e308

#: The operations every backend has.
OPERATIONS = ("sqrt", "cos", "sin", "atan2", "exp", "abs", "floor", "maximum", "minimum", "clip", "mod", "inv",
              "where", "where3", "logic_or", "logic_and")  # fmt: skip


class Backend:
    """A named set of the elementary operations (:data:`OPERATIONS`) and whether its values are arrays.

    Args:
        name: What the numbers are ("floats", "numpy", "casadi").
        vector: Whether a choice must be written as ``where`` (no Python ``if`` on a value).
        **operations: One function per name of :data:`OPERATIONS`.
    """

    def __init__(self, name: str, vector: bool, **operations) -> None:
        if sorted(operations) != sorted(OPERATIONS):
            missing = sorted(set(OPERATIONS) - set(operations))
            extra = sorted(set(operations) - set(OPERATIONS))
            raise TypeError(f"backend {name!r}: missing {missing}, unknown {extra}")
        self.name = name
        self.vector = vector
        self.__dict__.update(operations)

    def __repr__(self) -> str:
        return f"Backend({self.name!r})"


def _casadi_mod(x, p):
    r = ca.fmod(x, p)  # C's fmod has the sign of the dividend
    return ca.if_else(r < 0, r + p, r)


SCALAR = Backend(
    "floats", False,
    sqrt=math.sqrt, cos=math.cos, sin=math.sin, atan2=math.atan2, exp=math.exp, abs=abs, floor=math.floor,
    maximum=lambda a, b: a if a > b else b, minimum=lambda a, b: a if a < b else b,
    clip=lambda x, lo, hi: lo if x < lo else (hi if x > hi else x), mod=lambda x, p: x % p, inv=lambda x: 1.0 / x,
    where=lambda c, a, b: a if c else b, where3=lambda c, a, b: a if c else b,
    logic_or=lambda a, b: a or b, logic_and=lambda a, b: a and b,
)  # fmt: skip

VECTOR = Backend(
    "numpy", True,
    sqrt=np.sqrt, cos=np.cos, sin=np.sin, atan2=np.arctan2, exp=np.exp, abs=np.abs, floor=np.floor,
    maximum=np.maximum, minimum=np.minimum, clip=lambda x, lo, hi: np.minimum(np.maximum(x, lo), hi),
    mod=np.mod, inv=lambda x: 1.0 / x,
    where=np.where, where3=lambda c, a, b: tuple(np.where(c, x, y) for x, y in zip(a, b)),
    logic_or=np.logical_or, logic_and=np.logical_and,
)  # fmt: skip

CASADI = Backend(
    "casadi", True,
    sqrt=ca.sqrt, cos=ca.cos, sin=ca.sin, atan2=ca.atan2, exp=ca.exp, abs=ca.fabs, floor=ca.floor,
    maximum=ca.fmax, minimum=ca.fmin, clip=lambda x, lo, hi: ca.fmin(ca.fmax(x, lo), hi),
    mod=_casadi_mod, inv=lambda x: ca.fmin(1.0 / x, DBL_MAX),
    where=ca.if_else, where3=lambda c, a, b: tuple(ca.if_else(c, x, y) for x, y in zip(a, b)),
    logic_or=ca.logic_or, logic_and=ca.logic_and,
)  # fmt: skip
