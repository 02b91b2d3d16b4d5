"""Recording CSV/NPZ round trips and errors, estimate CSV, setup TOML loading."""

from __future__ import annotations

import csv
import io
import warnings
from pathlib import Path

import numpy as np
import pytest
from urdf_variants import hand_offset, whole_body, y_up

from armik_pin import (
    ArmModel,
    Estimate,
    FrameNotFound,
    InputError,
    JointNotFound,
    MissingSamplesWarning,
    Recording,
    RecordingError,
    SetupError,
    load_setup,
    read_recording,
    validate_recording,
    write_recording,
)
from armik_pin.model.anthropometry import JOINT_NAMES
from armik_pin.cli import main
from armik_pin.io import QUATERNION_TOLERANCE, REQUIRED_COLUMNS, write_estimate

N = 12


def _unit_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def make_recording(seed: int = 0, n: int = N, with_ref: bool = True) -> Recording:
    """A recording whose floats exercise repr round-tripping (random
    mantissas, -0.0, subnormals, huge and tiny magnitudes)."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.001, 0.02, size=n)) + 1.0 / 3.0
    pos = rng.normal(size=(n, 3))
    pos[0] = [-0.0, 5e-324, 1e300]
    acc_a = rng.normal(scale=9.81, size=(n, 3))
    acc_a[1] = [1e-310, -1e-17, 123456789.123456789]
    acc_b = rng.normal(scale=9.81, size=(n, 3))
    ref = {j: rng.uniform(-2, 2, size=n) for j in JOINT_NAMES} if with_ref else {}
    return Recording(t, pos, _unit_quaternions(rng, n), acc_a, acc_b, reference=ref)


def _bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64).view(np.uint64)


def assert_bit_exact(a: Recording, b: Recording) -> None:
    for name in ("t", "hand_position", "hand_quaternion", "acc_a", "acc_b"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        nan = np.isnan(x)
        np.testing.assert_array_equal(nan, np.isnan(y), err_msg=name)
        np.testing.assert_array_equal(_bits(x)[~nan], _bits(y)[~nan], err_msg=name)
    assert list(a.reference) == list(b.reference)
    for k in a.reference:
        np.testing.assert_array_equal(_bits(a.reference[k]), _bits(b.reference[k]), err_msg=k)


# ------------------------------------------------------------- round trips
@pytest.mark.parametrize("ext", ["csv", "npz"])
def test_round_trip_bit_exact(tmp_path, ext):
    rec = make_recording()
    path = tmp_path / f"rec.{ext}"
    write_recording(rec, path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean file must not warn
        back = read_recording(path)
    assert_bit_exact(rec, back)
    assert back.source == str(path)
    assert not back.missing.any()


def test_round_trip_methods_and_missing(tmp_path):
    rec = make_recording(1, with_ref=False)
    rec.hand_position[3, 1] = np.nan
    rec.acc_b[7] = np.nan
    rec.to_csv(tmp_path / "a.csv")
    rec.to_npz(tmp_path / "a.npz")
    with pytest.warns(MissingSamplesWarning):
        a = Recording.from_csv(tmp_path / "a.csv")
    with pytest.warns(MissingSamplesWarning):
        b = Recording.from_npz(tmp_path / "a.npz")
    for back in (a, b):
        assert_bit_exact(rec, back)
        assert back.missing.tolist() == rec.missing.tolist()
        assert np.flatnonzero(back.missing).tolist() == [3, 7]


def test_write_csv_to_stdout(capsys):
    rec = make_recording(2, n=3, with_ref=False)
    write_recording(rec, "-")
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split(",") == list(REQUIRED_COLUMNS)
    assert len(lines) == 4
    assert float(lines[1].split(",")[0]) == rec.t[0]


# ------------------------------------------------------------------ helpers
def csv_lines(rec: Recording | None = None) -> list[list[str]]:
    buf = io.StringIO()
    rec = rec or make_recording(3, n=6, with_ref=False)
    from armik_pin.io.columns import recording_columns
    from armik_pin.io.csv import write_rows

    write_rows(buf, *recording_columns(rec))
    return [line.split(",") for line in buf.getvalue().splitlines()]


def write_lines(path: Path, lines: list[list[str]]) -> Path:
    path.write_text("".join(",".join(cells) + "\n" for cells in lines))
    return path


def col(lines, name: str) -> int:
    return lines[0].index(name)


def raises_at(path: Path, row: int | None, column: str | None, *fragments: str) -> RecordingError:
    with pytest.raises(RecordingError) as info:
        read_recording(path)
    err = info.value
    assert err.path == str(path)
    assert err.row == row
    assert err.column == column
    text = str(err)
    assert str(path) in text
    if row is not None:
        assert f"row {row}" in text
    if column is not None:
        assert repr(column) in text
    for f in fragments:
        assert f in text, text
    return err


# ------------------------------------------------------------- CSV errors
def test_missing_column(tmp_path):
    lines = csv_lines()
    k = col(lines, "acc_b_z")
    lines = [row[:k] + row[k + 1 :] for row in lines]
    raises_at(write_lines(tmp_path / "r.csv", lines), 1, "acc_b_z", "missing", "'acc_b_z'")


def test_unknown_column_lists_valid(tmp_path):
    lines = csv_lines()
    lines = [row + (["hand_roll"] if i == 0 else ["0.0"]) for i, row in enumerate(lines)]
    raises_at(write_lines(tmp_path / "r.csv", lines), 1, "hand_roll", "unknown", "hand_qw", "ref_<joint name>")


def test_duplicate_column(tmp_path):
    lines = csv_lines()
    k = col(lines, "hand_y")
    lines = [row + [row[k]] for row in lines]
    raises_at(write_lines(tmp_path / "r.csv", lines), 1, "hand_y", "duplicate")


def test_empty_header_cell(tmp_path):
    lines = csv_lines()
    lines = [row + ([""] if i == 0 else ["1.0"]) for i, row in enumerate(lines)]
    raises_at(write_lines(tmp_path / "r.csv", lines), 1, None, "empty")


def test_non_numeric_cell(tmp_path):
    lines = csv_lines()
    lines[3][col(lines, "hand_y")] = "1.2.3"
    raises_at(write_lines(tmp_path / "r.csv", lines), 4, "hand_y", "'1.2.3'", "not a number")


def test_wrong_cell_count(tmp_path):
    lines = csv_lines()
    lines[2] = lines[2][:-1]
    raises_at(write_lines(tmp_path / "r.csv", lines), 3, None, "13 cells", "14")


@pytest.mark.parametrize("mode", ["equal", "decreasing"])
def test_non_increasing_time(tmp_path, mode):
    lines = csv_lines()
    k = col(lines, "t")
    lines[5][k] = lines[4][k] if mode == "equal" else repr(float(lines[4][k]) - 1.0)
    raises_at(write_lines(tmp_path / "r.csv", lines), 6, "t", "does not increase", "row 5")


@pytest.mark.parametrize("cell", ["", "nan", "NaN"])
def test_missing_time_is_error(tmp_path, cell):
    lines = csv_lines()
    lines[2][col(lines, "t")] = cell
    raises_at(write_lines(tmp_path / "r.csv", lines), 3, "t", "time is missing")


def test_infinite_value(tmp_path):
    lines = csv_lines()
    lines[4][col(lines, "acc_a_y")] = "-inf"
    raises_at(write_lines(tmp_path / "r.csv", lines), 5, "acc_a_y", "infinite")


def test_non_unit_quaternion_reports_norm(tmp_path):
    lines = csv_lines()
    names = ["hand_qx", "hand_qy", "hand_qz", "hand_qw"]
    q = np.array([float(lines[3][col(lines, c)]) for c in names]) * 1.001
    for c, v in zip(names, q):
        lines[3][col(lines, c)] = repr(float(v))
    err = raises_at(write_lines(tmp_path / "r.csv", lines), 4, "hand_qx..hand_qw", "norm")
    assert repr(float(np.linalg.norm(q))) in str(err)


def test_quaternion_within_tolerance_accepted(tmp_path):
    # Scaling by 1 + tol/2 keeps |q| - 1 = tol/2 < tol: accepted, kept as written.
    lines = csv_lines()
    names = ["hand_qx", "hand_qy", "hand_qz", "hand_qw"]
    for c in names:
        k = col(lines, c)
        lines[2][k] = repr(float(lines[2][k]) * (1 + QUATERNION_TOLERANCE / 2))
    rec = read_recording(write_lines(tmp_path / "r.csv", lines))
    assert abs(np.linalg.norm(rec.hand_quaternion[1]) - 1 - QUATERNION_TOLERANCE / 2) < 1e-12


@pytest.mark.parametrize("text", ["", "\n\n", "   \n"])
def test_empty_file(tmp_path, text):
    path = tmp_path / "r.csv"
    path.write_text(text)
    raises_at(path, None, None, "empty")


def test_header_only(tmp_path):
    lines = csv_lines()[:1]
    raises_at(write_lines(tmp_path / "r.csv", lines), 2, None, "no samples")


def test_blank_line_inside(tmp_path):
    lines = csv_lines()
    path = tmp_path / "r.csv"
    text = "".join(",".join(r) + "\n" for r in lines[:3]) + "\n" + "".join(",".join(r) + "\n" for r in lines[3:])
    path.write_text(text)
    raises_at(path, 4, None, "blank line")


def test_trailing_blank_lines_ignored(tmp_path):
    lines = csv_lines()
    path = write_lines(tmp_path / "r.csv", lines)
    path.write_text(path.read_text() + "\n\n")
    assert len(read_recording(path)) == len(lines) - 1


def test_unknown_extension_and_missing_file(tmp_path):
    p = tmp_path / "r.txt"
    p.write_text("t\n")
    raises_at(p, None, None, "'.csv'", "'.npz'")
    raises_at(tmp_path / "nope.csv", None, None, "does not exist")


# ---------------------------------------------------------- missing samples
def test_missing_samples_kept_flagged_warned(tmp_path):
    lines = csv_lines(make_recording(4, n=8, with_ref=False))
    lines[2][col(lines, "hand_x")] = ""  # line 3: empty cell
    lines[4][col(lines, "acc_a_z")] = "nan"  # line 5
    lines[5][col(lines, "acc_b_x")] = "NaN"  # line 6
    lines[7][col(lines, "hand_qw")] = ""  # line 8: only one quaternion component missing
    path = write_lines(tmp_path / "r.csv", lines)
    with pytest.warns(MissingSamplesWarning) as record:
        rec = read_recording(path)
    assert len(rec) == 8  # nothing dropped
    assert np.flatnonzero(rec.missing).tolist() == [1, 3, 4, 6]
    assert record[0].filename == __file__  # the warning points at the caller, not at armik_pin
    w = record[0].message
    assert w.count == 4 and w.rows == [3, 5, 6, 8] and w.path == str(path)
    assert "4 of 8 samples" in str(w) and "3, 5, 6, 8" in str(w)
    # NaN exactly where the cells were, every other value as written.
    assert np.isnan(rec.hand_position[1, 0]) and np.isnan(rec.hand_quaternion[6, 3])
    assert np.isfinite(rec.hand_quaternion[6, :3]).all()
    assert np.isnan(rec.hand_position).sum() == 1 and np.isnan(rec.hand_quaternion).sum() == 1
    assert float(lines[7][col(lines, "hand_qx")]) == rec.hand_quaternion[6, 0]


# ----------------------------------------------------------------- NPZ errors
def _npz_arrays(rec: Recording | None = None) -> dict[str, np.ndarray]:
    from armik_pin.io.columns import recording_columns

    names, cols = recording_columns(rec or make_recording(5, n=6, with_ref=False))
    return {n: np.array(c) for n, c in zip(names, cols)}


def _save(path: Path, arrays: dict) -> Path:
    np.savez(path, **arrays)
    return path


def test_npz_missing_and_unknown_keys(tmp_path):
    a = _npz_arrays()
    del a["hand_qw"]
    raises_at(_save(tmp_path / "a.npz", a), None, "hand_qw", "missing")
    a = _npz_arrays()
    a["gyro_x"] = a["t"]
    raises_at(_save(tmp_path / "b.npz", a), None, "gyro_x", "unknown", "hand_qw")


def test_npz_bad_shapes_and_types(tmp_path):
    a = _npz_arrays()
    a["acc_a_x"] = np.zeros((6, 2))
    raises_at(_save(tmp_path / "a.npz", a), None, "acc_a_x", "1-D", "(6, 2)")
    a = _npz_arrays()
    a["acc_a_y"] = np.zeros(5)
    raises_at(_save(tmp_path / "b.npz", a), None, "acc_a_y", "5 samples", "6")
    a = _npz_arrays()
    a["hand_z"] = np.array(["a"] * 6)
    raises_at(_save(tmp_path / "c.npz", a), None, "hand_z", "numbers")
    a = _npz_arrays()
    a["hand_z"] = np.array([object()] * 6, dtype=object)
    raises_at(_save(tmp_path / "d.npz", a), None, "hand_z", "pickle")


def test_npz_values_checked_like_csv(tmp_path):
    a = _npz_arrays()
    a["t"][3] = a["t"][2]
    raises_at(_save(tmp_path / "a.npz", a), 4, "t", "does not increase")
    a = _npz_arrays()
    a["hand_qw"][1] *= 2.0
    raises_at(_save(tmp_path / "b.npz", a), 2, "hand_qx..hand_qw", "norm")
    a = _npz_arrays()
    a["t"][0] = np.nan
    raises_at(_save(tmp_path / "c.npz", a), 1, "t", "time is missing")


def test_npz_not_a_zip(tmp_path):
    p = tmp_path / "a.npz"
    p.write_text("t,hand_x\n")
    raises_at(p, None, None, "not an NPZ file")


# ------------------------------------------------------- reference validation
def test_validate_recording_reference_names(tmp_path):
    arm = ArmModel.default()
    rec = make_recording(6)
    validate_recording(rec, arm)  # all seven names exist
    lines = csv_lines(make_recording(6, n=4, with_ref=False))
    lines = [row + (["ref_elbow"] if i == 0 else ["0.5"]) for i, row in enumerate(lines)]
    path = write_lines(tmp_path / "r.csv", lines)
    rec = read_recording(path)
    with pytest.raises(JointNotFound) as info:
        validate_recording(rec, arm)
    text = str(info.value)
    assert "'elbow'" in text and "'ref_elbow'" in text and str(path) in text
    assert info.value.valid == list(JOINT_NAMES)


def test_cli_estimate_rejects_wrong_reference_name(tmp_path, capsys):
    lines = csv_lines(make_recording(7, n=4, with_ref=False))
    lines = [row + (["ref_wrist"] if i == 0 else ["0.1"]) for i, row in enumerate(lines)]
    path = write_lines(tmp_path / "r.csv", lines)
    assert main(["estimate", str(path), "-o", str(tmp_path / "out.csv")]) == 2
    err = capsys.readouterr().err
    assert "'ref_wrist'" in err and "'wrist_flexion'" in err
    assert not (tmp_path / "out.csv").exists()


# ----------------------------------------------------------------- estimates
def _estimate(with_std: bool) -> Estimate:
    rng = np.random.default_rng(9)
    n = 5
    q = rng.uniform(-1, 1, size=(n, 7))
    q[2] = np.nan
    status = np.array(["ok", "ok", "missing", "height_clamped", "ok"])
    std = rng.uniform(0, 0.1, size=(n, 7)) if with_std else None
    return Estimate(np.arange(n) * 0.01, q, status, JOINT_NAMES, "test", std=std)


def test_write_estimate_columns_and_values(tmp_path):
    est = _estimate(with_std=True)
    path = tmp_path / "e.csv"
    write_estimate(est, path, with_std=True)
    rows = list(csv.reader(path.open()))
    assert rows[0] == ["t", *JOINT_NAMES, "status", *("std_" + j for j in JOINT_NAMES)]
    assert len(rows) == 6
    for i, row in enumerate(rows[1:]):
        assert float(row[0]) == est.t[i]
        q = np.array([float(x) for x in row[1:8]])
        np.testing.assert_array_equal(_bits(q)[~np.isnan(q)], _bits(est.q[i])[~np.isnan(est.q[i])])
        assert np.isnan(q).tolist() == np.isnan(est.q[i]).tolist()
        assert row[8] == est.status[i]
        np.testing.assert_array_equal(np.array([float(x) for x in row[9:]]), est.std[i])


def test_write_estimate_stdout_without_std(capsys):
    write_estimate(_estimate(with_std=False), "-")
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == ",".join(["t", *JOINT_NAMES, "status"])
    assert lines[3].split(",")[8] == "missing"


def test_write_estimate_std_requires_method_with_std(tmp_path):
    with pytest.raises(InputError, match="'test'"):
        write_estimate(_estimate(with_std=False), tmp_path / "e.csv", with_std=True)


# -------------------------------------------------------------------- setup
def _toml(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_setup_relative_urdf_and_placements(tmp_path, monkeypatch):
    v = hand_offset(tmp_path / "sub")
    setup = _toml(
        tmp_path / "sub" / "setup.toml",
        f"""
