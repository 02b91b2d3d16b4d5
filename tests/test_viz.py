"""Viewer scene, static export, plots, loopback server and live view (no browser).

Expected values are derived from the model (Pinocchio forward kinematics,
geometry placements) and from the recording itself, never pasted from a run.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from armik_pin import ArmModel
from armik_pin.cli import main
from armik_pin.estimate import available_methods, estimate
from armik_pin.exceptions import InputError
from armik_pin.io import read_recording, write_estimate, write_recording
from armik_pin.metrics import angle_error, error_report
from armik_pin.model.arm import angle_wrap
from armik_pin.sim.simulate import simulate_session
from armik_pin.viz import plots
from armik_pin.viz.live import LiveView
from armik_pin.viz.scene import ESTIMATE_PATH, REFERENCE_PATH, build_scene, scene_frames
from armik_pin.viz.server import ViewerServer, check_loopback
from armik_pin.viz.static import StaticWindow, static_visualizer, write_static_html

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def arm():
    return ArmModel.default()


@pytest.fixture(scope="module")
def rec(arm):
    return simulate_session(arm, task="reach_forward", duration=2.0, rate=100.0, seed=3)


@pytest.fixture(scope="module")
def rec_csv(rec, tmp_path_factory):
    path = tmp_path_factory.mktemp("viz") / "rec.csv"
    write_recording(rec, path)
    return path


def _methods():
    methods = available_methods()
    if not methods:
        pytest.fail("no estimation method is registered in armik_pin.estimate.METHODS")
    return methods[:3]


# ---------------------------------------------------------------- frames
def test_scene_frames_keep_the_real_time_base():
    t = np.arange(0, 1001) / 100.0  # 100 Hz, 10 s
    f = scene_frames(t, max_fps=30.0)
    # stride: smallest integer with 100/stride <= 30 -> 4, 25 keyframes per second
    assert f.fps == pytest.approx(25.0, rel=1e-12)
    assert np.all(np.diff(f.indices) <= 4) and f.indices[-1] == 1000
    np.testing.assert_allclose(f.times / f.fps, t[f.indices] - t[0], atol=1e-12)
    # irregular sampling: key times still follow the recording's clock
    rng = np.random.default_rng(0)
    t2 = np.cumsum(rng.uniform(0.008, 0.012, size=500))
    f2 = scene_frames(t2, max_fps=50.0)
    np.testing.assert_allclose(f2.times / f2.fps, t2[f2.indices] - t2[0], atol=1e-12)
    with pytest.raises(InputError):
        scene_frames(t, max_fps=0.0)


# ---------------------------------------------------------------- scene
def _scene_tree(window: StaticWindow, path: str):
    node = window.tree
    for part in ("meshcat/" + path).split("/"):
        if part not in node:
            return None
        node = node[part]
    return node


def _objects_under(node) -> int:
    from meshcat.servers.tree import walk

    return sum(1 for n in walk(node) if n.object is not None)


def _matrix(packed: bytes) -> np.ndarray:
    return np.asarray(umsgpack.unpackb(packed)["matrix"], dtype=float).reshape(4, 4).T


def test_scene_holds_both_arms_and_animates_at_recording_time(arm, rec):
    est = estimate(arm, rec, method=_methods()[0])
    vis = static_visualizer()
    info = build_scene(vis, arm, rec, est)
    window = vis.window
    visual = arm.build_visual_model()
    # each arm: the URDF visuals the seven joints carry; the body: those fixed to the base, once
    limb = [o for o in visual.geometryObjects if o.parentJoint != 0]
    body = [o for o in visual.geometryObjects if o.parentJoint == 0]
    n_visuals = len(limb)
    assert 0 < n_visuals < len(visual.geometryObjects) and len(body) == 2  # shipped: thorax, head
    assert info.has_reference and info.n_arm_objects == n_visuals and info.n_body_objects == len(body)
    assert _objects_under(_scene_tree(window, REFERENCE_PATH)) == n_visuals
    assert _objects_under(_scene_tree(window, ESTIMATE_PATH)) == n_visuals
    assert _objects_under(_scene_tree(window, info.paths["body"])) == len(body) and not info.generic_trunk
    for key in ("hand", "shoulder_wrist", "swivel_circle", "elbow_candidate_0", "elbow_candidate_1"):
        assert _objects_under(_scene_tree(window, info.paths[key])) >= 1, key
    for acc in arm.accelerometers:
        assert _objects_under(_scene_tree(window, info.paths[acc.name])) == 3  # box, shaft, head

    # Static pose = first sample: each estimate visual sits where Pinocchio puts it.
    gdata = visual.createData()
    pin.forwardKinematics(arm.model, arm.data, est.q[0])
    pin.updateGeometryPlacements(arm.model, arm.data, visual, gdata)
    for k, obj in enumerate(visual.geometryObjects):
        root = ESTIMATE_PATH if obj.parentJoint != 0 else info.paths["body"]
        node = _scene_tree(window, f"{root}/visuals/{obj.name}")
        np.testing.assert_allclose(_matrix(node.transform), gdata.oMg[k].homogeneous, atol=1e-9)
    # The measured hand frame is the recording's hand pose.
    hand = _matrix(_scene_tree(window, info.paths["hand"]).transform)
    np.testing.assert_allclose(hand[:3, 3], rec.hand_position[0], atol=1e-12)
    np.testing.assert_allclose(hand[:3, :3], rec.hand_rotation()[0], atol=1e-9)

    # Animation: one clip per animated node, last key at the recording's duration.
    anim = umsgpack.unpackb(window.tree.animation)
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    ref_clip = clips[f"/meshcat/{REFERENCE_PATH}/visuals/{limb[1].name}"]
    # the body does not move: no clip
    assert not any(p.startswith(f"/meshcat/{info.paths['body']}") for p in clips)
    times = [k["time"] for k in ref_clip["tracks"][0]["keys"]]
    assert times[-1] / ref_clip["fps"] == pytest.approx(rec.t[-1] - rec.t[0], abs=1e-9)
    assert len(times) == len(info.frames.indices)


def test_scene_without_reference_shows_only_the_estimate(arm, rec):
    est = estimate(arm, rec, method=_methods()[0])
    no_ref = rec.slice(0, len(rec))
    no_ref.reference = {}
    vis = static_visualizer()
    info = build_scene(vis, arm, no_ref, est)
    assert not info.has_reference and "reference" not in info.paths
    assert _scene_tree(vis.window, REFERENCE_PATH) is None
    assert _objects_under(_scene_tree(vis.window, ESTIMATE_PATH)) == info.n_arm_objects


def test_scene_rejects_an_estimate_of_other_samples(arm, rec):
    est = estimate(arm, rec.slice(0, 50), method=_methods()[0])
    with pytest.raises(InputError, match="sample times"):
        build_scene(static_visualizer(), arm, rec, est)


def test_static_html_is_self_contained(arm, rec, tmp_path):
    est = estimate(arm, rec, method=_methods()[0])
    vis = static_visualizer()
    build_scene(vis, arm, rec, est)
    path = write_static_html(vis, tmp_path / "v.html")
    text = path.read_text()
    assert "MeshCat.Viewer" in text and "armik_ready" in text
    # No external resource: the viewer bundle is inline.
    assert "<script src=" not in text
    assert text.count("armik_commands.push(") == len(vis.window.commands())


def test_view_cli_writes_static_html(rec_csv, tmp_path, capsys):
    out = tmp_path / "view.html"
    assert main(["view", str(rec_csv), "--method", _methods()[0], "--html", str(out)]) == 0
    assert out.stat().st_size > 100_000  # holds the viewer bundle
    assert "reference and estimate" in capsys.readouterr().out


def test_view_cli_reads_an_estimate_csv(arm, rec, rec_csv, tmp_path):
    est = estimate(arm, rec, method=_methods()[0])
    est_csv = tmp_path / "est.csv"
    write_estimate(est, est_csv)
    from armik_pin.io import read_estimate

    back = read_estimate(est_csv, arm.joint_names)
    np.testing.assert_array_equal(back.q, est.q)
    np.testing.assert_array_equal(back.status, est.status)
    out = tmp_path / "view.html"
    assert main(["view", str(rec_csv), "--estimate", str(est_csv), "--html", str(out)]) == 0
    assert out.exists()


# ---------------------------------------------------------------- plots
def _capture_figure(monkeypatch):
    captured = {}
    original = plots.save_figure

    def save(fig, path, **kw):
        captured["fig"] = fig
        return original(fig, path, **kw)

    monkeypatch.setattr(plots, "save_figure", save)
    return captured


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_plot_command_panels_and_traces(arm, rec, rec_csv, tmp_path, monkeypatch):
    methods = _methods()
    captured = _capture_figure(monkeypatch)
    out = tmp_path / "fig.png"
    assert main(["plot", str(rec_csv), "--methods", ",".join(methods), "-o", str(out)]) == 0
    fig = captured["fig"]
    w, h = fig.get_size_inches() * plots.DPI
    # pixel size = inches x dpi, up to matplotlib's rounding of a fractional pixel
    assert np.abs(np.array(_png_size(out)) - np.array([w, h])).max() < 1.0
    axes = fig.axes
    assert len(axes) == 7 + 7 + 1
    rec_back = read_recording(rec_csv)
    q_ref = rec_back.reference_array(arm.joint_names)
    ests = {m: estimate(arm, rec_back, method=m) for m in methods}
    for j in range(7):
        angle_lines = {ln.get_label(): ln for ln in axes[j].get_lines()}
        assert set(angle_lines) == {"reference", *methods}
        np.testing.assert_allclose(angle_lines["reference"].get_ydata(), np.degrees(q_ref[:, j]))
        for m in methods:
            y = np.asarray(angle_lines[m].get_ydata(), dtype=float)
            assert y.size == len(rec) and np.isfinite(y).any()
            np.testing.assert_allclose(y, np.degrees(ests[m].q[:, j]))
            assert angle_lines[m].get_linestyle() == (":" if m == plots.UNFILTERED else "-")
        err_lines = {ln.get_label(): ln for ln in axes[7 + j].get_lines() if not ln.get_label().startswith("_")}
        for m in methods:
            expected = np.degrees(angle_error(ests[m].q[:, j], q_ref[:, j]))
            np.testing.assert_allclose(err_lines[m].get_ydata(), expected)
    # RMS bars: one group of (7 joints + mean) per method, heights from error_report.
    bars = axes[14].patches
    assert len(bars) == 8 * len(methods)
    for i, m in enumerate(methods):
        rep = error_report(ests[m].q, q_ref, arm)
        heights = [b.get_height() for b in bars[8 * i : 8 * (i + 1)]]
        np.testing.assert_allclose(heights, np.append(rep.rms_deg, rep.mean_rms_deg), rtol=1e-12)


def test_plot_without_reference_and_other_formats(arm, rec, tmp_path, monkeypatch):
    no_ref = rec.slice(0, len(rec))
    no_ref.reference = {}
    path = tmp_path / "noref.csv"
    write_recording(no_ref, path)
    captured = _capture_figure(monkeypatch)
    m = _methods()[0]
    for suffix, magic in ((".svg", b"<?xml"), (".pdf", b"%PDF")):
        out = tmp_path / f"fig{suffix}"
        assert main(["plot", str(path), "--methods", m, "-o", str(out)]) == 0
        assert out.read_bytes().startswith(magic)
        axes = captured["fig"].axes
        assert len(axes) == 7
        assert all(len(ax.get_lines()) == 1 and np.isfinite(ax.get_lines()[0].get_ydata()).any() for ax in axes)


def test_plot_command_rejects_bad_extension_and_method(rec_csv, tmp_path, capsys):
    assert main(["plot", str(rec_csv), "-o", str(tmp_path / "fig.jpg")]) == 2
    assert ".png" in capsys.readouterr().err
    assert main(["plot", str(rec_csv), "--methods", "nonsense", "-o", str(tmp_path / "f.png")]) == 2
    assert "nonsense" in capsys.readouterr().err


# ---------------------------------------------------------------- server
@pytest.mark.parametrize("host", ["0.0.0.0", "::", "192.168.1.20", "10.0.0.1", "example.com", "", "127.0.0.1.5"])
def test_server_refuses_non_loopback_hosts(host):
    with pytest.raises(InputError, match="loopback"):
        check_loopback(host)
    with pytest.raises(InputError, match="loopback"):
        ViewerServer(host=host)


@pytest.mark.parametrize(("host", "bound"), [("127.0.0.1", "127.0.0.1"), ("127.0.0.2", "127.0.0.2"), ("localhost", "127.0.0.1")])
def test_server_accepts_loopback_hosts(host, bound):
    assert check_loopback(host) == bound


def test_server_refuses_ipv6_loopback_with_the_reason():
    with pytest.raises(InputError, match="IPv6"):
        check_loopback("::1")


def test_server_process_and_cli_refuse_non_loopback(rec_csv, capsys):
    r = subprocess.run(
        [sys.executable, "-m", "armik_pin.viz.server", "--host", "0.0.0.0"], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and "loopback" in r.stderr
    assert main(["view", str(rec_csv), "--host", "0.0.0.0"]) == 2
    assert "loopback" in capsys.readouterr().err


def _listening_addresses(port: int) -> list[str]:
    """Local addresses of LISTEN sockets on ``port`` from /proc/net/tcp{,6}."""
    found = []
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(name):
            continue
        with open(name) as f:
            next(f)
            for line in f:
                fields = line.split()
                addr, state = fields[1], fields[3]
                hex_ip, hex_port = addr.split(":")
                if state == "0A" and int(hex_port, 16) == port:
                    found.append(hex_ip)
    return found


@pytest.mark.parametrize(("host", "address"), [("127.0.0.1", "127.0.0.1"), ("localhost", "127.0.0.1"), ("127.0.0.2", "127.0.0.2")])
def test_running_server_listens_on_loopback_only(host, address):
    if not os.path.exists("/proc/net/tcp"):
        pytest.skip("needs Linux /proc/net/tcp to list listening sockets")
    # /proc/net/tcp writes the IPv4 address as little-endian hex
    proc_hex = "".join(f"{int(b):02X}" for b in reversed(address.split(".")))
    with ViewerServer(host=host) as server:
        assert server.web_url.startswith(f"http://{address}:")
        web_port = int(server.web_url.split(":")[2].split("/")[0])
        zmq_port = int(server.zmq_url.rsplit(":", 1)[1])
        for port in (web_port, zmq_port):
            addrs = _listening_addresses(port)
            assert addrs, f"nothing listens on port {port}"
            assert set(addrs) == {proc_hex}, addrs
        # and the page is served there
        with socket.create_connection((address, web_port), timeout=10) as s:
            s.sendall(b"GET /static/ HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")
            assert b"MeshCat" in s.recv(65536) + s.recv(65536)
    assert not server.running


# ---------------------------------------------------------------- live view
class _SlowWindow(StaticWindow):
    """A static window that takes ``delay`` seconds per command (a slow link)."""

    def __init__(self, delay: float) -> None:
        super().__init__()
        self.delay = delay

    def send(self, command) -> None:
        time.sleep(self.delay)
        super().send(command)


def test_live_view_is_rate_limited_and_never_blocks(arm):
    import meshcat

    window = _SlowWindow(0.0)
    vis = meshcat.Visualizer(window=window)
    rate = 20.0
    view = LiveView(arm, vis=vis, max_rate=rate)
    window.delay = 0.005  # each frame: one command per visual -> ~45 ms per frame
    rng = np.random.default_rng(7)
    qs = arm.random_configurations(400, rng)
    t0 = time.monotonic()
    for q in qs:
        view.update(q)
        time.sleep(0.002)
    view.close()
    elapsed = time.monotonic() - t0
    assert view.updates == 400
    # Drawing at most max_rate frames per second (plus the first one) ...
    assert 2 <= view.frames_drawn <= elapsed * rate + 1
    # ... and the updates did not wait for the drawing: most were superseded before a frame was
    # sent (their latency is measured by benchmarks/bench_viz.py, not asserted here).
    assert view.frames_drawn < view.updates
    # The last configuration offered is the one shown.
    visual = view._estimate.visual_model
    gdata = visual.createData()
    pin.forwardKinematics(arm.model, arm.data, qs[-1])
    pin.updateGeometryPlacements(arm.model, arm.data, visual, gdata)
    for k, obj in enumerate(visual.geometryObjects):
        node = _scene_tree(window, f"{ESTIMATE_PATH}/visuals/{obj.name}")
        np.testing.assert_allclose(_matrix(node.transform), gdata.oMg[k].homogeneous, atol=1e-9)
    with pytest.raises(InputError, match="closed"):
        view.update(qs[0])


def test_live_view_draws_the_reference_when_given(arm):
    import meshcat

    window = StaticWindow()
    view = LiveView(arm, vis=meshcat.Visualizer(window=window), max_rate=100.0)
    q = np.zeros(7)
    q_ref = angle_wrap(np.full(7, 0.2))
    view.update(q, q_ref)
    view.close()
    limb = [o for o in arm.build_visual_model().geometryObjects if o.parentJoint != 0]
    assert _objects_under(_scene_tree(window, REFERENCE_PATH)) == len(limb)
    with LiveView(arm, vis=meshcat.Visualizer(window=StaticWindow())) as other:
        with pytest.raises(InputError, match="shape"):
            other.update(np.zeros(6))


def test_view_serves_the_scene_and_ctrl_c_exits_cleanly(rec_csv):
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-m", "armik_pin", "view", str(rec_csv), "--method", _methods()[0]],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONFAULTHANDLER="1"),  # SIGABRT dumps every thread's stack
        # Ctrl-C as in a terminal: a test run started in the background of a non-interactive
        # shell (as a CI runner may start it) ignores SIGINT, and so would the child (Python
        # keeps an inherited SIG_IGN): then it rightly never sees the Ctrl-C.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        lines = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if "Ctrl-C" in line:
                break
        text = "".join(lines)
        assert "press Ctrl-C" in text, text + proc.stderr.read()
        url = text.split("open ", 1)[1].split()[0]
        assert url.startswith("http://127.0.0.1:")
        port = int(url.split(":")[2].split("/")[0])
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.sendall(b"GET /static/ HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")
            assert b"HTTP/1.1 200" in s.recv(65536)
        proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            # Say where it hangs (a CI run once timed out here; it never did when run alone).
            proc.send_signal(signal.SIGABRT)
            out, err = proc.communicate(timeout=30)
            pytest.fail(f"armik-pin view did not exit within 30 s of SIGINT; stdout:\n{out}\nits threads:\n{err}")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "stopped" in out and "Traceback" not in err
    # the server process went with it
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=5).close()


def test_scene_with_missing_samples_skips_them_without_failing(arm, rec):
    gap = rec.slice(0, len(rec))
    gap.hand_position = gap.hand_position.copy()
    gap.hand_position[40:80] = np.nan
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = estimate(arm, gap, method="analytic")
    vis = static_visualizer()
    info = build_scene(vis, arm, gap, est)
    anim = umsgpack.unpackb(vis.window.tree.animation)
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    name = arm.build_visual_model().geometryObjects[-1].name
    keys = {
        root: len(clips[f"/meshcat/{root}/visuals/{name}"]["tracks"][0]["keys"]) for root in (REFERENCE_PATH, ESTIMATE_PATH)
    }
    shown = info.frames.indices
    assert keys[REFERENCE_PATH] == len(shown)
    assert keys[ESTIMATE_PATH] == int(np.all(np.isfinite(est.q[shown]), axis=1).sum())
    hand_keys = clips[f"/meshcat/{info.paths['hand']}"]["tracks"][0]["keys"]
    assert len(hand_keys) == int((~gap.missing[shown]).sum()) < len(shown)


def _scale_property(node) -> np.ndarray:
    values = [umsgpack.unpackb(p) for p in node.properties]
    return np.asarray([v["value"] for v in values if v["property"] == "scale"][-1], dtype=float)


def test_scene_measurements_and_swivel_geometry(arm, rec):
    """First-sample nodes against an independent computation from the recording and the model."""
    from armik_pin.viz.scene import FORCE_SCALE

    rec = rec.slice(len(rec) // 2, len(rec))  # mid-reach: elbow bent, the circle is not degenerate
    est = estimate(arm, rec, method=_methods()[0])
    vis = static_visualizer()
    info = build_scene(vis, arm, rec, est)
    window = vis.window
    q_ref = rec.reference_array(arm.joint_names)
    data = arm.forward(q_ref[0])
    for acc, f in zip(arm.accelerometers, (rec.acc_a[0], rec.acc_b[0])):
        box = _matrix(_scene_tree(window, info.paths[acc.name]).transform)
        np.testing.assert_allclose(box, data.oMf[acc.frame_id].homogeneous, atol=1e-12)
        arrow = _scene_tree(window, info.paths[acc.name] + "/force")
        # the arrow's +y axis (in the sensor frame) is the measured specific force
        np.testing.assert_allclose(_matrix(arrow.transform)[:3, 1], f / np.linalg.norm(f), atol=1e-9)
        np.testing.assert_allclose(_scale_property(arrow), [1.0, FORCE_SCALE * np.linalg.norm(f), 1.0], rtol=1e-12)
    # wrist centre from the measured hand pose and the model's wrist-in-hand offset
    wrist = rec.hand_position[0] + rec.hand_rotation()[0] @ arm.wrist_in_hand
    s = arm.shoulder_position
    line = _scene_tree(window, info.paths["shoulder_wrist"])
    m = _matrix(line.transform)
    np.testing.assert_allclose(m[:3, 3], s, atol=1e-12)
    np.testing.assert_allclose(m[:3, 1], (wrist - s) / np.linalg.norm(wrist - s), atol=1e-9)
    np.testing.assert_allclose(_scale_property(line)[1], np.linalg.norm(wrist - s), rtol=1e-9)
    # circle: centre on the shoulder-wrist line, normal along it, radius from both spheres
    circle = _scene_tree(window, info.paths["swivel_circle"])
    c = _matrix(circle.transform)
    radius = _scale_property(circle)[0]
    assert radius > 0.05, "pick a sample with a bent elbow"
    np.testing.assert_allclose(c[:3, 2], (wrist - s) / np.linalg.norm(wrist - s), atol=1e-9)
    for phi in np.linspace(0.0, 2.0 * np.pi, 7):
        e = c[:3, 3] + radius * (np.cos(phi) * c[:3, 0] + np.sin(phi) * c[:3, 1])
        assert np.linalg.norm(e - s) == pytest.approx(arm.upper_arm_length, abs=1e-9)
    # both candidates: elbow points at upper-arm length from the shoulder on that circle
    for i in range(2):
        e = _matrix(_scene_tree(window, info.paths[f"elbow_candidate_{i}"]).transform)[:3, 3]
        assert np.linalg.norm(e - s) == pytest.approx(arm.upper_arm_length, abs=1e-9)
        assert abs((e - c[:3, 3]) @ c[:3, 2]) < 1e-9


def test_scene_is_upright_with_the_shoulder_at_the_origin(arm, rec, tmp_path):
    """The base frame is placed in meshcat's z-up world so that "up" is z and the shoulder is
    at the origin the camera orbits: the same physical arm described in a y-up base (OpenSim's
    convention) is shown exactly as the shipped z-up arm."""
    from urdf_variants import Y_UP, y_up

    from armik_pin.viz.scene import ROOT, display_transform

    v = y_up(tmp_path)
    arm_y = ArmModel.from_urdf(v.path, **v.kwargs)
    d_s, d_y = display_transform(arm), display_transform(arm_y)
    np.testing.assert_allclose(d_s[:3, :3], np.eye(3), atol=1e-12)  # x forward, z up already
    np.testing.assert_allclose(d_s[:3, 3], -arm.shoulder_position, atol=1e-12)
    np.testing.assert_allclose(d_y[:3, :3] @ arm_y.up, [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(d_y[:3, :3] @ d_y[:3, :3].T, np.eye(3), atol=1e-12)
    # y-up world point = Y_UP · thorax point; both arms put it at the same viewer point
    np.testing.assert_allclose(d_y @ Y_UP.homogeneous, d_s, atol=1e-12)
    for model, recording, want in ((arm, rec, d_s), (arm_y, simulate_session(arm_y, "reach_forward", duration=0.3, seed=1), d_y)):
        vis = static_visualizer()
        info = build_scene(vis, model, recording, estimate(model, recording, method="analytic"))
        # upright as display_transform, then moved so that the motion's box is centred at the origin
        placed = _matrix(_scene_tree(vis.window, ROOT).transform)
        np.testing.assert_allclose(placed[:3, :3], want[:3, :3], atol=1e-12)
        np.testing.assert_allclose(placed[:3, 3], want[:3, 3] - info.framing.centre, atol=1e-12)
        # camera on the right arm's side (world -y), in front (+x), above (+z): three.js (x, z, -y)
        node = vis.window.tree
        for part in ("Cameras", "default", "rotated", "<object>"):
            node = node[part]
        cam = [umsgpack.unpackb(p) for p in node.properties]
        x, z, minus_y = next(c["value"] for c in cam if c["property"] == "position")
        assert x > 0 and z > 0 and minus_y > 0, cam


def _props(window, path):
    node = window.tree
    for part in path.strip("/").split("/"):
        node = node[part]
    return {p["property"]: p["value"] for p in (umsgpack.unpackb(x) for x in node.properties)}


def test_view_frames_the_whole_motion_and_explains_the_scene(arm, rec):
    from armik_pin import Estimate
    from armik_pin.viz.scene import CAMERA_FOV_DEG, CANDIDATE_RADIUS, SENSOR_BOX, display_transform, legend, motion_points

    import trimesh

    q_ref = rec.reference_array(arm.joint_names)
    est = estimate(arm, rec, method="analytic")
    trunk = arm.build_visual_model()
    gdata = trunk.createData()
    pin.updateGeometryPlacements(arm.model, arm.forward(np.zeros(7)), trunk, gdata)

    def body_low(placed):
        """Lowest vertex of the body's meshes (fixed to the base) in the viewer's world [m]."""
        low = np.inf
        for k, o in enumerate(trunk.geometryObjects):
            if o.parentJoint == 0:
                v = np.asarray(trunk_mesh(o.meshPath).vertices) * o.meshScale
                m = placed @ gdata.oMg[k].homogeneous
                low = min(low, float((v @ m[:3, :3].T + m[:3, 3])[:, 2].min()))
        return low

    def trunk_mesh(path):
        return trimesh.load(path, force="mesh", process=False)

    for camera, axis in (("oblique", None), ("front", 0), ("side", 1), ("top", 2)):
        vis = static_visualizer()
        info = build_scene(vis, arm, rec, est, camera=camera)
        placed = _matrix(_scene_tree(vis.window, "armik").transform)
        # every joint and hand of both arms at every shown sample lies in the framed box,
        # and the box is centred at the origin the camera orbits
        pts = motion_points(arm, [q_ref[info.frames.indices], est.q[info.frames.indices]], rec.hand_position[info.frames.indices])
        world = pts @ placed[:3, :3].T + placed[:3, 3]
        box = info.framing
        assert np.all(world >= box.low - box.centre - 1e-9) and np.all(world <= box.high - box.centre + 1e-9)
        cam = _props(vis.window, "Cameras/default/rotated/<object>")["position"]
        cam_world = np.array([cam[0], -cam[2], cam[1]])
        # the sphere around the box fits the vertical field of view
        assert np.linalg.norm(cam_world) * np.sin(np.radians(CAMERA_FOV_DEG / 2)) >= box.radius
        if axis is not None:
            assert np.argmax(np.abs(cam_world)) == axis, (camera, cam_world)
        # world axes and meshcat's grid (through the origin) hidden; our floor grid just under the lowest point
        assert _props(vis.window, "Axes")["visible"] is False
        assert _props(vis.window, "Grid")["visible"] is False
        floor = _matrix(_scene_tree(vis.window, "armik_floor").transform)[2, 3]
        lowest = min(world[:, 2].min(), box.low[2] - box.centre[2], body_low(placed))
        assert lowest - 0.03 < floor < lowest
    # the elbow candidates are larger than the limb at the elbow; the collars wider than the upper arm
    # (distances of the meshes' vertices from the straight arm's axis at q = 0)
    shoulder, elbow = arm.shoulder_position, arm.elbow_position(np.zeros(7))
    axis = (elbow - shoulder) / np.linalg.norm(elbow - shoulder)
    radial = {}
    for k, o in enumerate(trunk.geometryObjects):
        if o.parentJoint != 0 and o.meshPath.endswith((".stl", ".obj")):
            m = gdata.oMg[k].homogeneous
            v = (np.asarray(trunk_mesh(o.meshPath).vertices) * o.meshScale) @ m[:3, :3].T + m[:3, 3] - shoulder
            along = v @ axis
            radial[o.name] = (along, np.linalg.norm(v - along[:, None] * axis, axis=1))
    near_elbow = np.concatenate([r[np.abs(a - arm.upper_arm_length) < 0.02] for a, r in radial.values()])
    assert near_elbow.size > 0 and near_elbow.max() + 0.005 < CANDIDATE_RADIUS
    upper = radial[next(n for n in radial if "upper_arm" in n)][1]
    assert upper.max() + 0.005 < SENSOR_BOX[0] / 2
    lines = legend(info, est.method)
    assert any("world axes are hidden" in ln for ln in lines)
    err = info.error
    assert err["max_deg"] > 0.1 and not any("coincide" in ln for ln in lines)
    # an estimate equal to the reference: the legend says they coincide
    same = Estimate(t=rec.t, q=q_ref.copy(), status=np.full(len(rec), "ok"), joint_names=arm.joint_names, method="copy")
    info = build_scene(static_visualizer(), arm, rec, same)
    assert info.error["max_deg"] == 0.0
    assert any("they coincide" in ln for ln in legend(info, "copy"))
    with pytest.raises(InputError, match="camera preset 'back' not in"):
        build_scene(static_visualizer(), arm, rec, est, camera="back")
    assert display_transform(arm).shape == (4, 4)


def test_figure_legends_sit_outside_the_data_and_name_identical_methods(arm, rec):
    from armik_pin.report import calibration_note
    from armik_pin.model.noise import ADXL202
    from armik_pin.viz import plots

    q_ref = rec.reference_array(arm.joint_names)
    a = estimate(arm, rec, method="analytic")
    same = dataclasses.replace(a, method="copy", q=a.q.copy())
    ests = [a, same]
    labels = plots.method_labels(ests)
    assert labels == {"analytic": "analytic", "copy": "copy (identical to analytic, hides it)"}
    for fig in (plots.errors_figure(rec.t, ests, q_ref, arm.joint_names), plots.angles_figure(rec.t, ests, q_ref, arm.joint_names)):
        assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in fig.axes)
        texts = [t.get_text() for t in fig.legends[0].get_texts()]
        assert "copy (identical to analytic, hides it)" in texts
        # the legend is above every panel
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        FigureCanvasAgg(fig).draw()
        box = fig.legends[0].get_window_extent()
        assert all(box.y0 >= ax.get_window_extent().y1 - 1e-6 for ax in fig.axes)
    fig = plots.rms_figure(plots.error_reports(ests, q_ref, arm), arm.joint_names)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    ax = fig.axes[0]
    assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1 - 1e-6  # beside the bars
    assert "copy (identical to analytic)" in [t.get_text() for t in ax.get_legend().get_texts()]
    note = calibration_note(ADXL202)
    assert "constant" in note and "adxl202-white" in note and f"{ADXL202.bias_std * 1000:.0f} mm/s²" in note


# ---------------------------------------------------------------- body and overlay
def test_overlay_data_hold_each_keyframes_errors_and_the_camera_presets(arm, rec):
    """The overlay's readout values are the estimate's errors at each keyframe (wrapped joint
    errors, elbow positions from Pinocchio), its presets where build_scene puts the camera."""
    from armik_pin.viz.overlay import OVERLAY_PATH
    from armik_pin.viz.scene import CAMERA_PRESETS

    est = estimate(arm, rec, method="analytic")
    q_ref = rec.reference_array(arm.joint_names)
    vis = static_visualizer()
    info = build_scene(vis, arm, rec, est)
    obj = umsgpack.unpackb(_scene_tree(vis.window, OVERLAY_PATH).object)["object"]["object"]
    data = obj["userData"]["armik"]
    assert data == info.overlay
    idx = info.frames.indices
    np.testing.assert_allclose(data["times"], rec.t[idx] - rec.t[0], atol=1e-12)
    eid = arm.joint_ids[3]
    for j, k in enumerate(idx):
        err = np.degrees(np.abs(np.angle(np.exp(1j * (est.q[k] - q_ref[k])))))
        elbows = []
        for q in (est.q[k], q_ref[k]):
            d = arm.model.createData()
            pin.forwardKinematics(arm.model, d, q)
            elbows.append(d.oMi[eid].translation.copy())
        assert data["max_deg"][j] == pytest.approx(err.max(), abs=0.005 + 1e-9)
        assert data["rms_deg"][j] == pytest.approx(np.sqrt(np.mean(err**2)), abs=0.005 + 1e-9)
        assert data["elbow_cm"][j] == pytest.approx(100 * np.linalg.norm(elbows[0] - elbows[1]), abs=0.005 + 1e-9)
    assert max(data["max_deg"]) > 0.1  # analytic is not exact here: a readout that can fail
    assert "legend" in data and any("buttons or keys" in ln for ln in data["legend"])
    for preset in CAMERA_PRESETS:
        other = static_visualizer()
        build_scene(other, arm, rec, est, camera=preset)
        np.testing.assert_allclose(data["cameras"][preset], _props(other.window, "Cameras/default/rotated/<object>")["position"],
                                   atol=1e-12)  # fmt: skip
    # without reference: times and presets, no errors
    no_ref = rec.slice(0, len(rec))
    no_ref.reference = {}
    info = build_scene(static_visualizer(), arm, no_ref, est)
    assert "max_deg" not in info.overlay and len(info.overlay["times"]) == len(info.frames.indices)


def test_an_arm_without_a_trunk_gets_the_shipped_one_medial_to_its_shoulder(arm, rec, tmp_path):
    """The shipped URDF without its thorax visuals: the viewer draws the shipped trunk and head,
    scaled from the upper arm and half a biacromial width medial to the shoulder, which for the
    shipped proportions is exactly where the shipped URDF has them (scale 1 at the base origin)."""
    import xml.etree.ElementTree as ET

    from armik_pin.viz.body import body_model, split_visual_model

    root = ET.fromstring((REPO / "urdf" / "human_arm.urdf").read_text())
    thorax = next(link for link in root.iter("link") if link.get("name") == "thorax")
    for visual in thorax.findall("visual"):
        thorax.remove(visual)
    path = tmp_path / "no_trunk.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    bare = ArmModel.from_urdf(path)
    limb, body = split_visual_model(bare.build_visual_model())
    assert len(body.geometryObjects) == 0
    drawn, generic = body_model(bare, body)
    assert generic and [Path(o.meshPath).stem.split("_")[0] for o in drawn.geometryObjects] == ["thorax", "head"]
    for o in drawn.geometryObjects:
        np.testing.assert_allclose(o.placement.homogeneous, np.eye(4), atol=2e-6)
        np.testing.assert_allclose(o.meshScale, np.ones(3), atol=1e-5)
    vis = static_visualizer()
    info = build_scene(vis, bare, rec, estimate(bare, rec, method="analytic"))
    assert info.generic_trunk and info.n_body_objects == 2
    assert any("the shipped trunk" in ln for ln in info.overlay["legend"])
    # the shipped arm has its own
    assert not build_scene(static_visualizer(), arm, rec, estimate(arm, rec, method="analytic")).generic_trunk


def test_the_server_page_carries_the_overlay():
    import urllib.request

    with ViewerServer() as server:
        for url in (server.web_url, server.web_url.rstrip("/") + "/index.html", server.web_url.rstrip("/") + "/main.min.js"):
            with urllib.request.urlopen(url, timeout=10) as r:
                body = r.read()
                assert r.status == 200
            assert (b"armik_set_camera" in body) == (not url.endswith(".js")), url
