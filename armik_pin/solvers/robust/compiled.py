"""The streaming ``robust`` step's arithmetic compiled to machine code (the same kernels).

:class:`~armik_pin.solvers.robust.streaming.RobustEstimator` spends most of a
step in three pieces of plain arithmetic, each written once as a
backend-generic kernel (numpy, plain floats, CasADi ``SX``):

* **front**: the sample's swivel circle (:func:`~armik_pin.solvers.closed_form.swivel.circle_kernel`),
  the reference direction carried onto it (:func:`~armik_pin.solvers.closed_form.swivel.transport_kernel`),
  the elbow bend (:func:`~armik_pin.solvers.closed_form.analytic.elbow_bend`), the upper
  arm's rotation at zero swivel (:func:`~armik_pin.solvers.closed_form.analytic.shoulder_rotation_for`)
  and both sensors' vectors (:func:`~armik_pin.solvers.robust.grid.sensor_terms`);
* **measure**: both sensors' quadratic forms at the measurement sample
  (:func:`~armik_pin.solvers.robust.grid.quadratic_form`) and the local
  minimum near the filter's prediction (:func:`~armik_pin.solvers.robust.grid.local_minimum`);
* **closed**: the seven angles for a swivel direction, both elbow bends and
  the choice between them (:func:`~armik_pin.solvers.closed_form.hinted.best_bend`, the
  expression form of :func:`~armik_pin.solvers.closed_form.analytic.solve_swivel_sample`).

This module evaluates those kernels on the :data:`~armik_pin.solvers.closed_form.hinted.CASADI`
backend, so each piece becomes one CasADi expression graph, compiled by
CasADi's JIT through the system C compiler (:mod:`armik_pin.solvers.jit`)
once per arm and process, and called through zero-copy buffers. There is no
second copy of any formula; the tests check every output against the Python
kernels to 1e-12. What a graph cannot express — an Euler singularity of
either elbow bend, where the free angle comes from the reference — is
flagged (``singular``) and left to the Python kernels.
"""

from __future__ import annotations

import weakref

import casadi as ca
import numpy as np

from ...exceptions import SolverError
from ..closed_form.bend import elbow_bend, shoulder_rotation_for
from ..backends import CASADI
from ..closed_form.hinted import best_bend
from ..jit import compile_function
from ..closed_form.swivel import circle_kernel, geometry, transport_kernel
from .grid import TRANSPORT_TOLERANCE, local_minimum, quadratic_form, sensor_terms
from .kernel_io import (
    CLOSED,
    CLOSED_ARG,
    CLOSED_IN,
    CLOSED_OUT,
    FRONT,
    FRONT_ARG,
    FRONT_IN,
    MEASURE,
    MEASURE_ARG,
    MEASURE_IN,
    size,
)

__all__ = ["ClosedBatch", "RobustKernels", "closed_function", "front_function", "measure_function"]

def _pack(layout: dict, parts: dict) -> ca.SX:
    size = max(start + n for start, n in layout.values())
    y = [None] * size
    for name, (start, n) in layout.items():
        vals = list(parts[name])
        if len(vals) != n:
            raise SolverError(f"robust kernel output {name!r} has {len(vals)} values, expected {n}")
        y[start:start + n] = vals
    return ca.vertcat(*y)


def front_function(arm, sensors, limit_slack: float) -> ca.Function:
    """The front piece as an ``SX`` function (see the module docstring; layout :data:`~armik_pin.solvers.robust.kernel_io.FRONT`).

    Args:
        arm: The arm model.
        sensors: Per sensor ``(d, r0)``: origin minus shoulder centre at ``q = 0`` [m] and the
            sensor frame's rotation at ``q = 0`` (base frame), as from
            :func:`~armik_pin.solvers.robust.track.sensor_geometry`.
        limit_slack: The closed form's limit slack [rad] of the elbow bend's choice.
    """
    G, Gs = geometry(arm), geometry(arm, limit_slack)
    x = ca.SX.sym("x", FRONT_IN)
    v = [x[i] for i in range(FRONT_IN)]
    arg = FRONT_ARG
    pos, rot, fa, fb = v[arg.position], v[arg.rotation], v[arg.acc_a], v[arg.acc_b]
    prev, has_prev, q4 = v[arg.x_ref], v[arg.has_x_ref], v[arg.elbow]
    wh = G.wrist_in_hand
    wrist = tuple(pos[i] + rot[3 * i] * wh[0] + rot[3 * i + 1] * wh[1] + rot[3 * i + 2] * wh[2] for i in range(3))
    circ = circle_kernel(CASADI, G, *wrist)
    n = circ["n"]
    moved = transport_kernel(CASADI, circ, *prev, tolerance=TRANSPORT_TOLERANCE)
    x_ref = CASADI.where3(has_prev > 0.5, moved, circ["xu"])
    sigma = elbow_bend(CASADI, Gs, circ["c4"], circ["s4"], q4)
    s0 = shoulder_rotation_for(CASADI, G, n, x_ref, circ["c4"], circ["s4"], sigma)
    row, z = [], []
    for (d, r0), f in zip(sensors, (fa, fb)):
        r = [float(c) for c in np.asarray(r0).ravel()]
        r0f = tuple(r[3 * i] * f[0] + r[3 * i + 1] * f[1] + r[3 * i + 2] * f[2] for i in range(3))
        u, nu, pu, zi = sensor_terms(s0, n, tuple(float(c) for c in d), r0f)
        row += [*u, *nu, *pu]
        z.append(list(zi))
    parts = {"wrist": wrist, "n": n, "reach": [circ["reach"]], "x_ref": x_ref, "row": row, "z_a": z[0], "z_b": z[1]}
    return ca.Function("armik_robust_front", [x], [_pack(FRONT, parts)], ["x"], ["y"])


