"""The closed form's step compiled to machine code: the CasADi backend and the compiled kernels.

The kernels of :mod:`armik_pin.solvers.closed_form.bend`,
:mod:`armik_pin.solvers.closed_form.sample`, :mod:`armik_pin.solvers.closed_form.swivel`,
the history rules of :mod:`armik_pin.solvers.closed_form.branch` and the
state's of :mod:`armik_pin.solvers.closed_form.state` run on a
third backend, :data:`CASADI`, whose values are CasADi ``SX`` expressions:
they build one expression graph of a whole streaming step, which CasADi's
JIT compiles through the system C compiler (:mod:`armik_pin.solvers.jit`).
There is no second copy of the formulas; the tests check the compiled
results against the Python ones sample by sample.

- :func:`step_function`: one step of
  :class:`~armik_pin.solvers.closed_form.streaming.AnalyticEstimator`
  (state vector in, next state and the sample's results out): the sample's
  plausibility and elbow height, both elbow candidates each with both
  bends, and the choice — with a hint (or for a first sample) the better
  full solution, else the candidate continuing the elbow's motion.
  :class:`~armik_pin.solvers.closed_form.compiled.StepKernel` runs it
  through zero-copy buffers.
- :func:`continuing_function`: the lean step of a continuing sample (the
  candidate by continuity first, then only its bend): what the batch runs
  over a recording and the streaming step for such a sample
  (:mod:`~armik_pin.solvers.closed_form.compiled`).

What the graph leaves to the Python kernels (the output ``fallback`` says
so; the Python step then solves the sample from the same state): a held
swivel (half vertical range of the circle below ``swivel_tolerance``), an
Euler singularity, and in :func:`continuing_function` also a first sample
and an elbow-bend tie. These are rare away from a straight arm.

The solve is exact in the sense of the Python kernels: the same operations
in the same order on IEEE doubles (no fast-math), so the angles agree to
rounding (the tests find them equal to 1e-12 rad). A choice between two
solutions whose limit violations or distances differ by rounding only
could differ; the tests count none over 11,000 samples (11 arms).
"""

from __future__ import annotations

import weakref

import casadi as ca

from ...exceptions import SolverError
from ...inputs import MAX_HAND_DISTANCE, MAX_SPECIFIC_FORCE
from ..backends import CASADI, DBL_MAX
from ..jit import compile_function
from .bend import elbow_violation, solve_bend
from .branch import (TIE_TOLERANCE, continuity_choice, elbow_prediction, prefer_second, reference_extrapolation,
                     reference_history)  # fmt: skip
from .flags import FLAG_HEIGHT, FLAG_REACH, FLAG_ROTATION
from .height import height_from_readings
from .sample import sample_circle
from .state import NS, advanced, missed
from .swivel import Geometry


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


#: Layout of a step's input vector (name → (start, length)): the hand pose
#: in the base frame as the 4×4 homogeneous matrix, row-major (rotation
#: base ← hand and position [m]; the last row unread), the two specific
#: forces [m/s²] (sensor frames) and the height coefficients of
#: :func:`~armik_pin.solvers.closed_form.height.height_coefficients`, the
#: singular and swivel [m] tolerances, whether the sample is hinted and the
#: hint [rad], the estimator's first-sample hint [rad], and 1 where the
#: sample is to be solved (0: missing).
INPUT = {
    "pose": (0, 16), "fa": (16, 3), "fb": (19, 3), "ca": (22, 3), "cb": (25, 3), "sing_tol": (28, 1),
    "swivel_tol": (29, 1), "hinted": (30, 1), "hint": (31, 7), "first": (38, 7), "valid": (45, 1),
}  # fmt: skip
#: Length of the input vector.
NX = 46

#: Layout of :func:`step_function`'s output vector: name → (start, length)
#: (``flags``: the sample's flag bits of :mod:`~armik_pin.solvers.closed_form.flags`).
OUTPUT = {
    "q": (0, 7), "branch": (7, 1), "psi0": (8, 1), "fallback": (9, 1), "missing": (10, 1), "flags": (11, 1),
    "e0": (12, 3), "e1": (15, 3), "m": (18, 3), "n": (21, 3), "d": (24, 1), "c": (25, 3), "rho": (28, 1),
    "x": (29, 1), "c4": (30, 1), "s4": (31, 1), "nu": (32, 1), "hr": (33, 1), "xu": (34, 3), "yu": (37, 3),
    "wrist": (40, 3), "height": (43, 1), "fa": (44, 3), "fb": (47, 3),
}  # fmt: skip
N_OUT = 50


