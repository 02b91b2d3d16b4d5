"""The hinted closed form compiled to machine code (the filters' hot path).

:meth:`AnalyticEstimator.step(..., hint=...) <armik_pin.solvers.closed_form.streaming.AnalyticEstimator.step>`
solves one sample as a first sample with that hint: both elbow candidates,
each with both elbow bends, the full angle set of each, the choice by limit
violation then by distance to the hint. In plain Python that is 26–39 µs a
sample — the larger part of a ``kalman`` step. This module runs the very
same kernels of :mod:`armik_pin.solvers.closed_form.bend`,
:mod:`armik_pin.solvers.closed_form.sample` and
:mod:`armik_pin.solvers.closed_form.swivel` on a third backend, :data:`CASADI`, whose
values are CasADi ``SX`` expressions: the kernels then build one expression
graph of the whole hinted solve (all four bend solutions and the choices as
``if_else``), which CasADi's JIT compiles through the system C compiler
(:mod:`armik_pin.solvers.jit`). There is no second copy of the formulas;
the tests check the compiled result against the Python one sample by sample.

What the graph cannot express in closed form is left to the Python kernels,
which are then run instead (the output ``fallback`` says so): a held swivel
(half vertical range of the circle below ``swivel_tolerance``: the swivel
comes from the hint's elbow side) and an Euler singularity in any of the
four solutions (the free angle is set from the hint). Both are rare away
from a straight arm.

The solve is exact in the sense of the Python kernels: the same operations
in the same order on IEEE doubles (no fast-math), so the angles agree to
rounding (the tests find them equal to 1e-12 rad). A choice between two
solutions whose limit violations or distances differ by rounding only
could differ; the tests count none over 11,000 samples (11 arms).
"""

from __future__ import annotations

import math
import struct
import weakref

import casadi as ca
import numpy as np

from ...exceptions import SolverError
from ..jit import compile_function
from .bend import elbow_violation, solve_bend
from .branch import TIE_TOLERANCE, continuity_choice, predicted_elbow, prefer_second, reference_extrapolation
from .flags import FLAG_HEIGHT, FLAG_REACH, FLAG_ROTATION, STATUS_OF_FLAGS
from .sample import Sample, sample_circle
from .swivel import Geometry

#: Layout of the kernel's output vector: name → (start, length).
OUTPUT = {
    "q": (0, 7),
    "branch": (7, 1),
    "psi0": (8, 1),
    "fallback": (9, 1),
    "reach": (10, 1),
    "clamped": (11, 1),
    "e0": (12, 3),
    "e1": (15, 3),
    "m": (18, 3),
    "n": (21, 3),
    "d": (24, 1),
    "c": (25, 3),
    "rho": (28, 1),
    "x": (29, 1),
    "c4": (30, 1),
    "s4": (31, 1),
    "nu": (32, 1),
    "hr": (33, 1),
    "xu": (34, 3),
    "yu": (37, 3),
    "wrist": (40, 3),
    "rotation": (43, 1),
}
N_OUT = 44

# The output slots by name (an index for one value, a slice for several), read by HintedKernel.sample.
(_Q, _BRANCH, _PSI0, _FALLBACK, _REACH, _CLAMPED, _E0, _E1, _M, _N, _D, _C, _RHO, _X, _C4, _S4, _NU, _HR, _XU, _YU,
 _WRIST, _ROTATION) = (slice(a, a + n) if n > 1 else a for a, n in OUTPUT.values())  # fmt: skip

#: Layout of the input vector: hand position [m] (3) and rotation (9,
#: row-major) in the base frame, elbow height above the shoulder [m],
#: singular tolerance, swivel tolerance [m]; the reference of the discrete
#: choices: the last three estimates or the hint [rad] (3 × 7, newest first)
#: and the order of their extrapolation
#: (:func:`~armik_pin.solvers.closed_form.branch.reference_extrapolation`);
#: then the candidate choice: 1 for a hinted (or first) sample, 0 for a
#: continuing one, the predicted elbow [m] (3), the previous elbow [m] (3)
#: and the threshold [m] of :func:`~armik_pin.solvers.closed_form.branch.continuity_choice`.
N_IN = 45


