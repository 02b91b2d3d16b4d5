"""Seeded random corruptions of every reader: CSV, NPZ, TOML (setup, marker map), URDF, C3D.

Each corrupted file must be read correctly or refused with an ArmikError
whose message is one line naming the file — never another exception, a
crash, a hang or C++ output on the terminal. 240 cases in all, a few
seconds (the C3D parser runs in a guarded child process).
"""

from __future__ import annotations

import io
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from armik_pin import ArmikError, ArmModel, simulate_session
from armik_pin.mocap.c3d import read_c3d
from armik_pin.exceptions import MissingSamplesWarning
from armik_pin.io import read_csv, read_npz, write_csv, write_npz
from armik_pin.mocap.markers import load_marker_map, shipped_marker_map
from armik_pin.model.setup import load_setup

REPO = Path(__file__).resolve().parents[1]

SETUP_TEXT = """\
[model]
urdf = "arm.urdf"
joints = ["shoulder_flexion", "shoulder_abduction", "shoulder_rotation",
          "elbow_flexion", "forearm_pronation", "wrist_flexion", "wrist_deviation"]
hand_frame = "hand"
gravity = [0.0, 0.0, -9.81]

[[accelerometer]]
name = "acc_front"
parent = "upper_arm"
xyz = [0.0, 0.0, -0.08]
rpy = [1.5707963267948966, 0.0, 0.0]

[[accelerometer]]
frame = "acc_b"
"""


def _corrupt(data: bytes, rng: np.random.Generator, text: bool) -> bytes:
    """One random corruption: flipped bytes, a deleted, duplicated or truncated span, inserted junk."""
    b = bytearray(data)
    n = len(b)
    kind = int(rng.integers(6))
    if kind == 0:
        for _ in range(int(rng.integers(1, 8))):
            i = int(rng.integers(n))
            b[i] = int(rng.integers(256))
    elif kind == 1:
        i = int(rng.integers(n))
        del b[i : i + int(rng.integers(1, 64))]
    elif kind == 2:
        i = int(rng.integers(n))
        j = min(n, i + int(rng.integers(1, 200)))
        b[i:i] = b[i:j]
    elif kind == 3:
        b = b[: int(rng.integers(n))]
    elif kind == 4:
        i = int(rng.integers(n))
        pool = b',;"\'\t\n[]{}=#_<>/\\\x00\xff\xfe.eE-+' if text else bytes(range(256))
        junk = bytes(pool[int(k)] for k in rng.integers(len(pool), size=int(rng.integers(1, 12))))
        b[i:i] = junk
    else:
        # Swap two spans (moves lines, tags or blocks around).
        i, j = sorted(int(x) for x in rng.integers(n, size=2))
        w = int(rng.integers(1, 40))
        if j - i > w:
            b[i : i + w], b[j : j + w] = b[j : j + w], b[i : i + w]
    return bytes(b)


