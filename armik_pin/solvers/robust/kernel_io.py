"""Input and output layouts of the compiled streaming kernels of method ``robust``, by name.

Each kernel of :mod:`armik_pin.solvers.robust.compiled` takes one flat input
vector and returns one flat output vector. Their layouts are defined here
once: ``name → (start, length)`` for :func:`~armik_pin.solvers.robust.compiled.front_function`
and its siblings, which pack their outputs by them, and as named slices
(:class:`Slices`) for the callers, which read them by name
(``o[FRONT_OUT.wrist]``). This module needs neither CasADi nor numpy, so the
streaming estimator reads outputs by name without loading CasADi before it
compiles.
"""

from __future__ import annotations

__all__ = ["CLOSED", "CLOSED_IN", "CLOSED_OUT", "FRONT", "FRONT_IN", "FRONT_OUT", "MEASURE", "MEASURE_IN", "MEASURE_OUT",
           "Slices", "size"]  # fmt: skip

#: Outputs of the front function: name → (start, length). Inputs: hand position [m] (3), hand
#: rotation base ← hand row-major (9), both specific forces [m/s²] (3 + 3, sensor frames), the
#: previous reference direction (3, base frame), whether there is one (1), the reference elbow angle [rad] (1).
#: Outputs: wrist centre [m], shoulder-wrist direction ``n``, out of reach (1) or not (0), the reference
#: direction ``x_ref`` (base frame), the 18 components of ``u, n × u, (n·u) n`` of both sensors and each
#: sensor's ``S0 R(0) f`` [m/s²] (base frame).
FRONT = {"wrist": (0, 3), "n": (3, 3), "reach": (6, 1), "x_ref": (7, 3), "row": (10, 18), "z_a": (28, 3), "z_b": (31, 3)}
FRONT_IN = 23

#: Outputs of the measure function. Inputs: both sensors' ``S0 R(0) f`` [m/s²] (6), the unit
#: shoulder-wrist direction (3) and the 18 second derivatives of ``u, n × u, (n·u) n`` (base frame)
#: at the measurement sample, and the local search's start [rad] (1). Outputs: the quadratic form's six
#: coefficients [m²/s⁴], the local minimum's swivel [rad], its residual [m²/s⁴] and half curvature.
MEASURE = {"wq": (0, 6), "psi": (6, 1), "res": (7, 1), "radius": (8, 1)}
MEASURE_IN = 28

#: Outputs of the closed function. Inputs: wrist centre [m] (3), elbow direction (3, base frame),
#: hand rotation (9), reference angles [rad] (7), singular tolerance (1). Outputs: the angles [rad]
#: and 1 where an Euler singularity leaves them to the Python kernels.
CLOSED = {"q": (0, 7), "singular": (7, 1)}
CLOSED_IN = 23


def size(layout: dict[str, tuple[int, int]]) -> int:
    """Length of the flat vector of a layout."""
    return max(start + n for start, n in layout.values())


class Slices:
    """A layout's fields as attributes: a ``slice`` for a field of several values, an ``int`` for one."""

    def __init__(self, layout: dict[str, tuple[int, int]]) -> None:
        for name, (start, n) in layout.items():
            setattr(self, name, slice(start, start + n) if n > 1 else start)


FRONT_OUT = Slices(FRONT)
MEASURE_OUT = Slices(MEASURE)
CLOSED_OUT = Slices(CLOSED)