class _Casadi:
    """Backend of CasADi ``SX`` scalars (builds the expression graph).

    Like the numpy backend (``vector = True``): choices are ``if_else``
    expressions, nothing branches on a value in Python. CasADi's SX
    ``if_else`` evaluates as ``c ? a : b``, exactly the chosen operand.
    """

    vector = True
    sqrt = staticmethod(ca.sqrt)
    cos = staticmethod(ca.cos)
    sin = staticmethod(ca.sin)
    atan2 = staticmethod(ca.atan2)
    abs = staticmethod(ca.fabs)
    maximum = staticmethod(ca.fmax)
    minimum = staticmethod(ca.fmin)
    floor = staticmethod(ca.floor)
    logic_or = staticmethod(ca.logic_or)
    logic_and = staticmethod(ca.logic_and)

    @staticmethod
    def where(c, a, b):
        return ca.if_else(c, a, b)

    @staticmethod
    def where3(c, a, b):
        return tuple(ca.if_else(c, x, y) for x, y in zip(a, b))

    @staticmethod
    def clip(x, lo, hi):
        return ca.fmin(ca.fmax(x, lo), hi)

    @staticmethod
    def mod(x, p):
        """``x mod p`` as Python's float ``%`` for ``p > 0`` (C ``fmod``, then into ``[0, p)``)."""
        r = ca.fmod(x, p)
        return ca.if_else(r < 0, r + p, r)


#: The CasADi backend of the kernels.
CASADI = _Casadi()


def best_bend(G: Geometry, n, m, c4, s4m, rot, ref, sing_tol):
    """:func:`armik_pin.solvers.closed_form.bend.solve_best_bend` (with distances) as an expression.

    Returns:
        (q (7), violation, distance, singular, missed rotation [rad] of the
        chosen bend): ``singular`` is true when either bend's shoulder or
        distal group is singular.
    """
    xp = CASADI
    vp = elbow_violation(xp, G, c4, s4m, 1.0, ref[3])
    vm = elbow_violation(xp, G, c4, s4m, -1.0, ref[3])
    a = solve_bend(xp, G, n, m, c4, s4m, 1.0, rot, ref, sing_tol)
    b = solve_bend(xp, G, n, m, c4, s4m, -1.0, rot, ref, sing_tol)
    # clear q4 preference: the bend with the smaller elbow violation; else the
    # better full solution (violation, then distance on a tie)
    clear = ca.fabs(vp - vm) > TIE_TOLERANCE
    better_b, _ = prefer_second(xp, a.violation, a.distance, b.violation, b.distance)
    take_b = ca.if_else(clear, vm < vp, better_b)
    q = [ca.if_else(take_b, y, x) for x, y in zip(a.q, b.q)]
    singular = ca.logic_or(ca.logic_or(a.shoulder_singular, a.distal_singular),
                           ca.logic_or(b.shoulder_singular, b.distal_singular))  # fmt: skip
    pick = lambda x, y: ca.if_else(take_b, y, x)  # noqa: E731
    return q, pick(a.violation, b.violation), pick(a.distance, b.distance), singular, pick(a.missed, b.missed)


