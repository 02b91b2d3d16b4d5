"""The closed form over a whole recording (method ``analytic``'s :func:`estimate`), vectorised over samples.

Blocks of ``chunk_size`` samples run the kernels on numpy arrays: the swivel
circles and candidates, the candidate choice (runs of samples whose branch
carries on, :func:`~armik_pin.solvers.closed_form.branch.continuing_samples`;
the others by the scalar rule in order), then the angles of every sample at
once. Samples whose angles depend on the previous estimates (a held swivel,
a limit tie, a singular group, a first sample) are redone in order by the
scalar kernel of :mod:`~armik_pin.solvers.closed_form.sample`, so the result
is that of feeding the samples to
:class:`~armik_pin.solvers.closed_form.streaming.AnalyticEstimator` (to rounding).
Base frame, metres, radians.
"""

from __future__ import annotations

import time

import numpy as np
import numpy.typing as npt

from ...exceptions import InputError
from ...inputs import QUATERNION_NORM, check_initial, plausible_rows
from ...io.recording import Recording
from ...result import Estimate
from .bend import SINGULAR_TOLERANCE, solve_best_bend, solve_best_bend_vector
from .branch import HISTORY_SPAN, continuing_samples, nearest_candidate, prefer_second, sequence_reference
from .flags import (FLAG_MISSING, SOLUTION_FLAGS, STATUS_ARRAY, circle_flags, solution_flags,
                    solution_flags_vector)  # fmt: skip
from .height import height_coefficients, height_from_readings
from .compiled import continuing_library
from .hinted import INPUT, N_OUT, NX, OUTPUT
from .sample import ClosedFormOptions, Sample, reference_elbow, solve_sample
from .state import NS
from .streaming import solve_step
from ..backends import SCALAR, VECTOR
from .swivel import (SWIVEL_TOLERANCE, candidates_kernel, circle_at, circle_kernel, geometry, transport_kernel,
                     wrist_kernel)  # fmt: skip

__all__ = ["ESTIMATE_OPTIONS", "estimate"]


class _Batch:
    """Output arrays of the batch estimator, filled chunk by chunk."""

    def __init__(self, n: int, missing: np.ndarray) -> None:
        self.q = np.empty((n, 7))
        self.flags = np.empty(n, dtype=np.int64)
        self.cands = np.empty((n, 2, 3))
        self.elbow = np.empty((n, 3))
        self.m = np.empty((n, 3))
        self.branch = np.empty(n, dtype=np.int64)
        self.swivel = np.empty(n)
        self.centre = np.empty((n, 3))
        self.normal = np.empty((n, 3))
        self.radius = np.empty(n)
        self.mark_missing(missing)

    def mark_missing(self, missing: np.ndarray) -> None:
        """NaN, ``FLAG_MISSING`` and branch -1 on the rows ``missing`` ((N,) bool)."""
        if missing.any():
            for a in (self.q, self.cands, self.elbow, self.m, self.swivel, self.centre, self.normal, self.radius):
                a[missing] = np.nan
            self.flags[missing] = FLAG_MISSING
            self.branch[missing] = -1

    def put_scalar(self, i: int, out: Sample) -> None:
        self.q[i] = out.q
        self.flags[i] = out.flags
        self.elbow[i] = out.elbow
        self.m[i] = out.m
        self.branch[i] = out.branch
        self.swivel[i] = out.swivel


#: Options of :func:`estimate` and their defaults.
ESTIMATE_OPTIONS = {
    "swivel_tolerance": SWIVEL_TOLERANCE,
    "singular_tolerance": SINGULAR_TOLERANCE,
    "independent": False,
    "chunk_size": 8192,
    "jit": None,
}


