"""``armik-pin demo``: every file is written and the printed RMS table is the
one recomputed from the written recording and estimates."""

from __future__ import annotations

import numpy as np
import pytest

from armik_pin import ArmModel
from armik_pin.cli import main
from armik_pin.estimate import available_methods
from armik_pin.io import read_estimate
from armik_pin.io import read_recording
from armik_pin.metrics import error_report
from armik_pin.report import DEMO_DURATION, DEMO_RATE, rms_table
from armik_pin.viz.scene import ESTIMATE_PATH, REFERENCE_PATH


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "armik-pin-demo"
    import contextlib
    import io

    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main(["demo", "--out", str(out)])
    return status, out, stdout.getvalue(), stderr.getvalue()


def test_demo_writes_every_file(demo):
    status, out, stdout, _ = demo
    assert status == 0
    methods = available_methods()
    assert methods, "no estimation method registered"
    expected = ["recording.csv", "rms.md", "angles.png", "errors.png", "rms.png", "summary.png", "viewer.html"]
    expected += [f"estimate_{m}.csv" for m in methods]
    for name in expected:
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, name
        assert str(path) in stdout, f"{name} not listed in the output"
    # nothing else: the demo lists only methods that exist
    assert sorted(p.name for p in out.iterdir()) == sorted(expected)
    for name in ("angles.png", "errors.png", "rms.png", "summary.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (out / "viewer.html").read_text()
    assert "MeshCat.Viewer" in html and "<script src=" not in html


def test_demo_session_and_table_are_recomputable(demo):
    status, out, stdout, _ = demo
    arm = ArmModel.default()
    rec = read_recording(out / "recording.csv")
    # samples k / rate for k = 0 .. duration * rate
    np.testing.assert_allclose(rec.t, np.arange(round(DEMO_DURATION * DEMO_RATE) + 1) / DEMO_RATE, rtol=0, atol=1e-12)
    q_ref = rec.reference_array(arm.joint_names)
    assert q_ref is not None
    reports = {}
    for m in available_methods():
        est = read_estimate(out / f"estimate_{m}.csv", arm.joint_names)
        np.testing.assert_array_equal(est.t, rec.t)
        reports[m] = error_report(est.q, q_ref, arm)
    table = rms_table(reports)
    # Every row of the recomputed table (without the timing column) is in rms.md and on stdout.
    md = (out / "rms.md").read_text()
    for row in table.strip().splitlines()[2:]:
        cells = row.rstrip(" |")
        assert cells in md
        assert cells in stdout
    header = table.splitlines()[0].rstrip(" |")
    assert header in md
    # Each method's mean error in the table is the mean over joints of its row.
    for m, rep in reports.items():
        assert rep.mean_rms_deg == pytest.approx(np.mean(rep.rms_deg), rel=1e-12)
        assert np.all(np.isfinite(rep.rms_deg))


def test_demo_shows_progress_and_viewer(demo):
    _, out, stdout, stderr = demo
    lines = [ln for ln in stderr.splitlines() if ln.startswith("[")]
    n_steps = len(available_methods()) + 3  # simulate, each method, plot, viewer
    assert len(lines) == n_steps + 1 and lines[-1].split()[1] == f"{n_steps}/{n_steps}"
    assert "done" in lines[-1]
    html = (out / "viewer.html").read_text()
    # The scene tree (path names are in the packed commands, base64) holds both arms:
    import base64
    import re

    import umsgpack

    paths = set()
    for blob in re.findall(r'base64,([A-Za-z0-9+/=]+)"', html):
        cmd = umsgpack.unpackb(base64.b64decode(blob))
        if cmd["type"] == "set_object":
            paths.add(cmd["path"])
    visual = ArmModel.default().build_visual_model().geometryObjects
    n_visuals = sum(o.parentJoint != 0 for o in visual)  # each arm: what the arm joints carry
    assert sum(p.startswith(f"/meshcat/{REFERENCE_PATH}/visuals/") for p in paths) == n_visuals
    assert sum(p.startswith(f"/meshcat/{ESTIMATE_PATH}/visuals/") for p in paths) == n_visuals
    # the body (thorax and head, fixed to the base) once, and the overlay's data
    assert sum(p.startswith("/meshcat/armik/body/visuals/") for p in paths) == len(visual) - n_visuals == 2
    assert "/meshcat/armik/overlay" in paths
    assert "viewer.html" in stdout
