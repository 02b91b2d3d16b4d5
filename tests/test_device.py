"""The device holding the hand: [device] set-ups, dev_* recordings, device FK
against Pinocchio, device IK in the simulator, locked trunk joints, combined
URDFs, on the shipped exoskeleton and example-robot-data's Panda."""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from urdf_variants import TORSO_HEIGHT, whole_body

from armik_pin import (
    ADXL202,
    ROBOT_ENCODERS,
    ArmModel,
    FrameNotFound,
    InputError,
    JointNotFound,
    ModelError,
    RecordingError,
    SetupError,
    estimate,
    load_setup,
    read_recording,
    simulate_session,
    write_recording,
)
from armik_pin.model.anthropometry import JOINT_NAMES
from armik_pin.cli import main
from armik_pin.model.device import DeviceModel
from armik_pin.model.urdf import se3_from_xyz_rpy
from armik_pin.model.packages import example_robot_data_share, package_dirs, resolve_package_uri
from armik_pin.sim.simulate import device_recording

REPO = Path(__file__).resolve().parents[1]
EXO_SETUP = REPO / "urdf" / "upper_limb_exoskeleton.toml"
EXO_URDF = REPO / "urdf" / "upper_limb_exoskeleton.urdf"
PANDA_URI = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]

# Device FK is one chain of SE3 products: agreement to 1e-12 with an
# independent Pinocchio evaluation of the full URDF (rounding only).
FK_TOL = 1e-12


def _panda_urdf() -> Path:
    found = resolve_package_uri(PANDA_URI, package_dirs())
    if found is None:
        pytest.skip("example-robot-data's Panda is not installed")
    return found


def _toml_list(xs) -> str:
    return "[" + ", ".join(repr(x) if isinstance(x, str) else repr(float(x)) for x in xs) + "]"


def _panda_setup_text(base_xyz, base_rpy, grasp_xyz, grasp_rpy, urdf=PANDA_URI) -> str:
    return (
        f'[device]\nurdf = "{urdf}"\njoints = {_toml_list(PANDA_JOINTS).replace(chr(39), chr(34))}\n'
        f'tool_frame = "panda_hand"\nbase_xyz = {_toml_list(base_xyz)}\nbase_rpy = {_toml_list(base_rpy)}\n'
        f"grasp_xyz = {_toml_list(grasp_xyz)}\ngrasp_rpy = {_toml_list(grasp_rpy)}\n"
        "locked = { panda_finger_joint1 = 0.02 }\n"
    )


@pytest.fixture(scope="module")
def exo_setup():
    return load_setup(EXO_SETUP)


@pytest.fixture(scope="module")
def exo(exo_setup):
    return exo_setup.build_device()


@pytest.fixture(scope="module")
def arm():
    return ArmModel.default()


def _independent_hand(urdf: Path, joints, tool: str, base: pin.SE3, grasp: pin.SE3, locked: dict, enc) -> pin.SE3:
    """base * tool(q) * grasp from the FULL URDF model (no reduction, no folding)."""
    full = pin.buildModelFromUrdf(str(urdf))
    data = full.createData()
    q = pin.neutral(full)
    for name, value in list(zip(joints, enc)) + list(locked.items()):
        q[full.idx_qs[full.getJointId(name)]] = value
    pin.framesForwardKinematics(full, data, q)
    return base * data.oMf[full.getFrameId(tool)] * grasp