def hinted_function(G: Geometry) -> ca.Function:
    """The hinted solve of one sample as a CasADi ``SX`` function (see the module docstring).

    Input ``x`` (:data:`N_IN`), output ``y`` (:data:`N_OUT`, layout :data:`OUTPUT`).
    """
    x = ca.SX.sym("x", N_IN)
    xs = [x[i] for i in range(N_IN)]
    p, rot, h, sing_tol, swivel_tol = xs[0:3], tuple(xs[3:12]), xs[12], xs[13], xs[14]
    a, b, c, order = tuple(xs[15:22]), tuple(xs[22:29]), tuple(xs[29:36]), xs[36]
    hinted, pred, prev, threshold = xs[37], xs[38:41], xs[41:44], xs[44]
    ref = reference_extrapolation(CASADI, a, b, c, order)
    wrist, circ, _, _, m0, m1, clamped, psi0 = sample_circle(CASADI, G, p, rot, h)
    cx, cy, cz = circ["c"]
    rho, n = circ["rho"], circ["n"]
    e0 = (cx + rho * m0[0], cy + rho * m0[1], cz + rho * m0[2])
    e1 = (cx + rho * m1[0], cy + rho * m1[1], cz + rho * m1[2])
    qa, va, da, sing_a, miss_a = best_bend(G, n, m0, circ["c4"], circ["s4"], rot, ref, sing_tol)
    qb, vb, db, sing_b, miss_b = best_bend(G, n, m1, circ["c4"], circ["s4"], rot, ref, sing_tol)
    # the candidate choice of sample.finish_sample: with a hint (or a first sample), the
    # better full solution; continuing, the candidate continuing the elbow's motion
    better_b, _ = prefer_second(CASADI, va, da, vb, db)
    branch = ca.if_else(hinted, better_b, continuity_choice(CASADI, e0, e1, pred, prev, threshold))
    q = [ca.if_else(branch, b, a) for a, b in zip(qa, qb)]
    m = [ca.if_else(branch, b, a) for a, b in zip(m0, m1)]
    fallback = ca.logic_or(circ["hr"] < swivel_tol, ca.logic_or(sing_a, sing_b))
    parts = {
        "q": q, "branch": [branch], "psi0": [psi0], "fallback": [fallback], "reach": [circ["reach"]],
        "clamped": [clamped], "e0": e0, "e1": e1, "m": m, "n": n, "d": [circ["d"]], "c": circ["c"],
        "rho": [rho], "x": [circ["x"]], "c4": [circ["c4"]], "s4": [circ["s4"]], "nu": [circ["nu"]],
        "hr": [circ["hr"]], "xu": circ["xu"], "yu": circ["yu"], "wrist": wrist,
        "rotation": [ca.if_else(branch, miss_b, miss_a) > 0.0],
    }  # fmt: skip
    y = [None] * N_OUT
    for name, (start, size) in OUTPUT.items():
        vals = parts[name]
        if len(vals) != size:
            raise SolverError(f"hinted kernel output {name!r} has {len(vals)} values, expected {size}")
        y[start : start + size] = vals
    return ca.Function("armik_hinted_closed_form", [x], [ca.vertcat(*y)], ["x"], ["y"])


_FUNCTIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

#: The candidate-choice inputs of a hinted (or first) sample.
_HINTED = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0)


def compiled_function(G: Geometry, jit: bool | None = None) -> tuple[ca.Function, bool]:
    """:func:`hinted_function` of ``G`` through :func:`armik_pin.solvers.jit.compile_function`.

    Built once per geometry and JIT choice (about 0.5 s to compile) and shared
    by every estimator of that arm; each :class:`HintedKernel` has its own
    buffers, so estimators in different threads do not share memory.
    """
    per = _FUNCTIONS.setdefault(G, {})
    key = None if jit is None else bool(jit)
    out = per.get(key)
    if out is None:
        out = per[key] = compile_function(hinted_function(G), jit, "the hinted closed form")
    return out


