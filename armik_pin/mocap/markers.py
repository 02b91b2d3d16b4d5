"""Marker maps (TOML): which C3D/TRC labels give which anatomical landmark.

A marker map names which labels give the base frame, the shoulder, elbow and
wrist centres and the hand frame (see the maps in ``armik_pin/data/`` and the
README's worked examples); :func:`load_marker_map` reads and checks one,
table by table (``[thorax]``, ``[shoulder]``, ``[elbow]``, ``[wrist]``,
``[hand]``), every error naming the key at fault. One marker may not serve
two roles. The landmarks a map defines are computed by
:mod:`armik_pin.mocap.landmarks`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import SetupError
from ..io.textfile import parse_toml, read_text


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


class _Tables:
    """The tables of a marker-map document, read with errors naming the file and the key."""

    def __init__(self, doc: dict, src: str, side: str) -> None:
        self.doc, self.src, self.side = doc, src, side

    def table(self, name: str) -> dict:
        """The table ``[name]``; missing or not a table raises."""
        value = self.doc.get(name)
        if not isinstance(value, dict):
            raise SetupError(f"missing table [{name}]", path=self.src, key=name)
        return value

    def check_keys(self, name: str, allowed: tuple[str, ...]) -> dict:
        """The table ``[name]``, every key checked against ``allowed``."""
        tab = self.table(name)
        for k in tab:
            if k not in allowed:
                raise SetupError(f"unknown key; expected one of {sorted(allowed)}", path=self.src, key=f"{name}.{k}")
        return tab

    def label(self, tab: dict, name: str, role: str, required: bool = True) -> str | None:
        """The marker label of ``role`` (``{side}`` expanded), ``None`` when absent and not required."""
        value = tab.get(role)
        if value is None and not required:
            return None
        if not isinstance(value, str) or not value:
            raise SetupError(f"missing marker label (a string) for {role!r}", path=self.src, key=f"{name}.{role}")
        return _expand(value, self.side)

    def label_list(self, tab: dict, name: str, role: str, least: int) -> tuple[str, ...]:
        """A list of marker labels (empty when absent); when given, at least ``least`` distinct ones."""
        value = tab.get(role, [])
        if not isinstance(value, list) or not all(isinstance(c, str) and c for c in value):
            raise SetupError("must be a list of marker labels", path=self.src, key=f"{name}.{role}")
        out = tuple(_expand(c, self.side) for c in value)
        if value and len(set(out)) < least:
            raise SetupError(f"needs at least {least} distinct markers, got {list(value)}", path=self.src,
                             key=f"{name}.{role}")  # fmt: skip
        return out

    def length(self, tab: dict, name: str, key: str, lo: float, hi: float) -> float | None:
        """A length [m] in (lo, hi), ``None`` when absent."""
        value = tab.get(key)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (lo < value < hi):
            raise SetupError(f"must be a length in ({lo:g}, {hi:g}) m, got {value!r}", path=self.src,
                             key=f"{name}.{key}")  # fmt: skip
        return float(value)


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
    tables = _Tables(doc, src, side)
    fields = _top_level_keys(doc, src, side)
    fields.update(_thorax_table(tables))
    fields.update(_shoulder_table(tables))
    fields.update(_elbow_table(tables))
    fields.update(_wrist_table(tables, fields))
    fields.update(_hand_table(tables))
    mm = MarkerMap(side=side, source=src, **fields)
    seen: dict[str, str] = {}
    for key, name in mm.roles().items():
        if name in seen:
            raise SetupError(
                f"marker {name!r} is given for two roles, {seen[name]} and {key}: each landmark needs its own marker",
                path=src, key=key)  # fmt: skip
        seen[name] = key
    return mm


def _top_level_keys(doc: dict, src: str, side: str) -> dict:
    """``prefix``, ``max_missing_fraction`` and ``height`` [m] of the map (MarkerMap fields)."""
    prefix = doc.get("prefix", "")
    if not isinstance(prefix, str):
        raise SetupError("must be a string", path=src, key="prefix")
    frac = doc.get("max_missing_fraction", 0.5)
    if not isinstance(frac, (int, float)) or not (0.0 <= frac < 1.0):
        raise SetupError(f"must be a number in [0, 1), got {frac!r}", path=src, key="max_missing_fraction")
    height = doc.get("height")
    if height is not None:
        if isinstance(height, bool) or not isinstance(height, (int, float)) or not (0.5 < height < 2.6):
            raise SetupError(f"must be a body height in (0.5, 2.6) m, got {height!r}", path=src, key="height")
        height = float(height)
    return {"prefix": _expand(prefix, side), "max_missing_fraction": float(frac), "height": height}


def _thorax_table(r: _Tables) -> dict:
    """The ``[thorax]`` table: the base frame's kind, markers and axes (MarkerMap fields)."""
    src = r.src
    th = r.check_keys("thorax", ("frame", "ij", "px", "c7", "t8", "up", "lab_up", "vertical", "forward", "markers",
                                 "shoulder_width"))  # fmt: skip
    frame = th.get("frame", "isb")
    if frame not in THORAX_FRAMES:
        raise SetupError(f"{frame!r} not in {list(THORAX_FRAMES)}", path=src, key="thorax.frame")
    thorax: dict = {}
    if frame == "isb":
        for role in _ROLES["thorax"]:
            thorax[role] = r.label(th, "thorax", role)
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
        objects = r.label_list(th, "thorax", "markers", 3)
        if len(objects) < 3:
            raise SetupError("frame = 'markers' needs at least 3 markers on a fixed object", path=src,
                             key="thorax.markers")  # fmt: skip
    elif "markers" in th:
        raise SetupError("only used with frame = 'markers'", path=src, key="thorax.markers")
    shoulder_width = r.length(th, "thorax", "shoulder_width", 0.1, 0.8)
    if shoulder_width is not None and frame == "isb":
        raise SetupError("the thorax markers give the shoulder width with frame = 'isb'", path=src,
                         key="thorax.shoulder_width")  # fmt: skip
    return {"thorax": thorax, "up": up, "lab_up": lab_up, "thorax_frame": frame, "thorax_markers": objects,
            "forward": forward, "shoulder_width": shoulder_width}  # fmt: skip