def _check_outcome(read, path: Path, capfd) -> str:
    """Run one reader; returns "ok" or "refused" and checks the refusal."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", MissingSamplesWarning)
        try:
            read(path)
            outcome = "ok"
        except ArmikError as exc:
            message = str(exc)
            assert "\n" not in message, f"multi-line message for {path.name}: {message!r}"
            assert path.name in message, f"message does not name {path.name}: {message!r}"
            outcome = "refused"
    out, err = capfd.readouterr()
    assert out == "" and err == "", f"{path.name}: a reader printed {out + err!r}"
    return outcome


@pytest.fixture(scope="module")
def clean_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("clean")
    arm = ArmModel.default()
    rec = simulate_session(arm, task="reach_forward", duration=0.3, rate=50.0, seed=1)
    write_csv(rec, folder / "rec.csv")
    write_npz(rec, folder / "rec.npz")
    return {
        "csv": (folder / "rec.csv").read_bytes(),
        "npz": (folder / "rec.npz").read_bytes(),
        "urdf": (REPO / "urdf" / "human_arm.urdf").read_bytes(),
        "setup": SETUP_TEXT.encode(),
        "map": shipped_marker_map("pyomeca_right_arm").read_bytes(),
    }


def _npz_corrupt(data: bytes, rng: np.random.Generator) -> bytes:
    """Half the cases corrupt the zip bytes, half rewrite a well-formed archive with bad arrays."""
    if rng.random() < 0.5:
        return _corrupt(data, rng, text=False)
    with np.load(io.BytesIO(data)) as npz:
        arrays = {k: npz[k] for k in npz.files}
    keys = sorted(arrays)
    k = keys[int(rng.integers(len(keys)))]
    kind = int(rng.integers(7))
    if kind == 0:
        del arrays[k]
    elif kind == 1:
        arrays[k] = arrays[k][: int(rng.integers(len(arrays[k])))]
    elif kind == 2:
        arrays[k] = arrays[k].reshape(1, -1)
    elif kind == 3:
        arrays[k] = arrays[k].astype(str)
    elif kind == 4:
        a = arrays[k].copy()
        a[int(rng.integers(a.size))] = [np.nan, np.inf, -np.inf, 1e308, 0.0][int(rng.integers(5))]
        arrays[k] = a
    elif kind == 5:
        arrays["extra_" + k] = arrays[k]
    else:
        arrays[k] = arrays[k].astype(np.complex128)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, a in arrays.items():
            member = io.BytesIO()
            np.save(member, a)
            zf.writestr(name + ".npy", member.getvalue())
    return buf.getvalue()


@pytest.mark.parametrize(
    ("kind", "cases"), [("csv", 60), ("npz", 40), ("setup", 30), ("map", 30), ("urdf", 40)]
)
def test_text_and_npz_readers_survive_corruption(kind, cases, clean_files, tmp_path, capfd):
    rng = np.random.default_rng({"csv": 11, "npz": 12, "setup": 13, "map": 14, "urdf": 15}[kind])
    (tmp_path / "arm.urdf").write_bytes(clean_files["urdf"])
    readers = {
        "csv": read_csv,
        "npz": read_npz,
        "setup": lambda p: load_setup(p).build_model(),
        "map": load_marker_map,
        "urdf": ArmModel.from_urdf,
    }
    suffix = {"csv": ".csv", "npz": ".npz", "setup": ".toml", "map": ".toml", "urdf": ".urdf"}[kind]
    outcomes = []
    for k in range(cases):
        data = clean_files[kind]
        bad = _npz_corrupt(data, rng) if kind == "npz" else _corrupt(data, rng, text=True)
        path = tmp_path / f"case{k:03d}{suffix}"
        path.write_bytes(bad)
        outcomes.append(_check_outcome(readers[kind], path, capfd))
    # The corruptions are real: most files are refused, and the clean file reads.
    assert outcomes.count("refused") >= cases // 3
    path = tmp_path / f"clean{suffix}"
    path.write_bytes(clean_files[kind])
    assert _check_outcome(readers[kind], path, capfd) == "ok"


def _small_c3d(path: Path) -> None:
    import ezc3d

    rng = np.random.default_rng(3)
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = [f"M{k}" for k in range(6)]
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, 6, 40))
    pts[:3] = rng.uniform(-500.0, 500.0, (3, 6, 40))
    c3d["data"]["points"] = pts
    c3d.write(str(path))


def test_c3d_reader_survives_corruption(tmp_path, capfd):
    clean = tmp_path / "clean.c3d"
    _small_c3d(clean)
    data = clean.read_bytes()
    assert _check_outcome(read_c3d, clean, capfd) == "ok"
    pblock = data[0]
    start, end = 512 * (pblock - 1), 512 * (pblock - 1) + 512 * data[512 * (pblock - 1) + 2]
    rng = np.random.default_rng(16)
    outcomes = []
    for k in range(60):
        b = bytearray(data)
        if k % 3 == 0:  # the parameter section (where ezc3d segfaults or spins)
            for _ in range(int(rng.integers(1, 40))):
                b[int(rng.integers(start, end))] = int(rng.integers(256))
        elif k % 3 == 1:  # the header
            for _ in range(int(rng.integers(1, 4))):
                b[int(rng.integers(0, 512))] = int(rng.integers(256))
        else:
            b = bytearray(_corrupt(data, rng, text=False))
        path = tmp_path / f"case{k:03d}.c3d"
        path.write_bytes(bytes(b))
        outcomes.append(_check_outcome(lambda p: read_c3d(p, timeout=10.0), path, capfd))
    assert outcomes.count("refused") >= 20