def estimate(arm, recording: Recording, initial: npt.ArrayLike | None = None, **options) -> Estimate:
    """Closed-form joint angles of a whole recording (vectorised over samples).

    Gives the same numbers as feeding the samples in order to
    :class:`AnalyticEstimator` (to rounding).

    Args:
        arm: The arm model.
        recording: Hand poses (base frame) and accelerometer readings (sensor frames).
        initial: Configuration hint [rad]: shape (7,) for the first sample
            (then each sample continues from the previous one), or (N, 7)
            to estimate every sample on its own with its own hint.
        **options: ``swivel_tolerance`` [m] and ``singular_tolerance`` (see
            :class:`AnalyticEstimator`); ``independent`` (bool: every sample
            on its own, each with ``initial`` or the limits' centre as hint);
            ``chunk_size`` (samples per vectorised block, default 8192);
            ``jit`` (``True``: run a sequence through the compiled loop over
            samples of :mod:`~armik_pin.solvers.closed_form.compiled`, the
            streaming step's kernel, compiled once per arm and process in
            about 1 s; ``None``, the default, or ``False``: the numpy
            kernels, which on a 2-core machine run as fast; the same
            numbers to 1e-12 rad).

    Raises:
        InputError: Bad recording, ``initial`` or option.
        SensorGeometryError: Both accelerometers at the same distance from the shoulder.

    Returns:
        The estimate, with ``elbow_height`` [m] and in ``extra``:
        ``elbow_candidates`` (N, 2, 3) [m], ``branch`` (N,) (index of the
        chosen candidate, -1 where the swivel was held or missing),
        ``swivel_angle`` (N,) [rad] (0 with the elbow lowest on the circle,
        positive about the shoulder→wrist normal), ``elbow`` and ``wrist``
        (N, 3) [m], ``circle_centre``/``circle_normal`` (N, 3),
        ``circle_radius`` (N,) [m] and ``flags`` (N,) (bits, see the module).
    """
    t_start = time.perf_counter()
    opts, independent, chunk_size, jit = _parse_options(recording, options)
    n = len(recording)
    G = geometry(arm)
    ca, cb = height_coefficients(arm)
    init = check_initial(arm, initial, n)
    if independent and (init is None or init.ndim == 1):
        init = np.broadcast_to(np.array(G.centre) if init is None else init, (n, 7))
    per_sample = init is not None and init.ndim == 2
    rot_all = recording.hand_rotation()
    hint = tuple(init) if (init is not None and not per_sample) else G.centre
    hint = tuple(float(x) for x in hint)
    hint_elbow = reference_elbow(arm, np.array(hint))
    loop = None if per_sample else _loop_for(G, jit)
    if loop is not None:
        out, height, wrist = _sequential_compiled(loop, G, opts, ca, cb, recording, rot_all, hint, hint_elbow,
                                                  chunk_size)  # fmt: skip
    else:
        out, height, wrist = _numpy_batch(arm, G, opts, ca, cb, recording, rot_all, init if per_sample else None,
                                          hint, hint_elbow, chunk_size)  # fmt: skip
    return _as_estimate(arm, recording, out, height, wrist, time.perf_counter() - t_start)


def _numpy_batch(arm, G, opts, ca, cb, recording, rot_all, init, hint, hint_elbow, chunk_size):
    """The numpy kernels over the recording in chunks: a sequence (``init`` None) or every
    sample on its own with its own hint (``init`` (N, 7) [rad]). Returns ``(out, height [m], wrist [m])``."""
    n = len(recording)
    valid = plausible_rows(recording, G.s)
    pos = recording.hand_position
    fa, fb = recording.acc_a, recording.acc_b
    # the streaming step's formulas, on columns
    height = height_from_readings(ca, cb, fa.T, fb.T)
    wrist = np.column_stack(wrist_kernel(G, pos.T, rot_all.reshape(n, 9).T))
    height[~valid] = np.nan
    wrist[~valid] = np.nan
    out = _Batch(n, ~valid)
    idx = np.flatnonzero(valid)
    state = {"e": None, "hist": [], "m": None, "q": None, "last": None, "q_hist": []}
    for start in range(0, idx.size, chunk_size):
        ci = idx[start : start + chunk_size]
        if init is not None:
            _chunk_independent(arm, G, opts, ca, cb, recording, rot_all, height, wrist, init, ci, out)
        else:
            _chunk_sequential(G, opts, ca, cb, recording, rot_all, height, wrist, ci, out, state, hint, hint_elbow)
    return out, height, wrist


def _as_estimate(arm, recording: Recording, out: _Batch, height, wrist, elapsed: float) -> Estimate:
    """The batch's results as the method's :class:`~armik_pin.result.Estimate` (``elapsed`` [s])."""
    n = len(recording)
    status = STATUS_ARRAY[out.flags]
    return Estimate(
        t=recording.t.copy(),
        q=out.q,
        status=status,
        joint_names=tuple(arm.joint_names),
        method="analytic",
        elbow_height=height,
        timing={"total": elapsed, "per_sample": elapsed / max(n, 1)},
        extra={
            "elbow_candidates": out.cands,
            "branch": out.branch,
            "swivel_angle": out.swivel,
            "elbow": out.elbow,
            "wrist": wrist,
            "circle_centre": out.centre,
            "circle_normal": out.normal,
            "circle_radius": out.radius,
            "flags": out.flags,
        },
    )