[model]
urdf = "{v.path.name}"
hand_frame = "hand"
gravity = [0.0, 0.0, -9.81]

[[accelerometer]]
name = "s_near"
parent = "upper_arm"
xyz = [0.01, 0.0, -0.1]
rpy = [1.5707963267948966, 0.0, 0.0]

[[accelerometer]]
frame = "acc_b"
""",
    )
    monkeypatch.chdir(tmp_path)  # the URDF path is relative to the TOML, not the cwd
    s = load_setup(Path("sub") / "setup.toml")
    assert s.urdf == v.path.resolve()
    arm = s.build_model()
    ref = ArmModel.from_urdf(v.path)
    q = ref.random_configurations(1, np.random.default_rng(4))[0]
    np.testing.assert_allclose(arm.hand_pose(q).homogeneous, ref.hand_pose(q).homogeneous, atol=0)
    a, b = arm.accelerometers
    assert (a.name, b.name) == ("s_near", "acc_b")
    # upper_arm link origin is the shoulder and its -z the arm at q=0: 0.1 m down, 1 cm off.
    assert abs(a.distance - 0.1) < 1e-12
    assert abs(np.linalg.norm(a.offset) - 0.01) < 1e-12
    assert abs(b.distance - ref.accelerometers[1].distance) < 1e-15
    assert ArmModel.from_setup(setup).accelerometers[0].name == "s_near"


def test_setup_shipped_arm_and_default_frames(tmp_path):
    s = load_setup(_toml(tmp_path / "s.toml", "[model]\n"))
    assert s.urdf is None and s.accelerometers is None
    arm = s.build_model()
    d = ArmModel.default()
    q = d.random_configurations(1, np.random.default_rng(1))[0]
    np.testing.assert_array_equal(arm.hand_pose(q).homogeneous, d.hand_pose(q).homogeneous)
    assert [x.name for x in arm.accelerometers] == ["acc_a", "acc_b"]
    # The shipped arm with its own settings changed.
    arm2 = load_setup(_toml(tmp_path / "t.toml", '[model]\nhand_frame = "hand_link"\ngravity = [0, 0, -9.8]\n')).build_model()
    assert arm2.hand_frame == "hand_link" and arm2.gravity.tolist() == [0.0, 0.0, -9.8]


def test_setup_y_up_and_joint_selection(tmp_path):
    v = y_up(tmp_path)
    arm = load_setup(_toml(tmp_path / "y.toml", f'[model]\nurdf = "{v.path}"\ngravity = [0.0, -9.81, 0.0]\n')).build_model()
    np.testing.assert_array_equal(arm.up, [0.0, 1.0, 0.0])
    w = whole_body(tmp_path, "left")
    joints = ", ".join(f'"{j}"' for j in w.kwargs["joints"])
    text = f"""[model]
