"""The closed form's compiled kernels at work: the streaming step's buffers and the batch's loop over samples.

- :class:`StepKernel`: one estimator's zero-copy buffers around the compiled
  :func:`~armik_pin.solvers.closed_form.hinted.step_function` (hinted and
  first samples) and :func:`~armik_pin.solvers.closed_form.hinted.continuing_function`
  (continuing samples), reading and writing the state vector
  (:mod:`~armik_pin.solvers.closed_form.state`) by turns; the sample's
  intermediates are built only when read (:class:`_KernelSample`).
- :func:`continuing_library`: the continuing kernel's CasADi-generated C,
  with a small C loop around it that runs the kernel over the rows of an
  input matrix and stops at the first sample the kernel leaves to Python
  (``fallback``), compiled once per arm's constants into one shared library
  (:func:`armik_pin.solvers.jit.compile_library`); :meth:`ContinuingLibrary.run`
  is the batch's loop (:mod:`~armik_pin.solvers.closed_form.batch`), the
  same kernel the streaming step runs.

Base frame, metres, radians.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import struct
import warnings
import weakref

import casadi as ca
import numpy as np

from ...exceptions import SolverError
from ..jit import compile_library, have_compiler, remove_library
from .flags import FLAG_REACH
from .hinted import INPUT, N_OUT, NX, OUTPUT, compiled_function, continuing_function
from .sample import Sample
from .state import NS
from .swivel import Geometry

__all__ = ["ContinuingLibrary", "StepKernel", "continuing_library"]


def _slots(layout):
    """The slots of a layout by name: an index for one value, a slice for several."""
    return {k: (slice(a, a + n) if n > 1 else a) for k, (a, n) in layout.items()}


_O = _slots(OUTPUT)

#: The C loop around the continuing kernel (filled in by :class:`ContinuingLibrary`).
_DRIVER = """
#include <string.h>

/* The kernel on rows i = 0 .. n-1 of x (n x NX, row-major), results into the rows of y (n x NY);
   the state s moves on from row to row. Returns the first row the kernel leaves to Python
   (its output "fallback" set: s is the state before it), n after the last row, -1 on an error. */
