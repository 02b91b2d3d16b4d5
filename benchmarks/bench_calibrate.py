"""Set-up calibration on simulated 60 s sessions (fixed seeds).

For the shipped exoskeleton (urdf/upper_limb_exoskeleton.toml) and
example-robot-data's Panda, a 60 s session (ADXL202 accelerometers, robot
encoders) is simulated with the TRUE set-up; calibration starts from a
WRONG one: device base 2 cm and 5 deg off, the wrist centre in the tool
frame 1 cm off, upper arm +10 %, forearm -10 %. The base rotation error is
about horizontal axes through the shoulder: a turn about the vertical
through the shoulder is not identifiable from upper-arm accelerometers (the
last row of each device shows what calibration does when it is in the
error). Printed: base, wrist-centre and length errors after calibration, the
closed-form estimate's mean joint RMS with the calibrated / true / wrong
set-up and the ratio calibrated/true, and the calibration time (also as a
ratio to one ``pinocchio.framesForwardKinematics`` call of the arm measured
in the same run).

Also the device helpers: device FK vs Pinocchio, ``DeviceModel.hand_pose``
time, and the estimate of a device recording vs the equivalent hand-pose
recording.

Run: ``python benchmarks/bench_calibrate.py [--duration 60] [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from armik_pin import ADXL202, ADXL202_WHITE, ROBOT_ENCODERS, ArmModel, estimate, load_setup, simulate_session  # noqa: E402
from armik_pin.calibrate import CalibrationError, calibrate, edited_arm, perturbed_device  # noqa: E402
from armik_pin.device import DeviceModel, se3_from_xyz_rpy  # noqa: E402
from armik_pin.metrics import error_report  # noqa: E402
from armik_pin.motions import REST_POSE  # noqa: E402
from armik_pin.packages import package_dirs, resolve_package_uri  # noqa: E402
from armik_pin.simulate import device_recording  # noqa: E402

PANDA = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def fk_time(arm: ArmModel, reps: int = 20000) -> float:
    q = arm.random_configurations(1, np.random.default_rng(0))[0]
    data = arm.model.createData()
    t0 = time.perf_counter()
    for _ in range(reps):
        pin.framesForwardKinematics(arm.model, data, q)
    return (time.perf_counter() - t0) / reps


def devices(arm):
    exo = load_setup(ROOT / "urdf" / "upper_limb_exoskeleton.toml").build_device()
    out = {"exoskeleton": (exo, "random_reaches", None)}
    urdf = resolve_package_uri(PANDA, package_dirs())
    if urdf is not None:
        base = se3_from_xyz_rpy([0.8, -0.25, -0.2], [0.0, 0.0, math.pi])
        panda = DeviceModel.from_urdf(urdf, [f"panda_joint{i}" for i in range(1, 8)], "panda_hand", base, None,
                                      {"panda_finger_joint1": 0.02})  # fmt: skip
        e0 = np.array([0.0, 0.3, 0.0, -1.8, 0.0, 2.0, 0.8])
        grasp = panda.tool_placement(e0).actInv(arm.hand_pose(REST_POSE))
        out["panda"] = (panda.with_placements(grasp=grasp), "reach_forward", e0)
    return out


def mean_rms(arm, rec, method="ekf"):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = estimate(arm, rec, method=method)
    rep = error_report(est.q, rec.reference_array(arm.joint_names), arm)
    return rep.mean_rms_deg


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--quick", action="store_true", help="10 s sessions, exoskeleton only")
    ap.add_argument("--noise", choices=["adxl202", "adxl202-white", "both"], default="adxl202")
    ap.add_argument("--method", default="ekf", help="estimator of the RMS columns (default ekf)")
    args = ap.parse_args(argv)
    dur = 10.0 if args.quick else args.duration
    arm = ArmModel.default()
    t_fk = fk_time(arm)
    print(f"one framesForwardKinematics of the arm: {t_fk * 1e6:.2f} us")
    devs = devices(arm)
    # ---- device helpers
    for name, (dev, task, e0) in devs.items():
        rng = np.random.default_rng(1)
        enc = rng.uniform(dev.lower, dev.upper, size=(2000, dev.n_joints))
        t0 = time.perf_counter()
        for e in enc:
            dev.hand_pose(e)
        t_hp = (time.perf_counter() - t0) / len(enc)
        print(f"{name}: DeviceModel.hand_pose {t_hp * 1e6:.2f} us per encoder vector "
              f"({t_hp / t_fk:.1f} x one arm framesForwardKinematics)")  # fmt: skip
    print()
    header = (f"{'device':<12}{'noise':<14}{'free':<22}{'base mm':>8}{'base deg':>9}{'wrist mm':>9}{'l_u mm':>8}"
              f"{'l_f mm':>8}{'RMS cal':>8}{'RMS true':>9}{'RMS wrong':>10}{'cal/true':>9}{'time s':>8}"
              f"{'x FK':>10}  note")  # fmt: skip
    print(f"RMS columns: mean joint RMS [deg] of method {args.method!r} against the true angles")
    print(header)
    rows = []
    for name, (dev, task, e0) in devs.items():
        if args.quick and name != "exoskeleton":
            continue
        noises = [("adxl202", ADXL202), ("adxl202-white", ADXL202_WHITE)]
        for noise_name, noise in [x for x in noises if args.noise in (x[0], "both")]:
            rec = simulate_session(arm, task, duration=dur, accel_noise=noise, pose_noise=ROBOT_ENCODERS, seed=7)
            drec, ik = device_recording(rec, dev, initial=e0)
            rms_true = mean_rms(arm, drec, args.method)
            rng = np.random.default_rng(11)
            tilt = _unit(np.r_[rng.normal(size=2), 0.0])
            yaw = _unit(rng.normal(size=3))
            cases = [("tilt", tilt, "default", None), ("yaw", yaw, "default", None)]
            for kind, axis, free_name, extra in cases:
                base_err = np.r_[_unit(rng.normal(size=3)) * 0.02, axis * math.radians(5.0)]
                grasp_err = np.r_[_unit(rng.normal(size=3)) * 0.01, 0.0, 0.0, 0.0]
                wrong_dev = perturbed_device(dev, arm, base_err, grasp_err)
                wrong_arm = edited_arm(arm, upper_arm=0.1 * arm.upper_arm_length, forearm=-0.1 * arm.forearm_length)
                # The recording as the wrong set-up reads it: same encoders, wrong FK.
                from armik_pin import Recording

                pos, rot = wrong_dev.hand_poses(drec.device_array(dev.joint_names))
                from armik_pin.recording import quaternion_from_rotation

                wrec = Recording(drec.t, pos, quaternion_from_rotation(rot), drec.acc_a, drec.acc_b,
                                 reference=drec.reference, device=drec.device)  # fmt: skip
                rms_wrong = mean_rms(wrong_arm, wrec, args.method)
                from armik_pin.calibrate import default_free

                free = list(default_free(wrong_arm, wrong_dev))
                note = f"base error {kind}"
                t0 = time.perf_counter()
                try:
                    res = calibrate(wrong_arm, drec, free=free, device=wrong_dev, accel_noise=noise)
                except CalibrationError as exc:
                    res = exc.result
                    note += f"; CalibrationError: {str(exc)[:60]}"
                t_cal = time.perf_counter() - t0
                if res is None:
                    print(f"{name:<12}{noise_name:<14}{free_name:<22} failed: {note}")
                    continue
                cd = res.device
                b_mm = np.linalg.norm(cd.base.translation - dev.base.translation) * 1e3
                b_deg = math.degrees(np.linalg.norm(pin.log3(cd.base.rotation @ dev.base.rotation.T)))
                w_mm = np.linalg.norm(cd.grasp.act(arm.wrist_in_hand) - dev.grasp.act(arm.wrist_in_hand)) * 1e3
                lu = (res.arm.upper_arm_length - arm.upper_arm_length) * 1e3
                lf = (res.arm.forearm_length - arm.forearm_length) * 1e3
                pos, rot = cd.hand_poses(drec.device_array(dev.joint_names))
                crec = Recording(drec.t, pos, quaternion_from_rotation(rot), drec.acc_a, drec.acc_b,
                                 reference=drec.reference)  # fmt: skip
                rms_cal = mean_rms(res.arm, crec, args.method)
                print(f"{name:<12}{noise_name:<14}{free_name:<22}{b_mm:>8.2f}{b_deg:>9.3f}{w_mm:>9.2f}{lu:>8.2f}"
                      f"{lf:>8.2f}{rms_cal:>8.2f}{rms_true:>9.2f}{rms_wrong:>10.2f}{rms_cal / rms_true:>9.2f}"
                      f"{t_cal:>8.1f}{t_cal / t_fk:>10.2e}  {note}; {res.iterations} it", flush=True)  # fmt: skip
                rows.append(t_cal)
    if rows:
        print(f"\ncalibration time: median {np.median(rows):.1f} s for {dur:g} s sessions "
              f"(= {np.median(rows) / t_fk:.2e} arm framesForwardKinematics calls)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