urdf = "{w.path.name}"
joints = [{joints}]
hand_frame = "left_hand"
[[accelerometer]]
frame = "left_acc_a"
[[accelerometer]]
frame = "left_acc_b"
"""
    arm = load_setup(_toml(tmp_path / "w.toml", text)).build_model()
    assert arm.joint_names == tuple(w.kwargs["joints"]) and arm.shoulder_position[1] > 0


def _setup_error(tmp_path: Path, text: str, key: str | None, *fragments: str) -> SetupError:
    path = _toml(tmp_path / "bad.toml", text)
    with pytest.raises(SetupError) as info:
        load_setup(path)
    err = info.value
    assert err.key == key and err.path == str(path)
    assert str(path) in str(err)
    if key:
        assert repr(key) in str(err)
    for f in fragments:
        assert f in str(err), str(err)
    return err


def test_setup_errors(tmp_path):
    _setup_error(tmp_path, '[model]\nurdf = "a.urdf\n', None, "invalid TOML", "line 2")
    _setup_error(tmp_path, "[modle]\n", "modle", "unknown", "'model'", "'accelerometer'")
    _setup_error(tmp_path, '[model]\nurfd = "x"\n', "model.urfd", "'urdf'", "'hand_frame'", "'gravity'", "'joints'")
    _setup_error(tmp_path, '[model]\nurdf = "missing.urdf"\n', "model.urdf", "does not exist", str(tmp_path / "missing.urdf"))
    _setup_error(tmp_path, "[model]\nurdf = 3\n", "model.urdf", "string", "int")
    _setup_error(tmp_path, "[model]\ngravity = [0, -9.81]\n", "model.gravity", "3 numbers")
    _setup_error(tmp_path, '[model]\ngravity = "down"\n', "model.gravity", "3 numbers")
    _setup_error(tmp_path, "[model]\ngravity = [0, 0, 0]\n", "model.gravity", "zero")
    _setup_error(tmp_path, '[model]\njoints = "shoulder"\n', "model.joints", "7 arm joint names")
    _setup_error(tmp_path, "[model]\nhand_frame = true\n", "model.hand_frame", "bool")
    _setup_error(tmp_path, "model = 1\n", "model", "table")
    one = '[[accelerometer]]\nframe = "acc_a"\n'
    _setup_error(tmp_path, one, "accelerometer", "found 1", "exactly two")
    _setup_error(tmp_path, one * 3, "accelerometer", "found 3", "exactly two")
    _setup_error(
        tmp_path, '[[accelerometer]]\nframe = "acc_a"\nparent = "upper_arm"\n' + one, "accelerometer[1].frame", "not both"
    )
    _setup_error(tmp_path, one + '[[accelerometer]]\nname = "s"\n', "accelerometer[2].parent", "missing")
    _setup_error(
        tmp_path, one + '[[accelerometer]]\nname = "s"\nparent = "upper_arm"\nxyz = [0, "a", 0]\n', "accelerometer[2].xyz", "[m]"
    )
    _setup_error(
        tmp_path, one + '[[accelerometer]]\nname = "s"\nparent = "upper_arm"\nposition = [0, 0, 0]\n',
        "accelerometer[2].position", "unknown", "'xyz'", "'rpy'"
    )
    with pytest.raises(SetupError, match="does not exist"):
        load_setup(tmp_path / "none.toml")


def test_setup_unknown_link_or_frame_lists_valid(tmp_path):
    text = '[[accelerometer]]\nname = "s"\nparent = "humerus"\n[[accelerometer]]\nframe = "acc_b"\n'
    with pytest.raises(FrameNotFound) as info:
        load_setup(_toml(tmp_path / "a.toml", text)).build_model()
    assert "'humerus'" in str(info.value) and "'upper_arm'" in str(info.value)
    text = '[[accelerometer]]\nframe = "acc_z"\n[[accelerometer]]\nframe = "acc_b"\n'
    with pytest.raises(FrameNotFound) as info:
        load_setup(_toml(tmp_path / "b.toml", text)).build_model()
    assert "'acc_z'" in str(info.value) and "'acc_a'" in str(info.value)
    assert "acc_a" in info.value.valid
