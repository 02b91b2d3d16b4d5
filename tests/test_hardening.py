"""Each bad input of issue 13 gives one clear error naming the place (readers, API arguments)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from armik_pin import (
    ArmModel,
    InputError,
    ModelError,
    Recording,
    RecordingError,
    SetupError,
    estimate,
    load_setup,
    simulate_session,
)
from armik_pin.mocap.c3d import check_c3d_structure, read_c3d, run_guarded
from armik_pin.io import read_csv, read_estimate, read_npz, write_csv
from armik_pin.mocap.markers import load_marker_map, shipped_marker_map

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def arm():
    return ArmModel.default()


@pytest.fixture(scope="module")
def rec(arm):
    return simulate_session(arm, task="reach_forward", duration=0.2, rate=50.0, seed=2)


@pytest.fixture
def csv_lines(rec, tmp_path):
    path = tmp_path / "ok.csv"
    write_csv(rec, path)
    return path.read_text().splitlines()


def _refused(path: Path, read, *fragments: str, row: int | None = None) -> str:
    with pytest.raises((RecordingError, SetupError, ModelError)) as info:
        read(path)
    text = str(info.value)
    assert "\n" not in text and str(path) in text, text
    if row is not None:
        assert f"row {row}" in text, text
    for f in fragments:
        assert f in text, text
    return text


# ------------------------------------------------------------------------ CSV
def test_csv_cell_longer_than_the_csv_limit_names_the_row(csv_lines, tmp_path):
    path = tmp_path / "long.csv"
    cells = csv_lines[2].split(",")
    cells[3] = '"' + "1" * 140_000 + '"'
    path.write_text("\n".join([csv_lines[0], csv_lines[1], ",".join(cells)]) + "\n")
    _refused(path, read_csv, "longer than 131072 characters", row=3)


def test_csv_unclosed_quote_names_the_row_where_it_opened(csv_lines, tmp_path):
    path = tmp_path / "quote.csv"
    path.write_text("\n".join([csv_lines[0], csv_lines[1], '"' + csv_lines[2], csv_lines[3]]) + "\n")
    _refused(path, read_csv, "quote", "never closed", row=3)


@pytest.mark.parametrize("cell", ["1_0", "٣", "0x10", "1,5"])
def test_csv_python_only_number_syntax_is_refused(csv_lines, tmp_path, cell):
    # float() reads '1_0' as 10 and Arabic-Indic digits: a recording must not.
    path = tmp_path / "num.csv"
    cells = csv_lines[1].split(",")
    cells[2] = f'"{cell}"' if "," in cell else cell
    path.write_text("\n".join([csv_lines[0], ",".join(cells)]) + "\n")
    text = _refused(path, read_csv, "not a number", row=2)
    assert "'hand_y'" in text


@pytest.mark.parametrize(("delim", "word"), [(";", "semicolons"), ("\t", "tabs")])
def test_csv_other_delimiter_is_detected(csv_lines, tmp_path, delim, word):
    path = tmp_path / "excel.csv"
    path.write_text("\n".join(line.replace(",", delim) for line in csv_lines[:4]) + "\n")
    text = _refused(path, read_csv, word, "not commas", row=1)
    assert "unknown column" not in text


def test_estimate_csv_reader_shares_the_checks(arm, tmp_path):
    path = tmp_path / "est.csv"
    header = ["t", *arm.joint_names, "status"]
    path.write_text(";".join(header) + "\n" + ";".join(["0.0"] * 8 + ["ok"]) + "\n")
    with pytest.raises(RecordingError, match="semicolons"):
        read_estimate(path, arm.joint_names)
    path.write_text(",".join(header) + "\n" + ",".join(["0.0", "1_0"] + ["0.0"] * 6 + ["ok"]) + "\n")
    with pytest.raises(RecordingError, match=r"row 2, column 'shoulder_flexion'.*not a number"):
        read_estimate(path, arm.joint_names)


def test_csv_not_utf8_gives_the_byte_offset(csv_lines, tmp_path):
    path = tmp_path / "latin.csv"
    data = ("\n".join(csv_lines[:3]) + "\n").encode()
    at = len(csv_lines[0]) + 1 + 5
    path.write_bytes(data[:at] + b"\xe9" + data[at:])
    _refused(path, read_csv, f"byte 0xe9 at byte offset {at}", row=2)


# ------------------------------------------------------------------------ NPZ
def test_npy_named_npz_is_explained(tmp_path):
    path = tmp_path / "one.npz"
    with path.open("wb") as fh:
        np.save(fh, np.zeros((5, 14)))
    _refused(path, read_npz, "single NumPy array (.npy), not an NPZ archive")


def test_npz_text_file_is_refused(tmp_path):
    path = tmp_path / "text.npz"
    path.write_text("t,hand_x\n")
    _refused(path, read_npz, "not an NPZ file")


# --------------------------------------------------------------- text files
def test_urdf_not_utf8_names_file_and_byte_offset(tmp_path):
    data = (REPO / "urdf" / "human_arm.urdf").read_bytes()
    at = data.index(b"<link")
    path = tmp_path / "latin.urdf"
    path.write_bytes(data[:at] + b"\xff" + data[at:])
    line = data.count(b"\n", 0, at) + 1
    _refused(path, ArmModel.from_urdf, f"byte 0xff at byte offset {at} (line {line}", "not UTF-8")


def test_marker_map_not_utf8_names_file_and_byte_offset(tmp_path):
    data = shipped_marker_map("pyomeca_right_arm").read_bytes()
    at = data.index(b"[thorax]")
    path = tmp_path / "map.toml"
    path.write_bytes(data[:at] + b"\x96" + data[at:])
    _refused(path, load_marker_map, f"byte 0x96 at byte offset {at}")


def test_urdf_parse_error_keeps_urdfdoms_reason_and_prints_nothing(tmp_path, capfd):
    text = (REPO / "urdf" / "human_arm.urdf").read_text()
    path = tmp_path / "dup.urdf"
    path.write_text(text.replace("</robot>", '<link name="upper_arm"/></robot>'))
    _refused(path, ArmModel.from_urdf, "link 'upper_arm' is not unique")
    path.write_text(text.replace('<limit ', "<limitx ", 1))
    _refused(path, ArmModel.from_urdf, "does not specify limits")
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_toml_unclosed_array_names_the_line_where_it_opened(tmp_path):
    path = tmp_path / "setup.toml"
    path.write_text('# subject 3\n[model]\nhand_frame = "hand"\ngravity = [0.0, 0.0,\n  -9.81\n')
    _refused(path, load_setup, "Unclosed array", "opened at line 4, column 11")
    path.write_text('[model]\njoints = ["a", "b", # a comment with ] in it\n"c"\n\n[[accelerometer]]\nframe = "x"\n')
    _refused(path, load_setup, "opened at line 2, column 10")
    path.write_text('[model]\nhand_frame = "[hand"\ngravity = {x = 1\n')
    _refused(path, load_setup, "inline table opened at line 3, column 11")


def test_setup_model_error_names_the_setup_file(tmp_path):
    (tmp_path / "arm.urdf").write_text((REPO / "urdf" / "human_arm.urdf").read_text())
    path = tmp_path / "s.toml"
    path.write_text('[model]\nurdf = "arm.urdf"\nhand_frame = "palm"\n')
    with pytest.raises(ModelError, match=r"frame 'palm'.*setup .*s\.toml"):
        load_setup(path).build_model()


# ------------------------------------------------------------------------ C3D
def _small_c3d(path: Path, frames: int = 20) -> bytes:
    import ezc3d

    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ["A", "B", "C"]
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, 3, frames))
    pts[:3] = np.arange(9 * frames, dtype=float).reshape(3, 3, frames) + 1.0
    c3d["data"]["points"] = pts
    c3d.write(str(path))
    return path.read_bytes()


def _entry_offsets(data: bytes):
    """(position, name, offset-field position) of each parameter-section entry."""
    start = 512 * (data[0] - 1) + 4
    pos, out = start, []
    while True:
        nchar = data[pos] - 256 if data[pos] > 127 else data[pos]
        if nchar == 0:
            return out
        name = data[pos + 2 : pos + 2 + abs(nchar)]
        at = pos + 2 + abs(nchar)
        off = int.from_bytes(data[at : at + 2], "little", signed=True)
        out.append((pos, name, at))
        if off == 0:
            return out
        pos = at + off


def test_c3d_parameter_offset_pointing_backwards_is_refused_before_ezc3d(tmp_path):
    path = tmp_path / "loop.c3d"
    data = bytearray(_small_c3d(path))
    entries = _entry_offsets(bytes(data))
    _, name, at = entries[3]
    data[at : at + 2] = (-6).to_bytes(2, "little", signed=True)  # back onto itself: a parser loop
    path.write_bytes(bytes(data))
    _refused(path, read_c3d, "corrupted C3D file", name.decode().upper(), f"(byte {at})")


def test_c3d_parameter_dimensions_past_the_section_are_refused(tmp_path):
    path = tmp_path / "dims.c3d"
    data = bytearray(_small_c3d(path))
    for pos, name, at in _entry_offsets(bytes(data)):
        if name.upper() == b"LABELS":
            ndims = data[at + 3]
            data[at + 4 : at + 4 + ndims] = bytes([255] * ndims)
    path.write_bytes(bytes(data))
    _refused(path, read_c3d, "parameter 'LABELS'", "runs past the end of the parameter section")


def test_c3d_header_and_point_count_checked(tmp_path):
    path = tmp_path / "hdr.c3d"
    clean = _small_c3d(path)
    layout = check_c3d_structure(path)
    assert (layout.points, layout.frames, layout.processor) == (3, 20, 84)
    data = bytearray(clean)
    data[2:4] = (7).to_bytes(2, "little")
    path.write_bytes(bytes(data))
    _refused(path, read_c3d, "POINT:USED is 3 but the header says 7 points")
    data = bytearray(clean)
    data[512 * (data[0] - 1) + 3] = 99
    path.write_bytes(bytes(data))
    _refused(path, read_c3d, "processor type 99")


def _segfault():
    import ctypes

    ctypes.string_at(0)


def _spin():
    while True:
        pass


def _fail():
    raise RuntimeError("bad parameter block")


def test_guarded_parse_turns_a_crash_a_hang_and_an_error_into_messages():
    t0 = time.perf_counter()
    with pytest.raises(RecordingError, match=r"x\.c3d: ezc3d crashed \(SIGSEGV\)"):
        run_guarded(_segfault, (), 10.0, "ezc3d", "x.c3d")
    with pytest.raises(RecordingError, match=r"x\.c3d: ezc3d did not finish parsing the file within 0.5 s"):
        run_guarded(_spin, (), 0.5, "ezc3d", "x.c3d")
    with pytest.raises(RecordingError, match=r"cannot parse the file: RuntimeError: bad parameter block"):
        run_guarded(_fail, (), 10.0, "ezc3d", "x.c3d")
    assert time.perf_counter() - t0 < 8.0
    # No child left behind.
    with pytest.raises(ChildProcessError):
        os.waitpid(-1, os.WNOHANG)


def test_guarded_parse_returns_arrays():
    out = run_guarded(lambda: {"a": np.arange(3.0)}, (), 10.0, "test", "x")
    np.testing.assert_array_equal(out["a"], [0.0, 1.0, 2.0])


# --------------------------------------------------------- Recording in code
def test_recording_checks_quaternions_once_for_every_method(arm, rec):
    from armik_pin import MissingSamplesWarning, available_methods

    quat = rec.hand_quaternion.copy()
    quat[4] = 0.0
    quat[6] = [0.0, 0.0, 2.0, 0.0]
    with pytest.warns(MissingSamplesWarning, match=r"2 of \d+ samples is not a unit quaternion \(sample 5, index 4: .*norm 0; samples \[5, 7\]\)"):
        bad = Recording(rec.t, rec.hand_position, quat, rec.acc_a, rec.acc_b)
    assert bad.missing[4] and bad.missing[6] and bad.missing.sum() == 2
    nan = quat.copy()
    nan[[4, 6]] = np.nan
    same = Recording(rec.t, rec.hand_position, nan, rec.acc_a, rec.acc_b)
    import warnings

    for method in ("analytic", "kalman", "ekf"):
        assert method in available_methods()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a, b = estimate(arm, bad, method=method), estimate(arm, same, method=method)
        assert a.status[4] == "missing" or method == "ekf"
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.status, b.status)


# -------------------------------------------------------------- API arguments
def test_preset_names_are_accepted_wherever_a_preset_is(arm, rec):
    from armik_pin.model.noise import ADXL202, OPTICAL_TRACKER, as_accelerometer_noise, as_pose_noise
    from armik_pin.solvers.filters.kalman import KalmanEstimator
    from armik_pin.solvers.filters.noise_model import SensorNoise

    assert as_accelerometer_noise("adxl202") is ADXL202 and as_pose_noise("optical") is OPTICAL_TRACKER
    assert SensorNoise.from_models("adxl202", "optical") == SensorNoise.from_models(ADXL202, OPTICAL_TRACKER)
    by_name = estimate(arm, rec, method="kalman", accel_noise="adxl202", pose_noise="optical")
    by_object = estimate(arm, rec, method="kalman", accel_noise=ADXL202, pose_noise=OPTICAL_TRACKER)
    np.testing.assert_array_equal(by_name.q, by_object.q)
    a = simulate_session(arm, duration=0.2, accel_noise="adxl202", pose_noise="optical", seed=4)
    b = simulate_session(arm, duration=0.2, accel_noise=ADXL202, pose_noise=OPTICAL_TRACKER, seed=4)
    np.testing.assert_array_equal(a.acc_a, b.acc_a)
    KalmanEstimator(arm, accel_noise="none", pose_noise="encoders")
    with pytest.raises(InputError, match=r"accel_noise='adxl999' is not a preset; valid names are \['adxl202'"):
        estimate(arm, rec, method="kalman", accel_noise="adxl999")
    with pytest.raises(InputError, match=r"pose_noise must .*PoseNoise.*got 3"):
        estimate(arm, rec, method="refined", pose_noise=3)


def test_rate_that_is_not_a_number_is_refused(arm):
    from armik_pin.solvers.filters.ekf import EKFEstimator
    from armik_pin.solvers.filters.kalman import KalmanEstimator

    for cls in (KalmanEstimator, EKFEstimator):
        with pytest.raises(InputError, match=r"rate must be a positive sampling rate \[Hz\].*'fast'"):
            cls(arm, rate="fast")
    with pytest.raises(InputError, match="rate must be a number"):
        simulate_session(arm, rate="fast")


@pytest.mark.parametrize(
    ("spec", "fragment"),
    [
        ([{"bad": 1}, "acc_b"], r"accelerometer A: unknown field\(s\) \['bad'\]; valid fields are \['name', 'parent'"),
        ([3, "acc_b"], "accelerometer A must be a frame name.*got int 3"),
        (["acc_a", {"name": "x"}], r"accelerometer B: missing field\(s\) \['parent'\]"),
        (["acc_a", {"name": "x", "parent": "upper_arm", "xyz": [0, 0]}], r"accelerometer B: xyz must be 3 finite numbers \[m\]"),
        ("acc_a", "must be a list of two items"),
    ],
)
def test_accelerometer_spec_is_validated(spec, fragment):
    with pytest.raises(ModelError, match=fragment):
        ArmModel.default(accelerometers=spec)


def test_api_calls_with_wrong_types_raise_our_errors(arm, rec):
    from armik_pin import ArmikError, ArmParameters, read_recording

    bad_calls = [
        lambda: estimate(None, rec),
        lambda: estimate(arm, "rec.csv"),
        lambda: estimate(arm, rec, method=3),
        lambda: estimate(arm, rec, initial="abc"),
        lambda: estimate(arm, rec, method="refined", max_iter="x"),
        lambda: estimate(arm, rec, method="refined_window", window=2.5),
        lambda: estimate(arm, rec, method="smoother", initial_std="x"),
        lambda: estimate(arm, rec, method="kalman", movement_amplitude="x"),
        lambda: simulate_session(arm, seed="x"),
        lambda: Recording("abc", rec.hand_position, rec.hand_quaternion, rec.acc_a, rec.acc_b),
        lambda: Recording(rec.t, object(), rec.hand_quaternion, rec.acc_a, rec.acc_b),
        lambda: Recording(rec.t, rec.hand_position, rec.hand_quaternion, rec.acc_a, rec.acc_b, reference=5),
        lambda: Recording(rec.t, rec.hand_position, rec.hand_quaternion, rec.acc_a, rec.acc_b, reference={"a": "x"}),
        lambda: ArmModel.from_urdf(None),
        lambda: ArmModel.from_urdf(REPO / "urdf"),
        lambda: ArmModel.from_urdf(REPO / "urdf" / "human_arm.urdf", gravity="down"),
        lambda: arm.hand_pose("x"),
        lambda: read_recording(None),
        lambda: load_setup(None),
        lambda: ArmParameters.from_height("tall"),
    ]
    for k, call in enumerate(bad_calls):
        with pytest.raises(ArmikError):
            call()
