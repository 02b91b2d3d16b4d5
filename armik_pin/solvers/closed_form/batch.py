"""The closed form over a whole recording (method ``analytic``'s :func:`estimate`), vectorised over samples.

Blocks of ``chunk_size`` samples run the kernels on numpy arrays, in four phases:

1. geometry (:func:`_chunk_geometry`, independent per block): plausibility,
   height, hand rotation, wrist, the swivel circles and candidates, and which
   samples continue their branch
   (:func:`~armik_pin.solvers.closed_form.branch.continuing_samples`) or read
   their choice from the table of every history
   (:func:`~armik_pin.solvers.closed_form.branch.history_table`);
2. the candidate choice, in order (:func:`~armik_pin.solvers.closed_form.labels.block_labels`);
3. the angles of every sample given its choice (:func:`_chunk_angles`, independent per block);
4. in order: samples whose angles depend on the previous estimates (a held
   swivel, a limit tie, a singular group, a first sample) are redone by the
   scalar kernel of :mod:`~armik_pin.solvers.closed_form.sample`.

With the option ``threads`` above 1, phases 1 and 3 run on a pool of threads
(numpy releases the GIL in its loops), 2 and 4 on the caller's; the blocks
are the same whatever the thread count, so is every number. The result is that of feeding the samples to
:class:`~armik_pin.solvers.closed_form.streaming.AnalyticEstimator` (to rounding).
Base frame, metres, radians.
"""

from __future__ import annotations

import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import numpy.typing as npt

from ...exceptions import InputError
from ...inputs import QUATERNION_NORM, check_initial, plausible_rows
from ...io.recording import Recording, rotation_components
from ...result import Estimate
from .bend import SINGULAR_TOLERANCE, solve_best_bend, solve_best_bend_vector
from .branch import continuing_samples, history_samples, history_table, prefer_second, sequence_reference
from .flags import (FLAG_MISSING, SOLUTION_FLAGS, circle_flags, solution_flags, solution_flags_vector,
                    status_array)  # fmt: skip
from .height import height_coefficients, height_from_readings
from .compiled import continuing_library
from .hinted import INPUT, N_OUT, NX, OUTPUT
from .labels import block_labels
from .sample import ClosedFormOptions, Sample, reference_elbow, solve_sample
from .state import NS
from .streaming import solve_step
from ..backends import VECTOR
from .swivel import SWIVEL_TOLERANCE, candidates_kernel, circle_at, circle_kernel, geometry, wrist_kernel

__all__ = ["ESTIMATE_OPTIONS", "estimate"]


class _Batch:
    """Output arrays of the batch estimator, filled block by block (rows of different blocks by different threads)."""

    def __init__(self, n: int) -> None:
        self.q = np.empty((n, 7))
        self.flags = np.empty(n, dtype=np.int64)
        self.cands = np.empty((n, 2, 3))
        self.elbow = np.empty((n, 3))
        self.branch = np.empty(n, dtype=np.int64)
        self.swivel = np.empty(n)
        self.centre = np.empty((n, 3))
        self.normal = np.empty((n, 3))
        self.radius = np.empty(n)
        self.height = np.empty(n)
        self.wrist = np.empty((n, 3))

    def mark_missing(self, missing) -> None:
        """NaN, ``FLAG_MISSING`` and branch -1 on the rows ``missing`` ((N,) bool or indices)."""
        for a in (self.q, self.cands, self.elbow, self.swivel, self.centre, self.normal, self.radius, self.height,
                  self.wrist):  # fmt: skip
            a[missing] = np.nan
        self.flags[missing] = FLAG_MISSING
        self.branch[missing] = -1

    def put_scalar(self, i: int, out: Sample) -> None:
        self.q[i] = out.q
        self.flags[i] = out.flags
        self.elbow[i] = out.elbow
        self.branch[i] = out.branch
        self.swivel[i] = out.swivel