def _front(G: Geometry, x):
    """What both kernels start with: the inputs by name, plausibility, height, circle and both candidates."""
    xs = [x[i] for i in range(NX)]
    get = {k: (xs[a] if n == 1 else tuple(xs[a : a + n])) for k, (a, n) in INPUT.items()}
    h44 = get["pose"]
    p = (h44[3], h44[7], h44[11])
    rot = (h44[0], h44[1], h44[2], h44[4], h44[5], h44[6], h44[8], h44[9], h44[10])
    fa, fb = get["fa"], get["fb"]
    plausible = ca.logic_and(get["valid"] > 0.5, _plausible(G, p, rot, fa, fb))
    h = height_from_readings(get["ca"], get["cb"], fa, fb)
    wrist, circ, _, _, m0, m1, clamped, psi0 = sample_circle(CASADI, G, p, rot, h)
    cx, cy, cz = circ["c"]
    rho = circ["rho"]
    e0 = (cx + rho * m0[0], cy + rho * m0[1], cz + rho * m0[2])
    e1 = (cx + rho * m1[0], cy + rho * m1[1], cz + rho * m1[2])
    return get, p, rot, plausible, h, wrist, circ, m0, m1, e0, e1, clamped, psi0


def _plausible(G: Geometry, p, rot, fa, fb):
    """:func:`armik_pin.inputs.plausible_sample` as an expression (the same sums, the same bounds)."""
    total = 0.0
    for part in (p, rot, fa, fb):
        sub = 0.0
        for v in part:
            sub = sub + v
        total = total + sub
    ok = ca.fabs(total) <= DBL_MAX
    for v in (*fa, *fb):
        ok = ca.logic_and(ok, ca.logic_and(v <= MAX_SPECIFIC_FORCE, v >= -MAX_SPECIFIC_FORCE))
    for v, s in zip(p, G.s):
        ok = ca.logic_and(ok, ca.fabs(v - s) <= MAX_HAND_DISTANCE)
    return ok


def _flags(circ, clamped, missed_rotation):
    """The flag bits a kernel's solved sample carries (reach, height clamped, rotation out of reach)."""
    return (ca.if_else(circ["reach"], float(FLAG_REACH), 0.0) + ca.if_else(clamped, float(FLAG_HEIGHT), 0.0)
            + ca.if_else(missed_rotation > 0.0, float(FLAG_ROTATION), 0.0))  # fmt: skip


def _parts(q, branch, psi0, fallback, plausible, flags, e0, e1, m, circ, wrist, h, get) -> dict:
    """The values of :data:`OUTPUT` by name."""
    return {
        "q": q, "branch": [branch], "psi0": [psi0], "fallback": [fallback], "missing": [ca.logic_not(plausible)],
        "flags": [flags], "e0": e0, "e1": e1, "m": m, "n": circ["n"], "d": [circ["d"]], "c": circ["c"],
        "rho": [circ["rho"]], "x": [circ["x"]], "c4": [circ["c4"]], "s4": [circ["s4"]], "nu": [circ["nu"]],
        "hr": [circ["hr"]], "xu": circ["xu"], "yu": circ["yu"], "wrist": wrist, "height": [h], "fa": get["fa"],
        "fb": get["fb"],
    }  # fmt: skip


def _pack(layout, size, parts, what):
    y = [None] * size
    for name, (start, n) in layout.items():
        vals = parts[name]
        if len(vals) != n:
            raise SolverError(f"{what} output {name!r} has {len(vals)} values, expected {n}")
        y[start : start + n] = vals
    return ca.vertcat(*y)


def step_function(G: Geometry) -> ca.Function:
    """One streaming step as a CasADi ``SX`` function ``(s, x) -> (s_next, y)``.

    ``s``: the state (:mod:`~armik_pin.solvers.closed_form.state`, :data:`~armik_pin.solvers.closed_form.state.NS`);
    ``x``: the inputs (:data:`INPUT`); ``y``: the results (:data:`OUTPUT`).
    A missing sample moves only the sample index on; on a ``fallback``
    (only set for a sample that is not missing) the next state is left to
    the Python step.
    """
    s = ca.SX.sym("s", NS)
    x = ca.SX.sym("x", NX)
    ss = [s[i] for i in range(NS)]
    get, p, rot, plausible, h, wrist, circ, m0, m1, e0, e1, clamped, psi0 = _front(G, x)
    hinted = get["hinted"] > 0.5
    use_hint = ca.logic_or(hinted, ss[14] < 0.5)  # a hint, or no sample solved yet (has_e)
    a, b, c, order = reference_history(CASADI, ss, get["first"])
    a = tuple(ca.if_else(hinted, hv, av) for hv, av in zip(get["hint"], a))
    ref = reference_extrapolation(CASADI, a, b, c, ca.if_else(hinted, 0.0, order))
    pred, prev, threshold = elbow_prediction(CASADI, ss)
    sing_tol = get["sing_tol"]
    n = circ["n"]
    qa, va, da, sing_a, miss_a = best_bend(G, n, m0, circ["c4"], circ["s4"], rot, ref, sing_tol)
    qb, vb, db, sing_b, miss_b = best_bend(G, n, m1, circ["c4"], circ["s4"], rot, ref, sing_tol)
    # the candidate choice of sample.finish_sample: with a hint (or a first sample), the
    # better full solution; continuing, the candidate continuing the elbow's motion
    better_b, _ = prefer_second(CASADI, va, da, vb, db)
    branch = ca.if_else(use_hint, better_b, continuity_choice(CASADI, e0, e1, pred, prev, threshold))
    q = [ca.if_else(branch, y, z) for z, y in zip(qa, qb)]
    m = [ca.if_else(branch, y, z) for z, y in zip(m0, m1)]
    e = [ca.if_else(branch, y, z) for z, y in zip(e0, e1)]
    fallback = ca.logic_or(circ["hr"] < get["swivel_tol"], ca.logic_or(sing_a, sing_b))
    solved = ca.logic_and(plausible, ca.logic_not(fallback))
    s_next = [ca.if_else(solved, u, v) for u, v in zip(advanced(CASADI, ss, q, e, m), missed(ss))]
    flags = _flags(circ, clamped, ca.if_else(branch, miss_b, miss_a))
    parts = _parts(q, branch, psi0, ca.logic_and(plausible, fallback), plausible, flags, e0, e1, m, circ, wrist, h, get)
    y = _pack(OUTPUT, N_OUT, parts, "step kernel")
    return ca.Function("armik_closed_form_step", [s, x], [ca.vertcat(*s_next), y], ["s", "x"], ["s_next", "y"])


