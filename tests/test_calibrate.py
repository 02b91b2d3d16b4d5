"""Set-up calibration on simulated exoskeleton sessions: recovery of the base,
grasp and lengths, identifiability errors, the written set-up and the CLI."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from armik_pin import ADXL202_WHITE, NOISELESS_ACC, NOISELESS_POSE, ROBOT_ENCODERS, InputError, load_setup, simulate_session
from armik_pin.calibrate import CalibrationError, calibrate, default_free, perturbed_device, write_calibrated_setup
from armik_pin.cli import main
from armik_pin.io import write_recording
from armik_pin.simulate import device_recording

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


def test_non_identifiable_parameters_are_an_error(exo):
    _, arm, dev = exo
    rec = _session(arm, dev, 3.0, "none")
    with pytest.raises(CalibrationError) as info:
        calibrate(arm, rec, device=dev, free="base_rz,base_x,base_y,grasp_rx")
    err = info.value
    # The turn about the vertical through the shoulder and the grasp rotation
    # about the wrist centre are invisible to upper-arm accelerometers.
    assert "base_rz" in err.parameters and "grasp_rx" in err.parameters
    assert "not identifiable" in str(err) and "would need" in str(err)
    assert "\n" not in str(err)


def test_bad_free_and_missing_device(exo):
    _, arm, dev = exo
    rec = _session(arm, dev, 1.0, "none")
    with pytest.raises(InputError, match="unknown calibration parameter or group 'elbow'"):
        calibrate(arm, rec, device=dev, free="elbow")
    with pytest.raises(InputError, match=r"need a \[device\]"):
        calibrate(arm, rec, free="base")
    free = default_free(arm, dev)
    assert "base_rz" not in free and "grasp_rx" not in free
    assert {"base_x", "base_rx", "base_ry", "grasp_z", "upper_arm_length", "acc_b_bias_z", "acc_a_misalign_x"} <= set(free)