#: Options of :func:`estimate` and their defaults.
ESTIMATE_OPTIONS = {
    "swivel_tolerance": SWIVEL_TOLERANCE,
    "singular_tolerance": SINGULAR_TOLERANCE,
    "independent": False,
    "chunk_size": 8192,
    "jit": None,
    "threads": 1,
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
            ``threads`` (threads of the numpy kernels' independent phases,
            default 1: none; the same numbers whatever the count; on a
            shared 2-core machine 2 threads were no faster: numpy's loops
            over a block are short, and the threads queue for the GIL
            between them); ``jit`` (``True``: run a
            sequence through the compiled loop over samples of
            :mod:`~armik_pin.solvers.closed_form.compiled`, the streaming
            step's kernel, compiled once per arm and process in about 1 s,
            on one thread; ``None``, the default, or ``False``: the numpy
            kernels, faster on a 2-core machine; the same numbers to 1e-12 rad).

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
    opts, independent, chunk_size, jit, threads = _parse_options(recording, options)
    n = len(recording)
    G = geometry(arm)
    ca, cb = height_coefficients(arm)
    init = check_initial(arm, initial, n)
    if independent and (init is None or init.ndim == 1):
        init = np.broadcast_to(np.array(G.centre) if init is None else init, (n, 7))
    per_sample = init is not None and init.ndim == 2
    hint = tuple(init) if (init is not None and not per_sample) else G.centre
    hint = tuple(float(x) for x in hint)
    hint_elbow = reference_elbow(arm, np.array(hint))
    loop = None if per_sample else _loop_for(G, jit)
    if loop is not None:
        out = _sequential_compiled(loop, G, opts, ca, cb, recording, hint, hint_elbow, chunk_size)
    else:
        out = _numpy_batch(arm, G, opts, ca, cb, recording, init if per_sample else None, hint, hint_elbow,
                           chunk_size, threads)  # fmt: skip
    return _as_estimate(arm, recording, out, time.perf_counter() - t_start)


def _numpy_batch(arm, G, opts, ca, cb, recording, init, hint, hint_elbow, chunk_size, threads) -> _Batch:
    """The numpy kernels over the recording in blocks: a sequence (``init`` None) or every
    sample on its own with its own hint (``init`` (N, 7) [rad])."""
    n = len(recording)
    out = _Batch(n)
    starts = range(0, n, chunk_size)

    def block(i):
        a = starts[i]
        return _chunk_geometry(G, opts, ca, cb, recording, a, min(a + chunk_size, n), out, init is None)

    if init is not None:
        _pipeline(len(starts), block, lambda blk: None, lambda blk, _: _chunk_independent(G, opts, blk, init, out),
                  lambda blk, redo: _redo_independent(arm, G, opts, ca, cb, blk, init, redo, out), threads)  # fmt: skip
        return out
    state = {"e": None, "hist": [], "m": None, "q_hist": []}

    def labels(blk):
        return block_labels(G, opts, ca, cb, blk, state, hint, hint_elbow)

    def angles(blk, chosen):
        return _chunk_angles(G, opts, blk, *chosen, out)

    def finish(blk, done):
        _redo_in_order(G, opts, blk, *done, out, state, hint)

    _pipeline(len(starts), block, labels, angles, finish, threads)
    return out


def _pipeline(n_blocks: int, geometry_of, labels_of, angles_of, finish, threads: int) -> None:
    """The four phases of every block: ``geometry_of(i)`` and ``angles_of(blk, labels)`` on a pool of
    ``threads`` threads (independent per block), ``labels_of(blk)`` and ``finish(blk, angles)`` (``None``:
    nothing) in block order on this thread. A block ``None`` (every sample missing) is skipped."""
    if threads <= 1 or n_blocks < 2:
        for i in range(n_blocks):
            blk = geometry_of(i)
            if blk is not None:
                done = angles_of(blk, labels_of(blk))
                if finish is not None:
                    finish(blk, done)
        return
    with ThreadPoolExecutor(threads) as pool:
        ahead = deque(pool.submit(geometry_of, i) for i in range(min(threads + 1, n_blocks)))
        submitted = len(ahead)
        pending = deque()
        for _ in range(n_blocks):
            blk = ahead.popleft().result()
            if submitted < n_blocks:
                ahead.append(pool.submit(geometry_of, submitted))
                submitted += 1
            if blk is not None:
                pending.append((blk, pool.submit(angles_of, blk, labels_of(blk))))
            while pending and (len(pending) > threads or pending[0][1].done()):
                blk, fut = pending.popleft()
                done = fut.result()
                if finish is not None:
                    finish(blk, done)
        while pending:
            blk, fut = pending.popleft()
            done = fut.result()
            if finish is not None:
                finish(blk, done)


def _as_estimate(arm, recording: Recording, out: _Batch, elapsed: float) -> Estimate:
    """The batch's results as the method's :class:`~armik_pin.result.Estimate` (``elapsed`` [s])."""
    n = len(recording)
    status = status_array(out.flags)
    return Estimate(
        t=recording.t.copy(),
        q=out.q,
        status=status,
        joint_names=tuple(arm.joint_names),
        method="analytic",
        elbow_height=out.height,
        timing={"total": elapsed, "per_sample": elapsed / max(n, 1)},
        extra={
            "elbow_candidates": out.cands,
            "branch": out.branch,
            "swivel_angle": out.swivel,
            "elbow": out.elbow,
            "wrist": out.wrist,
            "circle_centre": out.centre,
            "circle_normal": out.normal,
            "circle_radius": out.radius,
            "flags": out.flags,
        },
    )


def _parse_options(recording, options: dict) -> tuple[ClosedFormOptions, bool, int, bool | None, int]:
    """The options of :func:`estimate` checked: (tolerances, independent, chunk size, jit, threads).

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
    threads = opt["threads"]
    if isinstance(threads, bool) or not (isinstance(threads, int) and threads >= 1):
        raise InputError(f"threads must be a positive integer, got {threads!r}")
    opts = ClosedFormOptions(opt["swivel_tolerance"], opt["singular_tolerance"])
    return opts, bool(opt["independent"]), chunk_size, jit, threads


def _loop_for(G, jit):
    """The compiled loop over samples to run a sequence with (``None``: the numpy kernels)."""
    return continuing_library(G, True) if jit else None


def _sequential_compiled(loop, G, opts, ca, cb, recording, hint, hint_elbow, block) -> _Batch:
    """The whole recording in order through the compiled loop (the streaming step's kernel).

    Blocks of ``block`` rows: the loop runs the continuing kernel row after
    row (the plausibility test of :func:`~armik_pin.inputs.plausible_sample`
    included) and stops at a sample it leaves to Python (a first sample, a
    held swivel, a bend tie, a singular group), which
    :func:`~armik_pin.solvers.closed_form.streaming.solve_step` solves from
    the same state, as the streaming estimator does; then the loop goes on.

    Returns:
        The :class:`_Batch` (NaN where missing).
    """
    n = len(recording)
    b = min(block, n)
    rot_all = recording.hand_rotation()
    out = _Batch(n)
    height, wrist = out.height, out.wrist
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
    return out


def _sample_inputs(recording, rot_all, i):
    p = recording.hand_position[i].tolist()
    r = rot_all[i].tolist()
    return p, (*r[0], *r[1], *r[2]), recording.acc_a[i].tolist(), recording.acc_b[i].tolist()


class _Chunk:
    """One block of valid samples (phase 1, :func:`_chunk_geometry`): inputs as component rows and geometry.

    Attributes:
        ci: Sample indices (M,); sel: the same as a slice where contiguous.
        pos, fa, fb: Hand position [m] and readings [m/s²] (3 rows (M,) each); rot: hand rotation (9 rows).
        circ, cp, sp, m0, m1, hcl: :func:`~armik_pin.solvers.closed_form.swivel.circle_kernel` and
            :func:`~armik_pin.solvers.closed_form.swivel.candidates_kernel` of the block.
        e0, e1: The two elbow candidates (3 rows) [m]; unobs: (M,) swivel held.
        continuing, table_rows, table: See :func:`~armik_pin.solvers.closed_form.labels.block_labels`
            (a sequence only).
    """

    def sample_inputs(self, j: int):
        """Sample ``j`` of the block as the scalar kernels take it: (p, rot, fa, fb) (floats)."""
        return ([float(c[j]) for c in self.pos], tuple(float(c[j]) for c in self.rot), [float(c[j]) for c in self.fa],
                [float(c[j]) for c in self.fb])  # fmt: skip


def _rows_of(a: np.ndarray, sel) -> tuple:
    """The columns of ``a[sel]`` ((M, k)) as k contiguous rows (M,)."""
    t = a[sel].T.copy()
    return tuple(t)


def _chunk_geometry(G, opts, ca, cb, recording, a: int, b: int, out: _Batch, sequence: bool) -> _Chunk | None:
    """Phase 1 of the samples ``a:b``: the independent per-sample work, its outputs written into ``out``.

    Returns:
        The :class:`_Chunk` of the valid samples (``None``: none).
    """
    valid = plausible_rows(recording, G.s, slice(a, b))
    blk = _Chunk()
    if valid.all():
        blk.ci, blk.sel = np.arange(a, b), slice(a, b)
    else:
        out.mark_missing(a + np.flatnonzero(~valid))
        blk.ci = blk.sel = a + np.flatnonzero(valid)
        if not blk.ci.size:
            return None
    sel = blk.sel
    blk.pos, blk.fa, blk.fb = (_rows_of(x, sel) for x in (recording.hand_position, recording.acc_a, recording.acc_b))
    blk.rot = rotation_components(*_rows_of(recording.hand_quaternion, sel))
    h = height_from_readings(ca, cb, blk.fa, blk.fb)
    w = wrist_kernel(G, blk.pos, blk.rot)
    circ = blk.circ = circle_kernel(VECTOR, G, *w)
    blk.cp, blk.sp, m0, m1, blk.hcl = candidates_kernel(VECTOR, circ, h)
    blk.m0, blk.m1 = m0, m1
    rho = circ["rho"]
    blk.e0 = tuple(c + rho * x for c, x in zip(circ["c"], m0))
    blk.e1 = tuple(c + rho * x for c, x in zip(circ["c"], m1))
    out.height[sel] = h
    out.radius[sel] = rho
    for k in range(3):
        out.wrist[sel, k] = w[k]
        out.cands[sel, 0, k] = blk.e0[k]
        out.cands[sel, 1, k] = blk.e1[k]
        out.centre[sel, k] = circ["c"][k]
        out.normal[sel, k] = circ["n"][k]
    blk.unobs = circ["hr"] < opts.swivel_tolerance
    if sequence:
        gap = np.zeros(blk.ci.size, dtype=bool)
        gap[1:] = np.diff(blk.ci) > 1
        blk.continuing = continuing_samples(blk.e0, blk.e1, gap, blk.unobs)
        # samples taken one by one (not continuing, or just after one: their history may have switched)
        one = ~blk.continuing
        one[1:] |= ~blk.continuing[:-1]
        one[2:] |= ~blk.continuing[:-2]
        blk.table_rows = np.flatnonzero(one & history_samples(gap, blk.unobs))
        blk.table = history_table(blk.e0, blk.e1, blk.table_rows)
    return blk


def _swivel(circ, mx, my, mz):
    xu, yu = circ["xu"], circ["yu"]
    return np.arctan2(mx * yu[0] + my * yu[1] + mz * yu[2], mx * xu[0] + my * xu[1] + mz * xu[2])


def _put_angles(out: _Batch, sel, sol, flags) -> None:
    for j in range(7):
        out.q[sel, j] = sol.q[j]
    out.flags[sel] = flags


def _chunk_angles(G, opts, blk: _Chunk, label, held, special, out: _Batch):
    """Phase 3: the angles of every sample of a block given its chosen candidate (``label``, ``held``:
    :func:`~armik_pin.solvers.closed_form.labels.block_labels`), written into ``out``.

    Returns:
        (elbow directions (3 rows), block indices whose angles phase 4 redoes).
    """
    circ = blk.circ
    one = label == 1
    mm = tuple(np.where(one, b, a) for a, b in zip(blk.m0, blk.m1))
    ch = tuple(np.where(one, b, a) for a, b in zip(blk.e0, blk.e1))
    for j, (m, e) in held.items():
        for d in range(3):
            mm[d][j] = m[d]
            ch[d][j] = e[d]
    psi0 = np.arctan2(blk.sp, blk.cp)
    psi = np.where(label >= 0, np.where(one, -psi0, psi0), np.nan)
    if held:
        h = np.fromiter(held, dtype=np.int64, count=len(held))
        circ_h = {"xu": tuple(c[h] for c in circ["xu"]), "yu": tuple(c[h] for c in circ["yu"])}
        psi[h] = _swivel(circ_h, mm[0][h], mm[1][h], mm[2][h])
    sol = solve_best_bend_vector(G, circ["n"], mm, circ["c4"], circ["s4"], blk.rot, G.centre, opts.singular_tolerance,
                                 need_dist=False)  # fmt: skip
    sel = blk.sel
    flags = circle_flags(circ, blk.hcl, blk.unobs) | solution_flags_vector(sol.shoulder_singular, sol.distal_singular,
                                                                            sol.missed)  # fmt: skip
    _put_angles(out, sel, sol, flags)
    for d in range(3):
        out.elbow[sel, d] = ch[d]
    out.branch[sel] = label
    out.swivel[sel] = psi
    return mm, np.flatnonzero(special | sol.tie)


def _redo_in_order(G, opts, blk: _Chunk, mm, redo, out: _Batch, state, hint) -> None:
    """Phase 4: samples ``redo`` of a block whose angles depend on the previous estimates, solved in order by
    the scalar kernel (``state``'s estimate history updated).

    The same elbow direction; the reference of the discrete choices is the
    previous estimates' extrapolation, as in the streaming step.
    """
    ci, circ = blk.ci, blk.circ
    for j in redo.tolist():
        i = int(ci[j])
        past = [(int(ci[b]), tuple(out.q[int(ci[b])].tolist())) for b in range(max(j - 3, 0), j)]
        ref, hold = sequence_reference((state["q_hist"] + past)[-3:], i, hint)
        sol = solve_best_bend(
            G, circle_at(circ, j)["n"], tuple(float(c[j]) for c in mm), float(circ["c4"][j]), float(circ["s4"][j]),
            tuple(float(c[j]) for c in blk.rot), ref, opts.singular_tolerance, True, hold,
        )  # fmt: skip
        out.q[i] = sol.q
        out.flags[i] = (int(out.flags[i]) & ~SOLUTION_FLAGS) | solution_flags(sol)
    nc = ci.size
    tail = [(int(ci[b]), tuple(out.q[int(ci[b])].tolist())) for b in range(max(nc - 3, 0), nc)]
    state["q_hist"] = (state["q_hist"] + tail)[-3:]


def _chunk_independent(G, opts, blk: _Chunk, init, out: _Batch) -> np.ndarray:
    """Phase 3 of a block of samples, each on its own with its own hint ``init[i]`` [rad].

    Returns:
        The block indices phase 4 (:func:`_redo_independent`) solves by the scalar kernel.
    """
    circ, rot, ci = blk.circ, blk.rot, blk.ci
    psi0 = np.arctan2(blk.sp, blk.cp)
    ref = tuple(np.ascontiguousarray(init[ci, k]) for k in range(7))
    tol = opts.singular_tolerance
    a = solve_best_bend_vector(G, circ["n"], blk.m0, circ["c4"], circ["s4"], rot, ref, tol)
    b = solve_best_bend_vector(G, circ["n"], blk.m1, circ["c4"], circ["s4"], rot, ref, tol)
    take_b, _ = prefer_second(VECTOR, a.violation, a.distance, b.violation, b.distance)
    q = np.where(take_b[:, None], np.column_stack(b.q), np.column_stack(a.q))
    ss = np.where(take_b, b.shoulder_singular, a.shoulder_singular)
    ds = np.where(take_b, b.distal_singular, a.distal_singular)
    miss = np.where(take_b, b.missed, a.missed)
    sel = blk.sel
    out.q[sel] = q
    out.flags[sel] = circle_flags(circ, blk.hcl, blk.unobs) | solution_flags_vector(ss, ds, miss)
    for d in range(3):
        out.elbow[sel, d] = np.where(take_b, blk.e1[d], blk.e0[d])
    out.branch[sel] = take_b.astype(np.int64)
    out.swivel[sel] = np.where(take_b, -psi0, psi0)
    special = blk.unobs | a.shoulder_singular | a.distal_singular | b.shoulder_singular | b.distal_singular
    if any(G.wide):
        special[:] = True
    return np.flatnonzero(special)


def _redo_independent(arm, G, opts, ca, cb, blk: _Chunk, init, redo, out: _Batch) -> None:
    """Phase 4 of a block of independent samples: ``redo`` by the scalar kernel (this thread: the arm's FK)."""
    ci = blk.ci
    for j in redo.tolist():
        i = int(ci[j])
        h = tuple(float(x) for x in init[i])
        p, r, fa, fb = blk.sample_inputs(j)
        res = solve_sample(G, opts, ca, cb, p, r, fa, fb, None, [], i, None, h, reference_elbow(arm, np.array(h)))
        out.put_scalar(i, res)
