"""Real-world marker layouts (issue 14): no thorax markers, lateral-only
elbow, one styloid, hand cluster with a static trial, one hand marker; TRC
files; checks that protect the reference (anthropometry, duplicate roles,
limit widening, segment spread, shoulder motion).

Synthetic trials place markers on a simulated arm by Pinocchio forward
kinematics (the answer is known) and add seeded skin-marker noise: a slow
drift per marker (three random sinusoids below 2 Hz, like soft tissue
sliding over bone) plus white noise, at stated levels and over several seeds
(the errors scale linearly with the noise). Real trials come from ``../shared/data``
(or ``$ARMIK_SHARED_DATA``) and are skipped when absent.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from shared_data import shared_data

from armik_pin.model.anthropometry import ArmParameters, generate_urdf
from armik_pin.mocap.c3d import MarkerData
from armik_pin.exceptions import FunctionalFitError, InputError, MocapWarning, RecordingError, SetupError
from armik_pin.mocap.joint_ranges import (
    DECOMPOSITION_MARGIN_DEG,
    MAX_RANGE_DEG,
    alternative_decomposition,
    continuous_decomposition,
    orthogonal_groups,
    widen_limits,
)
from armik_pin.mocap.markers import load_marker_map
from armik_pin.mocap.importer import import_c3d
from armik_pin.model.arm import ArmModel
from armik_pin.sim.tasks import task_trajectory
from armik_pin.mocap.trc import read_trc

SIM = ArmParameters(upper_arm=0.30, forearm=0.25, hand=0.18, shoulder_width=0.36)
RATE = 100.0
#: Laboratory <- base translation [m] (static trunk; the lab origin near the shoulder).
LAB_SHIFT = np.array([0.0, 0.18, 0.0])
THORAX = {"IJ": (0.03, 0.0, 0.05), "C7": (-0.12, 0.0, 0.05), "PX": (0.06, 0.0, -0.12), "T8": (-0.15, 0.0, -0.12)}
#: Chair (fixed object) markers in the laboratory [m]: seat corners and backrest.
CHAIR = {"CH1": (0.15, 0.0, -0.45), "CH2": (0.15, 0.45, -0.45), "CH3": (-0.25, 0.45, -0.45), "CH4": (-0.25, 0.0, 0.1)}
ACRO_OFFSET = np.array([0.0, -0.02, 0.05])
#: Upper-arm marker (Plug-in-Gait UPA) in the upper_arm link frame [m].
UPA = np.array([0.02, -0.05, -0.15])
#: Forearm marker (FRM) in the forearm frame (origin at the elbow, z proximal) [m]:
#: mid-forearm, a little to the ulnar side (the chord plane of a one-styloid wrist).
FRM = np.array([-0.02, 0.0, -0.12])
#: Hand markers in the hand frame, relative to the wrist centre [m].
MCP2 = np.array([0.05, 0.0, -0.08])
MCP5 = np.array([-0.05, 0.0, -0.08])
FIN = np.array([0.0, 0.0, -0.09])
HAND_CLUSTER = {"H1": (0.03, -0.03, -0.04), "H2": (-0.03, -0.03, -0.05), "H3": (0.0, -0.035, -0.09), "H4": (0.01, -0.045, -0.06)}
EPI_HALF = 0.035
STY_HALF = 0.03


@pytest.fixture(scope="module")
def sim_arm(tmp_path_factory) -> ArmModel:
    path = tmp_path_factory.mktemp("layouts") / "sim.urdf"
    path.write_text(generate_urdf(SIM))
    return ArmModel.from_urdf(path)


@pytest.fixture(scope="module")
def traj(sim_arm):
    return task_trajectory(sim_arm, "random_reaches", duration=6.0, rate=RATE, seed=3)


def place_markers(arm: ArmModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """Every marker of every layout in the base frame [m], exact, (N, 3) each."""
    n = q.shape[0]
    pts: dict[str, np.ndarray] = {k: np.tile(v, (n, 1)) for k, v in THORAX.items()}
    for k, v in CHAIR.items():
        pts[k] = np.tile(np.asarray(v) - LAB_SHIFT, (n, 1))  # fixed in the laboratory
    pts["ACRO"] = np.tile(arm.shoulder_position + ACRO_OFFSET, (n, 1))
    names = ("EPICl", "EPICm", "UPA", "STYLr", "STYLu", "FRM", "MCP2", "MCP5", "FIN", "ELB_TRUE", "WRIST_TRUE", *HAND_CLUSTER)
    for name in names:
        pts[name] = np.empty((n, 3))
    for k in range(n):
        d = arm.forward(q[k])
        e = arm.elbow_position(q[k])
        w = arm.wrist_position(q[k])
        _, dirs = arm.joint_axes(q[k])
        fa = d.oMf[arm.frame_id("forearm")]
        ua = d.oMf[arm.frame_id("upper_arm")]
        r = arm.hand_pose(q[k]).rotation
        pts["EPICl"][k] = e + EPI_HALF * dirs[3]  # flexion axis: lateral for the right arm
        pts["EPICm"][k] = e - EPI_HALF * dirs[3]
        pts["UPA"][k] = ua.act(UPA)
        pts["STYLr"][k] = w + STY_HALF * fa.rotation[:, 0]  # styloids move with the radius (pronation)
        pts["STYLu"][k] = w - STY_HALF * fa.rotation[:, 0]
        pts["FRM"][k] = fa.act(FRM)
        pts["MCP2"][k] = w + r @ MCP2
        pts["MCP5"][k] = w + r @ MCP5
        pts["FIN"][k] = w + r @ FIN
        for name, local in HAND_CLUSTER.items():
            pts[name][k] = w + r @ np.asarray(local)
        pts["ELB_TRUE"][k] = e
        pts["WRIST_TRUE"][k] = w
    return pts


def skin_noise(pts: dict, t: np.ndarray, seed: int, drift: float = 0.001, white: float = 0.0003) -> dict:
    """Seeded soft-tissue noise: per marker, 3 sinusoids (0.2-2 Hz, ``drift`` RMS per axis) + white noise [m]."""
    rng = np.random.default_rng(seed)
    out = {}
    for name in sorted(pts):
        x = pts[name]
        if name.endswith("_TRUE"):
            out[name] = x.copy()
            continue
        f = rng.uniform(0.2, 2.0, size=(3, 3))
        ph = rng.uniform(0, 2 * np.pi, size=(3, 3))
        amp = drift * math.sqrt(2.0 / 3.0)  # three sinusoids of this amplitude: `drift` RMS
        slow = np.stack([sum(amp * np.sin(2 * np.pi * f[a, j] * t + ph[a, j]) for j in range(3)) for a in range(3)], axis=1)
        out[name] = x + slow + rng.normal(scale=white, size=x.shape)
    return out


def marker_data(pts: dict, t: np.ndarray, names, prefix: str = "") -> MarkerData:
    xyz = np.stack([pts[k] + LAB_SHIFT for k in names], axis=1)
    return MarkerData(labels=tuple(prefix + k for k in names), positions=xyz, rate=RATE, t=t.copy(), units="m",
                      source="synthetic")  # fmt: skip


def write_trc(path: Path, labels, positions: np.ndarray, rate: float, units: str = "mm") -> None:
    """Markers (N, M, 3) [m] to a TRC file with armik_pin.io.write_trc (in ``units``)."""
    from armik_pin.io import write_trc as io_write_trc

    scale = {"mm": 1000.0, "m": 1.0}[units]
    t = np.arange(positions.shape[0]) / rate
    io_write_trc(path, t, {lab: positions[:, i] * scale for i, lab in enumerate(labels)}, rate=rate, units=units)


def write_map(folder: Path, name: str, text: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


ISB_MAP = """
side = "right"
[thorax]
ij = "IJ"
px = "PX"
c7 = "C7"
t8 = "T8"
[shoulder]
method = "functional"
marker = "ACRO"
[elbow]
lateral = "EPICl"
medial = "EPICm"
[wrist]
radial = "STYLr"
ulnar = "STYLu"
[hand]
radial = "MCP2"
ulnar = "MCP5"
length = 0.18
"""
ISB_NAMES = ("IJ", "PX", "C7", "T8", "ACRO", "EPICl", "EPICm", "STYLr", "STYLu", "MCP2", "MCP5")

#: Plug-in-Gait-like: C7 CLAV STRN T10 | SHO UPA ELB FRM WRA WRB FIN.
PIG_MAP = """
side = "right"
[thorax]
ij = "CLAV"
px = "STRN"
c7 = "C7"
t8 = "T10"
[shoulder]
method = "functional"
marker = "SHO"
[elbow]
lateral = "ELB"
width = 0.07
axis = "functional"
upper_arm = ["UPA"]
[wrist]
radial = "WRA"
ulnar = "WRB"
[hand]
marker = "FIN"
length = 0.18
"""
PIG_RENAME = {"CLAV": "IJ", "STRN": "PX", "C7": "C7", "T10": "T8", "SHO": "ACRO", "UPA": "UPA", "ELB": "EPICl",
              "FRM": "FRM", "WRA": "STYLr", "WRB": "STYLu", "FIN": "FIN"}  # fmt: skip

CHAIR_MAP = """
side = "right"
[thorax]
frame = "markers"
markers = ["CH1", "CH2", "CH3", "CH4"]
vertical = "+z"
forward = "+x"
shoulder_width = 0.36
[shoulder]
method = "functional"
marker = "ACRO"
[elbow]
lateral = "EPICl"
medial = "EPICm"
[wrist]
radial = "STYLr"
ulnar = "STYLu"
[hand]
cluster = ["H1", "H2", "H3", "H4"]
radial = "MCP2"
ulnar = "MCP5"
length = 0.18
"""
CHAIR_NAMES = ("CH1", "CH2", "CH3", "CH4", "ACRO", "EPICl", "EPICm", "STYLr", "STYLu", "H1", "H2", "H3", "H4")
#: The static trial shows the metacarpals too, and needs no shoulder marker.
STATIC_NAMES = tuple(k for k in CHAIR_NAMES if k != "ACRO") + ("MCP2", "MCP5")


def _pig_data(pts, t):
    xyz = np.stack([pts[v] + LAB_SHIFT for v in PIG_RENAME.values()], axis=1)
    return MarkerData(labels=tuple(PIG_RENAME), positions=xyz, rate=RATE, t=t.copy(), units="m", source="synthetic")


def _angle_rms_deg(res, q_true) -> np.ndarray:
    q = res.recording.reference_array(res.arm.joint_names)
    ok = np.all(np.isfinite(q), axis=1)
    assert ok.mean() > 0.95
    return np.degrees(np.sqrt(np.mean((q[ok] - q_true[ok]) ** 2, axis=0)))


def _elbow_error(res, pts) -> np.ndarray:
    """Distance [m] between the imported elbow centre and the true one, per frame (laboratory)."""
    lm = res.landmarks
    lab = np.einsum("nij,nj->ni", lm.thorax_rotation, lm.elbow) + lm.thorax_origin
    return np.linalg.norm(lab - (pts["ELB_TRUE"] + LAB_SHIFT), axis=1)


def _import(*args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MocapWarning)
        return import_c3d(*args, **kw)


# ----------------------------------------------------------- the three layouts
#: Skin-noise seeds of the accuracy tests (the bounds hold for each).
SEEDS = (1, 2, 3)


def test_full_isb_with_skin_noise_within_one_degree(sim_arm, traj, tmp_path):
    mp = write_map(tmp_path, "isb", ISB_MAP)
    exact = place_markers(sim_arm, traj.q)
    for seed in SEEDS:
        pts = skin_noise(exact, traj.t, seed=seed, drift=0.0003, white=0.0001)
        res = _import(marker_data(pts, traj.t, ISB_NAMES), mp, noise=None)
        rms = _angle_rms_deg(res, traj.q)
        # The errors grow linearly with the noise (measured worst joint RMS
        # over seeds 1-6: 0.43-0.75 deg here, 0.9-1.5 deg at twice the noise):
        # the sphere fit's upper-arm length (a few mm off) and the swivel
        # direction near full extension amplify the centres' noise, so 1 deg
        # is a real bound at this level.
        assert rms.max() < 1.0, (seed, rms)
        assert np.sqrt(np.mean(_elbow_error(res, pts) ** 2)) < 0.002


def test_pig_lateral_only_elbow_and_one_hand_marker(sim_arm, traj, tmp_path):
    exact = place_markers(sim_arm, traj.q)
    # Exact markers first: the functional axis (circle of the wrist centre in
    # the humerus frame S-ELB-UPA) and the lateral marker + half the width
    # give the elbow centre exactly; the one-marker hand frame is exact for
    # the model's wrist (flexion about the radio-ulnar axis, then deviation).
    mp = write_map(tmp_path, "pig", PIG_MAP)
    res = _import(_pig_data(exact, traj.t), mp, noise=None)
    assert np.max(_elbow_error(res, exact)) < 1e-6
    q = res.recording.reference_array(res.arm.joint_names)
    assert np.max(np.abs(q - traj.q)) < 1e-6
    assert res.elbow_fit.hinge.rms < 1e-9 and res.elbow_fit.width_residual < 1e-9
    assert any("functional flexion axis" in line for line in res.report)
    assert any("one hand marker" in line for line in res.report)
    # Skin noise (0.6 mm drift + 0.2 mm white, twice the full-ISB test's):
    # within the targets (3 deg, elbow centre 1 cm; measured worst joint
    # 1.1-1.45 deg and elbow 1.3-2.6 mm RMS over seeds 1-6).
    for seed in SEEDS:
        pts = skin_noise(exact, traj.t, seed=seed, drift=0.0006, white=0.0002)
        res = _import(_pig_data(pts, traj.t), mp, noise=None)
        assert _angle_rms_deg(res, traj.q).max() < 3.0
        assert np.sqrt(np.mean(_elbow_error(res, pts) ** 2)) < 0.01
        assert np.max(_elbow_error(res, pts)) < 0.02
    # Without a width the centre is the circle centre itself: exact on exact
    # markers, but its position is less certain (the wrist's circle in the
    # technical frame carries the frame's noise, ~5 mm at 25 cm from a 5 cm
    # UPA lever), so the width is the recommended input.
    nw = write_map(tmp_path, "pig_nw", PIG_MAP.replace("width = 0.07\n", ""))
    res = _import(_pig_data(exact, traj.t), nw, noise=None)
    assert np.max(_elbow_error(res, exact)) < 1e-6
    assert any("centre = circle centre" in line for line in res.report)


def test_plane_axis_elbow_and_one_styloid_wrist(sim_arm, traj, tmp_path):
    text = (PIG_MAP.replace('axis = "functional"\nupper_arm = ["UPA"]\n', 'axis = "plane"\n')
            .replace('ulnar = "WRB"', 'width = 0.06\nforearm = "FRM"'))  # fmt: skip
    mp = write_map(tmp_path, "plane", text)
    exact = place_markers(sim_arm, traj.q)
    res = _import(_pig_data(exact, traj.t), mp, noise=None)
    # The plane of shoulder, elbow and wrist is normal to the flexion axis, the
    # chord puts the wrist centre half the width from the styloid: exact,
    # except where the elbow is nearly straight (reported, left missing).
    q = res.recording.reference_array(res.arm.joint_names)
    ok = np.all(np.isfinite(q), axis=1)
    flex = traj.q[:, 3]
    assert np.array_equal(~ok, flex < np.radians(15.0)) or (~ok).sum() == (flex < np.radians(15.0)).sum()
    assert np.max(np.abs(q[ok] - traj.q[ok])) < 1e-6
    assert any("undefined in" in line for line in res.report)
    pts = skin_noise(exact, traj.t, seed=3, drift=0.0006, white=0.0002)
    res = _import(_pig_data(pts, traj.t), mp, noise=None)
    assert _angle_rms_deg(res, traj.q).max() < 3.0


def _static_trial(arm: ArmModel, seed: int) -> MarkerData:
    q0 = np.array([0.3, 0.25, 0.1, 1.2, 0.3, 0.1, 0.05])
    t = np.arange(60) / RATE
    pts = skin_noise(place_markers(arm, np.tile(q0, (60, 1))), t, seed=seed, drift=0.0005, white=0.0003)
    return marker_data(pts, t, STATIC_NAMES)


def test_chair_frame_with_hand_cluster_and_static(sim_arm, traj, tmp_path):
    mp = write_map(tmp_path, "chair", CHAIR_MAP)
    exact = place_markers(sim_arm, traj.q)
    static = _static_trial(sim_arm, seed=4)
    names = CHAIR_NAMES
    # The same noise as the lateral-only test (measured worst joint 0.9-1.4
    # deg over seeds 1-6; the static trial has 0.5 mm drift + 0.3 mm white).
    for seed in SEEDS:
        pts = skin_noise(exact, traj.t, seed=seed, drift=0.0006, white=0.0002)
        res = _import(marker_data(pts, traj.t, names), mp, static=static, noise=None)
        assert _angle_rms_deg(res, traj.q).max() < 2.0, seed
        assert np.sqrt(np.mean(_elbow_error(res, pts) ** 2)) < 0.01
    assert any("markers on a fixed object" in line for line in res.report)
    assert any("assumption: no thorax markers" in line for line in res.report)
    assert any("calibrated on the static trial" in line for line in res.report)
    # Exact markers: the chair frame has the laboratory axes, the base origin
    # is placed from the given shoulder width, so the subject arm is the simulated one.
    res = _import(marker_data(exact, traj.t, names), mp, static=_static_exact(sim_arm), noise=None)
    assert res.urdf_xml == generate_urdf(SIM)
    q = res.recording.reference_array(res.arm.joint_names)
    assert np.max(np.abs(q - traj.q)) < 1e-6
    # Without a static trial the cluster's orientation on the hand is unknown.
    with pytest.raises(RecordingError, match="needs a static trial"):
        import_c3d(marker_data(pts, traj.t, names), mp)


def _static_exact(arm):
    q0 = np.array([0.3, 0.25, 0.1, 1.2, 0.3, 0.1, 0.05])
    t = np.arange(20) / RATE
    return marker_data(place_markers(arm, np.tile(q0, (20, 1))), t, STATIC_NAMES)


def test_lab_frame_exact(sim_arm, traj, tmp_path):
    text = CHAIR_MAP.replace('frame = "markers"\nmarkers = ["CH1", "CH2", "CH3", "CH4"]\n', 'frame = "lab"\n')
    text = text.replace('cluster = ["H1", "H2", "H3", "H4"]\n', "")
    mp = write_map(tmp_path, "lab", text)
    exact = place_markers(sim_arm, traj.q)
    res = _import(marker_data(exact, traj.t, ("ACRO", "EPICl", "EPICm", "STYLr", "STYLu", "MCP2", "MCP5")), mp, noise=None)
    assert res.urdf_xml == generate_urdf(SIM)
    assert np.max(np.abs(res.recording.reference_array(res.arm.joint_names) - traj.q)) < 1e-6
    assert any("base frame: laboratory axes" in line for line in res.report)


# ------------------------------------------------------------------ TRC
def test_trc_round_trip_and_import(sim_arm, traj, tmp_path):
    pts = skin_noise(place_markers(sim_arm, traj.q), traj.t, seed=6)
    md = _pig_data(pts, traj.t)
    pos = md.positions.copy()
    pos[50:53, 2] = np.nan  # a gap: empty cells
    path = tmp_path / "pig.trc"
    write_trc(path, md.labels, pos, RATE, units="mm")
    back = read_trc(path)
    assert back.labels == md.labels and back.rate == RATE and back.units == "mm"
    assert np.allclose(back.t, traj.t)
    assert np.array_equal(np.isnan(back.positions), np.isnan(pos))
    assert np.nanmax(np.abs(back.positions - pos)) < 1e-12
    mp = write_map(tmp_path, "pig", PIG_MAP)
    gapped = MarkerData(labels=md.labels, positions=pos, rate=RATE, t=traj.t.copy(), units="m", source="synthetic")
    direct = _import(gapped, mp, noise=None)
    from_file = _import(tmp_path / "pig.trc", mp, noise=None)
    q1 = direct.recording.reference_array(direct.arm.joint_names)
    q2 = from_file.recording.reference_array(from_file.arm.joint_names)
    # The same markers (to the mm <-> m rounding) give the same reference.
    assert np.array_equal(np.isnan(q1), np.isnan(q2)) and np.all(np.isnan(q2[50:53]))
    assert np.nanmax(np.abs(q1 - q2)) < 1e-9


def test_trc_errors_name_line_and_column(tmp_path):
    path = tmp_path / "bad.trc"
    write_trc(path, ["A", "B"], np.zeros((3, 2, 3)) + 0.1, 100.0)
    lines = path.read_text().splitlines()
    cells = lines[7].split("\t")
    cells[2] = "abc"
    lines[7] = "\t".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match=r"row 8, column 'A.[XYZ]'.*'abc' is not a number"):
        read_trc(path)
    write_trc(path, ["A"], np.zeros((3, 1, 3)), 100.0)
    text = path.read_text().replace("\t3\t1\tmm", "\t4\t1\tmm", 1)
    path.write_text(text)
    with pytest.raises(RecordingError, match="NumFrames = 4, the file holds 3"):
        read_trc(path)
    path.write_text("hello\n")
    with pytest.raises(RecordingError, match="not a TRC file"):
        read_trc(path)


# --------------------------------------------------------------- CLI options
def test_cli_frames_side_static(sim_arm, traj, tmp_path, capsys):
    from armik_pin.cli import main
    from armik_pin.io import read_recording

    pts = place_markers(sim_arm, traj.q)
    md = _pig_data(pts, traj.t)
    trc = tmp_path / "pig.trc"
    write_trc(trc, md.labels, md.positions, RATE, units="m")
    mp = write_map(tmp_path, "pig", PIG_MAP)
    out = tmp_path / "rec.csv"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MocapWarning)
        assert main(["import-c3d", str(trc), "--markers", str(mp), "-o", str(out), "--noise", "none",
                     "--frames", "100:400"]) == 0  # fmt: skip
    rec = read_recording(out)
    assert len(rec) == 300
    assert "frames 100:400" in capsys.readouterr().out
    assert main(["import-c3d", str(trc), "--markers", str(mp), "-o", str(out), "--frames", "5"]) == 2
    assert "expected A:B" in capsys.readouterr().err
    # --side left on right-arm data: the shoulder is on the wrong side.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MocapWarning)
        assert main(["import-c3d", str(trc), "--markers", str(mp), "-o", str(out), "--side", "left"]) == 2
    assert "side = 'left'" in capsys.readouterr().err
    # A static trial in TRC calibrates a hand cluster.
    chair = write_map(tmp_path, "chair", CHAIR_MAP)
    st = _static_exact(sim_arm)
    st_path = tmp_path / "static.trc"
    write_trc(st_path, st.labels, st.positions, RATE, units="m")
    dyn = marker_data(pts, traj.t, CHAIR_NAMES)
    dyn_path = tmp_path / "chair.trc"
    write_trc(dyn_path, dyn.labels, dyn.positions, RATE, units="m")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MocapWarning)
        assert main(["import-c3d", str(dyn_path), "--markers", str(chair), "-o", str(out), "--noise", "none",
                     "--static", str(st_path)]) == 0  # fmt: skip
    rec = read_recording(out)
    arm = ArmModel.from_urdf(tmp_path / "sim.urdf") if (tmp_path / "sim.urdf").exists() else sim_arm
    assert np.max(np.abs(rec.reference_array(arm.joint_names) - traj.q)) < 1e-6


def test_side_placeholder_in_labels(tmp_path):
    text = PIG_MAP.replace('lateral = "ELB"', 'lateral = "{side}ELB"').replace('upper_arm = ["UPA"]', 'upper_arm = ["{side}UPA"]')
    mp = write_map(tmp_path, "sided", text)
    assert load_marker_map(mp).elbow["lateral"] == "RELB"
    left = load_marker_map(mp, side="left")
    assert left.side == "left" and left.elbow["lateral"] == "LELB" and left.upper_arm_markers == ("LUPA",)


# ------------------------------------------------------------------ checks
def test_marker_map_refuses_one_marker_for_two_roles(tmp_path):
    text = ISB_MAP.replace('medial = "EPICm"', 'medial = "EPICl"')
    with pytest.raises(SetupError, match=r"'EPICl' is given for two roles, elbow.lateral and elbow.medial"):
        load_marker_map(write_map(tmp_path, "dup", text))
    text = ISB_MAP.replace('t8 = "T8"', 't8 = "C7"')
    with pytest.raises(SetupError, match="thorax.c7 and thorax.t8"):
        load_marker_map(write_map(tmp_path, "dup2", text))
    # A lateral-only elbow without width or axis information is refused with the choices.
    with pytest.raises(SetupError, match="width"):
        load_marker_map(write_map(tmp_path, "lat", ISB_MAP.replace('medial = "EPICm"\n', "")))
    with pytest.raises(SetupError, match="forward"):
        load_marker_map(write_map(tmp_path, "lab", ISB_MAP.replace('ij = "IJ"\npx = "PX"\nc7 = "C7"\nt8 = "T8"\n', 'frame = "lab"\n')))


def test_two_labels_for_the_same_point_are_refused(sim_arm, traj, tmp_path):
    pts = place_markers(sim_arm, traj.q[:100])
    pts["EPICm"] = pts["EPICl"].copy()  # the lateral marker exported twice
    with pytest.raises(RecordingError, match=r"'EPICl' \(elbow.lateral\) and 'EPICm' \(elbow.medial\) are the same point"):
        import_c3d(marker_data(pts, traj.t[:100], ISB_NAMES), write_map(tmp_path, "isb", ISB_MAP))


def test_functional_centre_outside_anthropometry_is_an_error_not_a_side_error(sim_arm, traj, tmp_path):
    pts = place_markers(sim_arm, traj.q)
    md = marker_data(pts, traj.t, ISB_NAMES)
    # Height 1.30 m: Winter's upper arm 0.186 x 1.30 = 24.2 cm; the sphere
    # fit gives the true 30 cm (+24 %): outside the +-20 % band.
    text = "height = 1.30\n" + ISB_MAP
    with pytest.raises(FunctionalFitError, match=r"upper arm of 30.0 cm, outside \+-20 % of the 24.2 cm"):
        import_c3d(md, write_map(tmp_path, "short", text))
    # A sphere fit on a short, noisy arc: the radius comes out wrong, the
    # message blames the fit (not the side).
    q = traj.q[:120].copy()
    q[:, :3] = q[:1, :3] + 0.15 * (q[:, :3] - q[:1, :3])  # little shoulder motion
    noisy = skin_noise(place_markers(sim_arm, q), traj.t[:120], seed=9, drift=0.004)
    with pytest.raises(FunctionalFitError) as err:
        import_c3d(marker_data(noisy, traj.t[:120], ISB_NAMES), write_map(tmp_path, "isb", ISB_MAP))
    msg = str(err.value)
    assert "functional shoulder centre gives an upper arm of" in msg and "side =" not in msg
    # Given the right height the true arm passes.
    ok = _import(md, write_map(tmp_path, "tall", "height = 1.62\n" + ISB_MAP), noise=None)
    assert any("subject height 1.62 m (given" in line for line in ok.report)


def test_segment_spread_and_shoulder_motion_warn(sim_arm, traj, tmp_path):
    pts = place_markers(sim_arm, traj.q)
    # Forearm length oscillating by +-2.5 cm (a styloid pair sliding along the forearm).
    along = (pts["WRIST_TRUE"] - pts["ELB_TRUE"]) / SIM.forearm
    wobble = 0.025 * np.sin(2 * np.pi * 0.5 * traj.t)[:, None] * along
    for k in ("STYLr", "STYLu"):
        pts[k] = pts[k] + wobble
    # Shoulder (acromion) moving +-4 cm relative to the thorax.
    pts["ACRO"] = pts["ACRO"] + np.column_stack([0.0 * traj.t, 0.0 * traj.t, 0.04 * np.sin(2 * np.pi * 0.3 * traj.t)])
    with pytest.warns(MocapWarning) as rec:
        res = import_c3d(marker_data(pts, traj.t, ISB_NAMES), write_map(tmp_path, "isb", ISB_MAP), noise=None)
    topics = {(w.message.topic, w.message.name) for w in rec if isinstance(w.message, MocapWarning)}
    assert ("segment", "forearm") in topics and ("segment", "upper arm") not in topics
    assert ("shoulder", "shoulder") in topics
    rms, mx = res.shoulder_motion
    # Displacement from the acromion's median position (the thorax is fixed
    # here, so it is the 4 cm vertical sine about its median).
    z = 0.04 * np.sin(2 * np.pi * 0.3 * traj.t)
    d = np.abs(z - np.median(z))
    assert rms == pytest.approx(np.sqrt(np.mean(d**2)), abs=1e-9) and mx == pytest.approx(d.max(), abs=1e-9)
    assert any("shoulder displacement relative to the thorax" in line for line in res.report)


# ----------------------------------------------------- limits and decompositions
def test_alternative_decomposition_is_the_same_rotation(sim_arm):
    rng = np.random.default_rng(12)
    q = rng.uniform(-3, 3, size=(20, 7))
    groups = orthogonal_groups(sim_arm)
    assert groups == [(0, 1, 2), (4, 5, 6)]
    for g in groups:
        alt = alternative_decomposition(q, g)
        for k in range(20):
            assert np.allclose(sim_arm.hand_pose(alt[k]).rotation, sim_arm.hand_pose(q[k]).rotation, atol=1e-12)
            assert np.allclose(sim_arm.elbow_position(alt[k]), sim_arm.elbow_position(q[k]), atol=1e-12)


def test_reference_decomposition_is_continuous_and_limits_stay_unambiguous(sim_arm):
    # Shoulder motion through 90 deg abduction with wide flexion and rotation:
    # the closed form's limit-based pick would flip; the widened ranges must
    # not let both decompositions fit.
    t = np.linspace(0, 4, 400)
    q = np.zeros((400, 7))
    q[:, 0] = np.radians(60 + 110 * np.sin(0.8 * t))  # flexion -50..170
    q[:, 1] = np.radians(80 + 25 * np.sin(1.3 * t))  # abduction 55..105, through 90
    q[:, 2] = np.radians(-20 + 110 * np.sin(0.5 * t + 1))  # rotation -130..90 (beyond the default -90..70)
    q[:, 3] = np.radians(70)
    flipped = q.copy()
    flipped[::7] = alternative_decomposition(q[::7], (0, 1, 2))  # every 7th sample in the other decomposition
    lo = np.radians([sim_arm.model.lowerPositionLimit[i] * 0 + v[0] for i, v in enumerate(SIM.limits_deg.values())])
    hi = np.radians([v[1] for v in SIM.limits_deg.values()])
    out, choice = continuous_decomposition(flipped, orthogonal_groups(sim_arm), lo, hi, list(SIM.limits_deg))
    assert np.max(np.abs(out - q)) < 1e-9
    assert choice.switched["shoulder_flexion/shoulder_abduction/shoulder_rotation"] == len(q[::7])
    names = list(SIM.limits_deg)
    changes = widen_limits(SIM.limits_deg, names, out, orthogonal_groups(sim_arm), 5.0)
    new = {k: c.new for k, c in changes.items()}
    assert all(b - a < MAX_RANGE_DEG for a, b in new.values())
    w1 = new["shoulder_flexion"][1] - new["shoulder_flexion"][0]
    w3 = new["shoulder_rotation"][1] - new["shoulder_rotation"][0]
    assert min(w1, w3) <= 180.0 - DECOMPOSITION_MARGIN_DEG
    # No rotation fits twice: brute force over the (capped) box.
    rng = np.random.default_rng(3)
    box = np.array([new[k] for k in names[:3]])
    samp = np.radians(rng.uniform(box[:, 0], box[:, 1], size=(20000, 3)))
    alt = alternative_decomposition(np.column_stack([samp, np.zeros((20000, 4))]), (0, 1, 2))[:, :3]
    alt = np.degrees(alt)
    wrapped = [(alt[:, i] - box[i, 0]) % 360.0 + box[i, 0] for i in range(3)]
    inside = np.all([(w >= box[i, 0]) & (w <= box[i, 1]) for i, w in enumerate(wrapped)], axis=0)
    assert not inside.any()
    capped = [k for k, c in changes.items() if c.capped]
    assert capped and all(changes[k].outside > 0 for k in capped)


def test_widening_warns_reports_and_is_capped(sim_arm, tmp_path):
    def trial(lowest_deg):
        t = np.arange(300) / RATE
        q = np.zeros((300, 7))
        q[:, 0] = 0.4
        q[:, 1] = 0.3
        q[:, 2] = np.radians(-60 + (lowest_deg + 60) * np.sin(np.pi * t / 3.0))  # external rotation to lowest_deg
        q[:, 3] = np.radians(60 + 30 * np.sin(2 * t))
        q[:, 4] = 0.2 * np.sin(3 * t)
        q[:, 5] = 0.3 * np.sin(1.7 * t)
        q[:, 6] = 0.1 * np.sin(2.3 * t)
        return t, q

    text = ISB_MAP.replace('method = "functional"', 'method = "marker"\noffset = [0.0, 0.02, -0.05]')
    mp = write_map(tmp_path, "m", text)
    # Beyond the AAOS -90 deg by a little: widened to the observed minimum - 5 deg.
    t, q = trial(-92.0)
    lo = math.floor(np.degrees(q[:, 2].min()) - 5.0)
    with pytest.warns(MocapWarning, match=rf"shoulder_rotation widened from -90..70 deg to {lo:g}..70 deg"):
        res = import_c3d(marker_data(place_markers(sim_arm, q), t, ISB_NAMES), mp, noise=None)
    assert res.limit_changes["shoulder_rotation"].new == (lo, 70.0) and not res.limit_changes["shoulder_rotation"].capped
    assert np.max(np.abs(res.recording.reference_array(res.arm.joint_names) - q)) < 1e-6
    # Far beyond: the flexion range (240 deg) and abduction through 90 deg
    # already allow half a turn, so the rotation range must stay under
    # 180 deg minus the margin: capped, warned, and the samples left outside counted.
    t, q = trial(-120.0)
    with pytest.warns(MocapWarning, match="two decompositions .* cannot both fit"):
        res = import_c3d(marker_data(place_markers(sim_arm, q), t, ISB_NAMES), mp, noise=None)
    ch = res.limit_changes["shoulder_rotation"]
    assert ch.new[1] - ch.new[0] <= 180.0 - DECOMPOSITION_MARGIN_DEG and ch.new[1] == 70.0
    assert ch.outside == int(np.sum(np.degrees(q[:, 2]) < ch.new[0]))
    # The reference keeps the measured (continuous) angles, outside or not.
    assert np.max(np.abs(res.recording.reference_array(res.arm.joint_names) - q)) < 1e-6


# ------------------------------------------------------------ real trials


BIOPTIM = {name: shared_data() / f"bioptim_exo_{name}.c3d" for name in ("drinking", "armpit")}


@pytest.mark.parametrize("name", sorted(BIOPTIM))
def test_bioptim_trials_import_and_functional_fit_is_refused(name):
    path = BIOPTIM[name]
    if not path.is_file():
        pytest.skip(f"the shared bioptim_exo recording {path} is absent (set ARMIK_SHARED_DATA to its folder)")
    # As the data README says: the acromion marker + 6 cm down.
    res = _import(path, "bioptim_exo_right_arm", noise=None)
    s = res.scaling
    assert 0.27 < s.upper_arm.median < 0.36 and 0.22 < s.forearm.median < 0.30
    assert s.upper_arm.std < 0.01 and s.forearm.std < 0.01
    rms, mx = res.shoulder_motion
    assert 0.005 < rms < 0.03 and mx < 0.05
    q = res.recording.reference_array(res.arm.joint_names)
    assert np.all(np.isfinite(q)) and np.max(np.abs(np.diff(q, axis=0))) < 0.15
    # The sphere fit of this limited arc is refused by the anthropometric
    # check, and the message says so (not "wrong side").
    mm = load_marker_map("bioptim_exo_right_arm")
    from dataclasses import replace

    with pytest.raises(FunctionalFitError, match=r"functional shoulder centre gives an upper arm of .* outside \+-20 %"):
        import_c3d(path, replace(mm, shoulder_method="functional"), noise=None)


def test_shipped_layout_maps_load():
    from armik_pin.mocap.markers import SHIPPED_MARKER_MAPS

    for name in SHIPPED_MARKER_MAPS:
        mm = load_marker_map(name)
        assert mm.source.endswith(f"{name}.toml")
    assert {"pyomeca_right_arm", "bioptim_exo_right_arm", "plugin_gait_upper_limb", "chair_hand_cluster"} <= set(
        SHIPPED_MARKER_MAPS
    )
    assert load_marker_map("plugin_gait_upper_limb", side="left").elbow["lateral"] == "LELB"


def test_bad_inputs_raise_our_errors(tmp_path):
    from armik_pin.mocap.joint_centres import chord_point, fit_hinge
    from armik_pin.mocap.trc import parse_frames, select_frames

    with pytest.raises(InputError, match="at least 10"):
        fit_hinge(np.zeros((5, 3)))
    ang = np.linspace(0, 0.05, 50)
    with pytest.raises(InputError, match="turn too little"):
        fit_hinge(np.column_stack([np.cos(ang), np.sin(ang), 0 * ang]))
    j = chord_point(np.array([[0.0, 0.0, 0.3]]), np.zeros((1, 3)), np.array([[0.05, 0.0, 0.1]]), 0.03)
    assert np.linalg.norm(j[0]) == pytest.approx(0.03) and j[0] @ (j[0] - [0, 0, 0.3]) == pytest.approx(0.0, abs=1e-15)
    assert j[0, 0] > 0
    with pytest.raises(InputError, match="expected A:B"):
        parse_frames("12")
    md = MarkerData(labels=("A",), positions=np.zeros((10, 1, 3)), rate=100.0, t=np.arange(10) / 100.0, units="m")
    with pytest.raises(InputError, match="select 0 of the 10 frames"):
        select_frames(md, 20, 30)
    cut = select_frames(md, 2, -2)
    assert len(cut) == 6 and cut.t[0] == 0.0 and cut.first_frame == 2


def test_thorax_markers_far_from_upright_warn(sim_arm, traj, tmp_path):
    # The whole subject pitched 60 deg forward in the laboratory (e.g. chair
    # markers passed off as IJ/PX/C7/T8 give such frames): imported, with a
    # warning that names the remedy.
    import pinocchio as pin

    pts = place_markers(sim_arm, traj.q)
    rot = pin.exp3(np.array([0.0, math.radians(60.0), 0.0]))
    md = marker_data(pts, traj.t, ISB_NAMES)
    md.positions[:] = np.einsum("ij,nkj->nki", rot, md.positions)
    with pytest.warns(MocapWarning) as rec:
        res = import_c3d(md, write_map(tmp_path, "isb", ISB_MAP), noise=None)
    msgs = [w.message for w in rec if isinstance(w.message, MocapWarning) and w.message.topic == "thorax"]
    assert msgs and msgs[0].value == pytest.approx(60.0, abs=1e-6) and 'frame = "markers"' in str(msgs[0])
    assert any("trunk tilt from the vertical: median 60.0 deg" in line for line in res.report)


def test_readme_marker_maps_load(tmp_path):
    import re

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme[readme.index("### Marker layouts") :]
    section = section[: section.index("\n## ")]
    blocks = re.findall(r"```toml\n(.*?)```", section, re.S)
    assert len(blocks) == 3
    maps = [load_marker_map(write_map(tmp_path, f"readme{i}", b)) for i, b in enumerate(blocks)]
    assert maps[0].thorax_frame == "isb" and not maps[0].lateral_only_elbow
    assert maps[1].lateral_only_elbow and maps[1].elbow_axis == "functional" and maps[1].hand_marker == "RFIN"
    assert maps[2].thorax_frame == "markers" and len(maps[2].hand_cluster) == 3


REAL_TRIALS = [("pyomeca_markers_analogs", "pyomeca_right_arm", "ARMl"), ("bioptim_exo_drinking", "bioptim_exo_right_arm", "ARM"),
               ("bioptim_exo_armpit", "bioptim_exo_right_arm", "ARM")]  # fmt: skip


@pytest.mark.parametrize("trial,map_name,upa", REAL_TRIALS)
def test_real_lateral_only_elbow_against_both_epicondyles(trial, map_name, upa):
    """Drop the medial epicondyle of a real trial: the lateral marker + half
    the measured epicondyle width along the functional axis (one upper-arm
    skin marker for the technical frame) lands near the epicondyle midpoint."""
    from dataclasses import replace

    from armik_pin.mocap.c3d import read_c3d

    path = shared_data() / f"{trial}.c3d"
    if not path.is_file():
        pytest.skip(f"the shared recording {path} is absent (set ARMIK_SHARED_DATA to its folder)")
    mm = load_marker_map(map_name)
    full = _import(path, mm, noise=None)
    md = read_c3d(path)
    lat, med = (md.marker(mm.label(mm.elbow[r])) for r in ("lateral", "medial"))
    width = float(np.nanmedian(np.linalg.norm(lat - med, axis=1)))
    lateral_only = replace(mm, elbow={"lateral": mm.elbow["lateral"]}, elbow_axis="functional", elbow_width=width,
                           upper_arm_markers=(upa,))  # fmt: skip
    res = _import(md, lateral_only, noise=None)
    d = np.linalg.norm(res.landmarks.elbow - full.landmarks.elbow, axis=1)
    # Measured 1.1-1.8 cm RMS on these three trials: the skin marker's
    # wobble turns the technical frame by ~10-20 deg (the normals' spread in
    # the report), i.e. +-1-1.5 cm at half the elbow's width.
    assert np.sqrt(np.nanmean(d**2)) < 0.025
    assert res.elbow_fit.axis_spread < 30.0


def test_decomposition_continues_across_a_gap(sim_arm):
    # A gap, and after it the input starts in the other decomposition and a
    # full turn away: the output continues the rotation from before the gap.
    t = np.linspace(0, 2, 200)
    q = np.zeros((200, 7))
    q[:, 0] = 0.5 + 0.3 * np.sin(t)
    q[:, 1] = 0.4 + 0.2 * np.cos(t)
    q[:, 2] = -0.3 + 0.2 * np.sin(2 * t)
    q[:, 3] = 1.0
    inp = q.copy()
    inp[90:100] = np.nan
    inp[100:] = alternative_decomposition(q[100:], (0, 1, 2))
    inp[100:, 0] += 2 * np.pi
    lo = np.radians([v[0] for v in SIM.limits_deg.values()])
    hi = np.radians([v[1] for v in SIM.limits_deg.values()])
    out, _ = continuous_decomposition(inp, orthogonal_groups(sim_arm), lo, hi)
    ok = np.all(np.isfinite(inp), axis=1)
    assert np.max(np.abs(out[ok] - q[ok])) < 1e-12 and np.all(np.isnan(out[~ok]))
