"""Estimate outputs read back by strict parsers written here from each format's documentation.

* OpenSim Storage (.sto/.mot, "Storage file format" of the OpenSim documentation):
  a name line, ``key=value`` header lines up to ``endheader`` (``version``,
  ``nRows``, ``nColumns`` counting the time column, ``inDegrees``), a
  tab-separated label line starting with ``time``, then exactly ``nRows``
  rows of ``nColumns`` numbers.
* TRC (Motion Analysis Corp. "Track Row Column", PathFileType 4, as OpenSim
  reads it): ``PathFileType 4 (X/Y/Z) <file>``; the eight header names and
  their values; ``Frame# Time`` then each marker name followed by two empty
  cells; ``X1 Y1 Z1 ...``; blank line(s); rows ``frame time x y z ...``,
  frames numbered from 1, a missing marker as three empty cells.
* NPZ (numpy.lib.format, NEP 1): a ZIP archive of ``<key>.npy`` members, each
  ``\\x93NUMPY``, major/minor version, header length (uint16 LE for 1.0,
  uint32 LE for 2.0/3.0), a Python dict literal with ``descr``,
  ``fortran_order`` and ``shape``, then the raw data.
"""

from __future__ import annotations

import ast
import math
import struct
import zipfile

import numpy as np
import pytest

from armik_pin import ArmModel, estimate, isb_angles, simulate_session
from armik_pin.cli import main
from armik_pin.coordinates import load_coordinate_map, shipped_coordinate_map
from armik_pin.exceptions import SetupError
from armik_pin.io import read_estimate_npz, write_estimate_npz, write_recording
from armik_pin.io.anatomical import write_estimate_storage, write_estimate_trc

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib


def parse_storage(text: str) -> tuple[str, dict, list[str], np.ndarray]:
    lines = text.split("\n")
    if lines[-1] == "":
        lines = lines[:-1]
    name = lines[0]
    assert name.strip() and "=" not in name, "first line must be the name"
    header = {}
    i = 1
    while lines[i] != "endheader":
        key, sep, value = lines[i].partition("=")
        assert sep == "=" and key in {"version", "nRows", "nColumns", "inDegrees", "DataType", "OpenSimVersion"}, lines[i]
        assert key not in header
        header[key] = value
        i += 1
        assert i < len(lines), "no endheader"
    assert header["version"] == "1"
    assert header["inDegrees"] in ("yes", "no")
    n_rows, n_cols = int(header["nRows"]), int(header["nColumns"])
    labels = lines[i + 1].split("\t")
    assert labels[0] == "time" and len(labels) == n_cols and len(set(labels)) == n_cols
    assert all(lab and not any(c.isspace() for c in lab) for lab in labels)
    rows = lines[i + 2 :]
    assert len(rows) == n_rows, f"{len(rows)} rows, header says {n_rows}"
    data = np.array([[float(x) for x in r.split("\t")] for r in rows])
    assert data.shape == (n_rows, n_cols)
    assert np.all(np.diff(data[:, 0]) > 0)
    return name, header, labels, data


def parse_trc(text: str) -> tuple[dict, list[str], np.ndarray, np.ndarray]:
    lines = text.split("\n")
    first = lines[0].split("\t")
    assert first[:3] == ["PathFileType", "4", "(X/Y/Z)"]
    keys = lines[1].split("\t")
    assert keys == ["DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate",
                    "OrigDataStartFrame", "OrigNumFrames"]  # fmt: skip
    vals = dict(zip(keys, lines[2].split("\t")))
    rate, n, m = float(vals["DataRate"]), int(vals["NumFrames"]), int(vals["NumMarkers"])
    assert rate > 0 and vals["Units"] in ("m", "mm")
    names_row = lines[3].split("\t")
    assert names_row[:2] == ["Frame#", "Time"]
    names = [names_row[2 + 3 * k] for k in range(m)]
    assert all(names) and all(c == "" for k, c in enumerate(names_row[2:]) if k % 3)
    assert lines[4].split("\t") == ["", ""] + [f"{a}{k + 1}" for k in range(m) for a in "XYZ"]
    body = [ln for ln in lines[5:] if ln != ""]
    assert lines[5] == ""
    assert len(body) == n
    t = np.empty(n)
    xyz = np.full((n, m, 3), np.nan)
    for i, ln in enumerate(body):
        cells = ln.split("\t")
        assert len(cells) == 2 + 3 * m and int(cells[0]) == i + 1
        t[i] = float(cells[1])
        for k in range(m):
            c = cells[2 + 3 * k : 5 + 3 * k]
            if c != ["", "", ""]:
                xyz[i, k] = [float(x) for x in c]
    return vals, names, t, xyz


