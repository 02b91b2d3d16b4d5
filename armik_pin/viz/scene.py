"""The meshcat scene of a session: reference arm, estimated arm and what the
estimator measured, animated at the recording's real time base.

Scene layout (meshcat paths; every path is under ``/meshcat``):

- ``armik/reference``: the reference arm (the recording's ``ref_`` angles),
  opaque, in the URDF's own colours; absent without reference columns.
- ``armik/estimate``: the estimated arm, translucent, in :data:`ESTIMATE_COLOR`.
  Both are built from the URDF visual geometry carried by the seven arm
  joints (the URDF's meshes where it has them, decimated by
  :mod:`armik_pin.model.meshes`) by :class:`pinocchio.visualize.MeshcatVisualizer`.
- ``armik/body``: the body, drawn once and static (:mod:`armik_pin.viz.body`):
  the URDF's geometry fixed to the base (thorax, head, ...), or the shipped
  thorax and head when the URDF has no trunk.
- ``armik/overlay``: the data of the page's overlay (:mod:`armik_pin.viz.overlay`):
  the error of the shown sample beside its time, camera preset buttons, legend.
- ``armik/device``: the device holding the hand (robot or exoskeleton of the
  set-up's ``[device]``), animated from the recording's encoders, when the
  recording has ``dev_*`` columns (meshes resolved and decimated by
  :mod:`armik_pin.model.meshes`, a missing one drawn as a box with a warning).
- ``armik/measured/hand``: the measured hand frame (triad; x red, y green, z blue).
- ``armik/measured/<sensor name>``: each accelerometer as an orange collar
  around the upper arm at its frame on the reference arm (the estimated arm
  without reference; wider than the limb so that it shows), with a child
  ``force`` arrow along the measured specific force (:data:`FORCE_SCALE` m
  per m/s²).
- ``armik/geometry/shoulder_wrist``: the line from the shoulder centre to the
  wrist centre derived from the measured hand pose.
- ``armik/geometry/swivel_circle``: the circle of possible elbow positions and
  ``armik/geometry/elbow_candidate_0`` / ``_1``: the two elbow solutions of
  the closed-form estimator (both in the base frame), translucent spheres
  larger than the elbow joint so that the chosen one shows around it.

Framing (:func:`set_camera`): the bounding box of the whole motion (both
arms' joints and hands over every shown sample, the measured hand, and the
body down to the motion's lowest point) is centred at the origin the camera
orbits, the camera placed so that the box fits the view (front-side-above
by default; ``camera="front"``, ``"side"`` or ``"top"`` for the presets, which
the page also offers as buttons and keys), meshcat's world axes are hidden (the only
triad is the measured hand frame) and its grid is the floor, just below the
lowest point of the motion or of the body (a whole-body model's feet).

All positions are in the model's base frame [m]. The animation holds one
keyframe per shown sample; samples are decimated to at most ``max_fps`` per
second and keyframe times are the recording's own times, so playback runs
at real speed even for irregular sampling.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..result import Estimate
from ..exceptions import InputError
from ..model.arm import ArmModel, angle_wrap
from ..io.recording import Recording
from ..solvers.closed_form import analytic, swivel
from .body import BODY_PATH, body_model, body_points, body_visualizer, split_visual_model
from .overlay import OVERLAY_PATH, payload, set_overlay
from .world import aligned, display_transform, homogeneous, three_position

#: Root of every armik-pin node in the meshcat tree (under ``/meshcat``).
ROOT = "armik"
#: Path of the reference arm (under ``/meshcat``).
REFERENCE_PATH = f"{ROOT}/reference"
#: Path of the estimated arm (under ``/meshcat``).
ESTIMATE_PATH = f"{ROOT}/estimate"
#: Path of the measured quantities (hand frame, accelerometers).
MEASURED_PATH = f"{ROOT}/measured"
#: Path of the derived geometry (shoulder-wrist line, swivel circle, elbow candidates).
GEOMETRY_PATH = f"{ROOT}/geometry"
#: Path of the device holding the hand (robot or exoskeleton), when the set-up has one.
DEVICE_PATH = f"{ROOT}/device"
#: RGBA of a device whose URDF gives no colour.
DEVICE_COLOR = (0.55, 0.58, 0.62, 1.0)
#: Path of the floor grid (in the viewer's world, not under :data:`ROOT`).
FLOOR_PATH = "armik_floor"
#: Floor grid: half-size [m] and spacing of its lines [m].
FLOOR_GRID = (1.0, 0.1)

#: RGBA of the estimated arm (translucent blue).
ESTIMATE_COLOR = (0.15, 0.45, 1.0, 0.45)
#: Length of the specific-force arrow per unit specific force [m per m/s²].
FORCE_SCALE = 0.01
#: Size of an accelerometer collar [m]: across the limb (wider than the
#: shipped upper arm, 10 cm across at the deltoid) and along it.
SENSOR_BOX = (0.12, 0.02)
#: Radius of an elbow candidate sphere [m] (the shipped arm is 3.7 cm in radius at the elbow).
CANDIDATE_RADIUS = 0.045
#: Colours (0xRRGGBB) of the two elbow candidates.
CANDIDATE_COLORS = (0x22CC44, 0xDD22CC)
#: Camera directions of the presets, in the viewer's world (x forward, z up,
#: y to the arm's side), scaled to the framing distance.
CAMERA_PRESETS = {
    "oblique": (1.2, 0.9, 0.8),
    "front": (1.0, 0.0, 0.05),
    "side": (0.0, 1.0, 0.05),
    "top": (0.02, 0.0, 1.0),
}
#: Vertical field of view of meshcat's camera [deg] (three.js PerspectiveCamera in meshcat 0.3).
CAMERA_FOV_DEG = 75.0
#: Joint error [deg] and elbow error [cm] below which the legend and the readout say the arms coincide.
COINCIDE = (0.1, 0.1)
#: Background gradient (top, bottom) RGB.
BACKGROUND = ((0.97, 0.97, 0.97), (0.82, 0.84, 0.86))
#: Scale used to hide a node whose quantity is undefined at a sample.
_HIDDEN = 1e-6


def arm_visualizer(
    arm: ArmModel,
    vis,
    root: str,
    color: tuple[float, float, float, float] | None = None,
    limb: pin.GeometryModel | None = None,
):
    """Load one arm into a meshcat visualizer from the URDF's visual geometry of its limb.

    Args:
        arm: The arm model.
        vis: A ``meshcat.Visualizer`` (connected or static, see
            :func:`armik_pin.viz.static.static_visualizer`).
        root: Node path under ``/meshcat`` (e.g. :data:`REFERENCE_PATH`).
        color: RGBA override for every part (alpha < 1 is translucent);
            ``None`` keeps the URDF colours.
        limb: The geometry moved by the arm joints
            (:func:`armik_pin.viz.body.split_visual_model`); ``None`` builds it.

    Returns:
        The :class:`pinocchio.visualize.MeshcatVisualizer` of the arm.
    """
    from pinocchio.visualize import MeshcatVisualizer

    if limb is None:
        limb = split_visual_model(arm.build_visual_model())[0]
    viz = MeshcatVisualizer(arm.model, None, limb)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=root, visual_color=None if color is None else list(color))
    return viz


def device_visualizer(device, vis, root: str = DEVICE_PATH):
    """Load the device (robot, exoskeleton) into a meshcat visualizer.

    Its model has the base folded in, so it is drawn in the arm's base frame
    under :data:`ROOT`. Meshes are resolved, decimated or replaced by boxes
    (:meth:`~armik_pin.model.device.DeviceModel.build_visual_model`).

    Returns:
        The :class:`pinocchio.visualize.MeshcatVisualizer` of the device
        (place it with :func:`display_arm` and ``device.configuration(encoders)``).
    """
    from pinocchio.visualize import MeshcatVisualizer

    visual = device.build_visual_model()
    viz = MeshcatVisualizer(device.model, None, visual)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=root)
    return viz


def _device_configurations(device, recording: Recording) -> np.ndarray:
    """Pinocchio configurations of the device at every sample (NaN rows where an encoder is missing)."""
    enc = recording.device_array(device.joint_names)
    out = np.full((len(recording), device.model.nq), np.nan)
    for k in np.flatnonzero(np.all(np.isfinite(enc), axis=1)):
        out[k] = device.configuration(enc[k])
    return out


def display_arm(viz, target, q: npt.ArrayLike) -> None:
    """Place an arm loaded by :func:`arm_visualizer` at ``q`` [rad].

    Args:
        viz: The arm's :class:`pinocchio.visualize.MeshcatVisualizer`.
        target: Where the transforms go: its own visualizer, or a frame of a
            ``meshcat.animation.Animation`` (``animation.at_frame(vis, k)``).
        q: Joint angles [rad], shape (7,).
    """
    own = viz.viewer
    viz.viewer = target
    try:
        viz.display(np.asarray(q, dtype=float))
    finally:
        viz.viewer = own


def _set_scale(node, scale, animated: bool) -> None:
    value = [float(s) for s in scale]
    if animated:
        node.set_property("scale", "vector3", value)
    else:
        node.set_property("scale", value)


@dataclass
class SceneFrames:
    """Which samples become animation keyframes.

    Attributes:
        indices: Sample indices shown, shape (K,).
        fps: Keyframes per second of the animation clip (recording rate
            divided by the decimation stride).
        times: Keyframe times in clip frames, ``(t[k] - t[0]) * fps``, so
            the clip plays at the recording's real time base.
        duration: Recording duration [s].
    """

    indices: np.ndarray
    fps: float
    times: np.ndarray
    duration: float


def scene_frames(t: npt.ArrayLike, max_fps: float = 30.0) -> SceneFrames:
    """Decimate sample times [s] to at most ``max_fps`` keyframes per second.

    The stride is the smallest integer that brings the median rate to
    ``max_fps`` or below; the last sample is always kept.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    if t.size == 0:
        raise InputError("the recording has no samples to show")
    if not (np.isfinite(max_fps) and max_fps > 0):
        raise InputError(f"max_fps must be a positive frame rate [1/s], got {max_fps!r}")
    if t.size == 1:
        return SceneFrames(np.array([0]), float(max_fps), np.array([0.0]), 0.0)
    rate = 1.0 / float(np.median(np.diff(t)))
    stride = max(1, int(np.ceil(rate / max_fps - 1e-9)))
    idx = np.arange(0, t.size, stride)
    if idx[-1] != t.size - 1:
        idx = np.append(idx, t.size - 1)
    fps = rate / stride
    return SceneFrames(idx, fps, (t[idx] - t[0]) * fps, float(t[-1] - t[0]))


