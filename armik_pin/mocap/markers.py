"""Marker maps (TOML) and the anatomical landmarks they define.

A marker map names which C3D/TRC labels give the base frame, the shoulder,
elbow and wrist centres and the hand frame (see the maps in
``armik_pin/data/`` and the README's worked examples). :func:`compute_landmarks`
turns markers into landmarks expressed in the **base frame**: the thorax
frame defined below (``[thorax] frame = "isb"``, the default), the
laboratory axes (``frame = "lab"``, a named ``vertical`` and ``forward``), or
the frame of three or more markers on a fixed object (``frame = "markers"``:
a chair, a table, a robot base; its axes are the named vertical and forward
at the middle frame, and it moves with the object).

Layouts with fewer markers: a lateral-only elbow (the centre from the
lateral marker and the flexion axis, :mod:`armik_pin.mocap.joint_centres`; it
needs the shoulder centre first, so such landmarks are completed by
:func:`complete_landmarks`), one styloid and a width (Plug-in-Gait chord),
a hand cluster calibrated on a static trial, or one hand marker (the hand's
third axis from the forearm's radio-ulnar direction). One marker may not
serve two roles.

Thorax frame (after the ISB recommendation, Wu et al., J. Biomech. 38
(2005) 981–992, with the axes renamed to the armik-pin base convention
x forward, y left, z up):

* origin: the incisura jugularis marker ``ij`` (sternal notch);
* ISB ``Y_t`` (up): from the midpoint of ``px`` (xiphoid) and ``t8`` to the
  midpoint of ``ij`` and ``c7``;
* ISB ``Z_t`` (right): normal to the plane ``ij``, ``c7``, mid(``px``, ``t8``);
* ISB ``X_t`` (forward) = ``Y_t`` × ``Z_t``.

Base axes: x = ``X_t``, y = −``Z_t``, z = ``Y_t`` (``up = "thorax"``). With
``up = "lab"`` (the default) z is instead the laboratory vertical
``lab_up`` of the file and x the horizontal projection of ``X_t`` (y = z × x):
the frame turns and moves with the trunk, but gravity stays −z in it, so a
trunk that turns or walks does not corrupt the accelerometer model; trunk
lean then shows as shoulder motion and is reported.

Elbow centre: midpoint of the epicondyles; wrist centre: midpoint of the
styloids. Hand frame: origin at the wrist centre, z from the midpoint of the
two metacarpal markers to the wrist centre (proximal), x along the component
of (radial − ulnar metacarpal) orthogonal to z (towards the thumb), y = z × x
(towards the palm for a right arm). At the model's zero pose (arm hanging,
palm facing the body, thumb forward) these axes coincide with the base axes,
as the hand frame of :func:`armik_pin.model.anthropometry.generate_urdf` does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .c3d import MarkerData, fill_gaps, gap_runs
from ..exceptions import FunctionalFitError, InputError, RecordingError, SetupError

#: Shoulder-centre methods of a marker map.
SHOULDER_METHODS = ("functional", "marker", "score")

_ROLES = {
    "thorax": ("ij", "px", "c7", "t8"),
    "elbow": ("lateral", "medial"),
    "wrist": ("radial", "ulnar"),
    "hand": ("radial", "ulnar"),
}


@dataclass(frozen=True)
class MarkerMap:
    """Which marker labels define the landmarks (loaded from TOML).

    Attributes:
        side: ``"right"`` or ``"left"`` arm.
        prefix: Prepended to every label (e.g. ``"Daphnee:"``).
        thorax: Role → label for ``ij``, ``px``, ``c7``, ``t8`` (empty unless
            ``thorax_frame == "isb"``).
        up: ``"lab"`` or ``"thorax"`` (see the module docstring; ISB frame only).
        lab_up: Laboratory vertical in the file's axes (unit vector).
        shoulder_method: ``"functional"`` (sphere fit of the elbow centre, or
            of the lateral epicondyle marker without a medial one, in the
            base frame), ``"score"`` (SCoRE with an upper-arm marker
            cluster) or ``"marker"`` (a marker plus an offset).
        shoulder_marker: Label of the acromion marker (required for
            ``"marker"``; otherwise used, if given, for the shoulder
            displacement and the moving-shoulder option).
        shoulder_offset: Offset from the shoulder marker to the shoulder
            centre in the base frame axes [m].
        shoulder_cluster: Labels of at least three upper-arm markers moving
            rigidly with the humerus, required for ``"score"``.
        elbow: Role → label for ``lateral`` and, if given, ``medial`` epicondyle.
        wrist: Role → label for ``radial`` and/or ``ulnar`` styloid.
        hand: Role → label for ``radial``, ``ulnar`` metacarpal markers (in
            the static trial only when ``hand_cluster`` is given; empty with
            ``hand_marker``).
        hand_tip: Label of a distal hand marker whose distance to the wrist
            centre is the hand length, or ``None``.
        hand_length: Hand length [m] given explicitly, or ``None``.
        max_missing_fraction: Largest fraction of frames a required marker
            may miss.
        source: The TOML file.
        thorax_frame: ``"isb"`` (thorax markers), ``"lab"`` (laboratory
            axes) or ``"markers"`` (three or more markers on a fixed object).
        thorax_markers: Labels of the fixed-object markers (``"markers"``).
        forward: The subject's forward direction in the file's axes (unit,
            orthogonal to ``lab_up``; ``"lab"`` and ``"markers"`` frames).
        shoulder_width: Shoulder width [m] given for a frame without a
            sternum (places the mid-sagittal plane), or ``None``.
        height: Subject height [m] for the anthropometric checks, or ``None``.
        elbow_width: Distance between the two epicondyle marker centres [m]
            (lateral-only elbow), or ``None``.
        elbow_axis: ``"functional"`` or ``"plane"`` (lateral-only elbow), or ``None``.
        upper_arm_markers: Upper-arm markers of the humerus technical frame
            (functional elbow axis).
        wrist_width: Distance between the styloid marker centres [m] (one styloid), or ``None``.
        wrist_plane: Forearm marker giving the plane of the wrist centre (one styloid), or ``None``.
        hand_cluster: Labels of a rigid hand cluster (calibrated on a static trial).
        hand_marker: Label of a single hand marker on the hand's long axis, or ``None``.
    """

    side: str
    prefix: str
    thorax: dict
    up: str
    lab_up: np.ndarray
    shoulder_method: str
    shoulder_marker: str | None
    shoulder_offset: np.ndarray
    elbow: dict
    wrist: dict
    hand: dict
    hand_tip: str | None = None
    hand_length: float | None = None
    max_missing_fraction: float = 0.5
    source: str | None = None
    shoulder_cluster: tuple[str, ...] = ()
    thorax_frame: str = "isb"
    thorax_markers: tuple[str, ...] = ()
    forward: np.ndarray | None = None
    shoulder_width: float | None = None
    height: float | None = None
    elbow_width: float | None = None
    elbow_axis: str | None = None
    upper_arm_markers: tuple[str, ...] = ()
    wrist_width: float | None = None
    wrist_plane: str | None = None
    hand_cluster: tuple[str, ...] = ()
    hand_marker: str | None = None

    def label(self, name: str) -> str:
        """Full C3D label of a marker name of the map (prefix added)."""
        return f"{self.prefix}{name}"

    @property
    def lateral_only_elbow(self) -> bool:
        """True when the elbow centre comes from the lateral marker alone."""
        return "medial" not in self.elbow

    @property
    def one_styloid_wrist(self) -> bool:
        """True when the wrist centre comes from one styloid marker and a width."""
        return len(self.wrist) == 1

    def required_labels(self) -> list[str]:
        """Every label the map needs in the trial (prefix included)."""
        names = [*self.thorax.values(), *self.thorax_markers, *self.elbow.values(), *self.wrist.values()]
        names.extend(self.hand_cluster if self.hand_cluster else self.hand.values())
        if self.hand_marker:
            names.append(self.hand_marker)
        if self.wrist_plane:
            names.append(self.wrist_plane)
        names.extend(self.upper_arm_markers)
        if self.shoulder_method == "marker" and self.shoulder_marker:
            names.append(self.shoulder_marker)
        if self.shoulder_method == "score":
            names.extend(self.shoulder_cluster)
        return [self.label(n) for n in dict.fromkeys(names)]

    def optional_labels(self) -> list[str]:
        """Labels used when present (acromion for a functional shoulder, hand tip, upper-arm cluster)."""
        names = []
        if self.shoulder_method in ("functional", "score") and self.shoulder_marker:
            names.append(self.shoulder_marker)
        if self.hand_tip:
            names.append(self.hand_tip)
        if self.shoulder_method == "functional":
            names.extend(self.shoulder_cluster)  # SCoRE cross-check of the sphere fit
        return [self.label(n) for n in dict.fromkeys(names)]

    def roles(self) -> dict[str, str]:
        """Landmark role (TOML key) → marker name, for the roles that must be distinct markers."""
        out = {f"thorax.{k}": v for k, v in self.thorax.items()}
        out.update({f"thorax.markers[{i}]": v for i, v in enumerate(self.thorax_markers)})
        out.update({f"elbow.{k}": v for k, v in self.elbow.items()})
        out.update({f"wrist.{k}": v for k, v in self.wrist.items()})
        if not self.hand_cluster:
            out.update({f"hand.{k}": v for k, v in self.hand.items()})
        out.update({f"hand.cluster[{i}]": v for i, v in enumerate(self.hand_cluster)})
        if self.hand_marker:
            out["hand.marker"] = self.hand_marker
        if self.hand_tip and self.hand_tip != self.hand_marker:
            out["hand.tip"] = self.hand_tip
        if self.wrist_plane:
            out["wrist.forearm"] = self.wrist_plane
        out.update({f"elbow.upper_arm[{i}]": v for i, v in enumerate(self.upper_arm_markers)})
        if self.shoulder_marker:
            out["shoulder.marker"] = self.shoulder_marker
        return out


def _vector(value, path: str, key: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise SetupError(f"expected 3 numbers, got {value!r}", path=path, key=key) from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise SetupError(f"expected 3 finite numbers, got {value!r}", path=path, key=key)
    return v


#: Marker maps shipped with the package (``armik_pin/data/<name>.toml``), by name.
SHIPPED_MARKER_MAPS = ("bioptim_exo_right_arm", "chair_hand_cluster", "plugin_gait_upper_limb", "pyomeca_right_arm")


def shipped_marker_map(name: str) -> Path:
    """Path of a marker map shipped with armik-pin.

    Raises:
        SetupError: ``name`` is not a shipped map (the message lists them).
    """
    if name not in SHIPPED_MARKER_MAPS:
        raise SetupError(f"marker map {name!r} not in {list(SHIPPED_MARKER_MAPS)}")
    return Path(__file__).resolve().parent.parent / "data" / f"{name}.toml"


#: Base-frame kinds of the ``[thorax]`` table.
THORAX_FRAMES = ("isb", "lab", "markers")
#: Lateral-only elbow axis methods of the ``[elbow]`` table.
ELBOW_AXES = ("functional", "plane")

_AXIS_NAMES = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
               "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}  # fmt: skip


def _direction(value, path: str, key: str) -> np.ndarray:
    """A unit direction from a named laboratory axis (``"+z"``, ``"-y"``, ...) or 3 numbers."""
    if isinstance(value, str):
        v = _AXIS_NAMES.get(value.strip().lower())
        if v is None:
            raise SetupError(f"{value!r} is not an axis name; expected one of {list(_AXIS_NAMES)} or 3 numbers",
                             path=path, key=key)  # fmt: skip
        return np.array(v)
    v = _vector(value, path, key)
    if np.linalg.norm(v) < 1e-9:
        raise SetupError("must be a non-zero vector", path=path, key=key)
    return v / np.linalg.norm(v)


def _expand(name: str, side: str) -> str:
    """Replace ``{side}`` in a label by ``R`` (right arm) or ``L`` (left arm)."""
    return name.replace("{side}", "R" if side == "right" else "L")


def load_marker_map(path: str | Path, side: str | None = None) -> MarkerMap:
    """Load a marker map TOML file.

    Args:
        path: The TOML file (format in the README), or the name of a shipped
            map (:data:`SHIPPED_MARKER_MAPS`, e.g. ``"pyomeca_right_arm"`` for
            ``armik_pin/data/pyomeca_right_arm.toml``).
        side: ``"right"`` or ``"left"`` to override the map's ``side``
            (labels written with ``{side}`` become ``R...`` or ``L...``).

    Returns:
        The marker map.

    Raises:
        SetupError: The file is missing, not TOML, a key is missing or wrong,
            or one marker is given for two roles (the message names the keys).
    """
    if str(path) in SHIPPED_MARKER_MAPS:
        path = shipped_marker_map(str(path))
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise SetupError(f"marker map file does not exist (shipped maps: {list(SHIPPED_MARKER_MAPS)})", path=src)
    from ..io.textfile import parse_toml, read_text

    doc = parse_toml(read_text(path, lambda m: SetupError(m, path=src), "marker map file"), lambda m: SetupError(m, path=src))
    known = {"side", "prefix", "max_missing_fraction", "height", "thorax", "shoulder", "elbow", "wrist", "hand"}
    for k in doc:
        if k not in known:
            raise SetupError(f"unknown key; expected one of {sorted(known)}", path=src, key=k)

    map_side = doc.get("side", "right")
    if map_side not in ("right", "left"):
        raise SetupError(f"{map_side!r} not in ['left', 'right']", path=src, key="side")
    if side is not None and side not in ("right", "left"):
        raise SetupError(f"side override {side!r} not in ['left', 'right']", path=src)
    side = map_side if side is None else side

    def table(name: str) -> dict:
        value = doc.get(name)
        if not isinstance(value, dict):
            raise SetupError(f"missing table [{name}]", path=src, key=name)
        return value

    def check_keys(name: str, allowed: tuple[str, ...]) -> dict:
        tab = table(name)
        for k in tab:
            if k not in allowed:
                raise SetupError(f"unknown key; expected one of {sorted(allowed)}", path=src, key=f"{name}.{k}")
        return tab

    def label(tab: dict, name: str, role: str, required: bool = True) -> str | None:
        value = tab.get(role)
        if value is None and not required:
            return None
        if not isinstance(value, str) or not value:
            raise SetupError(f"missing marker label (a string) for {role!r}", path=src, key=f"{name}.{role}")
        return _expand(value, side)

    def label_list(tab: dict, name: str, role: str, least: int) -> tuple[str, ...]:
        value = tab.get(role, [])
        if not isinstance(value, list) or not all(isinstance(c, str) and c for c in value):
            raise SetupError("must be a list of marker labels", path=src, key=f"{name}.{role}")
        out = tuple(_expand(c, side) for c in value)
        if value and len(set(out)) < least:
            raise SetupError(f"needs at least {least} distinct markers, got {list(value)}", path=src,
                             key=f"{name}.{role}")  # fmt: skip
        return out

    def length(tab: dict, name: str, key: str, lo: float, hi: float) -> float | None:
        value = tab.get(key)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (lo < value < hi):
            raise SetupError(f"must be a length in ({lo:g}, {hi:g}) m, got {value!r}", path=src, key=f"{name}.{key}")
        return float(value)

    prefix = doc.get("prefix", "")
    if not isinstance(prefix, str):
        raise SetupError("must be a string", path=src, key="prefix")
    prefix = _expand(prefix, side)
    frac = doc.get("max_missing_fraction", 0.5)
    if not isinstance(frac, (int, float)) or not (0.0 <= frac < 1.0):
        raise SetupError(f"must be a number in [0, 1), got {frac!r}", path=src, key="max_missing_fraction")
    height = doc.get("height")
    if height is not None:
        if isinstance(height, bool) or not isinstance(height, (int, float)) or not (0.5 < height < 2.6):
            raise SetupError(f"must be a body height in (0.5, 2.6) m, got {height!r}", path=src, key="height")
        height = float(height)

    # --- thorax / base frame ---------------------------------------------------
    th = check_keys("thorax", ("frame", "ij", "px", "c7", "t8", "up", "lab_up", "vertical", "forward", "markers",
                               "shoulder_width"))  # fmt: skip
    frame = th.get("frame", "isb")
    if frame not in THORAX_FRAMES:
        raise SetupError(f"{frame!r} not in {list(THORAX_FRAMES)}", path=src, key="thorax.frame")
    thorax: dict = {}
    if frame == "isb":
        for role in _ROLES["thorax"]:
            thorax[role] = label(th, "thorax", role)
    else:
        for role in (*_ROLES["thorax"], "up"):
            if role in th:
                raise SetupError(f"not used with frame = {frame!r} (ISB thorax markers only)", path=src,
                                 key=f"thorax.{role}")  # fmt: skip
    up = th.get("up", "lab")
    if up not in ("lab", "thorax"):
        raise SetupError(f"{up!r} not in ['lab', 'thorax']", path=src, key="thorax.up")
    if "lab_up" in th and "vertical" in th:
        raise SetupError("give either lab_up or vertical (the same thing), not both", path=src, key="thorax.vertical")
    vkey = "vertical" if "vertical" in th else "lab_up"
    lab_up = _direction(th.get(vkey, [0.0, 0.0, 1.0]), src, f"thorax.{vkey}")
    forward = None
    objects: tuple[str, ...] = ()
    if frame != "isb":
        if "forward" not in th:
            raise SetupError(f"frame = {frame!r} needs the subject's forward direction (e.g. forward = \"+x\")",
                             path=src, key="thorax.forward")  # fmt: skip
        f = _direction(th["forward"], src, "thorax.forward")
        f = f - (f @ lab_up) * lab_up
        if np.linalg.norm(f) < 0.5:
            raise SetupError("forward must not be (nearly) parallel to the vertical", path=src, key="thorax.forward")
        forward = f / np.linalg.norm(f)
    elif "forward" in th:
        raise SetupError("forward is given by the thorax markers with frame = 'isb'", path=src, key="thorax.forward")
    if frame == "markers":
        objects = label_list(th, "thorax", "markers", 3)
        if len(objects) < 3:
            raise SetupError("frame = 'markers' needs at least 3 markers on a fixed object", path=src,
                             key="thorax.markers")  # fmt: skip
    elif "markers" in th:
        raise SetupError("only used with frame = 'markers'", path=src, key="thorax.markers")
    shoulder_width = length(th, "thorax", "shoulder_width", 0.1, 0.8)
    if shoulder_width is not None and frame == "isb":
        raise SetupError("the thorax markers give the shoulder width with frame = 'isb'", path=src,
                         key="thorax.shoulder_width")  # fmt: skip

    # --- shoulder --------------------------------------------------------------
    sh = check_keys("shoulder", ("method", "marker", "offset", "cluster"))
    method = sh.get("method", "functional")
    if method not in SHOULDER_METHODS:
        raise SetupError(f"{method!r} not in {list(SHOULDER_METHODS)}", path=src, key="shoulder.method")
    marker = label(sh, "shoulder", "marker", required=False) if "marker" in sh else None
    if method == "marker" and marker is None:
        raise SetupError("method 'marker' needs a marker label", path=src, key="shoulder.marker")
    offset = _vector(sh.get("offset", [0.0, 0.0, 0.0]), src, "shoulder.offset")
    cluster = label_list(sh, "shoulder", "cluster", 3)
    if method == "score" and len(set(cluster)) < 3:
        raise SetupError(
            f"method 'score' needs at least 3 distinct upper-arm cluster markers, got {list(cluster)}",
            path=src,
            key="shoulder.cluster",
        )

    # --- elbow -------------------------------------------------------------------
    el = check_keys("elbow", ("lateral", "medial", "width", "axis", "upper_arm"))
    elbow = {"lateral": label(el, "elbow", "lateral")}
    medial = label(el, "elbow", "medial", required=False)
    elbow_width = length(el, "elbow", "width", 0.02, 0.2)
    axis = el.get("axis")
    upper_arm = label_list(el, "elbow", "upper_arm", 1)
    if medial is not None:
        elbow["medial"] = medial
        for k in ("width", "axis", "upper_arm"):
            if k in el:
                raise SetupError("only used without a medial marker (lateral-only elbow)", path=src, key=f"elbow.{k}")
    else:
        if axis is None:
            axis = "functional" if upper_arm else "plane"
        if axis not in ELBOW_AXES:
            raise SetupError(f"{axis!r} not in {list(ELBOW_AXES)}", path=src, key="elbow.axis")
        if axis == "functional" and not upper_arm:
            raise SetupError(
                "axis = 'functional' needs at least one upper-arm marker (upper_arm = [...]) for the humerus "
                "technical frame (with the shoulder centre and the lateral marker)", path=src, key="elbow.upper_arm")
        if axis == "plane" and elbow_width is None:
            raise SetupError(
                "a lateral-only elbow needs medial = ..., or width = <distance between the epicondyle marker "
                "centres [m]> (axis = 'plane'), or axis = 'functional' with upper_arm = [...]",
                path=src, key="elbow.medial")  # fmt: skip
        if axis == "plane" and upper_arm:
            raise SetupError("only used with axis = 'functional'", path=src, key="elbow.upper_arm")

    # --- wrist -------------------------------------------------------------------
    wr = check_keys("wrist", ("radial", "ulnar", "width", "forearm"))
    wrist = {r: v for r in ("radial", "ulnar") if (v := label(wr, "wrist", r, required=False)) is not None}
    wrist_width = length(wr, "wrist", "width", 0.02, 0.15)
    wrist_plane = label(wr, "wrist", "forearm", required=False) if "forearm" in wr else None
    if not wrist:
        raise SetupError("missing marker label (a string) for 'radial' (and 'ulnar')", path=src, key="wrist.radial")
    if len(wrist) == 2:
        for k in ("width", "forearm"):
            if k in wr:
                raise SetupError("only used with one styloid marker", path=src, key=f"wrist.{k}")
    else:
        if wrist_width is None or wrist_plane is None:
            missing = "width" if wrist_width is None else "forearm"
            raise SetupError(
                f"one styloid marker ({next(iter(wrist))}) needs width = <distance between the styloid marker "
                f"centres [m]> and forearm = <a forearm marker on the joint centre's side of the line elbow-styloid>",
                path=src, key=f"wrist.{missing}")  # fmt: skip
        if "medial" not in elbow and axis == "functional":
            raise SetupError(
                "a one-styloid wrist needs the elbow centre first: give the medial epicondyle or use "
                "axis = 'plane' with width", path=src, key="wrist.width")  # fmt: skip

    # --- hand --------------------------------------------------------------------
    ht = check_keys("hand", ("radial", "ulnar", "tip", "length", "cluster", "marker"))
    hand_cluster = label_list(ht, "hand", "cluster", 3)
    if "cluster" in ht and len(hand_cluster) < 3:
        raise SetupError("a hand cluster needs at least 3 markers", path=src, key="hand.cluster")
    hand_marker = label(ht, "hand", "marker", required=False) if "marker" in ht else None
    hand = {}
    if hand_marker is not None:
        for k in ("radial", "ulnar", "cluster"):
            if k in ht:
                raise SetupError("not used with one hand marker (hand.marker)", path=src, key=f"hand.{k}")
    else:
        hand = {r: label(ht, "hand", r) for r in _ROLES["hand"]}
    tip = label(ht, "hand", "tip", required=False) if "tip" in ht else None
    hlen = ht.get("length")
    if hlen is not None and (not isinstance(hlen, (int, float)) or not (0.0 < hlen < 0.5)):
        raise SetupError(f"hand length must be in (0, 0.5) m, got {hlen!r}", path=src, key="hand.length")
    mm = MarkerMap(
        side=side,
        prefix=prefix,
        thorax=thorax,
        up=up,
        lab_up=lab_up,
        shoulder_method=method,
        shoulder_marker=marker,
        shoulder_offset=offset,
        elbow=elbow,
        wrist=wrist,
        hand=hand,
        hand_tip=tip,
        hand_length=None if hlen is None else float(hlen),
        max_missing_fraction=float(frac),
        source=src,
        shoulder_cluster=cluster,
        thorax_frame=frame,
        thorax_markers=objects,
        forward=forward,
        shoulder_width=shoulder_width,
        height=height,
        elbow_width=elbow_width,
        elbow_axis=None if medial is not None else axis,
        upper_arm_markers=upper_arm,
        wrist_width=wrist_width,
        wrist_plane=wrist_plane,
        hand_cluster=hand_cluster,
        hand_marker=hand_marker,
    )
    seen: dict[str, str] = {}
    for key, name in mm.roles().items():
        if name in seen:
            raise SetupError(
                f"marker {name!r} is given for two roles, {seen[name]} and {key}: each landmark needs its own marker",
                path=src, key=key)  # fmt: skip
        seen[name] = key
    return mm


@dataclass
class Landmarks:
    """Anatomical landmarks of a trial, in the thorax frame (see the module docstring).

    Attributes:
        t: Sample times [s], shape (N,).
        thorax_rotation: Laboratory←thorax rotations, shape (N, 3, 3).
        thorax_origin: Thorax-frame origin (the ``ij`` marker) in the laboratory [m], (N, 3).
        elbow: Elbow centre in the thorax frame [m], (N, 3).
        wrist: Wrist centre in the thorax frame [m], (N, 3).
        hand_rotation: Thorax←hand rotations, (N, 3, 3).
        hand_tip: Distal hand marker in the thorax frame [m], (N, 3), or ``None``.
        metacarpal_mid: Midpoint of the two metacarpal markers in the thorax frame [m], (N, 3).
        shoulder_marker: Shoulder marker (plus offset) in the thorax frame [m], (N, 3), or ``None``.
        trunk_tilt: Angle between the ISB thorax up axis and the laboratory vertical [rad], (N,).
        cluster_rotation: Thorax←cluster rotations of the upper-arm cluster, (N, 3, 3), or ``None``.
        cluster_origin: Cluster frame origin in the thorax frame [m], (N, 3), or ``None``.
        filled: Samples where any used marker was filled by the spline, (N,) bool.
        missing: Samples where any landmark is NaN, (N,) bool.
        gaps: Per label, the (start, stop) sample runs that stayed missing.
        filled_runs: Per label, the (start, stop) runs that were filled.
        elbow_lateral: Lateral epicondyle marker in the base frame [m], (N, 3),
            when there is no medial one (else ``None``).
        points: Every marker used, by label, in the base frame [m], (N, 3).
        frame_description: How the base frame was defined (for the report).
        assumptions: Assumptions the layout forces (for the report).
        elbow_fit: :class:`armik_pin.mocap.joint_centres.ElbowFit` of a lateral-only elbow.
        hand_calibration: How the hand frame was obtained (cluster / one marker), or ``None``.
        pending: The elbow (and what depends on it) waits for the shoulder
            centre (:func:`complete_landmarks`).
        hand_template: Hand cluster calibration (marker coordinates in the
            hand frame [m] (K, 3), metacarpal midpoint in it [m] (3,)), or ``None``.
        source: The marker file, for messages.
    """

    t: np.ndarray
    thorax_rotation: np.ndarray
    thorax_origin: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    hand_rotation: np.ndarray
    hand_tip: np.ndarray | None
    metacarpal_mid: np.ndarray
    shoulder_marker: np.ndarray | None
    trunk_tilt: np.ndarray
    filled: np.ndarray
    missing: np.ndarray
    gaps: dict = field(default_factory=dict)
    filled_runs: dict = field(default_factory=dict)
    cluster_rotation: np.ndarray | None = None
    cluster_origin: np.ndarray | None = None
    elbow_lateral: np.ndarray | None = None
    points: dict = field(default_factory=dict)
    frame_description: str = ""
    assumptions: list = field(default_factory=list)
    elbow_fit: object | None = None
    hand_calibration: str | None = None
    pending: bool = False
    hand_template: tuple | None = None
    source: str | None = None

    @property
    def sphere_points(self) -> np.ndarray:
        """Points a functional (sphere-fit) shoulder centre is fitted to, base frame [m], (N, 3).

        The elbow centre, or without a medial epicondyle marker the lateral
        one (fixed on the humerus too, so it turns about the same centre).
        """
        return self.elbow_lateral if self.elbow_lateral is not None else self.elbow


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def thorax_frames(
    ij: npt.ArrayLike,
    px: npt.ArrayLike,
    c7: npt.ArrayLike,
    t8: npt.ArrayLike,
    up: str = "lab",
    lab_up: npt.ArrayLike = (0.0, 0.0, 1.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thorax frames from the four ISB thorax markers.

    Args:
        ij: Incisura jugularis in the laboratory [m], (N, 3).
        px: Processus xiphoideus [m], (N, 3).
        c7: Spinous process of C7 (or T1) [m], (N, 3).
        t8: Spinous process of T8 (or T10) [m], (N, 3).
        up: ``"lab"`` (z = laboratory vertical) or ``"thorax"`` (z = ISB Y_t).
        lab_up: Laboratory vertical in the file's axes.

    Returns:
        (rotation laboratory←thorax (N, 3, 3), origin in the laboratory (N, 3),
        trunk tilt [rad] (N,): angle between ISB Y_t and the laboratory vertical).
    """
    ij, px, c7, t8 = (np.asarray(a, dtype=float).reshape(-1, 3) for a in (ij, px, c7, t8))
    g = np.asarray(lab_up, dtype=float)
    g = g / np.linalg.norm(g)
    y_t = _unit((ij + c7) / 2.0 - (px + t8) / 2.0)
    z_t = _unit(np.cross(ij - c7, y_t))
    x_t = np.cross(y_t, z_t)
    tilt = np.arccos(np.clip(y_t @ g, -1.0, 1.0))
    if up == "thorax":
        ex, ey, ez = x_t, -z_t, y_t
    else:
        ez = np.broadcast_to(g, x_t.shape)
        ex = _unit(x_t - (x_t @ g)[:, None] * g)
        ey = np.cross(ez, ex)
    rot = np.stack([ex, ey, ez], axis=2)
    return rot, ij, tilt