def _parse_options(recording, options: dict) -> tuple[ClosedFormOptions, bool, int, bool | None]:
    """The options of :func:`estimate` checked: (tolerances, independent, chunk size, jit).

    Raises:
        InputError: An unknown option, a bad value, or not a recording.
    """
    unknown = sorted(set(options) - set(ESTIMATE_OPTIONS))
    if unknown:
        raise InputError(f"unknown option(s) {unknown} of method 'analytic'; valid: {sorted(ESTIMATE_OPTIONS)}")
    opt = {**ESTIMATE_OPTIONS, **options}
    chunk_size = opt["chunk_size"]
    if not isinstance(recording, Recording):
        raise InputError(f"recording must be an armik_pin.Recording, got {type(recording).__name__}")
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise InputError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    jit = opt["jit"]
    if jit not in (None, True, False):
        raise InputError(f"jit must be None, True or False, got {jit!r}")
    opts = ClosedFormOptions(opt["swivel_tolerance"], opt["singular_tolerance"])
    return opts, bool(opt["independent"]), chunk_size, jit


def _loop_for(G, jit):
    """The compiled loop over samples to run a sequence with (``None``: the numpy kernels)."""
    return continuing_library(G, True) if jit else None


def _sequential_compiled(loop, G, opts, ca, cb, recording, rot_all, hint, hint_elbow, block):
    """The whole recording in order through the compiled loop (the streaming step's kernel).

    Blocks of ``block`` rows: the loop runs the continuing kernel row after
    row (the plausibility test of :func:`~armik_pin.inputs.plausible_sample`
    included) and stops at a sample it leaves to Python (a first sample, a
    held swivel, a bend tie, a singular group), which
    :func:`~armik_pin.solvers.closed_form.streaming.solve_step` solves from
    the same state, as the streaming estimator does; then the loop goes on.

    Returns:
        (the :class:`_Batch`, elbow heights (N,) [m], wrist centres (N, 3) [m]), NaN where missing.
    """
    n = len(recording)
    b = min(block, n)
    out = _Batch(n, np.zeros(n, dtype=bool))
    height = np.empty(n)
    wrist = np.empty((n, 3))
    missing = np.empty(n, dtype=bool)
    x = np.zeros((b, NX))
    y = np.empty((b, N_OUT))
    for name, value in (("ca", ca), ("cb", cb), ("first", hint), ("sing_tol", (opts.singular_tolerance,)),
                        ("swivel_tol", (opts.swivel_tolerance,))):  # fmt: skip
        start, size = INPUT[name]
        x[:, start : start + size] = value
    s = np.zeros(NS)
    pos, fa, fb, quat = recording.hand_position, recording.acc_a, recording.acc_b, recording.hand_quaternion
    col = {k: slice(a, a + size) if size > 1 else a for k, (a, size) in OUTPUT.items()}
    for b0 in range(0, n, b):
        b1 = min(b0 + b, n)
        m = b1 - b0
        h44 = x[:m, 0:16].reshape(m, 4, 4)
        h44[:, :3, :3] = rot_all[b0:b1]
        h44[:, :3, 3] = pos[b0:b1]
        x[:m, 16:19] = fa[b0:b1]
        x[:m, 19:22] = fb[b0:b1]
        with np.errstate(invalid="ignore", over="ignore"):
            n2 = np.einsum("ij,ij->i", quat[b0:b1], quat[b0:b1])  # the quaternion rule of plausible_rows
        x[:m, INPUT["valid"][0]] = (n2 >= QUATERNION_NORM[0]) & (n2 <= QUATERNION_NORM[1])
        python = []
        i = 0
        while i < m:
            j = loop.run(x, y, s, i, m)
            if j >= m:
                break
            p, r, a, c = _sample_inputs(recording, rot_all, b0 + j)
            python.append((b0 + j, solve_step(G, opts, ca, cb, hint, hint_elbow, s, s, p, r, a, c)))
            i = j + 1
        yb = y[:m]
        rows = slice(b0, b1)
        branch = yb[:, col["branch"]] != 0.0
        e0, e1 = yb[:, col["e0"]], yb[:, col["e1"]]
        psi0 = yb[:, col["psi0"]]
        out.q[rows] = yb[:, col["q"]]
        out.flags[rows] = yb[:, col["flags"]]
        out.branch[rows] = branch
        out.swivel[rows] = np.where(branch, -psi0, psi0)
        out.cands[rows, 0] = e0
        out.cands[rows, 1] = e1
        out.elbow[rows] = np.where(branch[:, None], e1, e0)
        out.m[rows] = yb[:, col["m"]]
        out.centre[rows] = yb[:, col["c"]]
        out.normal[rows] = yb[:, col["n"]]
        out.radius[rows] = yb[:, col["rho"]]
        height[rows] = yb[:, col["height"]]
        wrist[rows] = yb[:, col["wrist"]]
        missing[rows] = yb[:, col["missing"]] != 0.0
        for i, res in python:
            if res is None:  # not plausible after all: a missing sample
                missing[i] = True
            else:
                out.put_scalar(i, res)
    out.mark_missing(missing)
    height[missing] = np.nan
    wrist[missing] = np.nan
    return out, height, wrist