@dataclass
class SceneInfo:
    """What :func:`build_scene` put into the scene.

    Attributes:
        paths: Concept → meshcat path (under ``/meshcat``) of every node group.
        frames: The animation keyframes.
        has_reference: Whether the reference arm is shown.
        n_arm_objects: Geometry objects per arm (URDF visuals of the limb).
        n_body_objects: Geometry objects of the body.
        generic_trunk: Whether the body is the shipped trunk (the URDF has none).
        timing: Seconds spent loading, making keyframes and sending.
        framing: Where the camera looks.
        error: Estimate against reference over the whole recording (:func:`_errors`).
        overlay: The page overlay's data (:func:`armik_pin.viz.overlay.payload`).
    """

    paths: dict[str, str]
    frames: SceneFrames
    has_reference: bool
    n_arm_objects: int
    n_body_objects: int = 0
    generic_trunk: bool = False
    timing: dict[str, float] = field(default_factory=dict)
    framing: Framing | None = None
    error: dict[str, float] = field(default_factory=dict)
    overlay: dict = field(default_factory=dict)


def _swivel(arm: ArmModel, recording: Recording, estimate: Estimate):
    """Wrist centres, swivel circles and both elbow candidates of every sample (base frame).

    The wrist comes from the measured hand pose; the elbow height from the
    estimate when it has one (closed form and its filters), else from the
    closed form run on the recording.
    """
    wrist = analytic.wrist_from_hand(arm, recording.hand_position, recording.hand_rotation())
    circle = swivel.swivel_circle(arm, wrist)
    height = estimate.elbow_height
    if height is None:
        height = analytic.estimate(arm, recording).elbow_height
    candidates, _ = swivel.elbow_candidates(arm, wrist, height)
    return wrist, circle, candidates


