"""Speed and accuracy of ``refined`` (and ``refined_window``) against the closed form.

Speed: median cost of a streaming ``RefinedEstimator.step`` (all samples,
and the samples that need a solve), of the batch ``estimate(method="refined")``
amortised over a recording, and of the solver alone against the
alternatives (the same algorithm interpreted instead of compiled, CasADi
``sqpmethod`` with a Gauss–Newton Hessian and ``qrqp`` called through
``Function.buffer()``, IPOPT), each also as a ratio to one
``pinocchio.framesForwardKinematics`` call measured in the same run.

Accuracy: per-joint RMS angle error [deg] of ``analytic`` and ``refined`` on
the simulated sessions of the filtering benchmark (every task, 100 Hz,
ADXL202, robot-encoder hand pose, both sensors 1 cm off the upper-arm
axis), with the shipped model and with a subject whose shoulder flexion
goes beyond the model's limit (sessions simulated with the shipped arm,
estimated with a model whose shoulder-flexion upper limit is
:data:`NARROW_FLEXION_DEG`); and ``refined_window`` against ``smoother``.

Run: ``python benchmarks/bench_refine.py [--seeds 3] [--window-seeds 1] [--tasks reach_forward,...]``
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from armik_pin.model.anthropometry import ArmParameters, generate_urdf
from armik_pin.estimate import METHODS, estimate
from armik_pin.metrics import error_report
from armik_pin.model.arm import ArmModel
from armik_pin.sim.tasks import TASKS
from armik_pin.model.noise import ADXL202, ROBOT_ENCODERS
from armik_pin.sim.simulate import off_axis_placements, simulate_session
from armik_pin.solvers.refine import pointwise as refine
from armik_pin.solvers.refine.symbolic import se3_residual
from timing import fk_us, median_us

#: Shoulder-flexion upper limit [deg] of the model the "beyond the limits" subject is estimated with.
NARROW_FLEXION_DEG = 50.0


def narrow_model(tmp: Path) -> ArmModel:
    """The shipped arm with the shoulder-flexion upper limit at NARROW_FLEXION_DEG, sensors 1 cm off axis."""
    params = ArmParameters.from_height()
    limits = dict(params.limits_deg)
    limits["shoulder_flexion"] = (limits["shoulder_flexion"][0], NARROW_FLEXION_DEG)
    path = tmp / "narrow.urdf"
    path.write_text(generate_urdf(dataclasses.replace(params, limits_deg=limits)))
    plain = ArmModel.from_urdf(path)
    return ArmModel.from_urdf(path, accelerometers=off_axis_placements(plain, offset=0.01))


# ----------------------------------------------------------------------- speed
def streaming(arm: ArmModel, rec) -> dict[str, float]:
    est = refine.RefinedEstimator(arm)
    n = len(rec)
    poses = [(rec.hand_position[k], rec.hand_quaternion[k]) for k in range(n)]
    ts = np.empty(n)
    solved = np.zeros(n, dtype=bool)
    iters = np.zeros(n)
    for k in range(n):
        est.last = None
        t0 = time.perf_counter()
        est.step(poses[k], rec.acc_a[k], rec.acc_b[k])
        ts[k] = time.perf_counter() - t0
        if est.last is not None:
            solved[k] = True
            iters[k] = est.last.iterations[0]
    out = {"all": float(np.median(ts) * 1e6), "fraction solved": float(solved.mean())}
    if solved.any():
        out["solved median"] = float(np.median(ts[solved]) * 1e6)
        out["solved p90"] = float(np.percentile(ts[solved], 90) * 1e6)
        out["iterations"] = float(np.median(iters[solved]))
    return out


def batch(arm: ArmModel, rec, repeats: int = 3) -> dict[str, float]:
    runs = []
    for _ in range(repeats):
        e = estimate(arm, rec, method="refined")
        runs.append((e.timing["analytic"] + e.timing["refine"], e.timing["refine"], e.timing["n_refined"]))
    total, ref, nref = (float(np.median([r[i] for r in runs])) for i in range(3))
    return {
        "per sample (amortised)": total / len(rec) * 1e6,
        "per solved sample": ref / max(nref, 1.0) * 1e6,
        "fraction solved": nref / len(rec),
    }


def solved_problems(arm: ArmModel, rec, limit: int = 150):
    """(start, pos, rot, h_target, q_prev, refined q) of the samples ``refined`` had to solve.

    Every solver gets the streaming warm start: the previous sample's solution.
    """
    e = estimate(arm, rec, method="refined")
    idx = np.flatnonzero(e.extra["refined"] & (np.arange(len(rec)) > 0))[:limit]
    prev = e.q[idx - 1]
    problem = refine.problem_for(arm)
    h = problem.height_target(e.elbow_height[idx])
    return prev, rec.hand_position[idx], rec.hand_rotation()[idx], h, prev, e.q[idx]


def casadi_nlps(problem: refine.RefinementProblem):
    """The same per-sample problem as a CasADi NLP (for sqpmethod and IPOPT)."""
    arm, sym, w = problem.arm, problem.sym, problem.weights
    q = sym.q
    pm, rm, h, qp = ca.SX.sym("pm", 3), ca.SX.sym("Rm", 3, 3), ca.SX.sym("h"), ca.SX.sym("qp", 7)
    rot, pos = sym.frame_expr(arm.hand_frame)
    e = se3_residual(rot, pos, rm, pm)
    r = ca.vertcat(e[:3] / w.position_std, e[3:] / w.orientation_std, (q - qp) / w.prior_std)
    par = ca.vertcat(pm, ca.vec(rm), h, qp)
    nlp = {"x": q, "p": par, "f": 0.5 * ca.dot(r, r), "g": sym.elbow_height_expr - h}
    jac = ca.jacobian(r, q)
    lf, lg = ca.SX.sym("lf"), ca.SX.sym("lg")
    gn = ca.Function("gn_hess", [q, par, lf, lg], [lf * (jac.T @ jac) + lg * ca.hessian(sym.elbow_height_expr, q)[0]])
    quiet = {"print_time": False, "error_on_fail": False}
    sqp = ca.nlpsol(
        "sqp",
        "sqpmethod",
        nlp,
        dict(
            quiet,
            qpsol="qrqp",
            hess_lag=gn,
            print_header=False,
            print_iteration=False,
            print_status=False,
            max_iter=50,
            tol_pr=1e-10,
            tol_du=1e-6,
            qpsol_options={"print_iter": False, "print_header": False, "error_on_fail": False},
        ),
    )
    ipopt = ca.nlpsol("ipopt", "ipopt", nlp, dict(quiet, **{"ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10, "ipopt.bound_relax_factor": 0.0}))
    return sqp, ipopt


def alternatives(arm: ArmModel, rec, fk: float) -> list[tuple[str, float, float, float, float]]:
    """Per solver: median µs per solve, ×FK, fraction of solutions as good as the best found
    (feasible: limits and height to 1e-6 m; cost within 1e-6 relative of the lowest of all solvers),
    fraction of NLP successes (the solver's own flag)."""
    start, pos, rot, h, prev, _ = solved_problems(arm, rec)
    n = start.shape[0]
    problem = refine.problem_for(arm)
    results = []
    plain = refine.RefinementProblem(arm, problem.weights, jit=False)
    rows = []
    for label, p in (("refined solver, compiled (JIT)", problem), ("refined solver, interpreted SX", plain)):
        out = np.empty((n, 7))

        def one(i, p=p, out=out):
            out[i] = p.solve(start[i : i + 1], pos[i : i + 1], rot[i : i + 1], h[i : i + 1], prev[i : i + 1]).q[0]

        t = median_us(one, n)
        rows.append([label, t, t / fk, None, 1.0])
        results.append(out.copy())
    t0 = time.perf_counter()
    res = problem.solve(start, pos, rot, h, prev)
    t_all = (time.perf_counter() - t0) / n * 1e6
    rows.append([f"refined solver, {n} samples in one call", t_all, t_all / fk, None, 1.0])
    results.append(res.q.copy())
    sqp, ipopt = casadi_nlps(problem)
    par = np.concatenate([pos, rot.transpose(0, 2, 1).reshape(n, 9), h[:, None], prev], axis=1)
    # sqpmethod through Function.buffer() (zero-copy numpy memoryviews)
    buf, trigger = sqp.buffer()
    x0, pp = np.zeros(7), np.zeros(20)
    lbx, ubx, zero1 = arm.lower.copy(), arm.upper.copy(), np.zeros(1)
    lam_x0, lam_g0 = np.zeros(7), np.zeros(1)
    for i, a in enumerate((x0, pp, lbx, ubx, zero1, zero1, lam_x0, lam_g0)):
        buf.set_arg(i, memoryview(a))
    xo, fo, go, lxo, lgo, lpo = np.zeros(7), np.zeros(1), np.zeros(1), np.zeros(7), np.zeros(1), np.zeros(20)
    for i, a in enumerate((xo, fo, go, lxo, lgo, lpo)):
        buf.set_res(i, memoryview(a))
    out = np.empty((n, 7))
    ok = np.zeros(n, dtype=bool)

    def one_sqp(i):
        x0[:] = start[i]
        pp[:] = par[i]
        trigger()
        out[i] = xo

    t = median_us(one_sqp, n)
    for i in range(n):  # success flags need the ordinary call (no stats through the buffer)
        sqp(x0=start[i], p=par[i], lbx=arm.lower, ubx=arm.upper, lbg=0.0, ubg=0.0)
        ok[i] = bool(sqp.stats()["success"])
    rows.append(["sqpmethod + qrqp, GN Hessian, buffer", t, t / fk, None, float(ok.mean())])
    results.append(out.copy())
    out = np.full((n, 7), np.nan)
    m = min(n, 40)

    def one_ipopt(i):
        sol = ipopt(x0=start[i], p=par[i], lbx=arm.lower, ubx=arm.upper, lbg=0.0, ubg=0.0)
        out[i] = np.asarray(sol["x"]).ravel()
        ok[i] = ipopt.stats()["return_status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")

    t = median_us(one_ipopt, m)
    rows.append(["IPOPT (ordinary call, first 40)", t, t / fk, None, float(ok[:m].mean())])
    results.append(out)
    # quality: feasible and as cheap as the best solver's answer
    cost = np.full((len(results), n), np.inf)
    for i, qs in enumerate(results):
        good = np.all(np.isfinite(qs), axis=1)
        if not good.any():
            continue
        qg = np.clip(qs[good], arm.lower - 1.0, arm.upper + 1.0)
        _, c = problem.errors(qg, pos[good], rot[good], h[good])
        feas = arm.within_limits(qg, 1e-9) & (np.abs(c) <= 1e-6)
        val = problem.cost(qg, pos[good], rot[good], prev[good])
        cost[i, np.flatnonzero(good)[feas]] = val[feas]
    best = cost.min(axis=0)
    for i, row in enumerate(rows):
        counted = n if i < len(rows) - 1 else m
        row[3] = float(np.mean(cost[i, :counted] <= best[:counted] * (1 + 1e-6) + 1e-9))
    return [tuple(r) for r in rows]


# -------------------------------------------------------------------- accuracy
def _short(names):
    return [n.replace("shoulder_", "sh_").replace("forearm_", "fa_").replace("wrist_", "wr_").replace("elbow_", "el_") for n in names]


def _table(title: str, names, rows: dict[str, np.ndarray]) -> None:
    print(f"\n{title}")
    print(f"{'method':<16}" + "".join(f"{s:>12}" for s in _short(names)) + f"{'mean':>9}")
    for m, r in rows.items():
        print(f"{m:<16}" + "".join(f"{v:12.3f}" for v in r) + f"{r.mean():9.3f}")


def accuracy(sim_arm: ArmModel, est_arm: ArmModel, tasks, seeds: int, methods) -> tuple[dict, dict]:
    """Mean RMS [deg] per method over tasks × seeds, and sample statistics."""
    rms = {m: [] for m in methods}
    stats = {"beyond limits": [], "solved": [], "height_slack": [], "time refined [s]": []}
    for task in tasks:
        for seed in range(seeds):
            rec = simulate_session(sim_arm, task, rate=100.0, accel_noise=ADXL202, pose_noise=ROBOT_ENCODERS, seed=seed)
            ref = rec.reference_array(sim_arm.joint_names)
            stats["beyond limits"].append(float(np.mean(~est_arm.within_limits(ref))))
            for m in methods:
                e = estimate(est_arm, rec, method=m)
                rms[m].append(error_report(e.q, ref).rms_deg)
                if m == "refined":
                    stats["solved"].append(float(e.extra["refined"].mean()))
                    stats["height_slack"].append(float(np.mean(e.status == "height_slack")))
                    stats["time refined [s]"].append(e.timing["analytic"] + e.timing["refine"])
    return {m: np.mean(v, axis=0) for m, v in rms.items()}, {k: float(np.mean(v)) for k, v in stats.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--window-seeds", type=int, default=1)
    parser.add_argument("--tasks", default=",".join(TASKS))
    args = parser.parse_args()
    tasks = [t for t in args.tasks.split(",") if t]
    base = ArmModel.default()
    arm = ArmModel.default(accelerometers=off_axis_placements(base, offset=0.01))
    tmp = Path(tempfile.mkdtemp())
    narrow = narrow_model(tmp)
    print("arm: shipped, sensors 1 cm off axis; 100 Hz; ADXL202; ROBOT_ENCODERS")
    print(f"narrow model: shoulder_flexion upper limit {NARROW_FLEXION_DEG:g} deg (shipped: 180 deg)")

    # ---- speed
    fk = fk_us(arm)
    rec = simulate_session(arm, "random_reaches", rate=100.0, accel_noise=ADXL202, pose_noise=ROBOT_ENCODERS, seed=0)
    for a in (arm, narrow):
        refine.problem_for(a)  # build (and compile) once, outside the timings
    print(f"\nspeed, one random_reaches session ({len(rec)} samples), one core; framesForwardKinematics {fk:.2f} µs")
    print(f"{'':<46}{'median [µs]':>12}{'x FK':>10}{'target [µs]':>13}{'pass':>6}")
    for label, a in (("shipped model", arm), ("subject beyond the shoulder-flexion limit", narrow)):
        s = streaming(a, rec)
        b = batch(a, rec)
        print(f"{label}: {100 * s['fraction solved']:.1f} % of samples need a solve")
        rows = [
            ("streaming step, median over all samples", s["all"], 300.0),
            ("streaming step, median over solved samples", s.get("solved median", math.nan), None),
            ("streaming step, 90th percentile of solved", s.get("solved p90", math.nan), None),
            ("batch, amortised per sample", b["per sample (amortised)"], 100.0),
            ("batch, per solved sample", b["per solved sample"], None),
        ]
        for name, v, target in rows:
            tgt = f"{target:13.0f}" if target else f"{'':>13}"
            ok = ("yes" if v <= target else "NO") if target else ""
            print(f"  {name:<44}{v:12.1f}{v / fk:10.0f}{tgt}{ok:>6}")
        if "iterations" in s:
            print(f"  {'iterations per solve (median)':<44}{s['iterations']:12.0f}")

    print("\nsolver alternatives on the samples the narrow model had to solve (warm start: previous solution)")
    print(f"{'solver':<46}{'median [µs]':>12}{'x FK':>10}{'as good':>9}{'success':>9}")
    for label, t, ratio, agree, success in alternatives(narrow, rec, fk):
        print(f"{label:<46}{t:12.1f}{ratio:10.0f}{agree:9.2f}{success:9.2f}")

    # ---- accuracy
    t0 = time.perf_counter()
    names = arm.joint_names
    for label, est_arm in (("shipped model", arm), (f"subject beyond the model's shoulder flexion ({NARROW_FLEXION_DEG:g} deg)", narrow)):
        rms, st = accuracy(arm, est_arm, tasks, args.seeds, ("analytic", "refined"))
        _table(f"RMS error [deg], {label}; mean over {len(tasks)} tasks x {args.seeds} seeds", names, rms)
        print(
            f"  samples beyond the model's limits {100 * st['beyond limits']:.1f} %, solved {100 * st['solved']:.1f} %, "
            f"height_slack {100 * st['height_slack']:.1f} %"
        )
    methods = ["analytic", "refined", "refined_window"] + (["smoother"] if "smoother" in METHODS else [])
    rms, _ = accuracy(arm, arm, tasks, args.window_seeds, methods)
    _table(f"RMS error [deg], trajectory mode; shipped model, {len(tasks)} tasks x {args.window_seeds} seeds", names, rms)
    print(f"(accuracy part took {time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