def _sel(ci: np.ndarray):
    """A slice for a contiguous block of indices (faster indexing), else the indices."""
    return slice(int(ci[0]), int(ci[-1]) + 1) if int(ci[-1]) - int(ci[0]) + 1 == ci.size else ci


def _chunk_inputs(G, recording, rot_all, height, wrist, ci):
    ci = _sel(ci)
    rot = rot_all[ci].reshape(-1, 9).T.copy()
    rot = tuple(rot[k] for k in range(9))
    w = wrist[ci].T.copy()
    circ = circle_kernel(VECTOR, G, w[0], w[1], w[2])
    cp, sp, m0, m1, hcl = candidates_kernel(VECTOR, circ, height[ci])
    return rot, circ, cp, sp, m0, m1, hcl


def _store_geometry(out: _Batch, ci, circ, m0, m1) -> None:
    ci = _sel(ci)
    cx, cy, cz = circ["c"]
    rho = circ["rho"]
    for k, (c, a, b) in enumerate(zip((cx, cy, cz), m0, m1)):
        out.cands[ci, 0, k] = c + rho * a
        out.cands[ci, 1, k] = c + rho * b
        out.centre[ci, k] = c
        out.normal[ci, k] = circ["n"][k]
    out.radius[ci] = rho


def _swivel(circ, mx, my, mz):
    xu, yu = circ["xu"], circ["yu"]
    return np.arctan2(mx * yu[0] + my * yu[1] + mz * yu[2], mx * xu[0] + my * xu[1] + mz * xu[2])


def _sample_inputs(recording, rot_all, i):
    p = recording.hand_position[i].tolist()
    r = rot_all[i].tolist()
    return p, (*r[0], *r[1], *r[2]), recording.acc_a[i].tolist(), recording.acc_b[i].tolist()


def _chunk_sequential(G, opts, ca, cb, recording, rot_all, height, wrist, ci, out, state, hint, hint_elbow) -> None:
    """One block of samples in order, continuing from ``state`` (updated), as the streaming estimator would."""
    rot, circ, cp, sp, m0, m1, hcl = _chunk_inputs(G, recording, rot_all, height, wrist, ci)
    _store_geometry(out, ci, circ, m0, m1)
    unobs = circ["hr"] < opts.swivel_tolerance
    label, mm, ch, special = _block_labels(G, opts, ca, cb, recording, rot_all, ci, circ, m0, m1, unobs, state,
                                           hint, hint_elbow)  # fmt: skip
    psi0 = np.arctan2(sp, cp)
    psi = np.where(label >= 0, np.where(label == 1, -psi0, psi0), np.nan)
    mx, my, mz = mm[0], mm[1], mm[2]
    sol = solve_best_bend_vector(
        G, circ["n"], (mx, my, mz), circ["c4"], circ["s4"], rot, G.centre, opts.singular_tolerance, need_dist=False
    )
    flags = circle_flags(circ, hcl, unobs) | solution_flags_vector(sol.shoulder_singular, sol.distal_singular, sol.missed)
    sel = _sel(ci)
    out.q[sel] = np.column_stack(sol.q)
    out.flags[sel] = flags
    out.elbow[sel] = ch.T
    out.m[sel] = mm.T
    out.branch[sel] = label
    held = np.flatnonzero(label < 0)
    if held.size:
        circ_h = {"xu": tuple(c[held] for c in circ["xu"]), "yu": tuple(c[held] for c in circ["yu"])}
        psi[held] = _swivel(circ_h, mx[held], my[held], mz[held])
    out.swivel[sel] = psi
    _redo_in_order(G, opts, ci, circ, mm, rot, np.flatnonzero(special | sol.tie), out, state, hint)
    nc = ci.size
    tail = [(int(ci[b]), tuple(out.q[int(ci[b])].tolist())) for b in range(max(nc - 3, 0), nc)]
    state["q_hist"] = (state["q_hist"] + tail)[-3:]
    state.update(q=tuple(out.q[int(ci[-1])].tolist()), last=int(ci[-1]))