def _load_static_objects(vis, arm: ArmModel) -> dict[str, str]:
    import meshcat.geometry as g

    paths = {}
    hand = f"{MEASURED_PATH}/hand"
    vis[hand].set_object(g.triad(0.08))
    paths["hand"] = hand
    for acc in arm.accelerometers:
        p = f"{MEASURED_PATH}/{acc.name}"
        across, along = SENSOR_BOX
        vis[f"{p}/box"].set_object(g.Box([across, across, along]), g.MeshLambertMaterial(color=0xFFAA00))
        # thin side along the upper arm (acc.axis, in the sensor frame): a collar around the limb
        vis[f"{p}/box"].set_transform(homogeneous(aligned([0.0, 0.0, 1.0], acc.axis), np.zeros(3)))
        # Arrow of unit length along +y of the "force" node (meshcat cylinders are along y).
        shaft = f"{p}/force/shaft"
        vis[shaft].set_object(g.Cylinder(0.8, 0.003), g.MeshLambertMaterial(color=0xFF3300))
        vis[shaft].set_transform(homogeneous(np.eye(3), [0.0, 0.4, 0.0]))
        head = f"{p}/force/head"
        vis[head].set_object(g.Cylinder(0.2, radiusTop=0.0, radiusBottom=0.008), g.MeshLambertMaterial(color=0xFF3300))
        vis[head].set_transform(homogeneous(np.eye(3), [0.0, 0.9, 0.0]))
        paths[acc.name] = p
    line = f"{GEOMETRY_PATH}/shoulder_wrist"
    vis[f"{line}/rod"].set_object(g.Cylinder(1.0, 0.002), g.MeshBasicMaterial(color=0x333333))
    vis[f"{line}/rod"].set_transform(homogeneous(np.eye(3), [0.0, 0.5, 0.0]))
    paths["shoulder_wrist"] = line
    circle = f"{GEOMETRY_PATH}/swivel_circle"
    phi = np.linspace(0.0, 2.0 * np.pi, 96, endpoint=False)
    ring = np.vstack([np.cos(phi), np.sin(phi), np.zeros_like(phi)]).astype(np.float32)
    vis[f"{circle}/ring"].set_object(g.LineLoop(g.PointsGeometry(ring), g.LineBasicMaterial(color=0x7722AA)))
    paths["swivel_circle"] = circle
    for i, color in enumerate(CANDIDATE_COLORS):
        c = f"{GEOMETRY_PATH}/elbow_candidate_{i}"
        vis[c].set_object(g.Sphere(CANDIDATE_RADIUS), g.MeshLambertMaterial(color=color, opacity=0.5, transparent=True))
        paths[f"elbow_candidate_{i}"] = c
    return paths