CASADI_SYMBOL_EXPORT casadi_int armik_cf_run(const casadi_real* x, casadi_real* y, casadi_real* s, casadi_int n) {{
  casadi_real s2[{ns}], w[{sz_w}];
  casadi_int iw[{sz_iw}];
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int i;
  for (i = 0; i < n; ++i) {{
    arg[0] = s;
    arg[1] = x + i * {nx};
    res[0] = s2;
    res[1] = y + i * {ny};
    if ({name}(arg, res, iw, w, 0)) return -1;
    if (res[1][{fallback}] != 0.0) return i;
    memcpy(s, s2, sizeof(s2));
  }}
  return n;
}}
"""


class ContinuingLibrary:
    """:func:`~armik_pin.solvers.closed_form.hinted.continuing_function` of one arm compiled with its C loop.

    Args:
        G: The arm's closed-form constants.

    Attributes:
        function: The kernel as a CasADi function (loaded from the library; the streaming step's).

    Raises:
        SolverError: The compilation failed.
    """

    def __init__(self, G: Geometry) -> None:
        fun = continuing_function(G)
        cg = ca.CodeGenerator("armik_closed_form_loop.c", {"with_header": False})
        cg.add(fun)
        driver = _DRIVER.format(ns=NS, nx=NX, ny=N_OUT, fallback=OUTPUT["fallback"][0], name=fun.name(),
                                sz_w=max(fun.sz_w(), 1), sz_iw=max(fun.sz_iw(), 1), sz_arg=max(fun.sz_arg(), 2),
                                sz_res=max(fun.sz_res(), 2))  # fmt: skip
        source = cg.dump() + driver
        key = hashlib.sha256(source.encode()).hexdigest()
        cached = _BY_SOURCE.get(key)
        if cached is not None:
            self.function, self._lib = cached
        else:
            path = compile_library(source, "the closed form's loop over samples")
            try:
                self._lib = ctypes.CDLL(path)
                self.function = ca.external(fun.name(), path)
            except (OSError, RuntimeError) as exc:
                raise SolverError("loading the closed form's loop over samples failed", solver="casadi",
                                  backend_message=str(exc)) from None  # fmt: skip
            finally:
                remove_library(path)
            _BY_SOURCE[key] = (self.function, self._lib)
        run = self._lib.armik_cf_run
        run.restype = ctypes.c_longlong
        run.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_longlong]
        self._run = run

    def run(self, x: np.ndarray, y: np.ndarray, s: np.ndarray, start: int, stop: int) -> int:
        """Run the kernel on rows ``start`` … ``stop - 1`` of ``x`` into ``y``, the state ``s`` moving on (in place).

        Args:
            x: Inputs, C-contiguous float64 ``(rows, NX)`` (:data:`~armik_pin.solvers.closed_form.hinted.INPUT`).
            y: Outputs, C-contiguous float64 ``(rows, N_OUT)`` (:data:`~armik_pin.solvers.closed_form.hinted.OUTPUT`).
            s: The state vector (:data:`~armik_pin.solvers.closed_form.state.NS`), before row ``start``.

        Returns:
            The first row at or after ``start`` left to Python (``s`` is then
            the state before it), or ``stop``.

        Raises:
            SolverError: The kernel failed.
        """
        if not (x.flags.c_contiguous and y.flags.c_contiguous and x.shape[1] == NX and y.shape[1] == N_OUT
                and x.dtype == np.float64 and y.dtype == np.float64 and s.shape == (NS,) and stop <= x.shape[0]
                and stop <= y.shape[0]):  # fmt: skip
            raise SolverError("the closed form's loop needs C-contiguous float64 buffers of the kernel's layout")
        k = self._run(x.ctypes.data + 8 * NX * start, y.ctypes.data + 8 * N_OUT * start, s.ctypes.data, stop - start)
        if k < 0:
            raise SolverError("evaluation of the closed form's loop over samples failed", solver="casadi")
        return start + int(k)


#: Loaded libraries by their source's hash (arms with the same constants share one).
_BY_SOURCE: dict = {}
_BY_GEOMETRY: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def continuing_library(G: Geometry, jit: bool | None = None) -> ContinuingLibrary | None:
    """The arm's :class:`ContinuingLibrary`, built once per geometry (about 1 s; arms with the same constants share it).

    Args:
        G: The arm's closed-form constants.
        jit: ``True``: compile or raise; ``None``: compile when a C compiler is
            on the ``PATH``, ``None`` (with a ``RuntimeWarning``) when the
            compilation fails; ``False``: ``None``.

    Raises:
        SolverError: ``jit=True`` and the compilation failed.
    """
    if jit is False or (jit is None and not have_compiler()):
        return None
    lib = _BY_GEOMETRY.get(G)
    if lib is None:
        try:
            lib = ContinuingLibrary(G)
        except SolverError as exc:
            if jit:
                raise
            warnings.warn(f"{exc}; the closed form runs without its compiled loop (slower)", RuntimeWarning, stacklevel=2)
            lib = False
        _BY_GEOMETRY[G] = lib
    return lib or None


def has_library(G: Geometry) -> bool:
    """Whether the arm's :class:`ContinuingLibrary` is built already."""
    return bool(_BY_GEOMETRY.get(G))


class StepKernel:
    """The compiled step of one arm, with its own zero-copy buffers.

    The state lives in two vectors the kernel reads and writes by turns
    (:attr:`state` is the current one), so a step copies nothing but its
    inputs in and its results out.

    Args:
        G: The arm's closed-form constants (:func:`armik_pin.solvers.closed_form.swivel.geometry`).
        jit: See :func:`armik_pin.solvers.jit.compile_function`.

    Attributes:
        compiled: Whether the function runs as machine code.
        loop: Whether continuing samples run the lean kernel (:func:`continuing_library`:
            when the arm's library is built already, or after :meth:`use_loop`),
            else the step kernel.
        inputs: Input vector (:data:`INPUT`), written by the estimator.
        outputs: Output vector of the last step (:data:`OUTPUT`).
        state: The current state vector (after the last step).
        previous: The state vector before the last step.
    """

    def __init__(self, G: Geometry, jit: bool | None = None) -> None:
        self.function, self.compiled = compiled_function(G, jit)
        self._G = G
        self.inputs = np.zeros(NX)
        self.outputs = np.zeros(N_OUT)
        self._states = (np.zeros(NS), np.zeros(NS))
        self._step = self._buffers(self.function)
        self._continuing = self._step
        self.loop = False
        if self.compiled and has_library(G):
            self.use_loop(continuing_library(G))
        self._turn = 0
        self.state = self._states[0]
        self.previous = self._states[1]
        self.pose = self.inputs[0:16].reshape(4, 4)  # a view: a pinocchio.SE3's homogeneous matrix goes in as is
        self.fa = self.inputs[INPUT["fa"][0] : INPUT["fa"][0] + 3]  # views of the specific forces
        self.fb = self.inputs[INPUT["fb"][0] : INPUT["fb"][0] + 3]
        self._head = struct.Struct("12d").unpack_from

    def _buffers(self, fun: ca.Function) -> list:
        """Two zero-copy buffers of ``fun``: state 0 → 1 and state 1 → 0 (the inputs and outputs shared)."""
        calls = []
        for i in (0, 1):
            buf, trigger = fun.buffer()
            buf.set_arg(0, memoryview(self._states[i]))
            buf.set_arg(1, memoryview(self.inputs))
            buf.set_res(0, memoryview(self._states[1 - i]))
            buf.set_res(1, memoryview(self.outputs))
            calls.append((buf, trigger))
        return calls

    def use_loop(self, library: ContinuingLibrary) -> None:
        """Run continuing samples with the lean kernel of ``library`` (the batch's) instead of the step kernel."""
        self._continuing = self._buffers(library.function)
        self.loop = True

    def run(self, continuing: bool) -> tuple:
        """Evaluate a step on :attr:`inputs` and the current state; the first 12 outputs (``q`` … ``flags``).

        Args:
            continuing: Run :func:`~armik_pin.solvers.closed_form.hinted.continuing_function`
                (a continuing sample without a hint), else
                :func:`~armik_pin.solvers.closed_form.hinted.step_function`.

        Raises:
            SolverError: The evaluation failed (CasADi's return code kept).
        """
        turn = self._turn
        buf, trigger = (self._continuing if continuing else self._step)[turn]
        trigger()
        self.previous = self._states[turn]
        self._turn = turn = 1 - turn
        self.state = self._states[turn]
        o = self._head(self.outputs)
        # The generated straight-line code has nothing that can fail; the return code
        # (a swig call, 1.5 µs) is read only when an angle is not finite.
        if not math.isfinite(o[0] + o[1] + o[2] + o[3] + o[4] + o[5] + o[6]) and not o[10] and buf.ret() != 0:
            raise SolverError("evaluation of the hinted closed form failed", solver="casadi",
                              backend_message=f"{self.function.name()} returned {buf.ret()}")  # fmt: skip
        return o

    def sample(self, head: tuple, status: str) -> Sample:
        """The last step's :class:`~armik_pin.solvers.closed_form.sample.Sample` (fields built when read)."""
        out = _KernelSample()
        out.outputs = self.outputs.copy()
        out.q = head[0:7]
        out.flags = int(head[11])
        out.status = status
        out.branch = 1 if head[7] else 0
        return out


class _KernelSample(Sample):
    """A :class:`~armik_pin.solvers.closed_form.sample.Sample` from the kernel's outputs, its fields built when read."""

    __slots__ = ("outputs", "_circ")

    def _get(self, name):
        return tuple(self.outputs[_O[name]].tolist())

    @property
    def elbow(self):
        """Chosen elbow point [m] (base frame)."""
        return self._get("e1" if self.branch else "e0")

    @property
    def m(self):
        """Unit direction of the chosen elbow from the circle's centre."""
        return self._get("m")

    @property
    def cands(self):
        """The two elbow candidates [m]."""
        return (self._get("e0"), self._get("e1"))

    @property
    def swivel(self):
        """Swivel angle [rad] (0: elbow lowest on the circle)."""
        psi0 = float(self.outputs[_O["psi0"]])
        return -psi0 if self.branch else psi0

    @property
    def height(self):
        """Measured elbow height above the shoulder [m]."""
        return float(self.outputs[_O["height"]])

    @property
    def wrist(self):
        """Wrist centre [m]."""
        return self._get("wrist")

    @property
    def acc(self):
        """The two readings [m/s²] (sensor frames)."""
        o = self.outputs
        return (o[_O["fa"]].tolist(), o[_O["fb"]].tolist())

    @property
    def circ(self) -> dict:
        """The swivel circle (``circle_kernel``'s dict, plain floats)."""
        try:
            return self._circ
        except AttributeError:
            o = self.outputs.tolist()
            v = lambda name: o[_O[name]] if isinstance(_O[name], int) else tuple(o[_O[name]])  # noqa: E731
            self._circ = {
                "n": v("n"), "d": v("d"), "c": v("c"), "rho": v("rho"), "x": v("x"), "c4": v("c4"), "s4": v("s4"),
                "nu": v("nu"), "hr": v("hr"), "xu": v("xu"), "yu": v("yu"), "reach": bool(int(o[11]) & FLAG_REACH),
            }  # fmt: skip
            return self._circ