def _redo_in_order(G, opts, ci, circ, mm, rot, redo, out, state, hint) -> None:
    """Samples ``redo`` of a block whose angles depend on the previous estimates: solved in order by the scalar kernel.

    The same elbow direction; the reference of the discrete choices is the
    previous estimates' extrapolation, as in the streaming step.
    """
    for j in redo:
        i = int(ci[j])
        past = [(int(ci[b]), tuple(out.q[int(ci[b])].tolist())) for b in range(max(j - 3, 0), j)]
        ref, hold = sequence_reference((state["q_hist"] + past)[-3:], i, hint)
        sol = solve_best_bend(
            G, circle_at(circ, j)["n"], tuple(mm[:, j].tolist()), float(circ["c4"][j]), float(circ["s4"][j]),
            tuple(float(c[j]) for c in rot), ref, opts.singular_tolerance, True, hold,
        )  # fmt: skip
        out.q[i] = sol.q
        out.flags[i] = (int(out.flags[i]) & ~SOLUTION_FLAGS) | solution_flags(sol)


def _block_labels(G, opts, ca, cb, recording, rot_all, ci, circ, m0, m1, unobs, state, hint, hint_elbow):
    """The chosen candidate of every sample of a block, in order (``state``'s elbow history updated).

    The samples :func:`~armik_pin.solvers.closed_form.branch.continuing_samples`
    marks keep the previous samples' branch in runs; the others go through
    the scalar rule one by one (plain floats, as the streaming step).

    Returns:
        (label (N,) (-1: swivel held), elbow directions (3, N), elbows (3, N) [m],
        special (N,) bool: angles to redo by the scalar kernel).
    """
    nc = ci.size
    cx, cy, cz = circ["c"]
    rho = circ["rho"]
    e0 = (cx + rho * m0[0], cy + rho * m0[1], cz + rho * m0[2])
    e1 = (cx + rho * m1[0], cy + rho * m1[1], cz + rho * m1[2])
    last = state["last"]
    prev_idx = np.concatenate(([ci[0] - 1 if last is None else last], ci[:-1]))
    continuing = continuing_samples(e0, e1, (ci - prev_idx) > 1, unobs)
    label = np.full(nc, -1, dtype=np.int64)
    ch = np.empty((3, nc))
    mm = np.empty((3, nc))
    sp_idx, sp_lab, sp_m, sp_e = [], [], [], []  # results of the sequential samples
    special = np.zeros(nc, dtype=bool)  # angles redone by the scalar kernel afterwards
    prev_e, prev_m, hist = state["e"], state["m"], list(state["hist"])
    others = np.flatnonzero(~continuing).tolist()
    continuing_l = continuing.tolist()
    unobs_l = unobs.tolist()
    cil = ci.tolist()
    ptr = 0
    k = 0
    force = False
    lab_1 = lab_2 = -1  # labels of the two previous samples
    while k < nc:
        if force or not continuing_l[k]:
            now = cil[k]
            if hist and now - hist[0][0] > HISTORY_SPAN:
                hist = [h for h in hist if now - h[0] <= HISTORY_SPAN]
            if unobs_l[k]:
                m = transport_kernel(SCALAR, circle_at(circ, k), *(prev_m if prev_m is not None else hint_elbow))
                lab = -1
                special[k] = True
            else:
                if prev_e is None:
                    p, r, fa, fb = _sample_inputs(recording, rot_all, now)
                    lab = solve_sample(G, opts, ca, cb, p, r, fa, fb, None, [], now, None, hint, hint_elbow).branch
                    special[k] = True
                else:
                    a0 = (float(e0[0][k]), float(e0[1][k]), float(e0[2][k]))
                    a1 = (float(e1[0][k]), float(e1[1][k]), float(e1[2][k]))
                    lab = nearest_candidate(a0, a1, prev_e, hist, now)
                src = m1 if lab else m0
                m = (float(src[0][k]), float(src[1][k]), float(src[2][k]))
            rk = float(rho[k])
            prev_e = (float(cx[k]) + rk * m[0], float(cy[k]) + rk * m[1], float(cz[k]) + rk * m[2])
            prev_m = m
            sp_idx.append(k)
            sp_lab.append(lab)
            sp_m.append(m)
            sp_e.append(prev_e)
            hist = [] if lab < 0 else (hist + [(now, prev_e)])[-3:]
            force = lab == -1 or k < 2 or not (lab == lab_1 == lab_2)
            lab_2, lab_1 = lab_1, lab
            k += 1
            continue
        # a run of continuing samples: the previous branch carries on
        while ptr < len(others) and others[ptr] <= k:
            ptr += 1
        stop = others[ptr] if ptr < len(others) else nc
        lab = lab_1
        label[k:stop] = lab
        src_m, src_e = (m1, e1) if lab else (m0, e0)
        for d in range(3):
            mm[d, k:stop] = src_m[d][k:stop]
            ch[d, k:stop] = src_e[d][k:stop]
        end = stop - 1
        prev_e = (float(src_e[0][end]), float(src_e[1][end]), float(src_e[2][end]))
        prev_m = (float(src_m[0][end]), float(src_m[1][end]), float(src_m[2][end]))
        tail = [
            (cil[j], (float(src_e[0][j]), float(src_e[1][j]), float(src_e[2][j]))) for j in range(max(k, stop - 3), stop)
        ]
        hist = (hist + tail)[-3:]
        lab_2 = lab_1 = lab
        k = stop
    if sp_idx:
        label[sp_idx] = sp_lab
        mm[:, sp_idx] = np.array(sp_m).T
        ch[:, sp_idx] = np.array(sp_e).T
    state.update(e=prev_e, hist=hist, m=prev_m)
    return label, mm, ch, special