def _place_sample(target, animated: bool, arm: ArmModel, k: int, recording: Recording, q_sensor, geometry) -> None:
    """Transforms of the measured and derived nodes at sample ``k``."""
    wrist, circle, candidates, rotations = geometry
    rot = rotations[k]
    pos = recording.hand_position[k]
    if np.all(np.isfinite(pos)) and np.all(np.isfinite(rot)):
        target[f"{MEASURED_PATH}/hand"].set_transform(homogeneous(rot, pos))
    if q_sensor is not None and np.all(np.isfinite(q_sensor)):
        data = arm.forward(q_sensor)
        for acc, f in zip(arm.accelerometers, (recording.acc_a[k], recording.acc_b[k])):
            node = target[f"{MEASURED_PATH}/{acc.name}"]
            node.set_transform(data.oMf[acc.frame_id].homogeneous)
            if np.all(np.isfinite(f)):
                arrow = target[f"{MEASURED_PATH}/{acc.name}/force"]
                arrow.set_transform(homogeneous(aligned([0.0, 1.0, 0.0], f), np.zeros(3)))
                length = max(FORCE_SCALE * float(np.linalg.norm(f)), _HIDDEN)
                _set_scale(arrow, (1.0, length, 1.0), animated)
    s = arm.shoulder_position
    w = wrist[k]
    if np.all(np.isfinite(w)):
        node = target[f"{GEOMETRY_PATH}/shoulder_wrist"]
        node.set_transform(homogeneous(aligned([0.0, 1.0, 0.0], w - s), s))
        _set_scale(node, (1.0, max(float(np.linalg.norm(w - s)), _HIDDEN), 1.0), animated)
    c, n, r = circle.centre[k], circle.normal[k], float(circle.radius[k])
    node = target[f"{GEOMETRY_PATH}/swivel_circle"]
    if np.all(np.isfinite(c)) and np.all(np.isfinite(n)) and np.isfinite(r):
        node.set_transform(homogeneous(aligned([0.0, 0.0, 1.0], n), c))
        _set_scale(node, (max(r, _HIDDEN), max(r, _HIDDEN), 1.0), animated)
    else:
        _set_scale(node, (_HIDDEN, _HIDDEN, _HIDDEN), animated)
    for i in range(2):
        e = candidates[k, i]
        node = target[f"{GEOMETRY_PATH}/elbow_candidate_{i}"]
        if np.all(np.isfinite(e)):
            node.set_transform(homogeneous(np.eye(3), e))
            _set_scale(node, (1.0, 1.0, 1.0), animated)
        else:
            _set_scale(node, (_HIDDEN, _HIDDEN, _HIDDEN), animated)