def parse_npz(path) -> dict:
    out = {}
    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            assert info.filename.endswith(".npy")
            raw = z.read(info)
            assert raw[:6] == b"\x93NUMPY"
            major = raw[6]
            if major == 1:
                (hlen,) = struct.unpack("<H", raw[8:10])
                start = 10
            else:
                (hlen,) = struct.unpack("<I", raw[8:12])
                start = 12
            header = ast.literal_eval(raw[start : start + hlen].decode("latin1"))
            assert set(header) == {"descr", "fortran_order", "shape"}
            dt = np.dtype(header["descr"])
            assert dt != np.dtype(object), "no pickled objects"
            body = raw[start + hlen :]
            count = int(np.prod(header["shape"])) if header["shape"] else 1
            assert len(body) == count * dt.itemsize
            arr = np.frombuffer(body, dtype=dt, count=count)
            out[info.filename[:-4]] = arr.reshape(header["shape"], order="F" if header["fortran_order"] else "C")
    return out


@pytest.fixture(scope="module")
def arm():
    return ArmModel.default()


@pytest.fixture(scope="module")
def est(arm):
    rec = simulate_session(arm, task="hand_to_mouth", duration=1.5, seed=3)
    e = estimate(arm, rec, method="kalman")
    e.q[5] = np.nan  # a sample without an estimate
    return e


def test_mot_with_the_shipped_map_loads_column_for_column(arm, est, tmp_path):
    cmap = load_coordinate_map("mobl_arms")
    path = tmp_path / "est.mot"
    write_estimate_storage(est, path, arm, coordinate_map=cmap)
    _, header, labels, data = parse_storage(path.read_text())
    assert header["inDegrees"] == "yes"
    doc = tomllib.loads(shipped_coordinate_map("mobl_arms").read_text())
    assert labels[1:] == [c["opensim"] for c in doc["coordinate"]]
    np.testing.assert_array_equal(data[:, 0], est.t)
    isb = isb_angles(arm, est.q)
    names = list(isb.names)
    for k, c in enumerate(doc["coordinate"]):
        expected = c.get("sign", 1.0) * np.degrees(isb.angles[:, names.index(c["source"])]) + c.get("offset_deg", 0.0)
        np.testing.assert_allclose(data[:, 1 + k], expected, rtol=0, atol=1e-12, equal_nan=True)
    assert np.isnan(data[5, 1:]).all() and np.isfinite(data[4, 1:]).all()
    # the elbow flexion of the shipped arm is ISB elbow flexion (same axis, same zero)
    ok = np.isfinite(est.q[:, 3])
    np.testing.assert_allclose(data[ok, 1 + labels[1:].index("elbow_flexion")], np.degrees(est.q[ok, 3]), atol=1e-9)


def test_sto_of_joint_angles_via_cli(arm, tmp_path):
    rec = simulate_session(arm, task="reach_forward", duration=1.0, seed=1)
    write_recording(rec, tmp_path / "r.csv")
    assert main(["estimate", str(tmp_path / "r.csv"), "-o", str(tmp_path / "e.sto")]) == 0
    _, header, labels, data = parse_storage((tmp_path / "e.sto").read_text())
    assert labels == ["time", *arm.joint_names] and header["nRows"] == str(len(rec))
    ref = estimate(arm, rec)
    np.testing.assert_allclose(data[:, 1:], np.degrees(ref.q), rtol=1e-15, atol=1e-12)
    assert main(["estimate", str(tmp_path / "r.csv"), "-o", str(tmp_path / "e.mot"), "--angles", "isb"]) == 0
    _, _, labels, data = parse_storage((tmp_path / "e.mot").read_text())
    assert labels[1:] == list(isb_angles(arm, ref.q).names)
    assert main(["estimate", str(tmp_path / "r.csv"), "-o", str(tmp_path / "e.csv"), "--coordinates", "mobl_arms"]) == 2
    assert main(["estimate", str(tmp_path / "r.csv"), "-o", str(tmp_path / "e.xyz")]) == 2


def test_trc_virtual_markers(arm, est, tmp_path):
    path = tmp_path / "est.trc"
    write_estimate_trc(est, path, arm)
    vals, names, t, xyz = parse_trc(path.read_text())
    assert vals["Units"] == "m" and float(vals["DataRate"]) == pytest.approx(100.0)
    np.testing.assert_array_equal(t, est.t)
    k = 20
    q = est.q[k]
    m = dict(zip(names, xyz[k]))
    np.testing.assert_allclose(m["shoulder"], arm.shoulder_position, atol=1e-12)
    np.testing.assert_allclose(m["elbow"], arm.elbow_position(q), atol=1e-12)
    np.testing.assert_allclose(m["wrist"], arm.wrist_position(q), atol=1e-12)
    np.testing.assert_allclose(m["hand"], arm.hand_pose(q).translation, atol=1e-12)
    mid = 0.5 * (m["elbow_lateral"] + m["elbow_medial"])
    np.testing.assert_allclose(mid, m["elbow"], atol=1e-12)
    width = m["elbow_lateral"] - m["elbow_medial"]
    humerus = m["shoulder"] - m["elbow"]
    assert abs(width @ humerus) < 1e-9  # the epicondyle line is perpendicular to the humerus
    assert np.isnan(xyz[5]).all()  # no estimate: empty cells
    # Hanging right arm (q = 0): the lateral epicondyle is on the right (−y of the thorax frame).
    est0 = type(est)(t=np.array([0.0]), q=np.zeros((1, 7)), status=np.array(["ok"]), joint_names=arm.joint_names, method="x")
    write_estimate_trc(est0, tmp_path / "zero.trc", arm, axes="opensim")
    _, names0, _, xyz0 = parse_trc((tmp_path / "zero.trc").read_text())
    m0 = dict(zip(names0, xyz0[0]))
    assert m0["elbow_lateral"][2] > m0["elbow_medial"][2]  # OpenSim axes: z to the right
    assert m0["shoulder"][1] > m0["elbow"][1]  # y up


