"""Cramér–Rao bound (:func:`armik_pin.crlb`): accuracy against Monte-Carlo, cost, and estimators against it.

Tables:

1. Monte-Carlo at random static poses inside the limits (seeded): the
   per-joint standard deviation of the closed form (method ``analytic``,
   each noisy sample solved on its own with the true angles as hint) over
   ``--trials`` noisy samples, divided by the bound with the paper's
   information; and of a per-sample Gauss–Newton fit of all twelve
   measurements (the EKF's measurement model,
   :func:`armik_pin.solvers.filters.ekf_model.measurement_residual`, started from the
   closed form) divided by the bound with the full information. Target:
   median ratio within 15 % of 1. Poses where the bound is infinite are left
   out and counted.
2. Cost of the bound at a pose, median over poses, and its ratio to one
   ``pinocchio.framesForwardKinematics`` call measured in the same run
   (target ≤ 50×).
3. The bound on example-robot-data's ``human.urdf`` (right arm) at the
   issue's noise: median and 90th percentile per joint.
4. An estimator (``--method``, default ``robust`` if registered, else
   ``ekf``) on the simulated tasks with the default noise presets: RMS error
   beside the full-information bound at the true angles (at rest), their ratio, worst
   joint and share of samples more than 3 bounds off.

Run: ``python benchmarks/bench_crlb.py [--poses 200] [--trials 200]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from timing import fk_us, median_us  # noqa: E402

from armik_pin import ArmModel, AccelerometerPlacement, Recording, estimate  # noqa: E402
from armik_pin.constants import GRAVITY  # noqa: E402
from armik_pin.crlb import BoundModel, crlb  # noqa: E402
from armik_pin.metrics import angle_error, bound_report  # noqa: E402
from armik_pin.model.noise import exp_so3  # noqa: E402
from armik_pin.io.recording import quaternion_from_rotation  # noqa: E402
from armik_pin.sim.simulate import measure  # noqa: E402
from armik_pin.solvers.filters.ekf_model import measurement_residual  # noqa: E402
from armik_pin.solvers.filters.noise_model import SensorNoise  # noqa: E402

#: The issue's noise: hand pose 1 mm / 0.5° per axis, accelerometers 0.0176 m/s² per axis.
ISSUE_NOISE = SensorNoise(accel_std=0.0176, position_std=1e-3, orientation_std=math.radians(0.5))


def noisy_samples(arm, q, noise: SensorNoise, m: int, rng) -> Recording:
    """``m`` noisy static samples of configuration ``q`` (white noise of ``noise`` on every axis)."""
    meas = measure(arm, q)
    pos = meas.hand_position + noise.position_std * rng.standard_normal((m, 3))
    rot = meas.hand_rotation[0] @ exp_so3(noise.orientation_std * rng.standard_normal((m, 3)))
    acc_a = meas.acc_a + noise.accel_std * rng.standard_normal((m, 3))
    acc_b = meas.acc_b + noise.accel_std * rng.standard_normal((m, 3))
    return Recording(t=np.arange(m) * 0.01, hand_position=pos, hand_quaternion=quaternion_from_rotation(rot),
                     acc_a=acc_a, acc_b=acc_b)  # fmt: skip


def gauss_newton(arm, q0, pos, rot, acc, weights, data, iterations: int = 10) -> np.ndarray:
    """Per-sample weighted least squares of the 12 measurements at rest, from ``q0``."""
    q = q0.copy()
    x = np.zeros(21)
    w = weights[:, None]
    for _ in range(iterations):
        x[:7] = q
        r, h = measurement_residual(arm, x, pos, rot, acc, data)
        a = h[:, :7] * w
        step = np.linalg.solve(a.T @ a, a.T @ (r * weights))
        q = q + step
        if np.max(np.abs(step)) < 1e-10:
            break
    return q


def monte_carlo(arm, noise: SensorNoise, poses: int, trials: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    qs = arm.random_configurations(poses, rng, margin=0.1)
    paper, full = BoundModel(arm, noise, "paper"), BoundModel(arm, noise, "full")
    data = arm.model.createData()
    ratios = {"paper": [], "full": []}
    unbounded = {"paper": 0, "full": 0}
    t0 = time.perf_counter()
    for q in qs:
        rec = noisy_samples(arm, q, noise, trials, rng)
        est = estimate(arm, rec, method="analytic", initial=np.tile(q, (trials, 1)))
        cf = est.q
        sd_paper = np.sqrt(np.mean(angle_error(cf, np.tile(q, (trials, 1))) ** 2, axis=0))
        rot = np.array([exp for exp in _rotations(rec)])
        acc = np.hstack([rec.acc_a, rec.acc_b])
        gn = np.array([
            gauss_newton(arm, cf[k] if np.all(np.isfinite(cf[k])) else q, rec.hand_position[k], rot[k], acc[k],
                         full.weights, data)
            for k in range(trials)
        ])  # fmt: skip
        sd_full = np.sqrt(np.mean(angle_error(gn, np.tile(q, (trials, 1))) ** 2, axis=0))
        for name, model, sd in (("paper", paper, sd_paper), ("full", full, sd_full)):
            b = model.std(q)
            if not np.all(np.isfinite(b)):
                unbounded[name] += 1
                continue
            ratios[name].append(sd / b)
    return {"ratios": {k: np.array(v) for k, v in ratios.items()}, "unbounded": unbounded,
            "seconds": time.perf_counter() - t0}  # fmt: skip


def _rotations(rec: Recording):
    import pinocchio as pin

    for qx, qy, qz, qw in rec.hand_quaternion:
        yield pin.Quaternion(qw, qx, qy, qz).toRotationMatrix()


def human_arm() -> ArmModel | None:
    """Right arm of example-robot-data's ``human.urdf`` (y up), sensors at 25 % and 80 % of the upper arm."""
    try:
        from example_robot_data import getModelPath  # type: ignore
    except ImportError:
        getModelPath = None
    candidates = []
    if getModelPath is not None:
        candidates.append(Path(getModelPath("human_description/robots/human.urdf")) / "human_description/robots/human.urdf")
    import pinocchio

    root = Path(pinocchio.__file__).resolve()
    for parent in root.parents:
        p = parent / "share/example-robot-data/robots/human_description/robots/human.urdf"
        if p.is_file():
            candidates.append(p)
            break
    path = next((p for p in candidates if p.is_file()), None)
    if path is None:
        return None
    upper = 0.276  # right_elbow_Z origin in right_upperarm [m]
    joints = ["right_shoulder_Z", "right_shoulder_X", "right_shoulder_Y", "right_elbow_Z", "right_elbow_Y",
              "right_wrist_Z", "right_wrist_X"]  # fmt: skip
    sensors = [AccelerometerPlacement(name, "right_upperarm", (0.0, -f * upper, 0.0)) for name, f in (("acc_a", 0.25), ("acc_b", 0.8))]
    return ArmModel.from_urdf(path, joints=joints, hand_frame="right_hand", gravity=(0.0, -GRAVITY, 0.0), accelerometers=sensors)