# ------------------------------------------------------------------ device FK
def test_exoskeleton_urdf_is_as_documented(arm):
    full = pin.buildModelFromUrdf(str(EXO_URDF))
    assert 4 <= full.nq <= 7
    data = full.createData()
    pin.forwardKinematics(full, data, pin.neutral(full))
    offsets, tilts = [], []
    anatomical = np.eye(3)
    for jid in range(2, full.njoints):
        offsets.append(np.linalg.norm(full.jointPlacements[jid].translation))
    for jid in range(1, full.njoints):
        axis = data.oMi[jid].rotation @ full.joints[jid].extract().axis
        # Angle to the nearest anatomical (thorax) axis, either sign.
        tilts.append(min(math.degrees(math.acos(min(1.0, abs(axis @ a)))) for a in anatomical))
    # Consecutive shoulder joints 2-5 cm apart (their axes miss each other:
    # no spherical joint); every axis tilted >= 5 deg from the anatomical ones.
    assert 0.02 <= offsets[0] <= 0.05
    assert min(tilts) >= 5.0
    # The exoskeleton's base is 2-5 cm from the arm's shoulder centre.
    gap = np.linalg.norm(np.array(load_setup(EXO_SETUP).device.base_xyz) - arm.shoulder_position)
    assert 0.02 <= gap <= 0.05


@pytest.mark.parametrize("which", ["exo", "panda"])
def test_device_fk_agrees_with_pinocchio(which, exo):
    rng = np.random.default_rng(4)
    if which == "exo":
        dev, urdf, locked = exo, EXO_URDF, {}
    else:
        urdf = _panda_urdf()
        locked = {"panda_finger_joint1": 0.02}
        dev = DeviceModel.from_urdf(
            urdf, PANDA_JOINTS, "panda_hand", se3_from_xyz_rpy([0.7, -0.3, -0.2], [0.1, -0.05, 3.0]),
            se3_from_xyz_rpy([0.01, -0.02, 0.1], [0.3, -0.2, 1.1]), locked,
        )  # fmt: skip
    enc = rng.uniform(dev.lower, dev.upper, size=(20, dev.n_joints))
    pos, rot = dev.hand_poses(enc)
    for k in range(len(enc)):
        exp = _independent_hand(urdf, dev.joint_names, dev.tool_frame, dev.base, dev.grasp, locked, enc[k])
        np.testing.assert_allclose(pos[k], exp.translation, atol=FK_TOL, rtol=0)
        np.testing.assert_allclose(rot[k], exp.rotation, atol=FK_TOL, rtol=0)
        # The streaming helper gives the same pose.
        m = dev.hand_pose(enc[k])
        np.testing.assert_array_equal(m.translation, pos[k])
        np.testing.assert_allclose(dev.tool_placement(enc[k]).homogeneous, (exp * dev.grasp.inverse()).homogeneous,
                                   atol=FK_TOL)  # fmt: skip
    # The device's root link frame is at ``base`` in the arm's base frame.
    root = dev.model.frames[1]
    assert root.parentJoint == 0
    np.testing.assert_allclose(root.placement.homogeneous, dev.base.homogeneous, atol=FK_TOL)


def test_device_ik_recovers_encoders(exo):
    rng = np.random.default_rng(9)
    enc = rng.uniform(exo.lower * 0.5, exo.upper * 0.5, size=(5, exo.n_joints))
    pos, rot = exo.hand_poses(enc)
    ik = exo.inverse(pos, rot)
    assert ik.max_position_residual < 1e-12 and ik.max_orientation_residual < 1e-12
    back_p, back_r = exo.hand_poses(ik.encoders)
    np.testing.assert_allclose(back_p, pos, atol=1e-12)
    np.testing.assert_allclose(back_r, rot, atol=1e-12)