def test_npz_has_every_array(est, tmp_path):
    path = tmp_path / "est.npz"
    write_estimate_npz(est, path)
    arrays = parse_npz(path)
    np.testing.assert_array_equal(arrays["t"], est.t)
    np.testing.assert_array_equal(arrays["q"], est.q)
    np.testing.assert_array_equal(arrays["std"], est.std)
    assert arrays["status"].tolist() == [str(s) for s in est.status]
    assert arrays["joint_names"].tolist() == list(est.joint_names)
    assert str(arrays["method"]) == "kalman"
    for k, v in est.extra.items():
        np.testing.assert_array_equal(arrays["extra_" + k], np.asarray(v))
    for k, v in est.timing.items():
        assert float(arrays["timing_" + k]) == v
    assert "extra_crlb" in arrays
    back = read_estimate_npz(path)
    np.testing.assert_array_equal(back.q, est.q)
    assert back.method == est.method and back.joint_names == est.joint_names


def test_coordinate_map_errors(arm, tmp_path):
    bad = tmp_path / "m.toml"
    bad.write_text('angles = "isb"\n[[coordinate]]\nopensim = "a"\nsource = "elbow"\n')
    with pytest.raises(SetupError, match="plane_of_elevation"):
        load_coordinate_map(bad)
    bad.write_text('angles = "isb"\n[[coordinate]]\nopensim = "a"\nsource = "elevation"\nsign = 2\n')
    with pytest.raises(SetupError, match="sign"):
        load_coordinate_map(bad)
    bad.write_text('angles = "isb"\nunits = "deg"\n[[coordinate]]\nopensim = "a"\nsource = "elevation"\n')
    with pytest.raises(SetupError, match="units"):
        load_coordinate_map(bad)
    bad.write_text('angles = "joints"\n[[coordinate]]\nopensim = "r_elbow_flex"\nsource = "elbow_flexion"\nsign = -1\noffset_deg = 5\n')
    cmap = load_coordinate_map(bad)
    q = np.array([[0.1, 0.2, 0.3, 1.0, 0.5, 0.6, 0.7]])
    np.testing.assert_allclose(cmap.apply(arm.joint_names, q), [[-math.degrees(1.0) + 5.0]])
    with pytest.raises(SetupError, match=r"does not exist \(shipped maps: \[.mobl_arms.\]\)"):
        load_coordinate_map("nope")


def test_mot_isb_with_a_thorax_frame_of_another_urdf(arm, tmp_path):
    """The combined variant (y up, rerooted, unaligned joints, hand moved): with --thorax thorax the
    ISB columns equal the shipped arm's at the same angles."""
    from urdf_variants import combined

    from armik_pin.sim.simulate import recording_from_trajectory

    variant = combined(tmp_path)
    other = ArmModel.from_urdf(variant.path, **variant.kwargs)
    q = 0.5 * (arm.lower + arm.upper) + 0.2 * np.sin(np.outer(np.arange(50) * 0.02, [1.1, 1.7, 1.3, 0.9, 2.3, 1.9, 1.5]))
    rec = recording_from_trajectory(other, np.arange(50) * 0.01, q)
    write_recording(rec, tmp_path / "c.csv")
    g = [float(x) for x in other.gravity]
    (tmp_path / "c.toml").write_text(
        f'[model]\nurdf = "{variant.path.name}"\nhand_frame = "hand"\ngravity = [{g[0]!r}, {g[1]!r}, {g[2]!r}]\n'
        '\n[[accelerometer]]\nframe = "acc_a"\n\n[[accelerometer]]\nframe = "acc_b"\n'
    )
    init = ",".join(repr(float(x)) for x in q[0])
    # the closed form: exact on these noise-free samples (the default method smooths over the motion)
    args = ["estimate", str(tmp_path / "c.csv"), "--setup", str(tmp_path / "c.toml"), "--initial", init,
            "--method", "analytic", "--angles", "isb", "-o", str(tmp_path / "c.mot")]  # fmt: skip
    assert main(args + ["--thorax", "thorax"]) == 0
    _, _, labels, data = parse_storage((tmp_path / "c.mot").read_text())
    np.testing.assert_allclose(data[:, 1:], np.degrees(isb_angles(arm, q).angles), atol=1e-6)
    assert main(args + ["--thorax", "no_such_frame"]) == 2