def continuing_function(G: Geometry) -> ca.Function:
    """The lean step of a continuing sample, ``(s, x) -> (s_next, y)`` (layouts as :func:`step_function`).

    The candidate continuing the elbow's motion is chosen first and only it
    is solved, with the elbow bend its limits prefer (one bend, where
    :func:`step_function` solves four): the choices of the Python step for
    such a sample. A first sample (no elbow yet), a held swivel, a bend tie
    (both bends' elbow angles equally inside the limits) or a singular group
    is a ``fallback`` (left to the Python step). Hints are not read.
    """
    s = ca.SX.sym("s", NS)
    x = ca.SX.sym("x", NX)
    ss = [s[i] for i in range(NS)]
    get, p, rot, plausible, h, wrist, circ, m0, m1, e0, e1, clamped, psi0 = _front(G, x)
    ref = reference_extrapolation(CASADI, *reference_history(CASADI, ss, get["first"]))
    pred, prev, threshold = elbow_prediction(CASADI, ss)
    branch = continuity_choice(CASADI, e0, e1, pred, prev, threshold)
    m = [ca.if_else(branch, y, z) for z, y in zip(m0, m1)]
    e = [ca.if_else(branch, y, z) for z, y in zip(e0, e1)]
    c4, s4m = circ["c4"], circ["s4"]
    vp = elbow_violation(CASADI, G, c4, s4m, 1.0, ref[3])
    vm = elbow_violation(CASADI, G, c4, s4m, -1.0, ref[3])
    sigma = ca.if_else(vp < vm, 1.0, -1.0)
    sol = solve_bend(CASADI, G, circ["n"], m, c4, s4m, sigma, rot, ref, get["sing_tol"])
    fallback = ca.logic_or(ca.logic_or(ss[14] < 0.5, circ["hr"] < get["swivel_tol"]),
                           ca.logic_or(ca.fabs(vp - vm) <= TIE_TOLERANCE,
                                       ca.logic_or(sol.shoulder_singular, sol.distal_singular)))  # fmt: skip
    solved = ca.logic_and(plausible, ca.logic_not(fallback))
    q = list(sol.q)
    s_next = [ca.if_else(solved, u, v) for u, v in zip(advanced(CASADI, ss, q, e, m), missed(ss))]
    parts = _parts(q, branch, psi0, ca.logic_and(plausible, fallback), plausible, _flags(circ, clamped, sol.missed), e0, e1, m, circ, wrist, h, get)
    y = _pack(OUTPUT, N_OUT, parts, "continuing kernel")
    return ca.Function("armik_closed_form_continuing", [s, x], [ca.vertcat(*s_next), y], ["s", "x"], ["s_next", "y"])


_FUNCTIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def compiled_function(G: Geometry, jit: bool | None = None) -> tuple[ca.Function, bool]:
    """:func:`step_function` of ``G`` through :func:`armik_pin.solvers.jit.compile_function`.

    Built once per geometry and JIT choice (about 0.5-1 s to compile) and
    shared by every estimator of that arm; each
    :class:`~armik_pin.solvers.closed_form.compiled.StepKernel` has its
    own buffers, so estimators in different threads do not share memory.
    """
    per = _FUNCTIONS.setdefault(G, {})
    key = None if jit is None else bool(jit)
    out = per.get(key)
    if out is None:
        out = per[key] = compile_function(step_function(G), jit, "the hinted closed form")
    return out
