"""The viewer in a real headless Chromium.

Chromium is driven through the DevTools protocol over a pipe
(``--remote-debugging-pipe``: JSON messages separated by NUL bytes on file
descriptors 3 and 4), so no debugging port is opened and no extra Python
package is needed. Each test loads a page (the static HTML export, or the
live server page), waits until the scene is built, and asks the page's own
JavaScript how many meshes meshcat holds under each arm's path; both must
equal the number of visual geometry objects the arm joints carry, and the
body's those fixed to the base. The animation's duration must equal the
recording's. The overlay's readout at a keyframe must say the error computed
here from the arrays (Pinocchio forward kinematics), and its camera buttons
and keys must move the camera to each preset. A screenshot of each page is saved in
the folder named by the environment variable ``ARMIK_TEST_ARTIFACTS``, else in
a fresh temporary folder (printed with ``pytest -s``), never in the repository.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from armik_pin import ArmModel
from armik_pin.estimate import available_methods, estimate
from armik_pin.sim.simulate import simulate_session
from armik_pin.viz.scene import ESTIMATE_PATH, REFERENCE_PATH, build_scene
from armik_pin.viz.server import ViewerServer
from armik_pin.viz.static import static_visualizer, write_static_html

_ARTIFACTS: list[Path] = []


def artifact(name: str) -> Path:
    """Where a screenshot goes: ``$ARMIK_TEST_ARTIFACTS/name``, else a temporary folder (one per run)."""
    if not _ARTIFACTS:
        env = os.environ.get("ARMIK_TEST_ARTIFACTS")
        folder = Path(env) if env else Path(tempfile.mkdtemp(prefix="armik-pin-test-artifacts-"))
        folder.mkdir(parents=True, exist_ok=True)
        print(f"test artifacts (screenshots) in {folder}")
        _ARTIFACTS.append(folder)
    return _ARTIFACTS[0] / name


#: Flags of every run: headless, no sandbox (containers), no GPU, and no
#: background traffic of the browser itself.
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1000,750",
)
#: Seconds a page may take to build its scene.
SCENE_TIMEOUT = 45.0


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Chromium:
    """A headless Chromium controlled over ``--remote-debugging-pipe``."""

    def __init__(self, binary: str, profile: str) -> None:
        to_chrome_r, self._w = os.pipe()
        self._r, from_chrome_w = os.pipe()

        def child_fds():
            # Chromium reads commands on fd 3 and writes answers on fd 4;
            # copy high first so the dup2 calls cannot clobber each other.
            a = fcntl.fcntl(to_chrome_r, fcntl.F_DUPFD, 10)
            b = fcntl.fcntl(from_chrome_w, fcntl.F_DUPFD, 10)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.log = Path(profile) / "chromium.log"
        self._log = open(self.log, "w")
        self.proc = subprocess.Popen(
            [binary, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-pipe", "about:blank"],
            pass_fds=(3, 4),
            preexec_fn=child_fds,
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=self._log,
            start_new_session=True,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buffer = b""
        self._id = 0
        self.console: list[str] = []

    def call(self, method: str, params: dict | None = None, session: str | None = None, timeout: float = 30.0):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session is not None:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            for reply in self._messages(deadline, method):
                if reply.get("id") == self._id:
                    if "error" in reply:
                        raise RuntimeError(f"{method}: {reply['error']}")
                    return reply["result"]
                if reply.get("method") == "Runtime.exceptionThrown":
                    self.console.append(json.dumps(reply["params"])[:500])

    def _messages(self, deadline: float, method: str):
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                raise TimeoutError(f"Chromium did not answer {method}; log: {self.log.read_text()[-2000:]}")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                raise RuntimeError(f"Chromium exited; log: {self.log.read_text()[-2000:]}")
            self._buffer += chunk
        *parts, self._buffer = self._buffer.split(b"\0")
        return [json.loads(p) for p in parts]

    def open_page(self, url: str) -> str:
        """Navigate the first tab to ``url``; returns the session id."""
        targets = self.call("Target.getTargets")["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        session = self.call("Target.attachToTarget", {"targetId": page["targetId"], "flatten": True})["sessionId"]
        self.call("Runtime.enable", session=session)
        self.call("Page.enable", session=session)
        self.call("Page.navigate", {"url": url}, session=session)
        return session

    def evaluate(self, session: str, expression: str):
        result = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True}, session=session)
        if "exceptionDetails" in result:
            raise RuntimeError(f"page script failed: {result['exceptionDetails']}")
        return result["result"].get("value")

    def screenshot(self, session: str, path: Path) -> Path:
        data = self.call("Page.captureScreenshot", {"format": "png"}, session=session)["data"]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(data))
        return path

    def close(self) -> None:
        for fd in (self._w, self._r):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()


#: Counts meshes under both arms and reports the animation, from the page.
_SCENE_JS = """(function () {
  if (typeof viewer === 'undefined' || !viewer.scene_tree) return null;
  if (typeof armik_ready !== 'undefined' && !armik_ready) return null;
  function meshes(path) {
    var node = viewer.scene_tree;
    for (var p of path) { if (!(p in node.children)) return 0; node = node.children[p]; }
    var n = 0;
    node.object.traverse(function (o) { if (o.isMesh) n += 1; });
    return n;
  }
  return {
    reference: meshes(%s),
    estimate: meshes(%s),
    body: meshes(["meshcat", "armik", "body"]),
    measured: meshes(["meshcat", "armik", "measured"]),
    overlay: typeof armik_set_camera === "function" && !!document.getElementById("armik-readout"),
    animations: viewer.animator.actions.length,
    duration: viewer.animator.duration
  };
})()"""


def _path_js(path: str) -> str:
    return json.dumps(["meshcat", *path.split("/")])


def _wait_for_scene(browser: Chromium, session: str, expected_meshes: int, animated: bool = True) -> dict:
    js = _SCENE_JS % (_path_js(REFERENCE_PATH), _path_js(ESTIMATE_PATH))
    deadline = time.monotonic() + SCENE_TIMEOUT
    state = None
    while time.monotonic() < deadline:
        state = browser.evaluate(session, js)
        if (
            state
            and state["estimate"] >= expected_meshes
            and state["reference"] >= expected_meshes
            and (state["animations"] > 0 or not animated)
        ):
            time.sleep(0.5)  # let a frame render before the screenshot
            return browser.evaluate(session, js)
        time.sleep(0.25)
    raise AssertionError(f"scene not complete after {SCENE_TIMEOUT} s: {state}; page errors: {browser.console}")


@pytest.fixture(scope="module")
def browser():
    binary = _chromium()
    if binary is None:
        pytest.skip("no Chromium binary (chromium, chromium-browser, google-chrome) on PATH; install it with apt-get install chromium")
    profile = tempfile.mkdtemp(prefix="armik-chromium-")
    b = Chromium(binary, profile)
    try:
        yield b
    finally:
        b.close()
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="module")
def session_data():
    arm = ArmModel.default()
    rec = simulate_session(arm, task="hand_to_mouth", duration=3.0, rate=100.0, seed=1)
    methods = available_methods()
    if not methods:
        pytest.fail("no estimation method is registered")
    est = estimate(arm, rec, method="analytic" if "analytic" in methods else methods[0])
    return arm, rec, est


def _limb_and_body(arm: ArmModel) -> tuple[int, int]:
    """Visual geometry objects the arm joints carry, and those fixed to the base (the body)."""
    objs = arm.build_visual_model().geometryObjects
    limb = sum(o.parentJoint != 0 for o in objs)
    return limb, len(objs) - limb


def _check(state: dict, arm: ArmModel, rec) -> None:
    n_visuals, n_body = _limb_and_body(arm)
    assert state["reference"] == n_visuals
    assert state["estimate"] == n_visuals
    assert state["body"] == n_body > 0 and state["overlay"]
    # two sensor boxes with a two-part arrow each
    assert state["measured"] == 6
    assert state["animations"] > 0
    assert state["duration"] == pytest.approx(rec.t[-1] - rec.t[0], abs=1e-3)


#: Pause the animation at a time and show/hide each arm (for the pixel checks).
_POSE_JS = """(function (time, ref, est) {
  viewer.animator.pause();
  viewer.animator.seek(time);
  viewer.scene_tree.find(%s).object.visible = ref;
  viewer.scene_tree.find(%s).object.visible = est;
  viewer.set_dirty();
  return true;
})(%%f, %%s, %%s)"""


#: Position of a node's group (parents have identity transforms) after seeking the animation.
_SEEK_JS = """(function (time, path) {
  viewer.animator.pause();
  viewer.animator.seek(time);
  return viewer.scene_tree.find(path).object.position.toArray();
})(%f, %s)"""


def _check_motion(browser: Chromium, session: str, arm: ArmModel, rec, est, info) -> None:
    """Seeking the page's animation to a keyframe's time [s] puts each arm's
    hand where Pinocchio puts it at that sample: both arms move, on the
    recording's own clock."""
    import pinocchio as pin

    visual = arm.build_visual_model()
    gdata = visual.createData()
    gid = visual.getGeometryId("hand_link_0")
    seen = {}
    for k in (int(info.frames.indices[1]), int(info.frames.indices[len(info.frames.indices) * 2 // 3])):
        t_key = rec.t[k] - rec.t[0]
        for root, q in ((REFERENCE_PATH, rec.reference_array(arm.joint_names)[k]), (ESTIMATE_PATH, est.q[k])):
            pin.forwardKinematics(arm.model, arm.data, q)
            pin.updateGeometryPlacements(arm.model, arm.data, visual, gdata)
            path = _path_js(f"{root}/visuals/hand_link_0")
            got = np.array(browser.evaluate(session, _SEEK_JS % (t_key, path)))
            np.testing.assert_allclose(got, gdata.oMg[gid].translation, atol=1e-5)
            seen.setdefault(root, []).append(got)
    for root, points in seen.items():
        assert np.linalg.norm(points[1] - points[0]) > 0.05, f"{root} does not move"


def _pixels(browser: Chromium, session: str, time_s: float, ref: bool, est: bool, path: Path) -> np.ndarray:
    js = _POSE_JS % (_path_js(REFERENCE_PATH), _path_js(ESTIMATE_PATH))
    browser.evaluate(session, js % (time_s, str(ref).lower(), str(est).lower()))
    time.sleep(0.4)  # a few animation frames
    from matplotlib.image import imread

    return imread(str(browser.screenshot(session, path)))[..., :3]


def _skin(img: np.ndarray) -> int:
    """Pixels of the URDF's skin colour (rgba 0.87 0.72 0.6), shaded: red > green > blue."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((r - b > 0.12) & (r > g) & (g > b) & (r > 0.35)).sum())


def _blue(img: np.ndarray) -> int:
    """Pixels of the translucent blue estimate (ESTIMATE_COLOR over the light background)."""
    r, b = img[..., 0], img[..., 2]
    return int((b - r > 0.15).sum())


def _check_pixels(browser: Chromium, session: str, rec, name: str) -> None:
    """Each arm alone adds pixels of its own colour to the scene without arms
    (which has orange sensor boxes and a blue triad axis of its own)."""
    t_mid = 0.5 * (rec.t[-1] - rec.t[0])
    both = _pixels(browser, session, t_mid, True, True, artifact(f"{name}.png"))
    ref = _pixels(browser, session, t_mid, True, False, artifact(f"{name}_reference_only.png"))
    est = _pixels(browser, session, t_mid, False, True, artifact(f"{name}_estimate_only.png"))
    none = _pixels(browser, session, t_mid, False, False, artifact(f"{name}_no_arm.png"))
    assert _skin(ref) - _skin(none) > 2000, f"reference arm: {_skin(ref)} skin pixels, {_skin(none)} without arms"
    assert _blue(est) - _blue(none) > 2000, f"estimated arm: {_blue(est)} blue pixels, {_blue(none)} without arms"
    # together (where they coincide the opaque reference may hide the translucent estimate)
    assert _skin(both) + _blue(both) - _skin(none) - _blue(none) > 2000


def _expected_readout(arm: ArmModel, head: str, q_est: np.ndarray, q_ref: np.ndarray) -> str:
    """The readout's text for one sample, from the arrays: joint errors wrapped to (-180, 180] deg
    through complex exponentials, the elbow joint's origin from Pinocchio's forward kinematics."""
    import pinocchio as pin

    err = np.degrees(np.abs(np.angle(np.exp(1j * (np.asarray(q_est) - np.asarray(q_ref))))))
    elbow = []
    for q in (q_est, q_ref):
        data = arm.model.createData()
        pin.forwardKinematics(arm.model, data, np.asarray(q, dtype=float))
        elbow.append(data.oMi[arm.joint_ids[3]].translation.copy())
    cm = 100.0 * np.linalg.norm(elbow[0] - elbow[1])
    text = f"{head}   joint error max {err.max():.2f} deg, RMS {np.sqrt(np.mean(err**2)):.2f} deg   elbow {cm:.2f} cm"
    if err.max() < 0.1 and cm < 0.1:
        text += "   = estimate and reference coincide"
    return text


_READOUT_JS = """(function (time) {
  viewer.animator.pause();
  viewer.animator.seek(time);
  return true;
})(%f)"""


def _readout(browser: Chromium, session: str) -> str:
    return browser.evaluate(session, "document.getElementById('armik-readout').textContent")


def _check_readout(browser: Chromium, session: str, arm: ArmModel, rec, est, info) -> None:
    """Seeking the animation to a keyframe shows that sample's time and errors beside it."""
    q_ref = rec.reference_array(arm.joint_names)
    seen = set()
    for k in (int(info.frames.indices[1]), int(info.frames.indices[len(info.frames.indices) * 2 // 3])):
        t_key = rec.t[k] - rec.t[0]
        browser.evaluate(session, _READOUT_JS % t_key)
        want = _expected_readout(arm, f"t = {t_key:.2f} s", est.q[k], q_ref[k])
        deadline = time.monotonic() + 10
        while _readout(browser, session) != want and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _readout(browser, session) == want
        seen.add(want)
    assert len(seen) == 2  # the readout follows the shown sample


def _camera(browser: Chromium, session: str) -> np.ndarray:
    return np.array(browser.evaluate(session, "viewer.camera.position.toArray()"))


def _check_cameras(browser: Chromium, session: str, info, name: str) -> None:
    """Each preset button, and its key, moves the camera to the preset's direction (front: world
    +x, side: y, top: z) at the framing distance; a screenshot of each view."""
    cams = info.overlay["cameras"]
    show = "viewer.scene_tree.find(%s).object.visible = true; viewer.scene_tree.find(%s).object.visible = true; true"
    browser.evaluate(session, show % (_path_js(REFERENCE_PATH), _path_js(ESTIMATE_PATH)))
    start = _camera(browser, session)
    np.testing.assert_allclose(start, cams[info.framing.preset], atol=1e-6)
    for preset, axis in (("front", 0), ("side", 1), ("top", 2), ("oblique", None)):
        browser.evaluate(session, f"document.getElementById('armik-camera-{preset}').click(); true")
        pos = _camera(browser, session)
        np.testing.assert_allclose(pos, cams[preset], atol=1e-6)
        assert np.linalg.norm(pos) == pytest.approx(np.linalg.norm(start), rel=1e-9)
        world = np.array([pos[0], -pos[2], pos[1]])  # three.js (y up) -> meshcat's world (z up)
        if axis is not None:
            assert np.argmax(np.abs(world)) == axis, (preset, world)
            assert world[axis] > 0 or axis == 1  # in front, above; the side is the arm's
        time.sleep(0.4)
        browser.screenshot(session, artifact(f"{name}_camera_{preset}.png"))
    for key, preset in (("t", "top"), ("f", "front")):
        browser.evaluate(session, f"document.dispatchEvent(new KeyboardEvent('keydown', {{key: '{key}'}})); true")
        np.testing.assert_allclose(_camera(browser, session), cams[preset], atol=1e-6)
        assert browser.evaluate(session, "window.armik_camera") == preset


def test_static_html_shows_two_arms(browser, session_data, tmp_path):
    arm, rec, est = session_data
    vis = static_visualizer()
    info = build_scene(vis, arm, rec, est)
    page = write_static_html(vis, tmp_path / "viewer.html")
    session = browser.open_page(page.resolve().as_uri())
    state = _wait_for_scene(browser, session, _limb_and_body(arm)[0])
    _check(state, arm, rec)
    _check_motion(browser, session, arm, rec, est, info)
    _check_pixels(browser, session, rec, "viewer_static")
    _check_readout(browser, session, arm, rec, est, info)
    _check_cameras(browser, session, info, "viewer_static")


def test_live_server_page_shows_two_arms(browser, session_data):
    arm, rec, est = session_data
    with ViewerServer() as server:
        info = build_scene(server.visualizer(), arm, rec, est)
        session = browser.open_page(server.web_url)
        state = _wait_for_scene(browser, session, _limb_and_body(arm)[0])
        _check(state, arm, rec)
        _check_motion(browser, session, arm, rec, est, info)
        _check_pixels(browser, session, rec, "viewer_live")
        _check_readout(browser, session, arm, rec, est, info)


def test_live_view_page_follows_updates(browser):
    import pinocchio as pin

    from armik_pin.viz import LiveView

    arm = ArmModel.default()
    rng = np.random.default_rng(11)
    q_est, q_ref = arm.random_configurations(2, rng)
    visual = arm.build_visual_model()
    gdata = visual.createData()
    gid = visual.getGeometryId("hand_link_0")
    with LiveView(arm, max_rate=30.0) as view:
        assert view.url.startswith("http://127.0.0.1:")
        view.update(q_est, q_ref)
        deadline = time.monotonic() + 20
        while view.frames_drawn < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert view.frames_drawn == 1
        session = browser.open_page(view.url)
        _wait_for_scene(browser, session, _limb_and_body(arm)[0], animated=False)
        for root, q in ((ESTIMATE_PATH, q_est), (REFERENCE_PATH, q_ref)):
            pin.forwardKinematics(arm.model, arm.data, q)
            pin.updateGeometryPlacements(arm.model, arm.data, visual, gdata)
            js = "viewer.scene_tree.find(%s).object.position.toArray()" % _path_js(f"{root}/visuals/hand_link_0")
            np.testing.assert_allclose(browser.evaluate(session, js), gdata.oMg[gid].translation, atol=1e-5)
        # the overlay: the drawn frame's errors, and the camera presets
        want = _expected_readout(arm, "live frame 1", q_est, q_ref)
        deadline = time.monotonic() + 10
        while _readout(browser, session) != want and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _readout(browser, session) == want
        browser.evaluate(session, "document.getElementById('armik-camera-side').click(); true")
        pos = _camera(browser, session)
        assert np.argmax(np.abs([pos[0], pos[2], pos[1]])) == 1  # world y: the side
        browser.screenshot(session, artifact("live_view.png"))


def test_static_readout_says_when_estimate_and_reference_coincide(browser, session_data, tmp_path):
    from armik_pin import Estimate

    arm, rec, _ = session_data
    q_ref = rec.reference_array(arm.joint_names)
    same = Estimate(t=rec.t, q=q_ref.copy(), status=np.full(len(rec), "ok"), joint_names=arm.joint_names, method="copy")
    vis = static_visualizer()
    info = build_scene(vis, arm, rec, same)
    session = browser.open_page(write_static_html(vis, tmp_path / "same.html").resolve().as_uri())
    _wait_for_scene(browser, session, _limb_and_body(arm)[0])
    k = int(info.frames.indices[len(info.frames.indices) // 2])
    t_key = rec.t[k] - rec.t[0]
    browser.evaluate(session, _READOUT_JS % t_key)
    want = f"t = {t_key:.2f} s   joint error max 0.00 deg, RMS 0.00 deg   elbow 0.00 cm   = estimate and reference coincide"
    assert want == _expected_readout(arm, f"t = {t_key:.2f} s", same.q[k], q_ref[k])
    deadline = time.monotonic() + 10
    while _readout(browser, session) != want and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _readout(browser, session) == want
    browser.screenshot(session, artifact("viewer_coincide.png"))


def _human_arm() -> ArmModel:
    """The right arm of example-robot-data's human.urdf (y up), with two upper-arm sensors."""
    from armik_pin.model.packages import example_robot_data_share

    share = example_robot_data_share()
    urdf = None if share is None else share / "example-robot-data/robots/human_description/robots/human.urdf"
    if urdf is None or not urdf.is_file():
        pytest.skip("example-robot-data's human.urdf is not installed")
    joints = [f"right_{j}" for j in ("shoulder_Z", "shoulder_X", "shoulder_Y", "elbow_Z", "elbow_Y", "wrist_Z", "wrist_X")]
    acc = [{"name": "acc_a", "parent": "right_upperarm", "xyz": [0.01, -0.08, 0.0]},
           {"name": "acc_b", "parent": "right_upperarm", "xyz": [0.0, -0.20, 0.01]}]  # fmt: skip
    return ArmModel.from_urdf(urdf, joints=joints, hand_frame="right_hand", gravity=(0, -9.81, 0), accelerometers=acc)


def _red(img: np.ndarray) -> int:
    """Pixels of human.urdf's red right arm (rgba 0.8 0 0), shaded."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((r - g > 0.3) & (r - b > 0.3)).sum())


def test_human_urdf_meshes_for_both_arms_and_its_body(browser, tmp_path):
    """example-robot-data's human: its own meshes (decimated) for the reference (URDF red) and the
    estimated (translucent blue) arm, its trunk, head, legs and other arm as the body; the page
    stays under 5 MB."""
    import trimesh

    from armik_pin.model.meshes import MAX_FACES

    arm = _human_arm()
    rec = simulate_session(arm, task="reach_forward", duration=1.0, rate=100.0, seed=2)
    est = estimate(arm, rec, method="analytic")
    vis = static_visualizer()
    info = build_scene(vis, arm, rec, est)
    page = write_static_html(vis, tmp_path / "human.html")
    assert page.stat().st_size < 5e6
    visual = arm.build_visual_model().geometryObjects
    limb = [o for o in visual if o.parentJoint != 0]
    body = [o for o in visual if o.parentJoint == 0]
    # the URDF's meshes, found through package:// and decimated, none replaced by a box
    assert len(limb) >= 4 and all(o.meshPath.endswith(".stl") for o in limb + body)
    assert all(len(trimesh.load(o.meshPath, force="mesh", process=False).faces) <= MAX_FACES for o in limb + body)
    assert any("thorax" in o.name for o in body) and any("head" in o.name for o in body)
    assert not any("right_upperarm" in o.name for o in body) and not info.generic_trunk
    session = browser.open_page(page.resolve().as_uri())
    state = _wait_for_scene(browser, session, len(limb))
    assert state["reference"] == state["estimate"] == len(limb) and state["body"] == len(body)
    names = browser.evaluate(session, "Object.keys(viewer.scene_tree.find(['meshcat','armik','body','visuals']).children)")
    assert set(names) == {o.name for o in body}
    t_mid = 0.5 * (rec.t[-1] - rec.t[0])
    ref = _pixels(browser, session, t_mid, True, False, artifact("human_reference_only.png"))
    est_img = _pixels(browser, session, t_mid, False, True, artifact("human_estimate_only.png"))
    none = _pixels(browser, session, t_mid, False, False, artifact("human_no_arm.png"))
    assert _red(ref) - _red(none) > 1500 and _blue(est_img) - _blue(none) > 1500
    _pixels(browser, session, t_mid, True, True, artifact("human.png"))
    _check_readout(browser, session, arm, rec, est, info)
    _check_cameras(browser, session, info, "human")