def _chunk_independent(arm, G, opts, ca, cb, recording, rot_all, height, wrist, init, ci, out) -> None:
    """One block of samples, each on its own with its own hint ``init[i]``."""
    rot, circ, cp, sp, m0, m1, hcl = _chunk_inputs(G, recording, rot_all, height, wrist, ci)
    _store_geometry(out, ci, circ, m0, m1)
    unobs = circ["hr"] < opts.swivel_tolerance
    psi0 = np.arctan2(sp, cp)
    ref = tuple(np.ascontiguousarray(init[ci, k]) for k in range(7))
    tol = opts.singular_tolerance
    a = solve_best_bend_vector(G, circ["n"], m0, circ["c4"], circ["s4"], rot, ref, tol)
    b = solve_best_bend_vector(G, circ["n"], m1, circ["c4"], circ["s4"], rot, ref, tol)
    take_b, _ = prefer_second(VECTOR, a.violation, a.distance, b.violation, b.distance)
    q = np.where(take_b[:, None], np.column_stack(b.q), np.column_stack(a.q))
    ss = np.where(take_b, b.shoulder_singular, a.shoulder_singular)
    ds = np.where(take_b, b.distal_singular, a.distal_singular)
    miss = np.where(take_b, b.missed, a.missed)
    mx, my, mz = (np.where(take_b, y, x) for x, y in zip(m0, m1))
    cx, cy, cz = circ["c"]
    rho = circ["rho"]
    sel = _sel(ci)
    out.q[sel] = q
    out.flags[sel] = circle_flags(circ, hcl, unobs) | solution_flags_vector(ss, ds, miss)
    out.elbow[sel] = np.column_stack((cx + rho * mx, cy + rho * my, cz + rho * mz))
    out.m[sel] = np.column_stack((mx, my, mz))
    out.branch[sel] = take_b.astype(np.int64)
    out.swivel[sel] = np.where(take_b, -psi0, psi0)
    special = unobs | a.shoulder_singular | a.distal_singular | b.shoulder_singular | b.distal_singular
    if any(G.wide):
        special[:] = True
    for j in np.flatnonzero(special):
        i = int(ci[j])
        h = tuple(float(x) for x in init[i])
        p, r, fa, fb = _sample_inputs(recording, rot_all, i)
        res = solve_sample(G, opts, ca, cb, p, r, fa, fb, None, [], i, None, h, reference_elbow(arm, np.array(h)))
        out.put_scalar(i, res)