def motion_points(arm: ArmModel, configurations: list[np.ndarray], hand_positions: np.ndarray | None = None) -> np.ndarray:
    """Points the view must hold, in the base frame [m]: every joint origin and
    the hand frame of each configuration, and the measured hand positions.

    Args:
        arm: The arm model.
        configurations: Arrays of joint angles [rad], each (K, 7) (NaN rows skipped).
        hand_positions: Measured hand positions [m], (K, 3), or ``None``.

    Returns:
        (M, 3) points (at least the shoulder centre).
    """
    pts = [np.asarray(arm.shoulder_position, dtype=float)[None]]
    for qs in configurations:
        for q in np.asarray(qs, dtype=float):
            if not np.all(np.isfinite(q)):
                continue
            data = arm.forward(q)
            pts.append(np.array([data.oMi[j].translation for j in arm.joint_ids]))
            pts.append(data.oMf[arm.hand_frame_id].translation[None])
    if hand_positions is not None:
        hp = np.asarray(hand_positions, dtype=float)
        pts.append(hp[np.all(np.isfinite(hp), axis=1)])
    return np.vstack(pts)


@dataclass
class Framing:
    """Where the view looks: the motion's bounding box in the viewer's world [m].

    Attributes:
        low: Lowest corner (x forward, y to the trunk's left, z up), (3,).
        high: Highest corner, (3,).
        camera: Camera position relative to the box centre, world axes [m], (3,).
        preset: The camera preset's name.
    """

    low: np.ndarray
    high: np.ndarray
    camera: np.ndarray
    preset: str

    @property
    def centre(self) -> np.ndarray:
        """Centre of the box [m]."""
        return 0.5 * (self.low + self.high)

    @property
    def radius(self) -> float:
        """Half the box diagonal [m]."""
        return float(0.5 * np.linalg.norm(self.high - self.low))


def framing(arm: ArmModel, points: npt.ArrayLike, camera: str = "oblique") -> Framing:
    """The camera that holds ``points`` (base frame [m]) in view.

    The camera looks at the centre of the points' bounding box (in the
    viewer's world, :func:`display_transform`) from the preset's direction
    (:data:`CAMERA_PRESETS`; y toward the arm's side), at the distance where
    the sphere around the box fits meshcat's vertical field of view with a
    10 % margin. Raises InputError for an unknown preset (the message lists them).
    """
    if camera not in CAMERA_PRESETS:
        raise InputError(f"camera preset {camera!r} not in {sorted(CAMERA_PRESETS)}")
    placement = display_transform(arm)
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    world = p @ placement[:3, :3].T + placement[:3, 3]
    low, high = world.min(axis=0), world.max(axis=0)
    radius = max(float(0.5 * np.linalg.norm(high - low)), 0.05)
    lateral = float(placement[:3, :3][1] @ np.asarray(arm.shoulder_position, dtype=float))
    side = np.sign(lateral) if abs(lateral) > 1e-9 else -1.0
    d = np.array(CAMERA_PRESETS[camera], dtype=float) * np.array([1.0, side, 1.0])
    distance = 1.1 * radius / np.sin(np.radians(CAMERA_FOV_DEG) / 2.0)
    return Framing(low, high, d / np.linalg.norm(d) * distance, camera)


def reach_points(arm: ArmModel) -> np.ndarray:
    """Corners of the cube the arm can reach (shoulder centre ± upper arm + forearm), base frame [m], (2, 3):
    what a view frames before any motion is known (a live view)."""
    reach = arm.upper_arm_length + arm.forearm_length
    s = np.asarray(arm.shoulder_position, dtype=float)
    return np.vstack([s - reach, s + reach])