def _shoulder_table(r: _Tables) -> dict:
    """The ``[shoulder]`` table: the centre's method, marker and offset [m], upper-arm cluster (MarkerMap fields)."""
    src = r.src
    sh = r.check_keys("shoulder", ("method", "marker", "offset", "cluster"))
    method = sh.get("method", "functional")
    if method not in SHOULDER_METHODS:
        raise SetupError(f"{method!r} not in {list(SHOULDER_METHODS)}", path=src, key="shoulder.method")
    marker = r.label(sh, "shoulder", "marker", required=False) if "marker" in sh else None
    if method == "marker" and marker is None:
        raise SetupError("method 'marker' needs a marker label", path=src, key="shoulder.marker")
    offset = _vector(sh.get("offset", [0.0, 0.0, 0.0]), src, "shoulder.offset")
    cluster = r.label_list(sh, "shoulder", "cluster", 3)
    if method == "score" and len(set(cluster)) < 3:
        raise SetupError(
            f"method 'score' needs at least 3 distinct upper-arm cluster markers, got {list(cluster)}",
            path=src,
            key="shoulder.cluster",
        )
    return {"shoulder_method": method, "shoulder_marker": marker, "shoulder_offset": offset,
            "shoulder_cluster": cluster}  # fmt: skip


def _elbow_table(r: _Tables) -> dict:
    """The ``[elbow]`` table: epicondyle markers, or a lateral-only elbow's width [m], axis method, upper-arm markers."""
    src = r.src
    el = r.check_keys("elbow", ("lateral", "medial", "width", "axis", "upper_arm"))
    elbow = {"lateral": r.label(el, "elbow", "lateral")}
    medial = r.label(el, "elbow", "medial", required=False)
    elbow_width = r.length(el, "elbow", "width", 0.02, 0.2)
    axis = el.get("axis")
    upper_arm = r.label_list(el, "elbow", "upper_arm", 1)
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
    return {"elbow": elbow, "elbow_width": elbow_width, "elbow_axis": None if medial is not None else axis,
            "upper_arm_markers": upper_arm}  # fmt: skip


def _wrist_table(r: _Tables, elbow_fields: dict) -> dict:
    """The ``[wrist]`` table: both styloids, or one with the width [m] and a forearm marker (MarkerMap fields)."""
    src = r.src
    wr = r.check_keys("wrist", ("radial", "ulnar", "width", "forearm"))
    wrist = {role: v for role in ("radial", "ulnar") if (v := r.label(wr, "wrist", role, required=False)) is not None}
    wrist_width = r.length(wr, "wrist", "width", 0.02, 0.15)
    wrist_plane = r.label(wr, "wrist", "forearm", required=False) if "forearm" in wr else None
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
        if "medial" not in elbow_fields["elbow"] and elbow_fields["elbow_axis"] == "functional":
            raise SetupError(
                "a one-styloid wrist needs the elbow centre first: give the medial epicondyle or use "
                "axis = 'plane' with width", path=src, key="wrist.width")  # fmt: skip
    return {"wrist": wrist, "wrist_width": wrist_width, "wrist_plane": wrist_plane}


def _hand_table(r: _Tables) -> dict:
    """The ``[hand]`` table: metacarpal markers, a cluster or one marker, tip marker, length [m] (MarkerMap fields)."""
    src = r.src
    ht = r.check_keys("hand", ("radial", "ulnar", "tip", "length", "cluster", "marker"))
    hand_cluster = r.label_list(ht, "hand", "cluster", 3)
    if "cluster" in ht and len(hand_cluster) < 3:
        raise SetupError("a hand cluster needs at least 3 markers", path=src, key="hand.cluster")
    hand_marker = r.label(ht, "hand", "marker", required=False) if "marker" in ht else None
    hand = {}
    if hand_marker is not None:
        for k in ("radial", "ulnar", "cluster"):
            if k in ht:
                raise SetupError("not used with one hand marker (hand.marker)", path=src, key=f"hand.{k}")
    else:
        hand = {role: r.label(ht, "hand", role) for role in _ROLES["hand"]}
    tip = r.label(ht, "hand", "tip", required=False) if "tip" in ht else None
    hlen = ht.get("length")
    if hlen is not None and (not isinstance(hlen, (int, float)) or not (0.0 < hlen < 0.5)):
        raise SetupError(f"hand length must be in (0, 0.5) m, got {hlen!r}", path=src, key="hand.length")
    return {"hand": hand, "hand_tip": tip, "hand_length": None if hlen is None else float(hlen),
            "hand_cluster": hand_cluster, "hand_marker": hand_marker}  # fmt: skip


__all__ = ["ELBOW_AXES", "SHIPPED_MARKER_MAPS", "SHOULDER_METHODS", "THORAX_FRAMES", "MarkerMap", "load_marker_map",
           "shipped_marker_map"]  # fmt: skip