def default_method() -> str:
    from armik_pin import available_methods

    return "robust" if "robust" in available_methods() else "ekf"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=200)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--method", default=None, help="estimator of table 4 (default: robust if registered, else ekf)")
    parser.add_argument("--skip-tasks", action="store_true")
    args = parser.parse_args(argv)
    arm = ArmModel.default()

    print(f"1. Monte-Carlo / bound at {args.poses} random static poses, {args.trials} noisy samples each, "
          f"shipped arm, noise 1 mm / 0.5 deg / 0.0176 m/s^2 per axis (seed {args.seed})")  # fmt: skip
    mc = monte_carlo(arm, ISSUE_NOISE, args.poses, args.trials, args.seed)
    print(f"{'information':<12}{'estimator':<24}{'median ratio':>13}{'p10':>7}{'p90':>7}{'worst joint (median)':>30}"
          f"{'|r-1|>15%':>10}{'unbounded':>10}")  # fmt: skip
    for name, label in (("paper", "closed form"), ("full", "Gauss-Newton (12 meas.)")):
        r = mc["ratios"][name]
        per_joint = np.median(r, axis=0)
        worst = int(np.argmax(np.abs(per_joint - 1.0)))
        far = float(np.mean(np.abs(r - 1.0) > 0.15))
        print(f"{name:<12}{label:<24}{np.median(r):>13.3f}{np.percentile(r, 10):>7.2f}{np.percentile(r, 90):>7.2f}"
              f"{arm.joint_names[worst] + f' {per_joint[worst]:.3f}':>30}{100 * far:>9.0f}%{mc['unbounded'][name]:>10d}")  # fmt: skip
    for name in ("paper", "full"):
        print(f"   {name} median ratio per joint: " + " ".join(f"{x:.3f}" for x in np.median(mc["ratios"][name], axis=0)))
    print(f"   ({mc['seconds']:.1f} s)")

    print("\n2. Cost of the bound at one pose (median over poses) and ratio to one framesForwardKinematics call")
    fk = fk_us(arm, 20000)
    qs = arm.random_configurations(2000, np.random.default_rng(args.seed + 1), margin=0.05)
    print(f"{'call':<36}{'median [us]':>12}{'x FK':>8}")
    print(f"{'pinocchio.framesForwardKinematics':<36}{fk:>12.2f}{1.0:>8.1f}")
    for name in ("paper", "full"):
        model = BoundModel(arm, ISSUE_NOISE, name)
        t = median_us(lambda i: model.std(qs[i]), len(qs))
        print(f"{'BoundModel.std (' + name + ')':<36}{t:>12.2f}{t / fk:>8.1f}")
    t = median_us(lambda i: crlb(arm, qs[i], ISSUE_NOISE, "full"), 500)
    print(f"{'armik_pin.crlb (full, checked)':<36}{t:>12.2f}{t / fk:>8.1f}")

    human = human_arm()
    print("\n3. Bound on example-robot-data human.urdf (right arm, y up), noise 1 mm / 0.5 deg / 0.0176 m/s^2")
    if human is None:
        print("   human.urdf not found (example-robot-data not installed); skipped")
    else:
        qh = human.random_configurations(args.poses, np.random.default_rng(args.seed + 2), margin=0.1)
        print(f"{'':<8}" + "".join(f"{j[6:]:>14}" for j in human.joint_names))
        for name in ("paper", "full"):
            b = np.degrees(crlb(human, qh, ISSUE_NOISE, name))
            print(f"{name + ' med':<8}" + "".join(f"{x:>14.2f}" for x in np.median(b, axis=0)))
            print(f"{name + ' p90':<8}" + "".join(f"{x:>14.2f}" for x in np.percentile(b, 90, axis=0)))

    if args.skip_tasks:
        return 0
    from armik_pin import TASKS, simulate_session

    method = args.method or default_method()
    noise = SensorNoise.from_models()
    print(f"\n4. Method {method!r} on the simulated tasks (ADXL202 + robot encoders), error vs the full-information "
          f"bound at the true angles [deg]")  # fmt: skip
    print(f"{'task':<16}{'mean RMS':>9}{'mean bound':>11}{'ratio':>7}{'err/bound RMS':>14}{'worst joint ratio':>26}{'>3 bounds':>10}")
    worst_task = (None, -1.0)
    for k, task in enumerate(TASKS):
        rec = simulate_session(arm, task=task, seed=k)
        q_ref = rec.reference_array(arm.joint_names)
        est = estimate(arm, rec, method=method)
        bound = np.full(q_ref.shape, np.nan)
        model = BoundModel(arm, noise, "full")
        for i in range(len(rec)):
            bound[i] = model.std(q_ref[i])
        rep = bound_report(est.q, q_ref, bound, arm.joint_names)
        e = np.abs(angle_error(est.q, q_ref))
        far = float(np.mean(np.any(e > 3.0 * bound, axis=1)))
        ratio = float(np.mean(rep.rms_deg) / np.mean(rep.bound_rms_deg))
        wj = int(np.argmax(rep.ratio))
        if ratio > worst_task[1]:
            worst_task = (task, ratio)
        print(f"{task:<16}{np.mean(rep.rms_deg):>9.3f}{np.mean(rep.bound_rms_deg):>11.3f}{ratio:>7.2f}{np.mean(rep.normalised_rms):>14.2f}"
              f"{arm.joint_names[wj] + f' {rep.ratio[wj]:.2f}':>26}{100 * far:>9.1f}%")  # fmt: skip
    print(f"worst task: {worst_task[0]} (ratio {worst_task[1]:.2f}); ratio = mean joint RMS error / mean joint RMS bound; "
          "err/bound RMS = RMS over samples of error / per-sample bound, mean over joints; >3 bounds = share of samples "
          "with some joint more than 3 bounds off")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