def set_camera(vis, arm: ArmModel, frame: Framing | None = None, floor_z: float | None = None) -> None:
    """Place the arm upright (:func:`display_transform`, on the :data:`ROOT`
    node) with the centre of ``frame``'s box at the origin the camera orbits,
    and the camera at ``frame.camera``; a light background so the translucent
    blue estimate stands out; meshcat's world axes hidden (the legend says
    the only triad is the measured hand frame); its grid as the floor, 2 cm
    below the lowest point of the motion, or of ``floor_z`` (the body's lowest
    point in the world [m], e.g. a whole-body model's feet) when lower.
    Without ``frame``: the shoulder centre and the reach of the arm."""
    vis["/Background"].set_property("top_color", list(BACKGROUND[0]))
    vis["/Background"].set_property("bottom_color", list(BACKGROUND[1]))
    placement = display_transform(arm)
    if frame is None:
        frame = framing(arm, reach_points(arm))
    shift = homogeneous(np.eye(3), -frame.centre)
    vis[ROOT].set_transform(shift @ placement)
    vis["/Cameras/default/rotated/<object>"].set_property("position", three_position(frame.camera))
    import meshcat.geometry as g

    vis["/Axes"].set_property("visible", False)
    # meshcat's own grid lies in the plane through the origin: our floor instead
    vis["/Grid"].set_property("visible", False)
    low = float(frame.low[2]) if floor_z is None else min(float(frame.low[2]), float(floor_z))
    floor = low - float(frame.centre[2]) - 0.02
    half, step = FLOOR_GRID
    ticks = np.arange(-half, half + 1e-9, step)
    segments = []
    for v in ticks:
        segments += [(v, -half, 0.0), (v, half, 0.0), (-half, v, 0.0), (half, v, 0.0)]
    points = np.array(segments, dtype=np.float32).T
    vis[FLOOR_PATH].set_object(g.LineSegments(g.PointsGeometry(points), g.LineBasicMaterial(color=0xAAAAAA)))
    vis[FLOOR_PATH].set_transform(homogeneous(np.eye(3), [0.0, 0.0, floor]))


def build_scene(
    vis,
    arm: ArmModel,
    recording: Recording,
    estimate: Estimate,
    max_fps: float = 30.0,
    play: bool = True,
    device=None,
    camera: str = "oblique",
) -> SceneInfo:
    """Fill a meshcat visualizer with the session and its animation.

    Args:
        vis: A ``meshcat.Visualizer`` (a server's, or a static one from
            :func:`armik_pin.viz.static.static_visualizer`).
        arm: The arm model.
        recording: The recording (hand pose in the base frame, specific
            forces in the sensor frames, optional reference angles [rad]).
        estimate: Estimated angles [rad] of the same samples.
        max_fps: Largest keyframe rate [1/s] of the animation.
        play: Start playing when the page opens (it can be paused and
            scrubbed in the "Animations" panel either way).
        device: The set-up's :class:`~armik_pin.model.device.DeviceModel`; with
            a recording of its encoders (``dev_*`` columns) the device is
            drawn at :data:`DEVICE_PATH`, animated from them.
        camera: Camera preset, one of :data:`CAMERA_PRESETS`.

    Returns:
        What was put where.

    Raises:
        InputError: The estimate does not have the recording's samples.
    """
    import time

    t0 = time.perf_counter()
    _check_scene_inputs(recording, estimate, camera)
    q_ref = recording.reference_array(arm.joint_names)
    frames = scene_frames(recording.t, max_fps)
    arms, paths, limb, body, generic = _add_objects(vis, arm, recording, estimate, q_ref, device)
    wrist, circle, candidates = _swivel(arm, recording, estimate)
    geometry = (wrist, circle, candidates, recording.hand_rotation())
    q_sensor = q_ref if q_ref is not None else estimate.q
    t1 = time.perf_counter()
    anim = _animation(vis, arm, recording, frames, arms, q_sensor, geometry)
    points, floor_z = _motion_extent(arm, recording, frames, arms, circle, body)
    frame_box = framing(arm, points, camera)
    set_camera(vis, arm, frame_box, floor_z)
    t2 = time.perf_counter()
    vis.set_animation(anim, play=play, repetitions=1)
    t3 = time.perf_counter()
    info = SceneInfo(
        paths=paths,
        frames=frames,
        has_reference=q_ref is not None,
        n_arm_objects=len(limb.geometryObjects),
        n_body_objects=len(body.geometryObjects),
        generic_trunk=generic,
        timing={"load": t1 - t0, "keyframes": t2 - t1, "send": t3 - t2, "total": t3 - t0},
        framing=frame_box,
        error=_errors(arm, estimate.q, q_ref),
    )
    errors = None if q_ref is None else readout_errors(arm, estimate.q[frames.indices], q_ref[frames.indices])
    cameras = {name: three_position(framing(arm, points, name).camera) for name in CAMERA_PRESETS}
    info.overlay = payload(frames.times / frames.fps, errors, cameras, camera, legend(info, estimate.method), COINCIDE)
    set_overlay(vis, info.overlay)
    paths["overlay"] = OVERLAY_PATH
    return info