def hand_frames(wrist: npt.ArrayLike, radial: npt.ArrayLike, ulnar: npt.ArrayLike) -> np.ndarray:
    """Hand orientations from the wrist centre and two metacarpal markers.

    Args:
        wrist: Wrist centre [m], (N, 3).
        radial: Radial (index-side) metacarpal marker [m], (N, 3).
        ulnar: Ulnar (little-finger-side) metacarpal marker [m], (N, 3).

    Returns:
        Rotations frame←hand (the frame the inputs are in), (N, 3, 3):
        z proximal (metacarpal midpoint → wrist), x towards the radial
        marker orthogonal to z, y = z × x.
    """
    w, r, u = (np.asarray(a, dtype=float).reshape(-1, 3) for a in (wrist, radial, ulnar))
    ez = _unit(w - (r + u) / 2.0)
    d = r - u
    ex = _unit(d - np.sum(d * ez, axis=1, keepdims=True) * ez)
    ey = np.cross(ez, ex)
    return np.stack([ex, ey, ez], axis=2)


def cluster_frames(points: npt.ArrayLike, min_markers: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Poses of a (nearly) rigid marker cluster.

    The cluster's shape (marker coordinates in its own frame) is the mean
    shape over the trial: first the frame with the most markers seen gives
    it, each frame's pose is the least-squares rigid fit (Kabsch/SVD) of
    that shape to the markers seen, then the shape is re-averaged in the
    fitted frames and the poses fitted again. The cluster frame's axes are
    those of the input frame at the reference frame, its origin the shape's
    centroid.

    Args:
        points: Cluster markers [m], (N, K, 3), NaN where not seen.
        min_markers: Fewest markers (non-collinear) needed for a pose.

    Returns:
        (rotations input←cluster (N, 3, 3), origins (N, 3)); NaN where fewer
        than ``min_markers`` markers are seen.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[1] < min_markers:
        raise InputError(f"cluster points must have shape (N, K >= {min_markers}, 3), got {p.shape}")
    seen = np.all(np.isfinite(p), axis=2)
    if not np.any(seen.sum(axis=1) >= min_markers):
        raise InputError(f"no frame sees {min_markers} markers of the cluster")
    ref = int(np.argmax(seen.sum(axis=1)))
    shape = p[ref] - np.nanmean(p[ref], axis=0)
    rot, org = fit_rigid(shape, p, min_markers)
    local = np.einsum("nji,nkj->nki", rot, p - org[:, None, :])
    with np.errstate(all="ignore"):
        counts = np.sum(np.isfinite(local[..., 0]), axis=0)
        mean = np.nanmean(np.where(np.isfinite(local), local, np.nan), axis=0)
    shape = np.where(counts[:, None] > 0, mean, shape)
    shape = shape - shape.mean(axis=0)
    return fit_rigid(shape, p, min_markers)


def fit_rigid(shape: npt.ArrayLike, points: npt.ArrayLike, min_markers: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid poses (Kabsch/SVD) of a known marker shape.

    Args:
        shape: Marker coordinates in the body's own frame [m], (K, 3).
        points: Observed markers [m], (N, K, 3), NaN where not seen.
        min_markers: Fewest (non-collinear) markers seen for a pose.

    Returns:
        (rotations input←body (N, 3, 3), origins (N, 3)) with
        ``points[k, i] ≈ R_k shape[i] + o_k``; NaN where fewer than
        ``min_markers`` markers are seen or they are collinear.
    """
    shape = np.asarray(shape, dtype=float)
    p = np.asarray(points, dtype=float)
    if p.ndim != 3 or p.shape[1:] != shape.shape or shape.ndim != 2 or shape.shape[1] != 3:
        raise InputError(f"points must have shape (N, {shape.shape[0]}, 3) for a shape {shape.shape}, got {p.shape}")
    n = p.shape[0]
    seen = np.all(np.isfinite(p), axis=2)
    rot = np.full((n, 3, 3), np.nan)
    org = np.full((n, 3), np.nan)
    for k in range(n):
        m = seen[k] & np.all(np.isfinite(shape), axis=1)
        if m.sum() < min_markers:
            continue
        a, b = shape[m], p[k, m]
        ca, cb = a.mean(axis=0), b.mean(axis=0)
        h = (a - ca).T @ (b - cb)
        u, sv, vt = np.linalg.svd(h)
        if sv[1] < 1e-9 * max(sv[0], 1e-300):
            continue  # collinear markers: rotation about their line unknown
        d = np.sign(np.linalg.det(vt.T @ u.T))
        r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
        rot[k] = r
        org[k] = cb - r @ ca
    return rot, org


def _to_thorax(rot: np.ndarray, origin: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.einsum("nji,nj->ni", rot, p - origin)


#: Two roles whose markers stay closer than this in every frame are the
#: same marker under two labels [m].
COINCIDENT_DISTANCE = 1e-3


def _base_frames(traj: dict, mmap: MarkerMap, n: int, src) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Laboratory←base rotations, origins, trunk tilt and a description of the base frame."""
    if mmap.thorax_frame == "isb":
        th = mmap.thorax
        m = {r: traj[mmap.label(v)] for r, v in th.items()}
        rot, origin, tilt = thorax_frames(m["ij"], m["px"], m["c7"], m["t8"], up=mmap.up, lab_up=mmap.lab_up)
        text = (f"base frame: ISB thorax ({th['ij']}, {th['px']}, {th['c7']}, {th['t8']}), "
                f"z = {'laboratory vertical' if mmap.up == 'lab' else 'ISB Y_t'}")  # fmt: skip
        return rot, origin, tilt, text
    ez = mmap.lab_up
    ex = mmap.forward
    r0 = np.column_stack([ex, np.cross(ez, ex), ez])  # laboratory <- base at rest
    tilt = np.full(n, np.nan)
    if mmap.thorax_frame == "lab":
        rot = np.broadcast_to(r0, (n, 3, 3)).copy()
        text = (f"base frame: laboratory axes (vertical {np.round(ez, 3).tolist()}, forward "
                f"{np.round(ex, 3).tolist()} in the file's axes), no thorax markers")  # fmt: skip
        return rot, np.zeros((n, 3)), tilt, text
    pts = np.stack([traj[mmap.label(c)] for c in mmap.thorax_markers], axis=1)
    try:
        rc, oc = cluster_frames(pts)
    except InputError as exc:
        raise RecordingError(f"fixed-object markers {list(mmap.thorax_markers)}: {exc}", path=src) from None
    # Rigidity and motion of the object, reported.
    shape = np.einsum("nji,nkj->nki", rc, pts - oc[:, None, :])
    dev = np.linalg.norm(shape - np.nanmedian(shape, axis=0), axis=2)
    with np.errstate(all="ignore"):
        rms = float(np.sqrt(np.nanmean(dev**2)))
        ref = np.nanmedian(oc, axis=0)
        move = float(np.nanmax(np.linalg.norm(oc - ref, axis=1)))
        rmed = rc[np.flatnonzero(np.all(np.isfinite(rc.reshape(n, 9)), axis=1))]
        turn = np.nanmax(np.arccos(np.clip((np.einsum("nii->n", np.einsum("ij,njk->nik", rmed[len(rmed) // 2].T, rmed))
                                            - 1.0) / 2.0, -1.0, 1.0)))  # fmt: skip
    rot = np.einsum("nij,jk->nik", rc, r0)
    text = (f"base frame: markers on a fixed object {list(mmap.thorax_markers)} (axes: vertical "
            f"{np.round(ez, 3).tolist()}, forward {np.round(ex, 3).tolist()} at the middle frame; rigid to "
            f"{rms * 1000:.2f} mm RMS; moved up to {move * 100:.2f} cm and {np.degrees(turn):.1f} deg), no thorax markers")
    return rot, oc, tilt, text


def _check_coincident(traj: dict, mmap: MarkerMap, src) -> None:
    roles = [(k, mmap.label(v)) for k, v in mmap.roles().items() if mmap.label(v) in traj]
    for i, (ka, la) in enumerate(roles):
        for kb, lb in roles[i + 1:]:
            d = np.linalg.norm(traj[la] - traj[lb], axis=1)
            d = d[np.isfinite(d)]
            if d.size and np.all(d < COINCIDENT_DISTANCE):
                raise RecordingError(
                    f"markers {la!r} ({ka}) and {lb!r} ({kb}) are the same point in every frame (within "
                    f"{COINCIDENT_DISTANCE * 1000:g} mm): one marker cannot give two landmarks",
                    path=src, column=lb)  # fmt: skip


def _hand_template(static: MarkerData, mmap: MarkerMap, fill_gap: int) -> tuple[np.ndarray, np.ndarray, str]:
    """Hand cluster calibrated on a static trial: marker coordinates in the anatomical hand frame.

    Returns:
        (cluster marker coordinates in the hand frame, origin at the wrist
        centre [m] (K, 3); metacarpal midpoint in the hand frame [m] (3,);
        report text).
    """
    from dataclasses import replace

    src = static.source
    # Only the wrist centre and the hand matter here: no shoulder markers needed.
    smap = replace(mmap, hand_cluster=(), hand_tip=None, shoulder_method="functional", shoulder_marker=None,
                   shoulder_cluster=())  # fmt: skip
    missing = [smap.label(v) for v in smap.hand.values() if smap.label(v) not in static.labels]
    missing += [smap.label(c) for c in mmap.hand_cluster if smap.label(c) not in static.labels]
    if missing:
        raise RecordingError(
            f"the static trial must show the hand cluster and the anatomical hand markers; {missing} are not in it "
            f"(its labels are {list(static.labels)})", path=src)  # fmt: skip
    lm = compute_landmarks(static, smap, fill_gap=fill_gap)
    if lm.pending:
        if smap.one_styloid_wrist:
            raise RecordingError(
                "the static calibration needs the wrist centre without the shoulder centre: give both styloids, or "
                "a medial epicondyle marker", path=src)  # fmt: skip
        p = lm.points
        lm.hand_rotation = hand_frames(lm.wrist, p[smap.label(smap.hand["radial"])], p[smap.label(smap.hand["ulnar"])])
        lm.metacarpal_mid = (p[smap.label(smap.hand["radial"])] + p[smap.label(smap.hand["ulnar"])]) / 2.0
    cl = np.stack([_to_thorax(lm.thorax_rotation, lm.thorax_origin, static.marker(mmap.label(c)))
                   for c in mmap.hand_cluster], axis=1)  # fmt: skip
    rh = lm.hand_rotation
    local = np.einsum("nji,nkj->nki", rh, cl - lm.wrist[:, None, :])
    mid = np.einsum("nji,nj->ni", rh, lm.metacarpal_mid - lm.wrist)
    ok = np.all(np.isfinite(local.reshape(len(local), -1)), axis=1) & np.all(np.isfinite(mid), axis=1)
    if ok.sum() < 1:
        raise RecordingError("no frame of the static trial shows the hand cluster and the hand markers together", path=src)
    template = np.median(local[ok], axis=0)
    spread = float(np.sqrt(np.mean(np.sum((local[ok] - template) ** 2, axis=2))))
    text = (f"hand frame: cluster {list(mmap.hand_cluster)} calibrated on the static trial {src} ({int(ok.sum())} "
            f"frames, anatomical frame from {list(mmap.hand.values())} and the wrist centre; cluster spread in it "
            f"{spread * 1000:.2f} mm RMS)")  # fmt: skip
    return template, np.median(mid[ok], axis=0), text


def compute_landmarks(
    markers: MarkerData,
    marker_map: MarkerMap,
    fill_gap: int = 0,
    static: MarkerData | None = None,
    shoulder: npt.ArrayLike | None = None,
) -> Landmarks:
    """Landmarks of a trial in the base frame.

    Args:
        markers: The markers (laboratory frame, metres).
        marker_map: Which labels give which landmark.
        fill_gap: Fill gaps of at most this many samples with a cubic spline
            (:func:`armik_pin.mocap.c3d.fill_gaps`); the samples are flagged in
            :attr:`Landmarks.filled`. 0: no filling.
        static: Static trial calibrating a hand cluster (``[hand] cluster``).
        shoulder: Shoulder centre in the base frame [m], (3,) or (N, 3), for a
            lateral-only elbow; without it such landmarks stay ``pending``
            (:func:`complete_landmarks`).

    Returns:
        The landmarks (NaN where a marker they need is missing).

    Raises:
        RecordingError: A label of the map is not in the file (lists the
            file's labels), a marker is never seen, a required marker is
            missing in more than ``max_missing_fraction`` of the frames, two
            roles are the same marker, or a hand cluster has no static trial.
    """
    src = markers.source
    n = len(markers)
    if marker_map.hand_cluster and static is None:
        raise RecordingError(
            f"[hand] cluster = {list(marker_map.hand_cluster)} needs a static trial (--static) showing the cluster "
            f"with the anatomical hand markers {list(marker_map.hand.values())}: without it the cluster's "
            f"orientation on the hand is unknown", path=src)  # fmt: skip
    required = [lab for lab in marker_map.required_labels()
                if not (marker_map.hand_cluster and lab in [marker_map.label(v) for v in marker_map.hand.values()])]
    labels_present = set(markers.labels)
    unknown = [lab for lab in required if lab not in labels_present]
    if unknown:
        raise RecordingError(
            f"marker map {marker_map.source or ''} names labels {unknown} that are not in the file; "
            f"the file's labels are {list(markers.labels)}",
            path=src,
        )
    optional = [lab for lab in marker_map.optional_labels() if lab in labels_present]
    if marker_map.hand_tip and marker_map.label(marker_map.hand_tip) not in labels_present:
        raise RecordingError(
            f"hand tip marker {marker_map.label(marker_map.hand_tip)!r} is not in the file; "
            f"the file's labels are {list(markers.labels)}",
            path=src,
        )
    traj: dict[str, np.ndarray] = {}
    filled = np.zeros(n, dtype=bool)
    gaps: dict[str, list] = {}
    filled_runs: dict[str, list] = {}
    for lab in [*required, *optional]:
        if lab in traj:
            continue
        x = markers.marker(lab)
        miss = ~np.all(np.isfinite(x), axis=1)
        if miss.all():
            raise RecordingError(f"marker {lab!r} is missing (NaN) in every frame", path=src, column=lab)
        frac = miss.mean()
        if lab in required and frac > marker_map.max_missing_fraction:
            raise RecordingError(
                f"marker {lab!r} is missing in {int(miss.sum())} of {n} frames ({100 * frac:.1f} %), more than "
                f"max_missing_fraction = {marker_map.max_missing_fraction}",
                path=src,
                column=lab,
            )
        if fill_gap:
            x, f = fill_gaps(markers.t, x, fill_gap, name=lab)
            if f.any():
                filled |= f
                filled_runs[lab] = gap_runs(f)
        still = ~np.all(np.isfinite(x), axis=1)
        if still.any():
            gaps[lab] = gap_runs(still)
        traj[lab] = x
    _check_coincident(traj, marker_map, src)

    rot, origin, tilt, frame_text = _base_frames(traj, marker_map, n, src)
    pts = {lab: _to_thorax(rot, origin, x) for lab, x in traj.items()}
    assumptions = []
    if marker_map.thorax_frame != "isb":
        assumptions.append(
            "no thorax markers: the trunk is assumed fixed in the base frame; trunk motion shows as shoulder "
            "motion (see the shoulder displacement) and the mid-sagittal plane is placed from the shoulder width"
        )
    template = None
    calib_text = None
    if marker_map.hand_cluster:
        template, mid_local, calib_text = _hand_template(static, marker_map, fill_gap)
    lm = Landmarks(
        t=markers.t.copy(),
        thorax_rotation=rot,
        thorax_origin=origin,
        elbow=np.full((n, 3), np.nan),
        wrist=np.full((n, 3), np.nan),
        hand_rotation=np.full((n, 3, 3), np.nan),
        hand_tip=None if not marker_map.hand_tip else pts[marker_map.label(marker_map.hand_tip)],
        metacarpal_mid=np.full((n, 3), np.nan),
        shoulder_marker=None,
        trunk_tilt=tilt,
        filled=filled,
        missing=np.ones(n, dtype=bool),
        gaps=gaps,
        filled_runs=filled_runs,
        points=pts,
        frame_description=frame_text,
        assumptions=assumptions,
        hand_calibration=calib_text,
        source=src,
    )
    if marker_map.shoulder_marker and marker_map.label(marker_map.shoulder_marker) in pts:
        lm.shoulder_marker = pts[marker_map.label(marker_map.shoulder_marker)] + marker_map.shoulder_offset
    if marker_map.shoulder_method == "score":
        cl = np.stack([pts[marker_map.label(c)] for c in marker_map.shoulder_cluster], axis=1)
        lm.cluster_rotation, lm.cluster_origin = cluster_frames(cl)
    if marker_map.lateral_only_elbow:
        lm.elbow_lateral = pts[marker_map.label(marker_map.elbow["lateral"])]
    lm.hand_template = (template, mid_local) if template is not None else None
    if marker_map.lateral_only_elbow and shoulder is None:
        lm.pending = True
        if not marker_map.one_styloid_wrist:
            lm.wrist = _wrist_centre(lm, marker_map)
        return lm
    return complete_landmarks(lm, marker_map, shoulder)


def _wrist_centre(lm: Landmarks, mmap: MarkerMap) -> np.ndarray:
    p = lm.points
    if not mmap.one_styloid_wrist:
        return (p[mmap.label(mmap.wrist["radial"])] + p[mmap.label(mmap.wrist["ulnar"])]) / 2.0
    from .joint_centres import chord_point

    role, name = next(iter(mmap.wrist.items()))
    return chord_point(lm.elbow, p[mmap.label(name)], p[mmap.label(mmap.wrist_plane)], 0.5 * mmap.wrist_width)


def complete_landmarks(lm: Landmarks, marker_map: MarkerMap, shoulder: npt.ArrayLike | None = None) -> Landmarks:
    """Elbow and wrist centres and hand frame once the shoulder centre is known.

    Args:
        lm: Landmarks from :func:`compute_landmarks`.
        marker_map: The marker map.
        shoulder: Shoulder centre in the base frame [m], (3,) or (N, 3)
            (needed for a lateral-only elbow only).

    Returns:
        ``lm``, completed in place.

    Raises:
        RecordingError: The lateral-only elbow axis cannot be found.
    """
    from .joint_centres import MAX_LATERAL_DISTANCE, functional_elbow, plane_axis_elbow

    mm = marker_map
    p = lm.points
    n = lm.t.shape[0]
    lab = mm.label
    if not mm.lateral_only_elbow:
        lm.elbow = (p[lab(mm.elbow["lateral"])] + p[lab(mm.elbow["medial"])]) / 2.0
        lm.wrist = _wrist_centre(lm, mm)
    else:
        if shoulder is None:
            raise InputError("a lateral-only elbow needs the shoulder centre")
        s = np.broadcast_to(np.asarray(shoulder, dtype=float), (n, 3))
        lm.wrist = _wrist_centre(lm, mm) if not mm.one_styloid_wrist else lm.wrist
        try:
            if mm.elbow_axis == "functional":
                ua = np.stack([p[lab(c)] for c in mm.upper_arm_markers], axis=1)
                lm.elbow, lm.elbow_fit = functional_elbow(s, lm.elbow_lateral, ua, lm.wrist, mm.side, mm.elbow_width)
                dist = lm.elbow_fit.lateral_distance
                if mm.elbow_width is None and dist > MAX_LATERAL_DISTANCE:
                    raise FunctionalFitError(
                        f"the functional elbow centre (circle of the wrist centre in the humerus technical frame, "
                        f"RMS residual {lm.elbow_fit.hinge.rms * 1000:.1f} mm) is {dist * 100:.1f} cm from the lateral "
                        f"epicondyle marker {mm.elbow['lateral']}, more than the {MAX_LATERAL_DISTANCE * 100:.0f} cm an "
                        f"elbow allows: the fit is not reliable on this trial; give the elbow width ([elbow] width = ...)",
                        path=lm.source, segment="forearm", length=dist, expected=MAX_LATERAL_DISTANCE)  # fmt: skip
            else:
                wr = lm.wrist
                if mm.one_styloid_wrist:
                    # The wrist centre needs the elbow centre and the plane axis the wrist: the styloid
                    # stands in for the wrist centre at first, then both are iterated.
                    wr = p[lab(next(iter(mm.wrist.values())))]
                    for _ in range(10):
                        lm.elbow, lm.elbow_fit = plane_axis_elbow(s, lm.elbow_lateral, wr, mm.side, mm.elbow_width)
                        wr = _wrist_centre(lm, mm)
                lm.elbow, lm.elbow_fit = plane_axis_elbow(s, lm.elbow_lateral, wr, mm.side, mm.elbow_width)
        except InputError as exc:
            raise RecordingError(f"lateral-only elbow ({mm.elbow['lateral']}): {exc}", path=lm.source) from None
        if mm.one_styloid_wrist:
            lm.wrist = _wrist_centre(lm, mm)
    lm.pending = False
    template = lm.hand_template
    if template is not None:
        shape, mid_local = template
        cl = np.stack([p[lab(c)] for c in mm.hand_cluster], axis=1)
        rh, org = fit_rigid(shape, cl)
        lm.hand_rotation = rh
        lm.metacarpal_mid = np.einsum("nij,j->ni", rh, mid_local) + org
        lm.assumptions.append(
            f"hand cluster: the wrist centre it carries is {_rms(org - lm.wrist) * 1000:.1f} mm RMS from the wrist "
            "markers' (the markers' is used)"
        )
    elif mm.hand_marker:
        # One hand marker on the hand's long axis: z from it to the wrist
        # centre; x from the forearm's radio-ulnar direction (styloids)
        # orthogonalised against z — exact for a wrist that flexes about the
        # radio-ulnar axis and then deviates (the subject model's order).
        tip = p[lab(mm.hand_marker)]
        x_f = _forearm_x(lm, mm)
        lm.hand_rotation = hand_frames(lm.wrist, tip + x_f, tip - x_f)
        lm.metacarpal_mid = tip
        lm.hand_calibration = (
            f"hand frame: one marker {mm.hand_marker} (long axis to the wrist centre), third axis from the forearm's "
            "radio-ulnar direction"
        )
        lm.assumptions.append(
            f"one hand marker: {mm.hand_marker} lies on the hand's long axis and the hand turns about its long "
            "axis only with the forearm (wrist flexion about the radio-ulnar axis, then deviation)"
        )
    else:
        mid = (p[lab(mm.hand["radial"])] + p[lab(mm.hand["ulnar"])]) / 2.0
        lm.hand_rotation = hand_frames(lm.wrist, p[lab(mm.hand["radial"])], p[lab(mm.hand["ulnar"])])
        lm.metacarpal_mid = mid
    lm.missing = ~(
        np.all(np.isfinite(lm.elbow), axis=1)
        & np.all(np.isfinite(lm.wrist), axis=1)
        & np.all(np.isfinite(lm.hand_rotation.reshape(n, 9)), axis=1)
    )
    if mm.shoulder_method == "marker":
        lm.missing |= ~np.all(np.isfinite(lm.shoulder_marker), axis=1)
    return lm


def _rms(d: np.ndarray) -> float:
    with np.errstate(all="ignore"):
        return float(np.sqrt(np.nanmean(np.sum(d * d, axis=1))))


def _forearm_x(lm: Landmarks, mm: MarkerMap) -> np.ndarray:
    """Unit radio-ulnar direction (towards the radius) of the forearm, base frame, (N, 3)."""
    p = lm.points
    if not mm.one_styloid_wrist:
        d = p[mm.label(mm.wrist["radial"])] - p[mm.label(mm.wrist["ulnar"])]
    else:
        role, name = next(iter(mm.wrist.items()))
        d = (p[mm.label(name)] - lm.wrist) * (1.0 if role == "radial" else -1.0)
    return _unit(d)


def describe_gaps(runs: dict, rate: float) -> list[str]:
    """Human-readable lines, one per label, listing its sample runs."""
    lines = []
    for lab, rr in runs.items():
        total = sum(b - a for a, b in rr)
        spans = ", ".join(f"{a}-{b - 1}" for a, b in rr[:8]) + (" ..." if len(rr) > 8 else "")
        lines.append(f"{lab}: {total} samples ({total / rate:.2f} s) in {len(rr)} runs [{spans}]")
    return lines


__all__ = [
    "Landmarks",
    "MarkerMap",
    "cluster_frames",
    "complete_landmarks",
    "compute_landmarks",
    "describe_gaps",
    "fit_rigid",
    "hand_frames",
    "load_marker_map",
    "thorax_frames",
]

