"""Set-up calibration on simulated 60 s sessions (fixed seeds).

For the shipped exoskeleton (urdf/upper_limb_exoskeleton.toml, task
``random_reaches``) and example-robot-data's Panda (random reaches it can
follow, :func:`armik_pin.sim.simulate.reachable_random_motion`), a session
(ADXL202 accelerometers with their per-run errors, robot encoders) is
simulated with the TRUE set-up; calibration (default free set) starts from
a WRONG one: device base 2 cm and 5 deg off (rotation about the shoulder
centre), the wrist centre in the tool frame 1 cm off, upper arm +10 %,
forearm -10 %. Two cases per device:

* ``tilt``: the base rotation error about a horizontal axis, no grasp
  rotation error: every error is one a session can identify;
* ``full``: the base rotation error about a random axis (its heading about
  the vertical included) and the grasp also rotated 5 deg about the wrist
  centre (random axis). The heading and the grasp rotation are not
  identifiable from upper-arm accelerometers (the calibration keeps them at
  their nominal values and says so), so they stay in the result; the
  ``+ref`` row shows the estimate once they are measured (taken from the
  truth, as a thorax-heading and hand-orientation reference would give).

Table 1 (set-up): the base error split into the part a session identifies
(translation once the heading is turned back about the shoulder, and the
rest of the rotation) and the heading, the whole base error, the wrist
centre, the grasp rotation and the lengths. Table 2 (estimate, default
method ``robust``): mean joint RMS [deg] against the true angles with the
calibrated / true / wrong set-up, the ratio calibrated/true, the worst
joint's RMS, the share of samples with a joint more than 5 deg off, and the
calibration time (also as a ratio to one ``pinocchio.framesForwardKinematics``
call of the arm measured in the same run).

Also the device helpers: ``DeviceModel.hand_pose`` time.

Run: ``python benchmarks/bench_calibrate.py [--duration 60] [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from armik_pin import ADXL202, ROBOT_ENCODERS, ArmModel, Recording, estimate, load_setup, simulate_session  # noqa: E402
from armik_pin.calibrate import CalibrationError, base_error_split, calibrate, edited_arm, perturbed_device  # noqa: E402
from armik_pin.model.device import DeviceModel  # noqa: E402
from armik_pin.model.urdf import se3_from_xyz_rpy  # noqa: E402
from armik_pin.metrics import error_report  # noqa: E402
from armik_pin.sim.motions import sample_times  # noqa: E402
from armik_pin.sim.tasks import REST_POSE  # noqa: E402
from armik_pin.model.packages import package_dirs, resolve_package_uri  # noqa: E402
from armik_pin.io.recording import quaternion_from_rotation  # noqa: E402
from armik_pin.sim.simulate import device_recording, reachable_random_motion, simulate_motion  # noqa: E402

PANDA = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
#: Threshold of the "far off" column [deg].
FAR_DEG = 5.0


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
    """name -> (device, initial encoders at the rest pose or None)."""
    exo = load_setup(ROOT / "urdf" / "upper_limb_exoskeleton.toml").build_device()
    out = {"exoskeleton": (exo, None)}
    urdf = resolve_package_uri(PANDA, package_dirs())
    if urdf is not None:
        base = se3_from_xyz_rpy([0.8, -0.25, -0.2], [0.0, 0.0, math.pi])
        panda = DeviceModel.from_urdf(urdf, [f"panda_joint{i}" for i in range(1, 8)], "panda_hand", base, None,
                                      {"panda_finger_joint1": 0.02})  # fmt: skip
        e0 = np.array([0.0, 0.3, 0.0, -1.8, 0.0, 2.0, 0.8])
        grasp = panda.tool_placement(e0).actInv(arm.hand_pose(REST_POSE))
        out["panda"] = (panda.with_placements(grasp=grasp), e0)
    return out


def session(arm, name, dev, e0, duration, seed):
    if name == "exoskeleton":
        rec = simulate_session(arm, "random_reaches", duration=duration, accel_noise=ADXL202,
                               pose_noise=ROBOT_ENCODERS, seed=seed)  # fmt: skip
    else:
        motion = reachable_random_motion(arm, dev, duration, seed=seed, initial=e0)
        rec = simulate_motion(arm, motion, sample_times(duration, 100.0), accel_noise=ADXL202,
                              pose_noise=ROBOT_ENCODERS, seed=seed)  # fmt: skip
    return device_recording(rec, dev, initial=e0)[0]


def hand_recording(drec, dev):
    """The encoders read through ``dev`` (its base and grasp) as hand poses."""
    pos, rot = dev.hand_poses(drec.device_array(dev.joint_names))
    return Recording(drec.t, pos, quaternion_from_rotation(rot), drec.acc_a, drec.acc_b, reference=drec.reference)


def accuracy(arm, rec):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = estimate(arm, rec)
    ref = rec.reference_array(arm.joint_names)
    rep = error_report(est.q, ref, arm)
    far = float(np.mean(np.any(np.abs(np.degrees(est.q - ref)) > FAR_DEG, axis=1)))
    return rep.mean_rms_deg, float(np.max(rep.rms_deg)), far


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--quick", action="store_true", help="10 s sessions, exoskeleton only")
    ap.add_argument("--seeds", default="7,8", help="comma-separated seeds of the sessions (the errors use seed + 4)")
    args = ap.parse_args(argv)
    dur = 10.0 if args.quick else args.duration
    arm = ArmModel.default()
    t_fk = fk_time(arm)
    print(f"one framesForwardKinematics of the arm: {t_fk * 1e6:.2f} us")
    devs = devices(arm)
    for name, (dev, _) in devs.items():
        rng = np.random.default_rng(1)
        enc = rng.uniform(dev.lower, dev.upper, size=(2000, dev.n_joints))
        t0 = time.perf_counter()
        for e in enc:
            dev.hand_pose(e)
        t_hp = (time.perf_counter() - t0) / len(enc)
        print(f"{name}: DeviceModel.hand_pose {t_hp * 1e6:.2f} us per encoder vector ({t_hp / t_fk:.1f} x FK)")
    up = np.asarray(arm.up, dtype=float)
    wrong_arm = edited_arm(arm, upper_arm=0.1 * arm.upper_arm_length, forearm=-0.1 * arm.forearm_length)
    setup_rows, est_rows, times = [], [], []
    seeds = [int(x) for x in args.seeds.split(",")]
    for name, (dev, e0), seed in ((n, d, s) for n, d in devs.items() for s in seeds):
        if args.quick and (name != "exoskeleton" or seed != seeds[0]):
            continue
        drec = session(arm, name, dev, e0, dur, seed)
        true = accuracy(arm, hand_recording(drec, dev))
        rng = np.random.default_rng(seed + 4)
        horizontal = _unit(np.cross(up, rng.normal(size=3)))
        for case, axis, grasp_axis in (("tilt", horizontal, None), ("full", _unit(rng.normal(size=3)),
                                                                     _unit(rng.normal(size=3)))):  # fmt: skip
            base_err = np.r_[_unit(rng.normal(size=3)) * 0.02, axis * math.radians(5.0)]
            g_rot = np.zeros(3) if grasp_axis is None else grasp_axis * math.radians(5.0)
            grasp_err = np.r_[_unit(rng.normal(size=3)) * 0.01, g_rot]
            wrong_dev = perturbed_device(dev, arm, base_err, grasp_err)
            wrong = accuracy(wrong_arm, hand_recording(drec, wrong_dev))
            note = ""
            t0 = time.perf_counter()
            try:
                res = calibrate(wrong_arm, drec, device=wrong_dev, accel_noise=ADXL202)
            except CalibrationError as exc:
                res = exc.result
                note = f"CalibrationError: {str(exc)[:70]}"
            t_cal = time.perf_counter() - t0
            if res is None:
                print(f"{name} {case}: failed: {note}")
                continue
            times.append(t_cal)
            cd = res.device
            split = base_error_split(cd.base, dev.base, arm)
            w_mm = np.linalg.norm(cd.grasp.act(arm.wrist_in_hand) - dev.grasp.act(arm.wrist_in_hand)) * 1e3
            g_deg = math.degrees(np.linalg.norm(pin.log3(cd.grasp.rotation @ dev.grasp.rotation.T)))
            lu = (res.arm.upper_arm_length - arm.upper_arm_length) * 1e3
            lf = (res.arm.forearm_length - arm.forearm_length) * 1e3
            setup_rows.append((name, seed, case, split["translation"] * 1e3, math.degrees(split["rotation"]),
                               math.degrees(split["heading"]), split["translation_total"] * 1e3,
                               math.degrees(split["rotation_total"]), w_mm, g_deg, lu, lf, res.iterations,
                               "yes" if res.converged else "NO", note))  # fmt: skip
            # As `estimate --setup calibrated.toml` reads it: the calibrated device, the
            # bias and scale removed from the readings, the misalignment in the sensor frames.
            cal = accuracy(res.arm, res.corrected_readings(hand_recording(drec, cd)))
            est_rows.append((name, seed, case, *cal, true[0], wrong[0], cal[0] / true[0], t_cal, t_cal / t_fk))
            if case == "full":
                # The heading and the grasp rotation measured (from the truth): the
                # base turned back about the vertical through the shoulder, the
                # grasp rotated about the wrist centre to the true orientation.
                back = pin.AngleAxis(-split["heading"], up).toRotationMatrix()
                c = arm.shoulder_position
                base = pin.SE3(back @ cd.base.rotation, back @ (cd.base.translation - c) + c)
                w = cd.grasp.act(arm.wrist_in_hand)
                rg = dev.grasp.rotation
                grasp = pin.SE3(rg, w - rg @ arm.wrist_in_hand)
                ref_dev = cd.with_placements(base=base, grasp=grasp)
                cal_ref = accuracy(res.arm, res.corrected_readings(hand_recording(drec, ref_dev)))
                est_rows.append((name, seed, "full+ref", *cal_ref, true[0], wrong[0], cal_ref[0] / true[0], t_cal,
                                 t_cal / t_fk))  # fmt: skip
            print(f"  {name} seed {seed} {case}: {t_cal:.1f} s, {res.iterations} iterations", flush=True)
    print(f"\nTable 1: set-up after calibration ({dur:g} s sessions; starting errors: base 20 mm and 5.00 deg, "
          "wrist centre 10 mm, grasp rotation 0 (tilt) / 5.00 deg (full), lengths +-10 %)")  # fmt: skip
    print(f"{'device':<12}{'seed':<5}{'case':<6}{'base mm':>8}{'base deg':>9}{'heading':>9}{'all mm':>8}{'all deg':>8}"
          f"{'wrist mm':>9}{'grasp deg':>10}{'l_u mm':>8}{'l_f mm':>8}{'it':>4}{'conv':>5}  note")  # fmt: skip
    print(f"{'':<23}{'(identifiable)':>17}{'(not id.)':>9}{'(whole base)':>16}{'':>9}{'(not id.)':>10}")
    for r in setup_rows:
        print(f"{r[0]:<12}{r[1]:<5}{r[2]:<6}{r[3]:>8.2f}{r[4]:>9.3f}{r[5]:>9.3f}{r[6]:>8.2f}{r[7]:>8.3f}{r[8]:>9.2f}"
              f"{r[9]:>10.3f}{r[10]:>8.2f}{r[11]:>8.2f}{r[12]:>4}{r[13]:>5}  {r[14]}")  # fmt: skip
    print(f"\nTable 2: estimate (method robust), mean joint RMS [deg] against the true angles; worst joint RMS "
          f"and share of samples with a joint > {FAR_DEG:g} deg off with the calibrated set-up")  # fmt: skip
    print(f"{'device':<12}{'seed':<5}{'case':<10}{'RMS cal':>8}{'worst j':>8}{'far %':>7}{'RMS true':>9}{'RMS wrong':>10}"
          f"{'cal/true':>9}{'time s':>8}{'x FK':>10}")  # fmt: skip
    for r in est_rows:
        print(f"{r[0]:<12}{r[1]:<5}{r[2]:<10}{r[3]:>8.3f}{r[4]:>8.3f}{r[5] * 100:>7.2f}{r[6]:>9.3f}{r[7]:>10.2f}"
              f"{r[8]:>9.2f}{r[9]:>8.1f}{r[10]:>10.2e}")  # fmt: skip
    if setup_rows:
        print("\nWorst session against the targets (identifiable part; heading and grasp rotation excluded):")
        print(f"  base {max(r[3] for r in setup_rows):.2f} mm (<= 1), {max(r[4] for r in setup_rows):.3f} deg (<= 0.2); "
              f"lengths {max(max(abs(r[10]), abs(r[11])) for r in setup_rows):.2f} mm (<= 2); wrist centre "
              f"{max(r[8] for r in setup_rows):.2f} mm; all converged: "
              f"{all(r[13] == 'yes' for r in setup_rows)}")  # fmt: skip
        ok = [r[8] for r in est_rows if r[2] in ("tilt", "full+ref")]
        full = [r[8] for r in est_rows if r[2] == "full"]
        print(f"  estimate cal/true {max(ok):.2f} (<= 1.2) with every error identifiable or measured; "
              f"{max(full):.2f} with the starting heading and grasp rotation left in (not identifiable)")  # fmt: skip
    if times:
        print(f"\ncalibration time: median {np.median(times):.1f} s, max {np.max(times):.1f} s for {dur:g} s sessions "
              f"(median = {np.median(times) / t_fk:.2e} arm framesForwardKinematics calls)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