def _check_scene_inputs(recording: Recording, estimate: Estimate, camera: str) -> None:
    """Refuse an estimate of other samples than the recording's, or an unknown camera preset."""
    if len(estimate) != len(recording) or not np.allclose(estimate.t, recording.t, rtol=0.0, atol=1e-9):
        raise InputError(
            f"the estimate ({len(estimate)} samples, method {estimate.method!r}) does not have the "
            f"recording's {len(recording)} sample times"
        )
    if camera not in CAMERA_PRESETS:
        raise InputError(f"camera preset {camera!r} not in {sorted(CAMERA_PRESETS)}")


def _add_objects(vis, arm: ArmModel, recording: Recording, estimate: Estimate, q_ref, device):
    """Put the arms (reference, estimate), the body, the device and the static objects into ``vis``.

    Returns:
        ``(arms, paths, limb, body, generic)``: the animated arms (name → (visualizer,
        angles [rad] (N, 7))), what was put where, the limb and body visual models, and
        whether the trunk is the generic one.
    """
    vis[ROOT].delete()
    vis[FLOOR_PATH].delete()
    limb, body = split_visual_model(arm.build_visual_model())
    body, generic = body_model(arm, body)
    arms = {}
    if q_ref is not None:
        arms["reference"] = (arm_visualizer(arm, vis, REFERENCE_PATH, limb=limb), q_ref)
    arms["estimate"] = (arm_visualizer(arm, vis, ESTIMATE_PATH, ESTIMATE_COLOR, limb=limb), estimate.q)
    paths = {name: (REFERENCE_PATH if name == "reference" else ESTIMATE_PATH) for name in arms}
    if len(body.geometryObjects):
        body_visualizer(arm, vis, body)
        paths["body"] = BODY_PATH
    if device is not None and recording.device:
        arms["device"] = (device_visualizer(device, vis, DEVICE_PATH), _device_configurations(device, recording))
        paths["device"] = DEVICE_PATH
    paths.update(_load_static_objects(vis, arm))
    return arms, paths, limb, body, generic


def _animation(vis, arm: ArmModel, recording: Recording, frames, arms: dict, q_sensor, geometry):
    """The keyframes of every animated object, and the scene as of the first sample (for viewers that do not animate)."""
    from meshcat.animation import Animation

    anim = Animation(default_framerate=frames.fps)
    for k, key in zip(frames.indices, frames.times):
        frame = anim.at_frame(vis, float(key))
        for viz, q in arms.values():
            if np.all(np.isfinite(q[k])):
                display_arm(viz, frame, q[k])
        _place_sample(frame, True, arm, int(k), recording, q_sensor[k], geometry)
    k0 = int(frames.indices[0])
    for viz, q in arms.values():
        if np.all(np.isfinite(q[k0])):
            display_arm(viz, vis, q[k0])
    _place_sample(vis, False, arm, k0, recording, q_sensor[k0], geometry)
    return anim


def _motion_extent(arm: ArmModel, recording: Recording, frames, arms: dict, circle, body):
    """Points the camera frames (the shown arms, hands and swivel circles, the body as far
    down as the motion goes), in the model's base frame [m], and the floor height [m] in the
    display frame (``None`` without a body)."""
    shown = [q[frames.indices] for _, q in arms.values()]
    # the swivel circles too: each as the box of its sphere (centre ± radius)
    c, r = circle.centre[frames.indices], circle.radius[frames.indices]
    ok = np.all(np.isfinite(c), axis=1) & np.isfinite(r)
    rings = (c[ok][:, None, :] + r[ok][:, None, None] * np.vstack([np.eye(3), -np.eye(3)])[None]).reshape(-1, 3)
    hands = np.vstack([recording.hand_position[frames.indices], rings])
    points = motion_points(arm, shown, hands)
    # the body as far down as the motion goes (a whole-body model's legs stay out of the framing)
    placement = display_transform(arm)
    trunk = body_points(arm, body) @ placement[:3, :3].T + placement[:3, 3]
    floor_z = float(trunk[:, 2].min()) if len(trunk) else None
    if len(trunk):
        lowest = float((points @ placement[:3, :3].T + placement[:3, 3])[:, 2].min())
        trunk[:, 2] = np.maximum(trunk[:, 2], lowest)
        points = np.vstack([points, (trunk - placement[:3, 3]) @ placement[:3, :3]])
    return points, floor_z