# ------------------------------------------------------------------ set-up errors
def _write_setup(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "setup.toml"
    path.write_text(text)
    return path


def _exo_text(**over) -> str:
    keys = {
        "urdf": f'"{EXO_URDF}"',
        "joints": _toml_list(load_setup(EXO_SETUP).device.joints).replace("'", '"'),
        "tool_frame": '"exo_handle"',
    }
    keys.update(over)
    return "[device]\n" + "".join(f"{k} = {v}\n" for k, v in keys.items() if v is not None)


def test_setup_device_errors_name_the_place(tmp_path):
    cases = [
        (_exo_text(joints='["exo_shoulder_1", "exo_elbo"]'), JointNotFound, ["'exo_elbo'", "'exo_elbow'"]),
        (_exo_text(tool_frame='"handle"'), FrameNotFound, ["'handle'", "'exo_handle'"]),
        (_exo_text(tool_frame='"exo_base"'), ModelError, ["'exo_base'", "not moved by the device joints"]),
        (_exo_text(locked="{ exo_elbow = 0.3 }"), ModelError, ["'exo_elbow'", "device joint"]),
        (_exo_text(grasp_rpy="[0.0, 1.0]"), SetupError, ["device.grasp_rpy", "3 numbers"]),
        (_exo_text(tool_frame=None), SetupError, ["device.tool_frame", "missing"]),
        (_exo_text(base="[0, 0, 0]"), SetupError, ["device.base", "valid keys", "base_xyz"]),
        (_exo_text(urdf='"nope.urdf"'), SetupError, ["device.urdf", "does not exist"]),
        ("[device]\njoints = [\"a\"]\ntool_frame = \"b\"\n", SetupError, ["device.urdf", "combined URDF"]),
    ]
    for text, exc, needles in cases:
        path = _write_setup(tmp_path, text)
        with pytest.raises(exc) as info:
            load_setup(path).build_device()
        msg = str(info.value)
        assert "\n" not in msg
        for needle in needles:
            assert needle in msg, (needle, msg)


def test_idle_device_joint_refused(tmp_path):
    urdf = _panda_urdf()
    with pytest.raises(ModelError) as info:
        DeviceModel.from_urdf(urdf, PANDA_JOINTS + ["panda_finger_joint1"], "panda_hand")
    assert "'panda_finger_joint1'" in str(info.value) and "do not move tool frame 'panda_hand'" in str(info.value)


# ------------------------------------------------------------------ recordings
@pytest.fixture(scope="module")
def exo_session(arm, exo):
    rec = simulate_session(arm, "random_reaches", duration=6.0, accel_noise=ADXL202, pose_noise=ROBOT_ENCODERS, seed=3)
    dev_rec, ik = device_recording(rec, exo)
    return rec, dev_rec, ik


@pytest.mark.parametrize("ext", ["csv", "npz"])
def test_dev_columns_round_trip_and_same_estimate(tmp_path, ext, arm, exo, exo_setup, exo_session):
    rec, dev_rec, ik = exo_session
    assert ik.max_position_residual < 1e-9 and ik.max_orientation_residual < 1e-9
    path = tmp_path / f"dev.{ext}"
    write_recording(dev_rec, path)
    header = list(np.load(path).files) if ext == "npz" else path.read_text().splitlines()[0].split(",")
    assert [c for c in header if c.startswith("dev_")] == ["dev_" + j for j in exo.joint_names]
    assert not any(c.startswith("hand_") for c in header)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = exo_setup.read_recording(path, arm=arm)
    # Encoders bit-exact; the hand pose is their FK again, so bit-exact too.
    for j in exo.joint_names:
        np.testing.assert_array_equal(back.device[j], dev_rec.device[j])
    np.testing.assert_array_equal(back.hand_position, dev_rec.hand_position)
    np.testing.assert_array_equal(back.hand_quaternion, dev_rec.hand_quaternion)
    # Same estimate as the equivalent hand-pose recording, to 1e-9 rad.
    hand_path = tmp_path / f"hand.{ext}"
    write_recording(rec, hand_path)
    e_dev = estimate(arm, back)
    e_hand = estimate(arm, read_recording(hand_path))
    assert np.all(np.isfinite(e_dev.q))
    assert np.abs(e_dev.q - e_hand.q).max() <= 1e-9
    assert list(e_dev.status) == list(e_hand.status)


def _dev_csv(tmp_path, exo_session, drop=None, extra=None, hand=False) -> Path:
    _, dev_rec, _ = exo_session
    path = tmp_path / "d.csv"
    write_recording(dev_rec.slice(0, 5), path)
    lines = path.read_text().splitlines()
    rows = [ln.split(",") for ln in lines]
    header = rows[0]
    if drop:
        k = header.index(drop)
        rows = [r[:k] + r[k + 1 :] for r in rows]
    if extra:
        rows = [r + ([extra] if i == 0 else ["0.0"]) for i, r in enumerate(rows)]
    if hand:
        rows = [r + (["hand_x"] if i == 0 else ["0.0"]) for i, r in enumerate(rows)]
    path.write_text("\n".join(",".join(r) for r in rows) + "\n")
    return path


def test_dev_column_errors(tmp_path, exo, exo_session):
    cases = [
        (dict(drop="dev_exo_elbow"), ["'dev_exo_elbow'", "missing", "row 1"]),
        (dict(extra="dev_exo_knee"), ["'dev_exo_knee'", "name no device joint", "'dev_exo_elbow'"]),
        (dict(hand=True), ["mixed", "hand_x"]),
    ]
    for kwargs, needles in cases:
        path = _dev_csv(tmp_path, exo_session, **kwargs)
        with pytest.raises(RecordingError) as info:
            read_recording(path, device=exo)
        for needle in needles:
            assert needle in str(info.value), (needle, str(info.value))
    path = _dev_csv(tmp_path, exo_session)
    with pytest.raises(RecordingError, match=r"device encoder reading.*\[device\]"):
        read_recording(path)
    # NPZ: the same checks by key.
    _, dev_rec, _ = exo_session
    npz = tmp_path / "d.npz"
    write_recording(dev_rec.slice(0, 5), npz)
    data = dict(np.load(npz))
    data.pop("dev_exo_wrist_2")
    np.savez(npz, **data)
    with pytest.raises(RecordingError, match="dev_exo_wrist_2"):
        read_recording(npz, device=exo)


def test_missing_encoder_is_a_missing_sample(tmp_path, exo, exo_session):
    from armik_pin import MissingSamplesWarning

    _, dev_rec, _ = exo_session
    small = dev_rec.slice(0, 6)
    small.device["exo_elbow"] = small.device["exo_elbow"].copy()  # slice() gives views of the fixture
    small.device["exo_elbow"][2] = np.nan
    path = tmp_path / "m.csv"
    write_recording(small, path)
    with pytest.warns(MissingSamplesWarning, match="row"):
        back = read_recording(path, device=exo)
    assert back.missing.tolist() == [False, False, True, False, False, False]


def test_grasp_out_of_reach_is_refused(tmp_path, arm, exo_session):
    _, dev_rec, _ = exo_session
    rec_path = tmp_path / "d.csv"
    write_recording(dev_rec, rec_path)
    text = EXO_SETUP.read_text().replace('urdf = "human_arm.urdf"', f'urdf = "{REPO / "urdf" / "human_arm.urdf"}"')
    text = text.replace('urdf = "upper_limb_exoskeleton.urdf"', f'urdf = "{EXO_URDF}"')
    text = text.replace("grasp_xyz = [-0.0153, -0.0106, -0.0325]", "grasp_xyz = [0.0, 0.0, -0.4]")
    setup = load_setup(_write_setup(tmp_path, text))
    with pytest.raises(ModelError) as info:
        setup.read_recording(rec_path)
    msg = str(info.value)
    assert str(rec_path) in msg and "sample " in msg and "beyond the arm's reach" in msg and "grasp_xyz" in msg


# ------------------------------------------------------------------ CLI
def test_cli_simulate_and_estimate_with_device(tmp_path, capsys):
    out = tmp_path / "exo.csv"
    assert main(["simulate", "--task", "reach_forward", "--duration", "3", "--setup", str(EXO_SETUP), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "dev_*" in text and "IK residual" in text
    header = out.read_text().splitlines()[0].split(",")
    assert "dev_exo_elbow" in header and "hand_x" not in header
    est = tmp_path / "est.csv"
    assert main(["estimate", str(out), "--setup", str(EXO_SETUP), "-o", str(est)]) == 0
    assert "wrote" in capsys.readouterr().out
    # Without the set-up the dev_ columns cannot be read: one-line error.
    assert main(["estimate", str(out), "-o", str(est)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "dev_exo_shoulder_1" in err and "[device]" in err


def test_cli_simulate_unreachable_names_first_sample(tmp_path, capsys):
    # A Panda 3 m away cannot reach the hand.
    _panda_urdf()
    setup = _write_setup(tmp_path, _panda_setup_text([3.0, 0.0, 0.0], [0.0, 0.0, math.pi], [0.0, 0.0, 0.1], [0, 0, 0]))
    assert main(["simulate", "--duration", "0.2", "--setup", str(setup), "-o", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot reach the hand pose of sample 1 " in err


# ------------------------------------------------------------------ panda
#: A Panda placement that reaches the simulated tasks' hand poses: base in
#: front of and below the right shoulder, facing the subject; the handle 10 cm
#: beyond the flange.
PANDA_BASE = ([0.8, -0.25, -0.2], [0.0, 0.0, math.pi])


def test_panda_whole_path(tmp_path, arm):
    _panda_urdf()
    from armik_pin.sim.tasks import REST_POSE

    base = se3_from_xyz_rpy(*PANDA_BASE)
    dev = DeviceModel.from_urdf(_panda_urdf(), PANDA_JOINTS, "panda_hand", base, None, {"panda_finger_joint1": 0.02})
    # A grasp that puts the flange 12 cm from the hand at a mid-range Panda posture.
    e0 = np.array([0.0, 0.3, 0.0, -1.8, 0.0, 2.0, 0.8])
    grasp = dev.tool_placement(e0).actInv(arm.hand_pose(REST_POSE))
    xyz, rpy = pin.SE3(grasp).translation, pin.rpy.matrixToRpy(grasp.rotation)
    setup = _write_setup(tmp_path, _panda_setup_text(PANDA_BASE[0], PANDA_BASE[1], xyz, rpy))
    dev = load_setup(setup).build_device()
    rec = simulate_session(arm, "reach_forward", duration=4.0, seed=1)
    dev_rec, ik = device_recording(rec, dev, initial=e0)
    assert ik.max_position_residual < 1e-9
    path = tmp_path / "panda.npz"
    write_recording(dev_rec, path)
    back = load_setup(setup).read_recording(path, arm=arm)
    assert np.abs(estimate(arm, back).q - estimate(arm, rec).q).max() <= 1e-9


# ------------------------------------------------------------------ locked / combined
def test_model_locked_trunk_posture(tmp_path):
    v = whole_body(tmp_path)
    text = f'[model]\nurdf = "{v.path}"\nlocked = {{ torso_yaw = 0.3, robot_lift = 0.2 }}\n'
    arm = load_setup(_write_setup(tmp_path, text)).build_model()
    straight = ArmModel.from_urdf(v.path, **v.kwargs)
    # The thorax is yawed 0.3 rad about the pelvis z axis: every arm point turns with it.
    rz = pin.rpy.rpyToMatrix(0.0, 0.0, 0.3)
    lift = np.array([0.0, 0.0, TORSO_HEIGHT])
    np.testing.assert_allclose(arm.shoulder_position, rz @ (straight.shoulder_position - lift) + lift, atol=1e-12)
    q = arm.random_configurations(3, np.random.default_rng(1))
    for qi in q:
        np.testing.assert_allclose(arm.wrist_position(qi), rz @ (straight.wrist_position(qi) - lift) + lift, atol=1e-12)
    for text, needles in (
        ('locked = { torso_pitch = 0.1 }', ["'torso_pitch'", "'torso_yaw'"]),
        ('locked = { elbow_flexion = 0.1 }', ["'elbow_flexion'", "arm joints"]),
    ):
        with pytest.raises(ModelError) as info:
            load_setup(_write_setup(tmp_path, f'[model]\nurdf = "{v.path}"\n{text}\n')).build_model()
        for needle in needles:
            assert needle in str(info.value)


def test_combined_urdf_device_chain(tmp_path, exo_setup, exo):
    # The shipped arm and the exoskeleton in one file, the exoskeleton's base
    # fixed to the thorax at the set-up's base placement.
    arm_root = ET.parse(REPO / "urdf" / "human_arm.urdf").getroot()
    exo_root = ET.parse(EXO_URDF).getroot()
    for el in exo_root:
        if el.tag == "material" and arm_root.find(f"material[@name='{el.get('name')}']") is not None:
            continue
        arm_root.append(el)
    d = exo_setup.device
    fixed = ET.SubElement(arm_root, "joint", {"name": "thorax_to_exo", "type": "fixed"})
    ET.SubElement(fixed, "parent", {"link": "thorax"})
    ET.SubElement(fixed, "child", {"link": "exo_base"})
    ET.SubElement(fixed, "origin", {"xyz": " ".join(map(repr, d.base_xyz)), "rpy": " ".join(map(repr, d.base_rpy))})
    path = tmp_path / "arm_and_exo.urdf"
    ET.ElementTree(arm_root).write(path)
    text = (
        f'[model]\nurdf = "{path}"\n[device]\njoints = {_toml_list(d.joints)}\ntool_frame = "exo_handle"\n'
        f"grasp_xyz = {_toml_list(d.grasp_xyz)}\ngrasp_rpy = {_toml_list(d.grasp_rpy)}\n"
    ).replace("'", '"')
    setup = load_setup(_write_setup(tmp_path, text))
    arm = setup.build_model()
    assert arm.joint_names == JOINT_NAMES
    combined = setup.build_device()
    enc = np.random.default_rng(2).uniform(exo.lower, exo.upper, size=(10, 7))
    p1, r1 = combined.hand_poses(enc)
    p2, r2 = exo.hand_poses(enc)
    np.testing.assert_allclose(p1, p2, atol=1e-12)
    np.testing.assert_allclose(r1, r2, atol=1e-12)
    # The arm's hand frame is not the device's tool: the tool frame of a combined
    # URDF must be moved by the device joints.
    bad = load_setup(_write_setup(tmp_path, text.replace('tool_frame = "exo_handle"', 'tool_frame = "hand"')))
    with pytest.raises(ModelError, match="'hand' is not moved by the device joints"):
        bad.build_device()


def test_package_uri_resolution(tmp_path, monkeypatch):
    share = example_robot_data_share()
    if share is None:
        pytest.skip("example-robot-data not installed")
    assert resolve_package_uri(PANDA_URI, package_dirs()) == share / PANDA_URI[len("package://") :]
    # ROS_PACKAGE_PATH: a package folder named like the URI's package.
    pkg = tmp_path / "ros" / "my_robot" / "urdf"
    pkg.mkdir(parents=True)
    (pkg / "r.urdf").write_text("<robot/>")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros"))
    assert resolve_package_uri("package://my_robot/urdf/r.urdf", package_dirs()) == pkg / "r.urdf"
    assert resolve_package_uri("package://other/x.urdf", package_dirs()) is None


def test_check_encoders_and_inputs(exo):
    with pytest.raises(InputError, match="shape \\(7,\\)"):
        exo.check_encoders(np.zeros(6))
    with pytest.raises(InputError, match="exo_elbow"):
        exo.check_encoders([0, 0, 0, np.nan, 0, 0, 0])


def test_streaming_from_encoders_matches_batch(arm, exo, exo_session):
    from armik_pin import AnalyticEstimator

    _, dev_rec, _ = exo_session
    batch = estimate(arm, dev_rec, method="analytic")  # the streaming closed form's batch twin
    est = AnalyticEstimator(arm)
    enc = dev_rec.device_array(exo.joint_names)
    exo.check_encoders(enc[0])
    for k in range(100):
        q, status = est.step(exo.hand_pose(enc[k]), dev_rec.acc_a[k], dev_rec.acc_b[k])
        assert np.abs(q - batch.q[k]).max() <= 1e-9, k
        assert status == batch.status[k]


# ------------------------------------------------------------------ viewer
def _scene_paths(vis) -> set[str]:
    out = set()

    def rec(node, prefix):
        for name, child in node.items():
            path = f"{prefix}/{name}"
            if child.object is not None:
                out.add(path)
            rec(child, path)

    rec(vis.window.tree, "")
    return out


@pytest.mark.parametrize("which", ["exo", "panda"])
def test_view_html_draws_the_device_under_5_mb(tmp_path, which, arm, exo, exo_session):
    from armik_pin.viz.scene import DEVICE_PATH, build_scene
    from armik_pin.viz.static import static_visualizer

    if which == "exo":
        setup_path, dev, rec = EXO_SETUP, exo, exo_session[1].slice(0, 300)
    else:
        from armik_pin.sim.tasks import REST_POSE

        base = se3_from_xyz_rpy(*PANDA_BASE)
        dev = DeviceModel.from_urdf(_panda_urdf(), PANDA_JOINTS, "panda_hand", base, None, {"panda_finger_joint1": 0.02})
        e0 = np.array([0.0, 0.3, 0.0, -1.8, 0.0, 2.0, 0.8])
        grasp = dev.tool_placement(e0).actInv(arm.hand_pose(REST_POSE))
        setup_path = _write_setup(tmp_path, _panda_setup_text(PANDA_BASE[0], PANDA_BASE[1], grasp.translation,
                                                              pin.rpy.matrixToRpy(grasp.rotation)))  # fmt: skip
        dev = load_setup(setup_path).build_device()
        rec, _ = device_recording(simulate_session(arm, "reach_forward", duration=3.0, seed=1), dev, initial=e0)
    rec_path = tmp_path / "dev.csv"
    write_recording(rec, rec_path)
    html = tmp_path / "scene.html"
    with warnings.catch_warnings():
        warnings.simplefilter("error", category=__import__("armik_pin").exceptions.MeshNotFoundWarning)
        assert main(["view", str(rec_path), "--setup", str(setup_path), "--html", str(html)]) == 0
    assert html.stat().st_size < 5e6
    # The device's links are in the scene, one node per visual, animated.
    vis = static_visualizer()
    info = build_scene(vis, arm, load_setup(setup_path).read_recording(rec_path, arm=arm),
                       estimate(arm, rec), device=dev)  # fmt: skip
    assert info.paths["device"] == DEVICE_PATH
    nodes = [p for p in _scene_paths(vis) if f"/{DEVICE_PATH}/" in p]
    assert len(nodes) == len(dev.build_visual_model().geometryObjects) > 0


def test_missing_mesh_is_a_warning_and_a_box(tmp_path, arm):
    from armik_pin.exceptions import MeshNotFoundWarning
    from armik_pin.model.meshes import MISSING_BOX

    text = EXO_URDF.read_text().replace(
        '<visual><geometry><box size="0.035 0.035 0.035"/></geometry><material name="exo_joint"/></visual>',
        '<visual><geometry><mesh filename="package://no_such_pkg/meshes/link.dae"/></geometry></visual>', 1,
    )  # fmt: skip
    urdf = tmp_path / "exo_mesh.urdf"
    urdf.write_text(text)
    dev = DeviceModel.from_urdf(urdf, list(load_setup(EXO_SETUP).device.joints), "exo_handle")
    with pytest.warns(MeshNotFoundWarning, match=r"'package://no_such_pkg/meshes/link.dae' of link 'exo_base'"):
        geom = dev.build_visual_model()
    g = geom.geometryObjects[0]
    assert g.meshPath == "" or not g.meshPath.endswith(".dae")
    np.testing.assert_allclose(2 * np.asarray(g.geometry.halfSide), [MISSING_BOX] * 3)


def test_decimate_keeps_the_shape():
    import trimesh

    from armik_pin.model.meshes import decimate

    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.1)  # 20480 faces
    v, f = decimate(sphere.vertices, sphere.faces, 2000)
    assert 200 < len(f) <= 2000
    r = np.linalg.norm(v[np.unique(f)], axis=1)
    # Cluster centroids of a 0.1 m sphere stay within a few mm of it.
    assert np.abs(r - 0.1).max() < 0.01