def measure_function(gravity, span: float, step: float, iterations: int) -> ca.Function:
    """The measure piece as an ``SX`` function (layout :data:`~armik_pin.solvers.robust.kernel_io.MEASURE`; the local search's constants baked in)."""
    x = ca.SX.sym("x", MEASURE_IN)
    v = [x[i] for i in range(MEASURE_IN)]
    arg = MEASURE_ARG
    z, n, d2, start = (v[arg.z_a], v[arg.z_b]), v[arg.n], v[arg.d2], v[arg.start]
    g = tuple(float(c) for c in gravity)
    wq = [0.0] * 6
    for i in range(2):
        b = 9 * i
        wi = quadratic_form(z[i], d2[b:b + 3], d2[b + 3:b + 6], d2[b + 6:b + 9], n, g)
        wq = [a + c for a, c in zip(wq, wi)]
    psi, res, radius = local_minimum(CASADI, wq, start, span, step, iterations)
    parts = {"wq": wq, "psi": [psi], "res": [res], "radius": [radius]}
    return ca.Function("armik_robust_measure", [x], [_pack(MEASURE, parts)], ["x"], ["y"])


def closed_function(arm, limit_slack: float) -> ca.Function:
    """The closed piece as an ``SX`` function (layout :data:`~armik_pin.solvers.robust.kernel_io.CLOSED`) for the closed form with ``limit_slack`` [rad]."""
    G = geometry(arm, limit_slack)
    x = ca.SX.sym("x", CLOSED_IN)
    v = [x[i] for i in range(CLOSED_IN)]
    arg = CLOSED_ARG
    wrist, direction, rot, ref = v[arg.wrist], v[arg.direction], tuple(v[arg.rotation]), tuple(v[arg.reference])
    sing_tol = v[arg.singular_tolerance]
    circ = circle_kernel(CASADI, G, *wrist)
    m = transport_kernel(CASADI, circ, *direction)
    q, _, _, singular, _ = best_bend(G, circ["n"], m, circ["c4"], circ["s4"], rot, ref, sing_tol)
    return ca.Function("armik_robust_closed", [x], [_pack(CLOSED, {"q": q, "singular": [singular]})], ["x"], ["y"])


class _Compiled:
    """One compiled function with its own zero-copy input and output buffers."""

    def __init__(self, fun: ca.Function, n_in: int, n_out: int) -> None:
        self.function = fun
        self.inputs = np.zeros(n_in)
        self.outputs = np.zeros(n_out)
        self._buf, self._trigger = fun.buffer()
        self._buf.set_arg(0, memoryview(self.inputs))
        self._buf.set_res(0, memoryview(self.outputs))

    def __call__(self, values) -> list[float]:
        """Evaluate on ``values`` (the whole input vector); the outputs as a list."""
        self.inputs[:] = values
        self.run()
        return self.outputs.tolist()

    def run(self) -> None:
        """Evaluate on the input buffer as it is (the outputs in :attr:`outputs`)."""
        self._trigger()
        if self._buf.ret() != 0:
            raise SolverError(f"evaluation of {self.function.name()} failed", solver="casadi",
                              backend_message=f"{self.function.name()} returned {self._buf.ret()}")  # fmt: skip


_FUNCTIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _function(arm, key, build, jit: bool | None) -> tuple[ca.Function, bool]:
    """``build()`` through :func:`~armik_pin.solvers.jit.compile_function`, once per arm, ``key`` and JIT choice."""
    per = _FUNCTIONS.setdefault(arm, {})
    full = (key, None if jit is None else bool(jit))
    out = per.get(full)
    if out is None:
        out = per[full] = compile_function(build(), jit, "the robust method's closed form" if key[0] == "closed"
                                           else "the robust streaming step")  # fmt: skip
    return out


class RobustKernels:
    """The compiled pieces of one arm's streaming step, each with its own buffers.

    Args:
        arm: The arm model.
        sensors: As for :func:`front_function`.
        limit_slack: The step's closed-form limit slack [rad].
        local: ``(span, step, iterations)`` of the local search.
        jit: See :func:`armik_pin.solvers.jit.compile_function`.

    Attributes:
        compiled: Whether the pieces run as machine code (``False``: no compiler
            or ``jit=False``; the estimator then runs the Python kernels instead).
    """

    def __init__(self, arm, sensors, limit_slack: float, local: tuple[float, float, int], jit: bool | None = None) -> None:
        skey = tuple((tuple(map(float, d)), tuple(np.asarray(r0, dtype=float).ravel())) for d, r0 in sensors)
        funs = (
            _function(arm, ("front", skey, float(limit_slack)), lambda: front_function(arm, sensors, limit_slack), jit),
            _function(arm, ("measure", tuple(local)), lambda: measure_function(arm.gravity, *local), jit),
            _function(arm, ("closed", float(limit_slack)), lambda: closed_function(arm, limit_slack), jit),
            _function(arm, ("closed", 0.0), lambda: closed_function(arm, 0.0), jit),
        )
        self.compiled = all(c for _, c in funs)
        sizes = ((FRONT_IN, size(FRONT)), (MEASURE_IN, size(MEASURE)), (CLOSED_IN, size(CLOSED)), (CLOSED_IN, size(CLOSED)))
        self.front, self.measure, self.closed, self.closed_limits = (
            _Compiled(f, n_in, n_out) for (f, _), (n_in, n_out) in zip(funs, sizes)
        )


class ClosedBatch:
    """The compiled closed piece over many samples (``CHUNK`` columns per call, each its own reference).

    Args:
        arm: The arm model.
        limit_slack: The closed form's limit slack [rad].
        jit: See :func:`armik_pin.solvers.jit.compile_function`.

    Attributes:
        compiled: Whether it runs as machine code (else callers use the numpy kernels).
    """

    #: Samples per call of the mapped function.
    CHUNK = 256

    def __init__(self, arm, limit_slack: float, jit: bool | None = None) -> None:
        fun, self.compiled = _function(arm, ("closed", float(limit_slack)), lambda: closed_function(arm, limit_slack), jit)
        self._fun = _Compiled(fun.map(self.CHUNK, "serial"), CLOSED_IN * self.CHUNK, size(CLOSED) * self.CHUNK) if self.compiled else None

    def __call__(self, wrist: np.ndarray, direction: np.ndarray, rot: np.ndarray, ref: np.ndarray,
                 singular_tolerance: float) -> tuple[np.ndarray, np.ndarray]:
        """Angles for elbow directions, each sample with its own reference.

        Args:
            wrist: Wrist centres [m], (N, 3); direction: elbow directions, (N, 3); rot: hand rotations
                base ← hand, (N, 3, 3) (all in the base frame; finite).
            ref: Reference angles [rad], (N, 7).
            singular_tolerance: See :class:`~armik_pin.solvers.closed_form.analytic.AnalyticEstimator`.

        Returns:
            (q [rad] (N, 7), singular (N,) bool: rows the numpy kernels must redo).
        """
        n = wrist.shape[0]
        x = np.empty((n, CLOSED_IN))
        arg = CLOSED_ARG
        x[:, arg.wrist], x[:, arg.direction], x[:, arg.rotation], x[:, arg.reference] = wrist, direction, rot.reshape(n, 9), ref
        x[:, arg.singular_tolerance] = singular_tolerance
        width = size(CLOSED)
        out = np.empty((n, width))
        c = self.CHUNK
        buf_in = self._fun.inputs.reshape(c, CLOSED_IN)
        buf_out = self._fun.outputs.reshape(c, width)
        for a in range(0, n, c):
            m = min(c, n - a)
            buf_in[:m] = x[a:a + m]
            buf_in[m:] = x[a]
            self._fun.run()
            out[a:a + m] = buf_out[:m]
        return out[:, CLOSED_OUT.q], out[:, CLOSED_OUT.singular] > 0.5