def sample_errors(arm: ArmModel, q_est: npt.ArrayLike, q_ref: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: absolute joint errors [deg], (K, 7), and elbow position error [cm], (K,),
    of the estimate against the reference (angles wrapped to (-180, 180] deg); NaN rows where
    either has a missing value."""
    q_est, q_ref = np.asarray(q_est, dtype=float), np.asarray(q_ref, dtype=float)
    joint = np.full(q_est.shape, np.nan)
    elbow = np.full(len(q_est), np.nan)
    ok = np.all(np.isfinite(q_est), axis=1) & np.all(np.isfinite(q_ref), axis=1)
    if ok.any():
        joint[ok] = np.degrees(np.abs(angle_wrap(q_est[ok] - q_ref[ok])))
        elbow[ok] = 100.0 * np.linalg.norm(arm.elbow_positions(q_est[ok]) - arm.elbow_positions(q_ref[ok]), axis=1)
    return joint, elbow


def readout_errors(arm: ArmModel, q_est: npt.ArrayLike, q_ref: npt.ArrayLike) -> dict[str, np.ndarray]:
    """What the overlay's readout shows per sample (:func:`sample_errors`): the largest
    (``max_deg``) and the RMS (``rms_deg``) joint error over the seven joints [deg] and the
    elbow position error (``elbow_cm``) [cm], each (K,), NaN where a value is missing."""
    joint, elbow = sample_errors(arm, q_est, q_ref)
    return {"max_deg": joint.max(axis=1), "rms_deg": np.sqrt(np.mean(joint**2, axis=1)), "elbow_cm": elbow}


def _errors(arm: ArmModel, q_est: np.ndarray, q_ref: np.ndarray | None) -> dict[str, float]:
    """Estimate against reference over the samples that have both: largest and RMS joint
    error [deg], largest elbow position error [cm]; empty without reference."""
    if q_ref is None:
        return {}
    joint, elbow = sample_errors(arm, q_est, q_ref)
    ok = np.isfinite(elbow)
    if not ok.any():
        return {}
    return {
        "max_deg": float(joint[ok].max()),
        "rms_deg": float(np.sqrt(np.mean(joint[ok] ** 2))),
        "elbow_max_cm": float(elbow[ok].max()),
        "samples": float(ok.sum()),
    }


def legend(info: SceneInfo, method: str) -> list[str]:
    """Plain-text key to the scene's colours, one line per element."""
    lines = []
    if info.has_reference:
        lines.append("reference arm (recording's ref_ angles): opaque, in the URDF's colours")
    lines += [
        f"estimated arm ({method}): translucent blue",
        *(["body (fixed to the base): grey" + (" - the shipped trunk, the URDF has none" if info.generic_trunk else "")]
          if "body" in info.paths else []),  # fmt: skip
        *(["device (robot/exoskeleton): from its encoders, in its URDF colours"] if "device" in info.paths else []),
        "measured hand frame: x red, y green, z blue (the only triad: meshcat's world axes are hidden)",
        f"accelerometers: orange collars, red arrow = measured specific force ({FORCE_SCALE * 100:g} cm per m/s²)",
        "shoulder-wrist line: dark grey; swivel circle: purple",
        "elbow candidates of the closed form: translucent green (+psi), magenta (-psi) spheres",
        f"animation: {info.frames.duration:.2f} s at real speed (Open Controls > Animations: play, pause, time)",
    ]
    if info.framing is not None:
        size = (info.framing.high - info.framing.low) * 100
        lines.append(
            f"view: {info.framing.preset} camera on the motion's box ({size[0]:.0f} x {size[1]:.0f} x {size[2]:.0f} cm); "
            "grid = floor below the lowest point; buttons or keys f, s, t, o: front, side, top, oblique"
        )
    e = info.error
    if e:
        text = (
            f"estimate vs reference over {int(e['samples'])} samples: joint error RMS {e['rms_deg']:.2f} deg, "
            f"max {e['max_deg']:.2f} deg; elbow max {e['elbow_max_cm']:.2f} cm (the top line: the shown sample)"
        )
        if e["max_deg"] < COINCIDE[0] and e["elbow_max_cm"] < COINCIDE[1]:
            text += " - they coincide: the blue arm is inside the opaque one"
        lines.append(text)
    return lines
