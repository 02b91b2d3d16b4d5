"""Set-up calibration on simulated exoskeleton sessions: recovery of the base,
grasp and lengths, identifiability errors, the written set-up and the CLI."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from armik_pin import ADXL202_WHITE, NOISELESS_ACC, NOISELESS_POSE, ROBOT_ENCODERS, InputError, load_setup, simulate_session
from armik_pin.calibrate import (
    CalibrationError,
    base_error_split,
    calibrate,
    default_free,
    edited_arm,
    heading,
    perturbed_device,
    structural_constraints,
    write_calibrated_setup,
)
from armik_pin.cli import main
from armik_pin.io import write_recording
from armik_pin.sim.motions import sample_times
from armik_pin.sim.tasks import REST_POSE
from armik_pin.sim.simulate import device_recording, measure, reachable_random_motion, simulate_motion

REPO = Path(__file__).resolve().parents[1]
EXO_SETUP = REPO / "urdf" / "upper_limb_exoskeleton.toml"


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


@pytest.fixture(scope="module")
def exo():
    setup = load_setup(EXO_SETUP)
    return setup, setup.build_model(), setup.build_device()


def _session(arm, dev, duration, noise, seed=5):
    kw = {"accel_noise": NOISELESS_ACC, "pose_noise": NOISELESS_POSE} if noise == "none" else {
        "accel_noise": ADXL202_WHITE, "pose_noise": ROBOT_ENCODERS}  # fmt: skip
    rec = simulate_session(arm, "random_reaches", duration=duration, seed=seed, **kw)
    return device_recording(rec, dev)[0]


def _errors(arm, rng):
    """Base error 2 cm / 5 deg (no turn about the vertical through the shoulder:
    not identifiable), the wrist centre in the tool frame moved 1 cm."""
    tilt = _unit(np.r_[rng.normal(size=2), 0.0]) * math.radians(5.0)
    base = np.r_[_unit(rng.normal(size=3)) * 0.02, tilt]
    grasp = np.r_[_unit(rng.normal(size=3)) * 0.01, 0.0, 0.0, 0.0]
    return base, grasp


def test_noise_free_session_recovers_base_and_grasp(exo):
    _, arm, dev = exo
    rec = _session(arm, dev, 5.0, "none")
    base_err, grasp_err = _errors(arm, np.random.default_rng(1))
    wrong = perturbed_device(dev, arm, base_err, grasp_err)
    # The geometry only (exact sensors): the default set less the sensor errors.
    geometric = [x for x in default_free(arm, wrong) if not x.startswith(("acc_a_", "acc_b_"))]
    res = calibrate(arm, rec, device=wrong, free=geometric)
    assert res.converged
    # Exact data: the fit returns the true set-up up to the finite-difference
    # model of the accelerations (O(h^2) of a smooth motion: micrometres).
    d = res.device
    assert np.abs(d.base.translation - dev.base.translation).max() < 1e-4
    assert np.degrees(np.linalg.norm(pin.log3(d.base.rotation @ dev.base.rotation.T))) < 0.01
    w_true, w_cal = dev.grasp.act(arm.wrist_in_hand), d.grasp.act(arm.wrist_in_hand)
    assert np.abs(w_cal - w_true).max() < 1e-4
    lengths = dict(zip(res.names, res.correction))
    assert abs(lengths["upper_arm_length"]) < 1e-4 and abs(lengths["forearm_length"]) < 1e-4
    assert "not identifiable: none" in res.report()


def test_wrong_lengths_are_recovered_and_written(tmp_path, exo):
    setup, arm, dev = exo
    rec = _session(arm, dev, 5.0, "none")
    path = tmp_path / "session.csv"
    write_recording(rec, path)
    # A set-up whose arm is 10 % too long (upper arm) and 10 % too short (forearm);
    # its sensors, at fixed fractions of the upper arm, are then 8 and 26 mm off too.
    from armik_pin import ArmParameters, generate_urdf

    p = ArmParameters.from_height()
    urdf = tmp_path / "wrong.urdf"
    urdf.write_text(generate_urdf(ArmParameters.from_height(upper_arm=p.upper_arm * 1.1, forearm=p.forearm * 0.9)))
    text = EXO_SETUP.read_text().replace('urdf = "human_arm.urdf"', f'urdf = "{urdf}"')
    text = text.replace('urdf = "upper_limb_exoskeleton.urdf"', f'urdf = "{REPO / "urdf" / "upper_limb_exoskeleton.urdf"}"')
    wrong_setup = tmp_path / "wrong.toml"
    wrong_setup.write_text(text)
    out = tmp_path / "calibrated.toml"
    assert main(["calibrate", str(path), "--setup", str(wrong_setup), "-o", str(out), "--free", "lengths,acc_a_along,acc_b_along",
                 "--noise", "none", "--pose-noise", "none"]) == 0  # fmt: skip
    cal = load_setup(out)
    arm_cal = cal.build_model()
    # Noise-free session: exact up to the finite-difference accelerations (micrometres).
    assert abs(arm_cal.upper_arm_length - arm.upper_arm_length) < 2e-5
    assert abs(arm_cal.forearm_length - arm.forearm_length) < 2e-5
    # The sensors' distances are seen through centripetal accelerations only,
    # where the finite-difference error weighs more: 0.1 mm.
    for a, b in zip(arm_cal.accelerometers, arm.accelerometers):
        assert abs(a.distance - b.distance) < 1e-4
    assert out.with_suffix(".urdf").is_file()
    # estimate reads the written set-up as is.
    est = tmp_path / "est.csv"
    assert main(["estimate", str(path), "--setup", str(out), "-o", str(est)]) == 0


# ----------------------------------------------------- directions no session identifies
def _resolve(arm, q, v, a, joints, frame_rotation, target_rotation, jacobian_rows):
    """Joint values of ``joints`` (indices) for which ``frame_rotation(q)`` is
    ``target_rotation``, and velocities/accelerations keeping that body's
    LOCAL spatial velocity and acceleration (Newton to machine precision)."""
    model = arm.model
    data = model.createData()
    q2 = q.copy()
    for _ in range(60):
        e = pin.log3(frame_rotation(data, q2).T @ target_rotation)
        if np.linalg.norm(e) < 1e-15:
            break
        q2[joints] += np.linalg.solve(jacobian_rows(data, q2)[3:6][:, joints], e)
    assert np.linalg.norm(pin.log3(frame_rotation(data, q2).T @ target_rotation)) < 1e-13
    return q2


def test_heading_and_grasp_rotation_change_no_measurement(exo):
    """The physics behind :data:`STRUCTURAL`: turn the arm about the vertical
    through the shoulder centre (what a device base turned so reads as) or
    rotate the hand about the wrist centre (a grasp turned so), re-solve the
    joint angles, and every accelerometer reading is the same and the hand
    poses are the turned ones, to 1e-12."""
    _, arm, _ = exo
    model = arm.model
    ids = list(arm.joint_ids)
    j3 = ids[2]
    up = np.asarray(arm.up)
    c = np.asarray(arm.shoulder_position)
    rng = np.random.default_rng(3)
    lo, hi = arm.lower + 0.3, arm.upper - 0.3  # away from the limits and the shoulder's gimbal lock
    wih = arm.wrist_in_hand

    def upper_rot(data, q):
        pin.forwardKinematics(model, data, q)
        return data.oMi[j3].rotation.copy()

    def upper_jac(data, q):
        return pin.computeJointJacobian(model, data, q, j3)  # LOCAL

    def hand_rot(data, q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[arm.hand_frame_id].rotation.copy()

    def hand_jac(data, q):
        return pin.computeFrameJacobian(model, data, q, arm.hand_frame_id, pin.LOCAL)

    for _ in range(5):
        q = rng.uniform(lo, hi)
        v = rng.normal(size=7) * 2.0
        a = rng.normal(size=7) * 20.0
        m0 = measure(arm, q, v, a)
        scale = 1.0 + np.abs(np.r_[m0.acc_a[0], m0.acc_b[0]]).max()
        # 1. A turn of 7 deg about the vertical through the shoulder centre.
        turn = pin.AngleAxis(math.radians(7.0), up).toRotationMatrix()
        q2 = _resolve(arm, q, v, a, [0, 1, 2], upper_rot, turn @ upper_rot(model.createData(), q), upper_jac)
        # The upper arm's LOCAL velocity and acceleration kept: solve for the shoulder rates.
        data = model.createData()
        w_body = upper_jac(data, q)[3:6] @ v
        v2 = v.copy()
        v2[:3] = np.linalg.solve(upper_jac(data, q2)[3:6, :3], w_body - upper_jac(data, q2)[3:6, 3:] @ v[3:])
        pin.forwardKinematics(model, data, q, v, a)
        alpha = data.a[j3].angular.copy()
        a2 = a.copy()
        a2[:3] = 0.0
        pin.forwardKinematics(model, data, q2, v2, a2)
        drift = data.a[j3].angular.copy()
        a2[:3] = np.linalg.solve(upper_jac(data, q2)[3:6, :3], alpha - drift)
        pin.forwardKinematics(model, data, q2, v2, a2)
        m2 = measure(arm, q2, v2, a2)
        assert np.abs(m2.acc_a - m0.acc_a).max() < 1e-12 * scale
        assert np.abs(m2.acc_b - m0.acc_b).max() < 1e-12 * scale
        assert np.abs(m2.hand_position[0] - (turn @ (m0.hand_position[0] - c) + c)).max() < 1e-12
        assert np.abs(m2.hand_rotation[0] - turn @ m0.hand_rotation[0]).max() < 1e-12
        # Not a trivial identity: a tilt about a horizontal axis does change the readings.
        tilt = pin.AngleAxis(math.radians(7.0), np.cross(up, [1.0, 0.0, 0.0]) / np.linalg.norm(np.cross(up, [1.0, 0.0, 0.0]))).toRotationMatrix()
        q3 = _resolve(arm, q, v, a, [0, 1, 2], upper_rot, tilt @ upper_rot(model.createData(), q), upper_jac)
        assert np.abs(measure(arm, q3).acc_a - measure(arm, q).acc_a).max() > 0.5
        # 2. The hand rotated 7 deg about the wrist centre (a random axis of the hand frame).
        rho = pin.AngleAxis(math.radians(7.0), _unit(rng.normal(size=3))).toRotationMatrix()
        r_h = m0.hand_rotation[0]
        q4 = _resolve(arm, q, v, a, [4, 5, 6], hand_rot, r_h @ rho, hand_jac)
        assert np.allclose(q4[:4], q[:4], rtol=0.0, atol=0.0)
        m4 = measure(arm, q4, v, a)
        assert np.abs(m4.acc_a - m0.acc_a).max() < 1e-12 * scale
        assert np.abs(m4.acc_b - m0.acc_b).max() < 1e-12 * scale
        # The hand frame turned about the wrist centre: H' = H · (rho, wih - rho wih).
        assert np.abs(m4.hand_position[0] - (m0.hand_position[0] + r_h @ (wih - rho @ wih))).max() < 1e-12


def test_heading_is_the_twist_about_up():
    rng = np.random.default_rng(0)
    up = _unit(rng.normal(size=3))
    for _ in range(20):
        w = rng.normal(size=3)
        swing = pin.exp3(np.cross(up, w))  # a rotation about an axis perpendicular to up
        psi = rng.uniform(-3.0, 3.0)
        twist = pin.AngleAxis(psi, up).toRotationMatrix()
        assert abs(heading(twist @ swing, up) - psi) < 1e-12
        assert abs(heading(swing @ twist, up) - psi) < 1e-12
        assert abs(heading(swing, up)) < 1e-12


def test_structural_directions_are_kept_nominal_and_reported(exo):
    _, arm, dev = exo
    # 8 s: from a shorter noise-free session the fit follows a long, shallow
    # valley (wrist centre in the tool frame, forearm length) for many more steps.
    rec = _session(arm, dev, 8.0, "none")
    rng = np.random.default_rng(2)
    # Base off by 2 cm and 5 deg about an axis with a heading component; the
    # grasp 1 cm off and turned 5 deg about the wrist centre.
    base_err = np.r_[_unit(rng.normal(size=3)) * 0.02, _unit([0.3, -0.5, 0.8]) * math.radians(5.0)]
    grasp_err = np.r_[_unit(rng.normal(size=3)) * 0.01, _unit(rng.normal(size=3)) * math.radians(5.0)]
    wrong = perturbed_device(dev, arm, base_err, grasp_err)
    res = calibrate(arm, rec, device=wrong, free="base,grasp,lengths")
    assert res.converged and not res.unidentifiable
    cal = res.device
    # Kept at the nominal values: the base's heading and the grasp's rotation.
    assert abs(heading(cal.base.rotation @ wrong.base.rotation.T, arm.up)) < 1e-12
    assert np.abs(cal.grasp.rotation - wrong.grasp.rotation).max() < 1e-12
    # What the session identifies is recovered (noise-free; finite-difference accelerations: micrometres).
    split = base_error_split(cal.base, dev.base, arm)
    start = base_error_split(wrong.base, dev.base, arm)
    assert abs(start["heading"]) > math.radians(2.0)  # the start has a heading error to keep
    assert split["translation"] < 1e-4 and math.degrees(split["rotation"]) < 0.01
    assert np.abs(cal.grasp.act(arm.wrist_in_hand) - dev.grasp.act(arm.wrist_in_hand)).max() < 1e-4
    # Reported: names, reason and what fixes them; no std for what is kept.
    kept = {n for names, _, _ in res.structural for n in names}
    assert kept == {"base_rz", "grasp_rx", "grasp_ry", "grasp_rz"}
    std = dict(zip(res.names, res.std))
    assert all(math.isinf(std[n]) for n in kept) and math.isfinite(std["base_rx"])
    lines = [x for x in res.report() if x.startswith("kept at nominal")]
    assert len(lines) == 2 and all("fixed by" in x for x in lines)
    assert "vertical through the shoulder" in lines[0] and "thorax" in lines[0]
    assert "wrist centre" in lines[1]


def test_only_structural_parameters_is_an_error(exo):
    _, arm, dev = exo
    rec = _session(arm, dev, 1.0, "none")
    with pytest.raises(CalibrationError) as info:
        calibrate(arm, rec, device=dev, free="base_rz,grasp_rx")
    assert info.value.parameters == ["base_rz", "grasp_rx"]
    assert "not identifiable by any session" in str(info.value) and "\n" not in str(info.value)


def test_structural_constraints_follow_up():
    # z up: the heading is base_rz alone.
    c, notes = structural_constraints(["base_x", "base_rx", "base_ry", "base_rz"], [0.0, 0.0, 1.0])
    assert np.allclose(c, [[0, 0, 0, 1]]) and notes[0][0] == ["base_rz"]
    # Tilted up: a combination, applied only when up is in the span of the free rotations.
    up = _unit([0.0, 0.6, 0.8])
    c, notes = structural_constraints(["base_rx", "base_ry", "base_rz"], up)
    assert np.allclose(c, [up]) and notes[0][0] == ["base_ry", "base_rz"]
    c, notes = structural_constraints(["base_rx", "base_rz"], up)
    assert c.shape == (0, 2) and not notes
    # The shoulder moved with the base along the same axis.
    c, notes = structural_constraints(["base_x", "shoulder_x", "shoulder_y"], [0.0, 0.0, 1.0])
    assert np.allclose(c, [[0, 1, 0]]) and notes[0][0] == ["shoulder_x"]


def test_sensor_rotation_about_the_arm_is_its_misalignment(exo):
    """A sensor on the shoulder-elbow line turned about the arm is the same
    as its misalignment about that axis: not identifiable from any session,
    an error naming the parameters (the data's information, not the prior)."""
    _, arm, dev = exo
    rec = _session(arm, dev, 2.0, "none")
    with pytest.raises(CalibrationError) as info:
        calibrate(arm, rec, device=dev, free="acc_a_about,acc_a_misalign_x,acc_a_misalign_y,acc_a_misalign_z")
    assert "acc_a_about" in info.value.parameters
    assert "not identifiable from this session" in str(info.value) and "\n" not in str(info.value)


# ----------------------------------------------------------------------- Panda
PANDA = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"


def test_panda_calibration_converges():
    from armik_pin import ArmModel
    from armik_pin.model.device import DeviceModel
    from armik_pin.model.urdf import se3_from_xyz_rpy
    from armik_pin.model.packages import package_dirs, resolve_package_uri

    urdf = resolve_package_uri(PANDA, package_dirs())
    if urdf is None:
        pytest.skip("example-robot-data's Panda URDF is not installed")
    arm = ArmModel.default()
    base = se3_from_xyz_rpy([0.8, -0.25, -0.2], [0.0, 0.0, math.pi])
    panda = DeviceModel.from_urdf(urdf, [f"panda_joint{i}" for i in range(1, 8)], "panda_hand", base, None,
                                  {"panda_finger_joint1": 0.02})  # fmt: skip
    e0 = np.array([0.0, 0.3, 0.0, -1.8, 0.0, 2.0, 0.8])
    panda = panda.with_placements(grasp=panda.tool_placement(e0).actInv(arm.hand_pose(REST_POSE)))
    # 10 s of reaches the Panda can follow (from 6 s the fit is still in a shallow valley after 60 steps).
    motion = reachable_random_motion(arm, panda, 10.0, seed=3, initial=e0)
    rec = simulate_motion(arm, motion, sample_times(10.0, 100.0), accel_noise=NOISELESS_ACC, pose_noise=NOISELESS_POSE)
    drec = device_recording(rec, panda, initial=e0)[0]
    base_err, grasp_err = _errors(arm, np.random.default_rng(4))
    wrong = perturbed_device(panda, arm, base_err, grasp_err)
    wrong_arm = edited_arm(arm, upper_arm=0.1 * arm.upper_arm_length, forearm=-0.1 * arm.forearm_length)
    res = calibrate(wrong_arm, drec, device=wrong, free="base,grasp,lengths")
    assert res.converged
    assert abs(heading(res.device.base.rotation @ wrong.base.rotation.T, arm.up)) < 1e-12  # kept nominal
    split = base_error_split(res.device.base, panda.base, arm)
    assert split["translation"] < 1e-4 and math.degrees(split["rotation"]) < 0.01
    assert np.abs(res.device.grasp.act(arm.wrist_in_hand) - panda.grasp.act(arm.wrist_in_hand)).max() < 1e-4
    assert abs(res.arm.upper_arm_length - arm.upper_arm_length) < 1e-4
    assert abs(res.arm.forearm_length - arm.forearm_length) < 1e-4


def test_bad_free_and_missing_device(exo):
    _, arm, dev = exo
    rec = _session(arm, dev, 1.0, "none")
    with pytest.raises(InputError, match="unknown calibration parameter or group 'elbow'"):
        calibrate(arm, rec, device=dev, free="elbow")
    with pytest.raises(InputError, match=r"need a \[device\]"):
        calibrate(arm, rec, free="base")
    free = default_free(arm, dev)
    assert {"base_x", "base_rx", "base_ry", "base_rz", "grasp_z", "grasp_rx", "upper_arm_length", "acc_b_bias_z",
            "acc_a_misalign_x"} <= set(free)  # fmt: skip
    # The heading and the grasp rotation are in the default set but pinned by constraints.
    c, notes = structural_constraints(free, arm.up)
    pinned = {free[int(np.flatnonzero(row)[0])] for row in c if np.count_nonzero(row) == 1}
    assert pinned == {"base_rz", "grasp_rx", "grasp_ry", "grasp_rz"}


def test_sensor_errors_are_written_and_removed_by_the_reader(tmp_path, exo):
    """Bias and scale go to the written set-up; its reader removes them from
    the readings, (y - b) / (1 + s), as the calibration's model has them."""
    from armik_pin import ADXL202
    from armik_pin.model.noise import remove_bias_scale

    setup, arm, dev = exo
    rec = simulate_session(arm, "random_reaches", duration=4.0, seed=6, accel_noise=ADXL202, pose_noise=ROBOT_ENCODERS)
    drec = device_recording(rec, dev)[0]
    path = tmp_path / "session.csv"
    write_recording(drec, path)
    res = calibrate(setup, path, free="sensor_errors")
    out = tmp_path / "calibrated.toml"
    write_calibrated_setup(res, setup, out)
    cal = load_setup(out)
    est = dict(zip(res.names, res.correction))
    for (bias, scale), p in zip(cal.accelerometer_errors, ("acc_a", "acc_b")):
        assert np.array_equal(bias, [est[f"{p}_bias_{x}"] for x in "xyz"])
        assert np.array_equal(scale, [est[f"{p}_scale_{x}"] for x in "xyz"])
        # The ADXL202 preset's per-run errors: 0.05 m/s² bias and 0.5 % scale (1 sigma).
        assert np.abs(bias).max() < 0.25 and np.abs(scale).max() < 0.025
    raw = setup.read_recording(path)
    read = cal.read_recording(path)
    (ba, sa), (bb, sb) = cal.accelerometer_errors
    assert np.abs(read.acc_a - remove_bias_scale(raw.acc_a, ba, sa)).max() < 1e-12
    assert np.abs(read.acc_b - remove_bias_scale(raw.acc_b, bb, sb)).max() < 1e-12
    assert np.abs(read.acc_a - raw.acc_a).max() > 1e-3  # a real correction
    # The same as the result's own helper.
    assert np.abs(res.corrected_readings(raw).acc_b - read.acc_b).max() < 1e-12
    # A scale at or below -1 is a one-line error naming the key.
    bad = tmp_path / "bad.toml"
    bad.write_text(out.read_text().replace("scale = [", "scale = [-1.5, 0.0, 0.0] #", 1))
    from armik_pin import SetupError

    with pytest.raises(SetupError, match=r"accelerometer\[1\]\.scale"):
        load_setup(bad)