class HintedKernel:
    """The compiled hinted solve of one arm, with its own zero-copy buffers.

    Args:
        G: The arm's closed-form constants (:func:`armik_pin.solvers.closed_form.swivel.geometry`).
        jit: See :func:`armik_pin.solvers.jit.compile_function`.

    Attributes:
        compiled: Whether the function runs as machine code.
        inputs: Input vector (:data:`N_IN`), written by :meth:`solve`.
        outputs: Output vector (:data:`N_OUT`).
    """

    def __init__(self, G: Geometry, jit: bool | None = None) -> None:
        self.function, self.compiled = compiled_function(G, jit)
        self.inputs = np.zeros(N_IN)
        self.outputs = np.zeros(N_OUT)
        self._buf, self._trigger = self.function.buffer()
        self._buf.set_arg(0, memoryview(self.inputs))
        self._buf.set_res(0, memoryview(self.outputs))
        self._pack = struct.Struct(f"{N_IN}d").pack_into
        self._unpack = struct.Struct(f"{N_OUT}d").unpack_from

    def solve(self, p, rot, h: float, history, sing_tol: float, swivel_tol: float, choice=_HINTED) -> tuple:
        """Evaluate one sample; the output vector as a tuple (layout :data:`OUTPUT`).

        Args:
            p: Hand position in the base frame [m] (3 floats).
            rot: Hand rotation base ← hand, row-major (9 floats).
            h: Elbow height above the shoulder along ``up`` [m].
            history: The reference's ``(a, b, c, order)``
                (:func:`~armik_pin.solvers.closed_form.branch.sequence_history`;
                a hint is ``(hint, hint, hint, 0)``).
            sing_tol: Singular tolerance (sine).
            swivel_tol: Swivel tolerance [m].
            choice: The candidate choice (see :data:`N_IN`): 8 floats (hinted
                flag, predicted elbow, previous elbow, threshold).

        Raises:
            SolverError: The evaluation failed (CasADi's return code kept).
        """
        a, b, c, order = history
        self._pack(self.inputs, 0, *p, *rot, h, sing_tol, swivel_tol, *a, *b, *c, order, *choice)
        self._trigger()
        o = self._unpack(self.outputs)
        # The generated straight-line code has nothing that can fail; the return code
        # (a swig call, 1.5 µs) is read only when an output is not finite.
        if not math.isfinite(sum(o)) and self._buf.ret() != 0:
            raise SolverError("evaluation of the hinted closed form failed", solver="casadi",
                              backend_message=f"{self.function.name()} returned {self._buf.ret()}")  # fmt: skip
        return o

    def sample(self, p, rot, h: float, history, opts, prev_e=None, hist=(), k: int = 0) -> Sample | None:
        """One sample as a :class:`~armik_pin.solvers.closed_form.sample.Sample` (``acc`` not set).

        Args:
            p, rot, h, history: As in :meth:`solve`.
            opts: The estimator's :class:`~armik_pin.solvers.closed_form.sample.ClosedFormOptions`.
            prev_e: The previous elbow [m] of a continuing sample (``None``:
                a hinted or first sample, the candidate by its full solution).
            hist, k: The chosen elbows ``(index, elbow)`` of the last samples
                and this sample's index (see
                :func:`~armik_pin.solvers.closed_form.branch.predicted_elbow`).

        Returns:
            ``None`` where the kernel leaves the sample to the Python kernels
            (a held swivel, a singular group: output ``fallback``).
        """
        if prev_e is None:
            choice = _HINTED
        else:
            pred, threshold = predicted_elbow(prev_e, hist, k)
            choice = (0.0, *pred, *prev_e, threshold)
        o = self.solve(p, rot, h, history, opts.singular_tolerance, opts.swivel_tolerance, choice)
        if o[_FALLBACK]:
            return None
        out = _KernelSample()
        out.q = o[_Q]
        branch = 1 if o[_BRANCH] else 0
        flags = (FLAG_REACH if o[_REACH] else 0) | (FLAG_HEIGHT if o[_CLAMPED] else 0) | (FLAG_ROTATION if o[_ROTATION] else 0)
        out.flags = flags
        out.status = STATUS_OF_FLAGS[flags]
        out.m = o[_M]
        e0, e1 = o[_E0], o[_E1]
        out.elbow = e1 if branch else e0
        out.cands = (e0, e1)
        out.branch = branch
        out.swivel = -o[_PSI0] if branch else o[_PSI0]
        out.height = h
        out.wrist = o[_WRIST]
        out.outputs = o
        return out


class _KernelSample(Sample):
    """A :class:`~armik_pin.solvers.closed_form.sample.Sample` from the kernel's outputs; its circle built when read."""

    __slots__ = ("outputs", "_circ")

    @property
    def circ(self) -> dict:
        """The swivel circle (``circle_kernel``'s dict, plain floats)."""
        try:
            return self._circ
        except AttributeError:
            o = self.outputs
            self._circ = {
                "n": o[_N], "d": o[_D], "c": o[_C], "rho": o[_RHO], "x": o[_X], "c4": o[_C4], "s4": o[_S4],
                "nu": o[_NU], "hr": o[_HR], "xu": o[_XU], "yu": o[_YU], "reach": bool(o[_REACH]),
            }  # fmt: skip
            return self._circ
