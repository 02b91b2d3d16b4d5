"""The refinement's solver: a damped SQP iteration as one CasADi function, and the loop that runs it.

One iteration for one sample (:func:`iteration_function`) is an expanded
``SX`` function of ``(q, state, p)``: the joint angles [rad] inside the
limits, the solver state (:data:`STATE`) and the sample's parameters (the
layout of :mod:`armik_pin.solvers.refine.problem`). It is a damped SQP with
the exact Hessian of the Lagrangian, the joint limits as an active set
(primal–dual passes over 8×8 KKT solves, so every iterate is inside the
limits), a second-order correction of the height and an exact-penalty
merit with Levenberg damping. :func:`chain` puts :data:`CHAIN` iterations in
one call; :func:`run_iterations` calls it, mapped over the samples still
iterating, through zero-copy buffers (:class:`Evaluator`), until every
sample has met the stopping test. A failed evaluation raises
:class:`~armik_pin.exceptions.SolverError` with CasADi's return code.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from ...exceptions import SolverError

#: The solver state of one sample, in this order: multiplier λ of the height [cost/m], merit
#: penalty ν [cost/m], damping μ, growth factor of μ after a rejected step, 1 while iterating,
#: floor of μ.
STATE = ("multiplier", "penalty", "damping", "growth", "active", "damping_floor")
MULTIPLIER, PENALTY, DAMPING, GROWTH, ACTIVE, DAMPING_FLOOR = range(len(STATE))

#: The state a following solve is warm-started from (:attr:`RefineResult.warm` columns).
WARM = [MULTIPLIER, PENALTY, DAMPING, DAMPING_FLOOR]

#: Warm-start row of a cold start: multiplier, penalty, damping, damping floor.
COLD_START = np.array([0.0, 0.0, 1e-8, 1e-12])

#: The ``info`` output of an iteration: done, converged, 1 if it iterated.
DONE, CONVERGED, ITERATED = range(3)

#: Solver iterations per call of the compiled iteration function.
CHAIN = 3

#: Primal–dual active-set passes of the quadratic step (each adds or releases limits).
QP_PASSES = 4

#: Height error [m] that weighs as much as one unit of cost when ranking two
#: starting configurations (the height has priority).
RANK_HEIGHT_STD = 1e-10

#: Distance [m] from an edge of the height band at which it counts as active.
EDGE_TOL = 1e-9


class Evaluator:
    """Zero-copy evaluation of a CasADi function (optionally mapped over N samples).

    Inputs and outputs are preallocated numpy arrays bound once to the
    function's buffer; :meth:`__call__` copies the inputs in and triggers
    the evaluation.
    """

    def __init__(self, fun: ca.Function, n: int) -> None:
        self.fun = fun if n == 1 else fun.map(n, "serial")
        self.n = n
        self.inputs = [np.zeros((n,) + (fun.size1_in(i) * fun.size2_in(i),)) for i in range(fun.n_in())]
        self.outputs = [np.zeros((n,) + (fun.size1_out(i) * fun.size2_out(i),)) for i in range(fun.n_out())]
        self._buf, self._trigger = self.fun.buffer()
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self.outputs):
            self._buf.set_res(i, memoryview(a))

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for dst, src in zip(self.inputs, args):
            dst[...] = src.reshape(dst.shape)
        self._trigger()
        if self._buf.ret() != 0:
            raise SolverError(
                "evaluation of the refinement residual failed", solver="casadi", backend_message=f"{self.fun.name()} returned {self._buf.ret()}"
            )
        return self.outputs


def _active_set_qp(a, q, g, hd, sc, c, lo, hi):
    """The step ``d`` of ``min ½ dᵀ hd d + gᵀd`` s.t. ``aᵀd = −c`` and the limits, and the multiplier of ``a``.

    :data:`QP_PASSES` primal–dual active-set passes, each an 8×8 KKT solve
    (equilibrated by the diagonal scaling ``sc``): joints at a limit whose
    multiplier has the wrong sign are released, free joints that would cross
    a limit are held at it.
    """
    eye = ca.SX.eye(7)
    held = ca.logic_or(ca.logic_and(q <= lo, g > 0), ca.logic_and(q >= hi, g < 0))
    fix = ca.SX.zeros(7)
    for _pass in range(QP_PASSES):
        free = 1 - held
        af = free * a * sc
        t = 1 / ca.fmax(ca.norm_2(af), 1e-12)
        kkt = ca.SX.zeros(8, 8)
        kkt[:7, :7] = ca.diag(held) @ eye + ca.diag(free) @ (ca.diag(sc) @ hd @ ca.diag(sc))
        kkt[:7, 7] = af * t
        kkt[7, :7] = (af * t).T
        kkt[7, 7] = -1e-20 * t * t
        rhs = ca.vertcat(held * fix / sc - free * sc * g, t * (-c - ca.dot(held * a, fix)))
        sol = ca.solve(kkt, rhs)
        d, lam_new = sol[:7] * sc, sol[7] * t
        used = held
        z = g + hd @ d + a * lam_new
        release = ca.logic_and(held, ca.logic_or(ca.logic_and(q + fix <= lo, z < 0), ca.logic_and(q + fix >= hi, z > 0)))
        new_lo = ca.logic_and(1 - held, q + d < lo)
        new_hi = ca.logic_and(1 - held, q + d > hi)
        keep = ca.logic_and(held, 1 - release)
        fix = new_lo * (lo - q) + new_hi * (hi - q) + keep * fix
        held = ca.logic_or(keep, ca.logic_or(new_lo, new_hi))
    # No joint free in the last solve moves the elbow: no multiplier.
    a_f = a * (1 - used)
    return d, ca.if_else(ca.dot(a_f, a_f) > 1e-16, lam_new, 0)


def _band_step(qp: Callable, h_lo, h_hi, hq, ah, c):
    """The QP step with the height band as an active set of one inequality: ``(d, λ, a)``.

    At an edge (or beyond it) the height's gradient ``ah`` is active; on an
    edge a multiplier of the wrong sign (pulling into the band) releases it.
    For the equality (``h_lo = h_hi``) it is always active.
    """
    band_on = h_hi > h_lo
    at_top = hq >= h_hi - EDGE_TOL
    at_bottom = hq <= h_lo + EDGE_TOL
    a_edge = ah * ca.logic_or(ca.logic_or(at_top, at_bottom), 1 - band_on)
    d_a, lam_a = qp(a_edge)
    wrong = ca.logic_or(
        ca.logic_and(ca.logic_and(at_top, 1 - at_bottom), lam_a < 0),
        ca.logic_and(ca.logic_and(at_bottom, 1 - at_top), lam_a > 0),
    )
    free_band = ca.logic_and(ca.logic_and(band_on, wrong), ca.fabs(c) <= EDGE_TOL)
    d_f, _ = qp(ca.SX.zeros(7))
    d = ca.if_else(free_band, d_f, d_a)
    lam_new = ca.if_else(free_band, 0, lam_a)
    a = ca.if_else(free_band, ca.SX.zeros(7), a_edge)
    return d, lam_new, a


def _corrected_point(q, d, par, height: ca.Function, hd, ah, lo, hi):
    """``q + d`` projected into the limits, then its second-order height correction: ``(q_t, q_t0 - q)``.

    The correction ``δ = −c(q+d) K⁻¹a / (aᵀK⁻¹a)`` is the cheapest pose
    change (in the metric of the QP) that restores the height, with the
    height's own gradient ``ah`` on the free joints (inside the band the
    step's ``a`` is 0, yet a step that leaves the band must be brought back).
    """
    eye = ca.SX.eye(7)
    q_t = ca.fmin(ca.fmax(q + d, lo), hi)
    dq0 = q_t - q
    c_t = height(q_t, par)
    free_t = 1 - ca.logic_or(q_t <= lo, q_t >= hi)
    a_t = ah * free_t
    x = ca.solve(ca.diag(1 - free_t) @ eye + ca.diag(free_t) @ hd, a_t)
    ax = ca.dot(a_t, x)
    q_t = ca.fmin(ca.fmax(q_t - ca.if_else(ax > 0, c_t / ax, 0) * x, lo), hi)
    return q_t, dq0


def _damping(mu, grow, mu_floor, active, actual, predicted):
    """Acceptance and Nielsen's update of the damping ``μ``: ``(accept, μ_new, floor_new)``.

    A step is accepted when the merit decreases. A QP step that does not even
    predict a decrease means negative curvature left in ``H + μD``: ``μ`` was
    too small — remembered as a floor (halved after each success), and ``μ``
    grows fast.
    """
    accept = ca.logic_and(actual > 0, active > 0)
    rho = actual / ca.if_else(predicted > 0, predicted, ca.inf)
    gain = ca.fmax(1.0 / 3.0, 1 - (2 * ca.fmin(ca.fmax(rho, 0), 1) - 1) ** 3)
    indefinite = predicted <= 0
    floor_new = ca.if_else(indefinite, ca.fmax(mu_floor, 2 * mu), ca.if_else(accept, ca.fmax(0.5 * mu_floor, 1e-12), mu_floor))
    mu_new = ca.if_else(accept, ca.fmax(mu * gain, floor_new), ca.if_else(indefinite, 10 * mu, mu * grow))
    mu_new = ca.fmin(ca.fmax(mu_new, 1e-12), 1e15)
    return accept, mu_new, floor_new


def _stopping(dq, accept, actual, predicted, merit, nu_new, c_new, mu_new):
    """The stopping test: ``(done, converged)``.

    Nothing left to gain — the step, the achieved or the predicted decrease
    is below the merit's rounding level (ν|c| at ~1e-16 |c|) — with the
    height met, or the damping saturated. (A predicted decrease well below
    zero is negative curvature, not convergence: μ grows.)
    """
    step_size = ca.mmax(ca.fabs(dq))
    level = 4e-15 * ca.fabs(merit) + 1e-16 * nu_new
    flat = ca.logic_and(predicted <= level, predicted >= -level)
    tiny = ca.logic_or(ca.logic_or(step_size <= 1e-10, ca.logic_and(accept, actual <= level)), flat)
    stalled = mu_new >= 1e15
    done = ca.logic_or(ca.logic_or(ca.logic_and(tiny, ca.fabs(c_new) <= 1e-12), stalled), step_size <= 1e-14)
    converged = ca.logic_and(ca.logic_and(done, 1 - stalled), ca.fabs(c_new) <= 1e-9)
    return done, converged


def iteration_function(step: ca.Function, height: ca.Function, cost_height: ca.Function,
                       lower: np.ndarray, upper: np.ndarray, npar: int, band: tuple[int, int]) -> ca.Function:
    """One solver iteration for one sample as an expanded SX function.

    Inputs: ``q`` (7) inside the limits, ``state`` (:data:`STATE`), ``p`` the
    sample's parameters (``npar``). Outputs: the new ``q`` and ``state`` and
    ``info`` (:data:`DONE`, :data:`CONVERGED`, :data:`ITERATED`). A sample
    whose ``active`` entry is 0 passes through unchanged, so several
    iterations can be chained in one call.

    1. ``f, g, H = ∇²f + λ∇²c, D = diag(JᵀJ), c, a`` at ``q`` (``step``);
    2. the step ``d`` of ``min ½ dᵀ(H + μD)d + gᵀd`` s.t. ``aᵀd = −c`` and
       the limits (:func:`_active_set_qp`, the band by :func:`_band_step`);
    3. projection of ``q + d`` into the limits, then a second-order
       correction of the height (:func:`_corrected_point`);
    4. acceptance when the exact-penalty merit ``f + ν|c|`` (``ν ≥ 2|λ|``)
       decreases, and Nielsen's update of ``μ`` from the ratio of actual to
       predicted decrease (:func:`_damping`). An indefinite ``H`` gives
       rejected steps until ``μD`` dominates it.

    Args:
        step: ``(q, [p; λ]) → (f, g, vec H, D, c, a, ah, h)`` (cost, gradient, Hessian of the
            Lagrangian, diag(JᵀJ), height violation and its gradient, the height's gradient, the height).
        height: ``(q, p) → c``, the height violation [m].
        cost_height: ``(q, p) → (f, c)``.
        lower, upper: Joint limits [rad], (7,).
        npar: Size of a sample's parameters.
        band: Indices of the band's lower and upper height [m] in a sample's parameters.
    """
    lo = ca.DM(lower)
    hi = ca.DM(upper)
    q = ca.SX.sym("q", 7)
    state = ca.SX.sym("state", len(STATE))
    par = ca.SX.sym("p", npar)
    lam, nu, mu, grow, active, mu_floor = (state[i] for i in range(len(STATE)))
    f, g, hess, dsc, c, a, ah, hq = step(q, ca.vertcat(par, lam))
    hess = ca.reshape(hess, 7, 7)
    floor = 1e-10 * (1.0 + ca.mmax(dsc))
    hd = hess + (mu * ca.mmax(dsc) + floor) * ca.SX.eye(7)
    # Symmetric diagonal scaling (equilibration) of the KKT matrix: the
    # hand weights make H ~1e9 while a ~0.3 m/rad.
    sc = 1 / ca.sqrt(ca.fmax(ca.diag(hd), floor))
    d, lam_new, a = _band_step(lambda a_: _active_set_qp(a_, q, g, hd, sc, c, lo, hi), par[band[0]], par[band[1]], hq, ah, c)
    q_t, dq0 = _corrected_point(q, d, par, height, hd, ah, lo, hi)
    f_t, c_t = cost_height(q_t, par)
    nu_new = ca.fmax(nu, 2 * ca.fabs(lam_new))
    merit = f + nu_new * ca.fabs(c)
    merit_t = f_t + nu_new * ca.fabs(c_t)
    dq = q_t - q
    # Predicted decrease from the QP step (before the correction, which
    # only removes the height's second-order error).
    model = f + ca.dot(g, dq0) + 0.5 * ca.dot(dq0, hess @ dq0) + nu_new * ca.fabs(c + ca.dot(a, dq0))
    predicted = merit - model
    actual = merit - merit_t
    accept, mu_new, floor_new = _damping(mu, grow, mu_floor, active, actual, predicted)
    c_new = ca.if_else(accept, c_t, c)
    done, converged = _stopping(dq, accept, actual, predicted, merit, nu_new, c_new, mu_new)
    on = active > 0
    new_state = ca.vertcat(
        ca.if_else(accept, lam_new, lam),
        ca.if_else(on, nu_new, nu),
        ca.if_else(on, mu_new, mu),
        ca.if_else(on, ca.if_else(accept, 2.0, 2.0 * grow), grow),
        ca.if_else(on, 1 - done, 0),
        ca.if_else(on, floor_new, mu_floor),
    )
    # (done, converged, iterations done) — an inactive sample passes through.
    info = ca.vertcat(ca.if_else(on, done, 1), ca.if_else(on, converged, 0), on)
    return ca.Function("refine_iteration", [q, state, par], [ca.if_else(accept, q_t, q), new_state, info], ["q", "state", "p"], ["q_new", "state_new", "info"])


def chain(one: ca.Function, k: int, err: ca.Function | None = None) -> ca.Function:
    """``k`` iterations in one call (an MX function calling ``one`` k times).

    Same inputs and outputs as ``one``; info = (done, converged,
    iterations done): one Python call per ``k`` iterations. With
    ``err`` (the hand/height error function) there is a second start
    ``q_alt`` after ``q``; the iterations begin at the one of lower merit
    ``f + |c| / 1e-10 m`` (the height first, :data:`RANK_HEIGHT_STD`).
    """
    q0 = ca.MX.sym("q", one.size1_in(0))
    s0 = ca.MX.sym("state", one.size1_in(1))
    par = ca.MX.sym("p", one.size1_in(2))
    inputs, names = [q0, s0, par], ["q", "state", "p"]
    q, state = q0, s0
    if err is not None:
        q_alt = ca.MX.sym("q_alt", one.size1_in(0))
        _, c0, f0 = err(q0, par)
        _, c1, f1 = err(q_alt, par)
        q = ca.if_else(f1 + ca.fabs(c1) / RANK_HEIGHT_STD < f0 + ca.fabs(c0) / RANK_HEIGHT_STD, q_alt, q0)
        inputs, names = [q0, q_alt, s0, par], ["q", "q_alt", "state", "p"]
    conv = ca.MX(0)
    count = ca.MX(0)
    for _ in range(k):
        q, state_new, info = one(q, state, par)
        conv = ca.if_else(state[ACTIVE] > 0, info[CONVERGED], conv)
        count = count + info[ITERATED]
        state = state_new
    info = ca.vertcat(1 - state[ACTIVE], conv, count)
    return ca.Function("refine_iterations", inputs, [q, state, info], names, ["q_new", "state_new", "info"])


def start_state(n: int, position_std: float, warm: np.ndarray | None) -> np.ndarray:
    """The solver state of ``n`` samples at the start, (n, len(STATE)).

    ν, the penalty of the height in the merit [cost/m], is from the first
    moment on at least the cost of moving the hand by 1 m
    (``1 / position_std²``), so a step cannot trade the height for the hand
    pose before λ is known. ``warm`` (n, 4) (:data:`WARM` of a previous
    solve; rows of :data:`COLD_START` are cold starts) gives the multiplier,
    the damping and its floor; the penalty restarts from the multiplier, not
    from the previous solve's (possibly inflated) penalty.
    """
    state = np.tile([0.0, 1.0 / position_std**2, 1e-8, 2.0, 1.0, 1e-12], (n, 1))
    if warm is not None:
        state[:, [MULTIPLIER, DAMPING, DAMPING_FLOOR]] = np.clip(warm[:, [0, 2, 3]], [-np.inf, 1e-12, 1e-12], [np.inf, 1e12, 1e12])
        state[:, PENALTY] = np.maximum(state[:, PENALTY], 2.0 * np.abs(warm[:, 0]))
    return state


def run_iterations(evaluator: Callable[[str, int], Evaluator], q: np.ndarray, alt: np.ndarray, par: np.ndarray,
                   state: np.ndarray, max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Iterate every sample until each has met the stopping test (batched, zero-copy).

    The first call (``evaluator("first", n)``: :func:`chain` with the error
    function) starts each sample at the better of ``q`` and ``alt``. The
    samples still iterating are kept compacted (one mapped call of
    ``evaluator("iterate", m)`` per :data:`CHAIN` iterations for all of
    them) until done, or ``max_iter`` iterations.

    Returns:
        ``(q, iterations, converged, state)``; ``q`` and ``state`` are updated in place.
    """
    n = q.shape[0]
    converged = np.zeros(n, dtype=bool)
    idx = np.arange(n)
    qa, sa, pa = q.copy(), state.copy(), par
    ev = evaluator("iterate", n)
    count = np.zeros(n, dtype=int)
    for call in range(0, max_iter, CHAIN):
        if call == 0:
            qn, sn, info = evaluator("first", n)(qa, alt, sa, pa)
        else:
            qn, sn, info = ev(qa, sa, pa)
        qa, sa = qn.copy(), sn.copy()
        count[idx] += info[:, ITERATED].astype(int)
        done = info[:, DONE] > 0
        if done.any():
            fin = idx[done]
            q[fin], state[fin] = qa[done], sa[done]
            converged[fin] = info[done, CONVERGED] > 0
            keep = ~done
            idx = idx[keep]
            if idx.size == 0:
                break
            qa, sa, pa = qa[keep], sa[keep], pa[keep]
            ev = evaluator("iterate", idx.size)
    if idx.size:
        q[idx], state[idx] = qa, sa
    return q, count, converged, state
