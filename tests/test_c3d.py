"""C3D import, marker maps, functional shoulder centre, subject scaling,
reference angles and accelerometer synthesis (issue 7).

Synthetic trials place virtual markers on the simulated arm by Pinocchio
forward kinematics, so the import has a known answer; the real trial is the
pyomeca sample recording in ``../shared/data`` (or ``$ARMIK_SHARED_DATA``),
skipped when absent.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from shared_data import shared_data

from armik_pin.model.anthropometry import FOREARM_FRACTION, UPPER_ARM_FRACTION, ArmParameters, generate_urdf
from armik_pin.mocap.c3d import MarkerData, fill_gaps, read_c3d
from armik_pin.exceptions import InputError, MissingSamplesWarning, RecordingError, SetupError
from armik_pin.mocap.functional import fit_sphere
from armik_pin.mocap.markers import load_marker_map
from armik_pin.mocap.importer import import_c3d
from armik_pin.model.arm import ArmModel
from armik_pin.sim.tasks import task_trajectory
from armik_pin.sim.simulate import measure

REPO = Path(__file__).resolve().parents[1]
SHIPPED_MAP = REPO / "armik_pin" / "data" / "pyomeca_right_arm.toml"




REAL_C3D = shared_data() / "pyomeca_markers_analogs.c3d"
needs_real = pytest.mark.skipif(
    not REAL_C3D.is_file(),
    reason=f"the shared pyomeca recording {REAL_C3D} is absent (set ARMIK_SHARED_DATA to its folder)",
)

# --------------------------------------------------------------- synthetic
#: The simulated subject: round lengths, so the URDF generator's 1 µm
#: rounding does not change them and the imported subject URDF must equal it.
SIM = ArmParameters(upper_arm=0.30, forearm=0.25, hand=0.18, shoulder_width=0.36)
RATE = 100.0

#: ISB thorax markers in the base frame [m], in the mid-sagittal plane y = 0
#: and with mid(IJ, C7) - mid(PX, T8) along z: both thorax frames ("lab"
#: with z vertical, and the ISB axes) then have the base axes, and the
#: subject base (origin level with the shoulder in that plane) is the
#: simulation's.
THORAX = {"IJ": (0.03, 0.0, 0.05), "C7": (-0.12, 0.0, 0.05), "PX": (0.06, 0.0, -0.12), "T8": (-0.15, 0.0, -0.12)}
#: Acromion marker relative to the shoulder centre, base axes [m].
ACRO_OFFSET = np.array([0.0, -0.02, 0.05])
#: Upper-arm cluster markers in the upper_arm link frame [m] (lateral side, mid-arm).
ARM_CLUSTER = {
    "ARM1": np.array([0.02, -0.05, -0.10]),
    "ARM2": np.array([-0.03, -0.05, -0.12]),
    "ARM3": np.array([0.0, -0.055, -0.18]),
}
#: Metacarpal markers in the hand frame, relative to the wrist centre [m].
MCP_RADIAL = np.array([0.05, 0.0, -0.08])
MCP_ULNAR = np.array([-0.05, 0.0, -0.08])

MAP_TEXT = """
side = "right"
prefix = "Sim:"
[thorax]
ij = "IJ"
px = "PX"
c7 = "C7"
t8 = "T8"
up = "lab"
lab_up = [0.0, 0.0, 1.0]
[shoulder]
method = "{method}"
marker = "ACRO"
offset = {offset}
cluster = ["ARM1", "ARM2", "ARM3"]
[elbow]
lateral = "EPICl"
medial = "EPICm"
[wrist]
radial = "STYLr"
ulnar = "STYLu"
[hand]
radial = "MCP2"
ulnar = "MCP5"
tip = "TIP"
"""


def _write_map(folder: Path, method: str = "functional", offset=(0.0, 0.0, 0.0), text: str | None = None) -> Path:
    path = folder / f"map_{method}.toml"
    body = MAP_TEXT.format(method=method, offset=list(map(float, offset))) if text is None else text
    path.write_text(body)
    return path


@pytest.fixture(scope="module")
def sim_arm(tmp_path_factory) -> ArmModel:
    path = tmp_path_factory.mktemp("sim") / "sim.urdf"
    path.write_text(generate_urdf(SIM))
    return ArmModel.from_urdf(path)


@pytest.fixture(scope="module")
def traj(sim_arm):
    # Random reaches move the elbow over a wide part of its sphere (the
    # functional fit needs more than one plane of motion).
    return task_trajectory(sim_arm, "random_reaches", duration=6.0, rate=RATE, seed=3)


def _lab_transform(t: np.ndarray, moving_trunk: bool) -> tuple[np.ndarray, np.ndarray]:
    """Laboratory←base rotation (about the vertical only) and translation [m].

    The laboratory origin is near the shoulder so marker coordinates stay
    below 0.8 m (float32 storage in the C3D file, see the round-trip test).
    """
    n = t.shape[0]
    if not moving_trunk:
        return np.broadcast_to(np.eye(3), (n, 3, 3)).copy(), np.tile([0.0, 0.18, 0.0], (n, 1))
    psi = 0.3 * np.sin(0.7 * t)
    c, s = np.cos(psi), np.sin(psi)
    rot = np.zeros((n, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    trans = np.column_stack([0.04 * np.sin(1.1 * t), 0.18 + 0.02 * t - 0.06, -0.02 + 0.0 * t])
    return rot, trans


def synthetic_markers(
    arm: ArmModel,
    q: np.ndarray,
    t: np.ndarray,
    moving_trunk: bool = True,
    shoulder_shift=None,
    hand: float = SIM.hand,
    tilt: np.ndarray | None = None,
):
    """Virtual markers of the simulated arm, in the laboratory [m].

    Args:
        shoulder_shift: Optional translation of the whole arm (shoulder
            centre, acromion and every distal marker) relative to the
            thorax, base axes [m], (N, 3).
        hand: Hand length [m]: the tip marker is that far from the wrist centre.
        tilt: Constant laboratory←base rotation applied first (a leaning trunk).

    Returns:
        (labels, positions (N, M, 3)).
    """
    n = q.shape[0]
    shift = np.zeros((n, 3)) if shoulder_shift is None else shoulder_shift
    pts = {k: np.tile(v, (n, 1)) for k, v in THORAX.items()}
    pts["ACRO"] = arm.shoulder_position + ACRO_OFFSET + shift
    for name in ("EPICl", "EPICm", "STYLr", "STYLu", "MCP2", "MCP5", "TIP", *ARM_CLUSTER):
        pts[name] = np.empty((n, 3))
    for k in range(n):
        e = arm.elbow_position(q[k])
        _, dirs = arm.joint_axes(q[k])
        w = arm.wrist_position(q[k])
        r = arm.hand_pose(q[k]).rotation
        pts["EPICl"][k] = e + 0.035 * dirs[3] + shift[k]
        pts["EPICm"][k] = e - 0.035 * dirs[3] + shift[k]
        pts["STYLr"][k] = w + 0.03 * r[:, 0] + shift[k]
        pts["STYLu"][k] = w - 0.03 * r[:, 0] + shift[k]
        pts["MCP2"][k] = w + r @ MCP_RADIAL + shift[k]
        pts["MCP5"][k] = w + r @ MCP_ULNAR + shift[k]
        pts["TIP"][k] = w + r @ np.array([0.0, 0.0, -hand]) + shift[k]
        u = arm.forward(q[k]).oMf[arm.frame_id("upper_arm")]
        for name, local in ARM_CLUSTER.items():
            pts[name][k] = u.act(local) + shift[k]
    rot, trans = _lab_transform(t, moving_trunk)
    if tilt is not None:
        rot = rot @ tilt
    labels = [f"Sim:{k}" for k in pts]
    xyz = np.stack([np.einsum("nij,nj->ni", rot, pts[k]) + trans for k in pts], axis=1)
    return labels, xyz


def _marker_data(labels, xyz, t) -> MarkerData:
    return MarkerData(labels=tuple(labels), positions=xyz.copy(), rate=RATE, t=t.copy(), units="m", source="synthetic")


def write_c3d(path: Path, labels, xyz_m: np.ndarray, units: str = "mm", rate: float = RATE) -> None:
    """Write markers (N, M, 3) [m] to a C3D file with ezc3d."""
    import ezc3d

    scale = {"mm": 1000.0, "m": 1.0}[units]
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [units]
    n, m, _ = xyz_m.shape
    pts = np.ones((4, m, n))
    pts[:3] = (xyz_m * scale).transpose(2, 1, 0)
    c3d["data"]["points"] = pts
    c3d.write(str(path))


def _ref(rec, arm) -> np.ndarray:
    return rec.reference_array(arm.joint_names)


# ------------------------------------------------------------ exact import
def test_synthetic_import_recovers_angles_shoulder_and_lengths(sim_arm, traj, tmp_path):
    labels, xyz = synthetic_markers(sim_arm, traj.q, traj.t)
    res = import_c3d(_marker_data(labels, xyz, traj.t), _write_map(tmp_path))
    # Functional shoulder centre in the thorax frame (origin IJ): exact on a sphere.
    true_shoulder = sim_arm.shoulder_position - np.array(THORAX["IJ"])
    assert np.linalg.norm(res.scaling.shoulder_in_thorax - true_shoulder) < 1e-3
    assert np.linalg.norm(res.shoulder_fit.centre - true_shoulder) < 1e-9
    assert abs(res.scaling.upper_arm.median - SIM.upper_arm) < 1e-9
    assert res.scaling.upper_arm.std < 1e-9
    assert abs(res.scaling.forearm.median - SIM.forearm) < 1e-9
    assert abs(res.scaling.hand - SIM.hand) < 1e-9
    assert abs(res.scaling.shoulder_width - SIM.shoulder_width) < 1e-9
    # Same lengths, so the generator must write the very same URDF.
    assert res.urdf_xml == generate_urdf(SIM)
    # The subject base is the simulation's base (see THORAX).
    assert np.allclose(res.base_origin, -np.array(THORAX["IJ"]) * [1, 0, 1], atol=1e-9)
    q_ref = _ref(res.recording, res.arm)
    assert np.max(np.abs(q_ref - traj.q)) < 1e-6
    # Hand pose columns: the simulated hand frame (same model, same base).
    exact = measure(sim_arm, traj.q)
    assert np.max(np.abs(res.recording.hand_position - exact.hand_position)) < 1e-9
    assert np.max(np.abs(res.recording.hand_rotation() - exact.hand_rotation)) < 1e-9
    assert not res.recording.missing.any()


def test_synthetic_left_arm(tmp_path):
    params = ArmParameters(upper_arm=0.28, forearm=0.24, hand=0.17, shoulder_width=0.34, side="left")
    path = tmp_path / "left.urdf"
    path.write_text(generate_urdf(params))
    arm = ArmModel.from_urdf(path)
    tr = task_trajectory(arm, "random_reaches", duration=4.0, rate=RATE, seed=11)
    labels, xyz = synthetic_markers(arm, tr.q, tr.t, hand=params.hand)
    text = MAP_TEXT.format(method="functional", offset=[0.0, 0.0, 0.0]).replace('side = "right"', 'side = "left"')
    res = import_c3d(_marker_data(labels, xyz, tr.t), _write_map(tmp_path, text=text))
    assert res.arm.shoulder_position[1] > 0  # left of the sternum (y left)
    assert res.urdf_xml == generate_urdf(params)
    assert np.max(np.abs(_ref(res.recording, res.arm) - tr.q)) < 1e-6
    # The wrong side is an error, not a silently mirrored subject.
    with pytest.raises(RecordingError, match="side = 'right'"):
        import_c3d(_marker_data(labels, xyz, tr.t), _write_map(tmp_path))


def test_thorax_up_follows_a_leaning_trunk(sim_arm, traj, tmp_path):
    # The trunk leans 12 deg forward for the whole trial: with up = "thorax"
    # the base is the ISB thorax frame (here the simulation's base), gravity
    # in it is tilted, and the accelerometers are those of the simulated arm
    # under that tilted gravity.
    tilt = pin.exp3(np.array([0.0, math.radians(12.0), 0.0]))
    labels, xyz = synthetic_markers(sim_arm, traj.q, traj.t, moving_trunk=False, tilt=tilt)
    text = MAP_TEXT.format(method="functional", offset=[0.0, 0.0, 0.0]).replace('up = "lab"', 'up = "thorax"')
    res = import_c3d(_marker_data(labels, xyz, traj.t), _write_map(tmp_path, text=text), noise=None)
    g = tilt.T @ np.array([0.0, 0.0, -9.81])
    assert np.allclose(res.arm.gravity, g, atol=1e-9)
    assert np.max(np.abs(_ref(res.recording, res.arm) - traj.q)) < 1e-6
    leaning = ArmModel.from_urdf(sim_arm.urdf_path, gravity=g)
    exact = measure(leaning, traj.q, traj.v, traj.a)
    inner = slice(30, -30)
    err = np.linalg.norm(res.recording.acc_a[inner] - exact.acc_a[inner], axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.03  # as in the synthesis test above
    assert any("trunk tilt from the vertical: median 12.0 deg" in line for line in res.report)


def test_thorax_frame_axes():
    from armik_pin.mocap.segments import thorax_frames

    ij, c7, px, t8 = (np.array([THORAX[k]]) for k in ("IJ", "C7", "PX", "T8"))
    # ISB: Y_t from mid(PX, T8) to mid(IJ, C7), Z_t right, X_t = Y_t x Z_t;
    # here all four lie in the plane y = 0, so Z_t = -y and Y_t is the
    # normalised (mid(IJ, C7) - mid(PX, T8)).
    y_t = (ij + c7)[0] / 2 - (px + t8)[0] / 2
    y_t /= np.linalg.norm(y_t)
    rot, origin, tilt = thorax_frames(ij, px, c7, t8, up="thorax")
    assert np.allclose(rot[0][:, 2], y_t, atol=1e-12)
    assert np.allclose(rot[0][:, 1], [0.0, 1.0, 0.0], atol=1e-12)
    assert np.allclose(origin, ij)
    assert tilt[0] == pytest.approx(math.acos(y_t[2]), abs=1e-12)
    # A rigid motion of the markers moves the ISB frame with them ...
    rng = np.random.default_rng(4)
    a = rng.normal(size=3)
    r = pin.exp3(a)
    p = rng.normal(size=3)
    moved = [m @ r.T + p for m in (ij, px, c7, t8)]
    rot2, origin2, _ = thorax_frames(*moved, up="thorax")
    assert np.allclose(rot2[0], r @ rot[0], atol=1e-12)
    assert np.allclose(origin2[0], r @ ij[0] + p, atol=1e-12)
    # ... while the "lab" frame keeps z on the laboratory vertical and only
    # follows the trunk's heading (a turn about the vertical).
    yaw = pin.exp3(np.array([0.0, 0.0, 0.8]))
    rot3, _, _ = thorax_frames(*[m @ yaw.T for m in (ij, px, c7, t8)], up="lab")
    assert np.allclose(rot3[0], yaw, atol=1e-12)


def test_synthetic_c3d_file_round_trip(sim_arm, traj, tmp_path):
    labels, xyz = synthetic_markers(sim_arm, traj.q, traj.t)
    path = tmp_path / "sim.c3d"
    write_c3d(path, labels, xyz, units="mm")
    data = read_c3d(path)
    assert data.labels == tuple(labels)
    assert data.units == "mm" and data.rate == RATE and len(data) == traj.t.shape[0]
    # C3D stores float32 millimetres: the reader must return exactly those values in metres.
    stored = (xyz * 1000.0).astype(np.float32).astype(float) / 1000.0
    assert np.max(np.abs(data.positions - stored)) < 1e-12
    assert np.allclose(data.t, np.arange(len(data)) / RATE)
    res = import_c3d(path, _write_map(tmp_path))
    true_shoulder = sim_arm.shoulder_position - np.array(THORAX["IJ"])
    assert np.linalg.norm(res.scaling.shoulder_in_thorax - true_shoulder) < 1e-3
    # float32 rounds each coordinate by at most |x| 2^-24 (3.5e-8 m here, the
    # laboratory origin sits near the shoulder to keep |x| < 0.6 m); over
    # marker baselines of 6-30 cm that moves the landmark directions by
    # ~1e-7-1e-6 rad in the worst case, and the exact float64 pipeline
    # (test above) adds nothing, so 1e-6 rad must hold.
    assert np.max(np.abs(xyz)) * 2.0**-24 < 4e-8
    q_ref = _ref(res.recording, res.arm)
    assert np.max(np.abs(q_ref - traj.q)) < 1e-6


def test_accelerometer_synthesis_matches_exact_sensor_model(sim_arm, traj, tmp_path):
    labels, xyz = synthetic_markers(sim_arm, traj.q, traj.t)
    res = import_c3d(_marker_data(labels, xyz, traj.t), _write_map(tmp_path), noise=None)
    exact = measure(sim_arm, traj.q, traj.v, traj.a)
    inner = slice(30, -30)  # away from the filter's edge transients (0.3 s)
    for got, want in ((res.recording.acc_a, exact.acc_a), (res.recording.acc_b, exact.acc_b)):
        err = np.linalg.norm(got[inner] - want[inner], axis=1)
        # Minimum-jerk reaches have almost no content above 3 Hz: the 6 Hz
        # Butterworth passes them (|H|^2 > 0.996 below 3 Hz) and the 5-point
        # second difference errs by h^2/3 * d4x/dt4 (~0.01 m/s^2 at 100 Hz),
        # so the RMS error is a few 0.01 m/s^2, far below a wrong frame or
        # gravity sign (~10 m/s^2). The largest errors sit at the onset of a
        # reach, where the minimum-jerk profile starts with a jerk step
        # (~100 rad/s^3 at the joints, ~25 m/s^3 at sensor B): a low-pass
        # spreads it over ~10 ms, i.e. ~0.25 m/s^2 at most.
        assert np.sqrt(np.mean(err**2)) < 0.03
        assert err.max() < 0.25
    assert not res.accelerometer_invalid.any()


def test_noise_model_is_applied_and_seeded(sim_arm, traj, tmp_path):
    from armik_pin.model.noise import ADXL202

    labels, xyz = synthetic_markers(sim_arm, traj.q, traj.t)
    md = _marker_data(labels, xyz, traj.t)
    mp = _write_map(tmp_path)
    clean = import_c3d(md, mp, noise=None).recording
    a = import_c3d(md, mp, noise=ADXL202, seed=5).recording
    b = import_c3d(md, mp, noise=ADXL202, seed=5).recording
    c = import_c3d(md, mp, noise=ADXL202, seed=6).recording
    assert np.array_equal(a.acc_a, b.acc_a) and np.array_equal(a.acc_b, b.acc_b)
    assert not np.array_equal(a.acc_a, c.acc_a)
    d = a.acc_a - clean.acc_a
    # White noise alone has sigma 0.0175 m/s^2; bias (5 mg), scale and
    # misalignment add more, yet stay well under 1 m/s^2.
    assert 0.0175 * 0.8 < np.std(d - d.mean(axis=0), axis=0).min()
    assert np.abs(d).max() < 1.0
    assert np.array_equal(a.reference_array(sim_arm.joint_names), clean.reference_array(sim_arm.joint_names))


def test_moving_shoulder_reference_and_accelerometers(sim_arm, traj, tmp_path):
    t = traj.t
    # Shoulder translation relative to the thorax: 1.5 cm at 0.5 Hz up-down,
    # 1 cm at 0.3 Hz forward (scapular elevation and protraction).
    w1, w2 = 2 * math.pi * 0.5, 2 * math.pi * 0.3
    shift = np.column_stack([0.01 * np.sin(w2 * t), 0.0 * t, 0.015 * np.sin(w1 * t)])
    shift_acc = np.column_stack([-0.01 * w2**2 * np.sin(w2 * t), 0.0 * t, -0.015 * w1**2 * np.sin(w1 * t)])
    labels, xyz = synthetic_markers(sim_arm, traj.q, t, moving_trunk=False, shoulder_shift=shift)
    mp = _write_map(tmp_path, method="marker", offset=-ACRO_OFFSET)
    md = _marker_data(labels, xyz, t)
    moving = import_c3d(md, mp, moving_shoulder=True, noise=None)
    assert np.max(np.abs(_ref(moving.recording, moving.arm) - traj.q)) < 1e-6
    exact = measure(sim_arm, traj.q, traj.v, traj.a)
    rot = np.array([[sim_arm.frame_placement(q, s.name).rotation for s in sim_arm.accelerometers] for q in traj.q])
    inner = slice(30, -30)
    for i, want in enumerate((exact.acc_a, exact.acc_b)):
        want = want + np.einsum("nji,nj->ni", rot[:, i], shift_acc)
        got = moving.recording.acc_a if i == 0 else moving.recording.acc_b
        err = np.linalg.norm(got[inner] - want[inner], axis=1)
        assert np.sqrt(np.mean(err**2)) < 0.05
    # With the shoulder held fixed the same trial gives other reference angles
    # (the shoulder moved ~1.5 cm: a few tenths of a degree at the shoulder).
    fixed = import_c3d(md, mp, moving_shoulder=False, noise=None)
    assert np.max(np.abs(_ref(fixed.recording, fixed.arm) - traj.q)) > 1e-3


def test_score_shoulder_centre(sim_arm, traj, tmp_path):
    # A rigid upper-arm cluster and a shoulder fixed in the thorax: SCoRE's
    # point fixed in both segments is the shoulder centre, in every frame.
    labels, xyz = synthetic_markers(sim_arm, traj.q, traj.t)
    res = import_c3d(_marker_data(labels, xyz, traj.t), _write_map(tmp_path, method="score"), moving_shoulder=True,
                     noise=None)
    true_shoulder = sim_arm.shoulder_position - np.array(THORAX["IJ"])
    assert np.linalg.norm(res.scaling.shoulder_in_thorax - true_shoulder) < 1e-3
    assert np.linalg.norm(res.shoulder_fit.centre_parent - true_shoulder) < 1e-9
    assert res.shoulder_fit.rms < 1e-9
    assert np.max(np.abs(res.shoulder_displacement)) < 1e-9
    assert abs(res.scaling.upper_arm.median - SIM.upper_arm) < 1e-9
    assert np.max(np.abs(_ref(res.recording, res.arm) - traj.q)) < 1e-6
    with pytest.raises(SetupError, match="at least 3 distinct"):
        load_marker_map(
            _write_map(tmp_path, text=MAP_TEXT.format(method="score", offset=[0.0, 0.0, 0.0]).replace('"ARM3"', '"ARM2"'))
        )


def test_cluster_frames_recover_a_rigid_motion():
    from armik_pin.mocap.segments import cluster_frames

    rng = np.random.default_rng(8)
    local = rng.normal(scale=0.05, size=(4, 3))
    n = 50
    rot = np.array([pin.exp3(rng.normal(size=3)) for _ in range(n)])
    org = rng.normal(size=(n, 3))
    pts = np.einsum("nij,kj->nki", rot, local) + org[:, None, :]
    pts[5, 1] = np.nan  # one marker unseen: three are enough
    pts[7, :2] = np.nan  # two unseen: no pose
    r, o = cluster_frames(pts)
    # The cluster frame is the input frame at the reference sample (0, all
    # markers seen), origin at the centroid: R_k = rot_k rot_0^T.
    for k in (0, 5, 20):
        assert np.allclose(r[k], rot[k] @ rot[0].T, atol=1e-9)
        assert np.allclose(o[k], rot[k] @ local.mean(axis=0) + org[k], atol=1e-9)
    assert np.all(np.isnan(r[7])) and np.all(np.isnan(o[7]))


# ------------------------------------------------------------------ gaps
def test_gaps_stay_nan_or_are_filled_and_flagged(sim_arm, traj, tmp_path):
    labels, xyz = synthetic_markers(sim_arm, traj.q, traj.t)
    k = labels.index("Sim:MCP2")
    xyz[100:105, k] = np.nan  # 5-sample gap
    xyz[300:320, k] = np.nan  # 20-sample gap
    md = _marker_data(labels, xyz, traj.t)
    mp = _write_map(tmp_path)
    raw = import_c3d(md, mp, noise=None)
    expected_missing = np.zeros(len(traj.t), dtype=bool)
    expected_missing[100:105] = expected_missing[300:320] = True
    assert np.array_equal(raw.recording.missing, expected_missing)
    assert np.all(np.isnan(_ref(raw.recording, raw.arm)[expected_missing]))
    assert not raw.filled.any()
    assert any("Sim:MCP2: 25 samples" in line for line in raw.report)
    filled = import_c3d(md, mp, fill_gap=5, noise=None)
    assert np.array_equal(filled.filled, np.isin(np.arange(len(traj.t)), np.arange(100, 105)))
    assert np.array_equal(filled.recording.missing, np.isin(np.arange(len(traj.t)), np.arange(300, 320)))
    assert any("filled by spline" in line for line in filled.report)
    # A spline through smooth 100 Hz motion over 50 ms: sub-millimetre, so
    # the hand orientation error stays below 1 mm / 13 cm ~ 0.01 rad.
    err = np.abs(_ref(filled.recording, filled.arm)[100:105] - traj.q[100:105])
    assert err.max() < 0.01


def test_fill_gaps_leaves_long_and_edge_gaps():
    t = np.arange(50) / 100.0
    x = np.column_stack([np.sin(t), np.cos(t), t**2])
    x[0:2] = np.nan
    x[10:13] = np.nan
    x[20:30] = np.nan
    y, f = fill_gaps(t, x, 3)
    assert np.array_equal(f, np.isin(np.arange(50), np.arange(10, 13)))
    assert np.all(np.isnan(y[0:2])) and np.all(np.isnan(y[20:30]))
    assert np.max(np.abs(y[10:13] - np.column_stack([np.sin(t), np.cos(t), t**2])[10:13])) < 1e-6


def test_sphere_fit_needs_spread():
    rng = np.random.default_rng(0)
    ang = rng.uniform(0, 2 * np.pi, 100)
    circle = np.column_stack([np.cos(ang), np.sin(ang), 0.0 * ang]) * 0.3
    with pytest.raises(InputError, match="more than one plane"):
        fit_sphere(circle)
    with pytest.raises(InputError, match="at least 10"):
        fit_sphere(np.full((20, 3), np.nan))


# -------------------------------------------------------------- bad input
def test_unknown_label_lists_the_file_labels(sim_arm, traj, tmp_path):
    labels, xyz = synthetic_markers(sim_arm, traj.q[:50], traj.t[:50])
    md = _marker_data(labels, xyz, traj.t[:50])
    text = MAP_TEXT.format(method="functional", offset=[0.0, 0.0, 0.0]).replace('lateral = "EPICl"', 'lateral = "NOPE"')
    with pytest.raises(RecordingError, match=r"\['Sim:NOPE'\].*Sim:EPICm"):
        import_c3d(md, _write_map(tmp_path, text=text))


def test_not_a_c3d_file(tmp_path):
    path = tmp_path / "fake.c3d"
    path.write_text("t,hand_x\n" * 100)
    with pytest.raises(RecordingError, match="not a C3D file"):
        read_c3d(path)
    with pytest.raises(RecordingError, match="does not exist"):
        read_c3d(tmp_path / "absent.c3d")


def test_truncated_c3d_file(sim_arm, traj, tmp_path):
    labels, xyz = synthetic_markers(sim_arm, traj.q[:200], traj.t[:200])
    path = tmp_path / "full.c3d"
    write_c3d(path, labels, xyz)
    data = path.read_bytes()
    cut = tmp_path / "cut.c3d"
    # 200 frames x 12 points x 4 float32 = 38 kB of point data after a few kB
    # of header and parameters: keeping 60 % of the bytes drops frames.
    cut.write_bytes(data[: int(0.6 * len(data))])
    with pytest.raises(RecordingError, match="truncated: its header declares 200 frames"):
        read_c3d(cut)


def test_all_nan_marker_and_too_many_gaps(sim_arm, traj, tmp_path):
    labels, xyz = synthetic_markers(sim_arm, traj.q[:60], traj.t[:60])
    k = labels.index("Sim:STYLu")
    bad = xyz.copy()
    bad[:, k] = np.nan
    path = tmp_path / "nan.c3d"
    write_c3d(path, labels, bad)
    with pytest.raises(RecordingError, match=r"'Sim:STYLu' is missing \(NaN\) in every frame"):
        import_c3d(path, _write_map(tmp_path))
    bad = xyz.copy()
    bad[:40, k] = np.nan
    with pytest.raises(RecordingError, match=r"'Sim:STYLu' is missing in 40 of 60 frames"):
        import_c3d(_marker_data(labels, bad, traj.t[:60]), _write_map(tmp_path))


def test_bad_marker_map(tmp_path):
    good = MAP_TEXT.format(method="functional", offset=[0.0, 0.0, 0.0])
    with pytest.raises(SetupError, match="shoulder.method"):
        load_marker_map(_write_map(tmp_path, text=good.replace('method = "functional"', 'method = "guess"')))
    with pytest.raises(SetupError, match="elbow.medial"):
        load_marker_map(_write_map(tmp_path, text=good.replace('medial = "EPICm"\n', "")))
    with pytest.raises(SetupError, match="invalid TOML"):
        load_marker_map(_write_map(tmp_path, text="side = \n"))
    with pytest.raises(SetupError, match="does not exist"):
        load_marker_map(tmp_path / "absent.toml")


def test_cli_import_and_errors(sim_arm, traj, tmp_path, capsys):
    from armik_pin.cli import main
    from armik_pin.io import read_recording

    labels, xyz = synthetic_markers(sim_arm, traj.q, traj.t)
    c3d = tmp_path / "sim.c3d"
    write_c3d(c3d, labels, xyz)
    out = tmp_path / "rec.csv"
    setup = tmp_path / "subject.toml"
    rc = main(["import-c3d", str(c3d), "--markers", str(_write_map(tmp_path)), "-o", str(out),
               "--setup-out", str(setup), "--noise", "none"])
    assert rc == 0
    rec = read_recording(out)
    arm = ArmModel.from_setup(setup)
    assert (tmp_path / "subject.urdf").read_text() == generate_urdf(SIM)
    assert np.max(np.abs(rec.reference_array(arm.joint_names) - traj.q)) < 1e-6
    assert "functional sphere fit" in capsys.readouterr().out
    # validate prints what metrics.error_report gives for each method.
    from armik_pin.estimate import estimate
    from armik_pin.metrics import error_report

    assert main(["validate", str(out), "--methods", "analytic", "--setup", str(setup)]) == 0
    lines = capsys.readouterr().out.splitlines()
    rep = error_report(estimate(arm, rec, method="analytic").q, rec.reference_array(arm.joint_names), arm)
    rows = {line[:25].strip(): line[25:].split() for line in lines if line[:25].strip()}
    for i, j in enumerate(arm.joint_names):
        assert float(rows[j][0]) == pytest.approx(rep.rms_deg[i], abs=0.006)
    assert float(rows["elbow position RMS [cm]"][0]) == pytest.approx(rep.elbow_rms_cm, abs=0.006)
    assert main(["validate", str(out), "--methods", "nope", "--setup", str(setup)]) == 2
    assert "method 'nope' not in" in capsys.readouterr().err
    rc = main(["import-c3d", str(tmp_path / "subject.toml"), "--markers", str(_write_map(tmp_path)), "-o", str(out)])
    assert rc == 2
    assert "not a C3D file" in capsys.readouterr().err


# ------------------------------------------------------------- real trial
@pytest.fixture(scope="module")
def real_import():
    if not REAL_C3D.is_file():
        pytest.skip(f"the shared pyomeca recording {REAL_C3D} is absent (set ARMIK_SHARED_DATA to its folder)")
    from armik_pin.model.noise import ADXL202

    return import_c3d(REAL_C3D, SHIPPED_MAP, noise=ADXL202, seed=0)


@needs_real
def test_real_trial_segment_lengths_are_plausible(real_import):
    # Winter (2009), Table 4.1: upper arm 0.186 H, forearm 0.146 H; adult
    # statures 1.50-1.90 m (ANSUR II 2012 covers about the 1st percentile of
    # women to the 99th of men).
    lo, hi = 1.50, 1.90
    s = real_import.scaling
    assert UPPER_ARM_FRACTION * lo < s.upper_arm.median < UPPER_ARM_FRACTION * hi
    assert FOREARM_FRACTION * lo < s.forearm.median < FOREARM_FRACTION * hi
    # Rigid-segment check: markers on the epicondyles and styloids keep the
    # forearm length within soft-tissue artefact (a few mm to ~1 cm).
    assert s.forearm.std < 0.015
    assert real_import.shoulder_fit.rms < 0.01


@needs_real
def test_real_trial_reference_is_continuous(real_import):
    rec = real_import.recording
    q = rec.reference_array(real_import.arm.joint_names)
    ok = np.all(np.isfinite(q), axis=1)
    assert ok.mean() > 0.9
    both = ok[1:] & ok[:-1]
    step = np.abs(np.diff(q, axis=0))[both]
    # 0.15 rad per frame at 100 Hz = 15 rad/s (860 deg/s), above the peak
    # joint speeds of voluntary arm movements (elbow and wrist below about
    # 10 rad/s even in fast throwing-like motions); a 2*pi wrap or a branch
    # flip would exceed it.
    assert step.max() < 0.15
    # The reference configuration reproduces the recording's hand pose: the
    # orientation always, the position where the wrist is within reach.
    arm = real_import.arm
    rot = rec.hand_rotation()
    for k in np.flatnonzero(ok)[::7]:
        pose = arm.hand_pose(q[k])
        assert np.allclose(pose.rotation, rot[k], atol=1e-9)
        if real_import.reference_status[k] == "ok":
            assert np.allclose(pose.translation, rec.hand_position[k], atol=1e-9)


@needs_real
def test_real_trial_estimators_run_end_to_end(real_import, tmp_path, capsys):
    from armik_pin.cli import main
    from armik_pin.estimate import available_methods, estimate
    from armik_pin.metrics import error_report

    rec = real_import.recording
    q_ref = rec.reference_array(real_import.arm.joint_names)
    est = estimate(real_import.arm, rec, method="analytic")
    rep = error_report(est.q, q_ref, real_import.arm)
    assert rep.n_used > 0.8 * len(rec)
    assert np.all(np.isfinite(rep.rms_deg)) and np.isfinite(rep.elbow_rms_cm)
    out = tmp_path / "real.csv"
    setup = tmp_path / "real.toml"
    assert main(["import-c3d", str(REAL_C3D), "--markers", str(SHIPPED_MAP), "-o", str(out), "--setup-out", str(setup)]) == 0
    capsys.readouterr()
    methods = available_methods()
    # The trial has marker gaps: the recording's reader reports them.
    with pytest.warns(MissingSamplesWarning, match="49 of 580 samples"):
        assert main(["validate", str(out), "--methods", ",".join(methods), "--setup", str(setup)]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = next(line for line in lines if line.startswith("joint RMS [deg]"))
    assert header.split()[3:] == methods
    elbow = next(line for line in lines if line.startswith("elbow position RMS [cm]"))
    assert all(np.isfinite(float(x)) for x in elbow.split()[4:])


@needs_real
def test_real_trial_moving_shoulder_and_filled_gaps():
    res = import_c3d(REAL_C3D, SHIPPED_MAP, moving_shoulder=True, fill_gap=15, noise=None)
    # Every gap of this trial is at most 14 samples: all are filled and flagged.
    assert res.filled.sum() > 0 and not res.recording.missing.any()
    assert any("filled by spline" in line for line in res.report)
    # The shoulder moved relative to the thorax (acromion, a few cm) and the
    # synthesis added it.
    d = np.linalg.norm(res.shoulder_displacement, axis=1)
    assert 0.005 < np.sqrt(np.mean(d**2)) < 0.06
    q = res.recording.reference_array(res.arm.joint_names)
    assert np.max(np.abs(np.diff(q, axis=0))) < 0.15


def test_shipped_marker_map_by_name_and_unknown_name():
    from armik_pin.exceptions import SetupError
    from armik_pin.mocap.markers import SHIPPED_MARKER_MAPS, load_marker_map, shipped_marker_map

    assert repr(load_marker_map("pyomeca_right_arm")) == repr(load_marker_map(SHIPPED_MAP))
    assert shipped_marker_map("pyomeca_right_arm") == SHIPPED_MAP.resolve()
    with pytest.raises(SetupError, match="not in"):
        shipped_marker_map("pyomeca_left_arm")
    assert "pyomeca_right_arm" in SHIPPED_MARKER_MAPS


def test_absurd_marker_coordinates_name_the_file(sim_arm, traj, tmp_path):
    # A segment 1e35 m long (a corrupted or mis-scaled file): the error names the file.
    labels, xyz = synthetic_markers(sim_arm, traj.q[:60], traj.t[:60])
    xyz[:, labels.index("Sim:EPICl")] *= 1e35
    path = tmp_path / "absurd.c3d"
    write_c3d(path, labels, xyz)
    with pytest.raises(RecordingError, match=r"absurd\.c3d: functional shoulder centre: the points span too little"):
        import_c3d(path, _write_map(tmp_path))
    with pytest.raises(RecordingError, match=r"absurd\.c3d: the segment lengths measured from the markers"):
        import_c3d(path, _write_map(tmp_path, method="marker"))


# ------------------------------------------------ independent reference (numerical IK)
#: Levenberg–Marquardt run to the rounding floor (the forward-difference Jacobian only sets the
#: convergence rate; the solution is where the residuals vanish).
_LM = {"method": "lm", "jac": "2-point", "xtol": 1e-14, "ftol": 1e-14, "gtol": 1e-14}
#: Sum of squared residuals [m², rad²] below which a frame is solved (residuals ~3e-9).
_SOLVED = 1e-17

def _ik_angles(arm, elbow, wrist, hand_rotation, use=None, rng_seed=0):
    """Joint angles solved by numerical inverse kinematics on the subject model, sharing no code
    with the estimators (and so with :func:`armik_pin.solvers.closed_form.analytic.angles_from_elbow`):
    Pinocchio forward kinematics and SciPy's Levenberg–Marquardt on the defining equations of the
    reference — the model's wrist centre at the measured one [m], its hand rotation the measured
    one (log map [rad]), and its elbow in the measured elbow's swivel direction about the
    shoulder–wrist line (angle [rad]). Each frame starts from the previous solved frame's solution;
    the first frame after a gap, or one whose solution leaves the limits (the two branches of a
    straight arm meet there), also from 30 seeded starts, keeping the exact solution of least
    limit violation, then nearest the last solution (across the gap; the limits' centre at the
    start). Only the frames ``use`` are solved. Returns (angles (N, 7), NaN where
    missing or not solved; final costs)."""
    from scipy.optimize import least_squares

    model, data = arm.model, arm.model.createData()
    ids = arm.joint_ids
    s = np.asarray(arm.shoulder_position)
    e_local, w_local = arm.elbow_in_upper_arm, arm.wrist_in_last
    hid = arm.hand_frame_id
    n = len(elbow)
    out = np.full((n, 7), np.nan)
    cost = np.full(n, np.nan)
    centre = 0.5 * (arm.lower + arm.upper)
    rng = np.random.default_rng(rng_seed)
    starts = [centre] + list(rng.uniform(arm.lower, arm.upper, size=(29, 7)))

    def residual(q, e_m, w_m, r_m):
        pin.framesForwardKinematics(model, data, q)
        w = data.oMi[ids[6]].act(w_local)
        e = data.oMi[ids[2]].act(e_local)
        nrm = (w_m - s) / np.linalg.norm(w_m - s)
        um = (e_m - s) - ((e_m - s) @ nrm) * nrm
        u = (e - s) - ((e - s) @ nrm) * nrm
        swivel = math.atan2(np.cross(u, um) @ nrm, u @ um)
        rot = pin.log3(r_m.T @ data.oMf[hid].rotation)
        return np.concatenate([w - w_m, rot, [swivel]])

    def violation(q):
        v = float(np.sum(np.maximum(arm.lower - q, 0.0) + np.maximum(q - arm.upper, 0.0)))
        return v if v > 1e-9 else 0.0

    def multistart(e_m, w_m, r_m, ref):
        best, key = None, (math.inf, math.inf)
        for q0 in [ref] + starts:
            sol = least_squares(residual, q0, args=(e_m, w_m, r_m), **_LM)
            q = arm.lower + np.mod(sol.x - arm.lower, 2 * np.pi)  # the 2π representative in the range
            if 2 * sol.cost < _SOLVED:
                k = (violation(q), float(np.linalg.norm(q - ref)))
                if k < key:
                    best, key = q, k
        return best

    prev, gap = None, True
    for k in range(n):
        e_m, w_m, r_m = elbow[k], wrist[k], hand_rotation[k]
        if not (np.all(np.isfinite(e_m)) and np.all(np.isfinite(w_m)) and np.all(np.isfinite(r_m))):
            gap = True
            continue
        if use is not None and not use[k]:
            continue
        best = None
        if prev is not None and not gap:
            sol = least_squares(residual, prev, args=(e_m, w_m, r_m), **_LM)
            if 2 * sol.cost < _SOLVED and violation(sol.x) == 0.0:
                best = sol.x
        if best is None:
            best = multistart(e_m, w_m, r_m, centre if prev is None else prev)
        if best is not None:
            out[k] = best
            cost[k] = float(np.sum(residual(best, e_m, w_m, r_m) ** 2))
            prev, gap = best, False
    return out, cost


def _reference_vs_ik(res, every=1):
    lm, arm = res.landmarks, res.arm
    sl = slice(None, None, every)
    elbow = (lm.elbow - res.base_origin)[sl]
    wrist = (lm.wrist - res.base_origin)[sl]
    q_ref = res.recording.reference_array(arm.joint_names)[sl]
    ok = (res.reference_status[sl] == "ok") & np.all(np.isfinite(q_ref), axis=1)
    q_ik, _ = _ik_angles(arm, elbow, wrist, lm.hand_rotation[sl], use=ok)
    solved = ok & np.all(np.isfinite(q_ik), axis=1)
    return np.angle(np.exp(1j * (q_ik - q_ref)))[solved], ok, solved


def test_synthetic_reference_equals_numerical_ik(sim_arm, traj, tmp_path):
    """The import's reference angles on a synthetic trial are the numerical IK's (and the truth)."""
    labels, xyz = synthetic_markers(sim_arm, traj.q[::6], traj.t[::6])
    res = import_c3d(_marker_data(labels, xyz, traj.t[::6]), _write_map(tmp_path))
    diff, ok, solved = _reference_vs_ik(res)
    assert ok.mean() > 0.99 and solved.sum() == ok.sum()
    # both solve the same equations; the IK's residuals (~3e-9 m, rad) over the Jacobian's
    # smallest singular value (~0.05 m/rad near a bent elbow) bound its angle error by ~1e-7 rad
    assert np.abs(diff).max() < 1e-6


@needs_real
def test_real_trial_reference_equals_numerical_ik(real_import):
    """On the real trial the reference angles solve the defining equations as found by an
    independent numerical IK on the subject model (every sixth frame, each IK started from the
    previous one's solution)."""
    diff, ok, solved = _reference_vs_ik(real_import, every=6)
    assert ok.sum() > 60
    assert solved.sum() >= 0.99 * ok.sum()
    assert np.abs(diff).max() < 1e-6, np.degrees(np.abs(diff).max(axis=0))


@pytest.mark.parametrize("trial", ["bioptim_exo_drinking.c3d", "bioptim_exo_armpit.c3d"])
def test_bioptim_trials_reference_equals_numerical_ik(trial):
    """The two bioptim_exo trials (another laboratory, marker set and subject): the reference
    angles are the independent numerical IK's too."""
    import warnings

    path = shared_data() / trial
    if not path.is_file():
        pytest.skip(f"the shared recording {path} is absent (set ARMIK_SHARED_DATA to its folder)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = import_c3d(path, "bioptim_exo_right_arm")
    diff, ok, solved = _reference_vs_ik(res, every=6)
    assert ok.sum() > 50
    assert solved.sum() >= 0.99 * ok.sum()
    assert np.abs(diff).max() < 1e-6, np.degrees(np.abs(diff).max(axis=0))
