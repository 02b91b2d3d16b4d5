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

__all__ = ["CLOSED", "CLOSED_IN", "CLOSED_INPUT", "CLOSED_OUT", "FRONT", "FRONT_IN", "FRONT_INPUT", "FRONT_OUT", "MEASURE",
           "MEASURE_IN", "MEASURE_INPUT", "MEASURE_OUT", "Slices", "size", "FRONT_ARG", "MEASURE_ARG", "CLOSED_ARG"]  # fmt: skip


def size(layout: dict[str, tuple[int, int]]) -> int:
    """Length of the flat vector of a layout."""
    return max(start + n for start, n in layout.values())


#: Inputs of the front function: name → (start, length): hand position [m] (base frame), hand
#: rotation base ← hand row-major, both specific forces [m/s²] (sensor frames), the previous
#: reference direction (base frame), whether there is one (1) or not (0), the reference elbow angle [rad].
FRONT_INPUT = {"position": (0, 3), "rotation": (3, 9), "acc_a": (12, 3), "acc_b": (15, 3), "x_ref": (18, 3),
               "has_x_ref": (21, 1), "elbow": (22, 1)}  # fmt: skip
FRONT_IN = size(FRONT_INPUT)

#: Outputs of the front function: wrist centre [m], shoulder-wrist direction ``n``, out of reach (1) or not (0), the reference
#: direction ``x_ref`` (base frame), the 18 components of ``u, n × u, (n·u) n`` of both sensors and each
#: sensor's ``S0 R(0) f`` [m/s²] (base frame).
FRONT = {"wrist": (0, 3), "n": (3, 3), "reach": (6, 1), "x_ref": (7, 3), "row": (10, 18), "z_a": (28, 3), "z_b": (31, 3)}

#: Inputs of the measure function: both sensors' ``S0 R(0) f`` [m/s²], the unit shoulder-wrist
#: direction and the 18 second derivatives of ``u, n × u, (n·u) n`` of both sensors (base frame) at
#: the measurement sample, and the local search's start [rad].
MEASURE_INPUT = {"z_a": (0, 3), "z_b": (3, 3), "n": (6, 3), "d2": (9, 18), "start": (27, 1)}
MEASURE_IN = size(MEASURE_INPUT)

#: Outputs of the measure function: the quadratic form's six
#: coefficients [m²/s⁴], the local minimum's swivel [rad], its residual [m²/s⁴] and half curvature.
MEASURE = {"wq": (0, 6), "psi": (6, 1), "res": (7, 1), "radius": (8, 1)}

#: Inputs of the closed function: wrist centre [m], elbow direction (base frame), hand rotation
#: base ← hand row-major, reference angles [rad], the singular tolerance.
CLOSED_INPUT = {"wrist": (0, 3), "direction": (3, 3), "rotation": (6, 9), "reference": (15, 7),
                "singular_tolerance": (22, 1)}  # fmt: skip
CLOSED_IN = size(CLOSED_INPUT)

#: Outputs of the closed function: the angles [rad]
#: and 1 where an Euler singularity leaves them to the Python kernels.
CLOSED = {"q": (0, 7), "singular": (7, 1)}


class Slices:
    """A layout's fields as attributes: a ``slice`` for a field of several values, an ``int`` for one."""

    def __init__(self, layout: dict[str, tuple[int, int]]) -> None:
        for name, (start, n) in layout.items():
            setattr(self, name, slice(start, start + n) if n > 1 else start)


FRONT_OUT = Slices(FRONT)
MEASURE_OUT = Slices(MEASURE)
CLOSED_OUT = Slices(CLOSED)
FRONT_ARG = Slices(FRONT_INPUT)
MEASURE_ARG = Slices(MEASURE_INPUT)
CLOSED_ARG = Slices(CLOSED_INPUT)
