"""Test helper: variant arm URDFs written to a temporary folder.

Every variant is derived from :func:`armik_pin.model.anthropometry.generate_urdf`
by an XML transformation whose effect on the kinematics is known exactly, so
tests can DERIVE what the variant's model must give from the default arm:

* a point ``p`` of the default arm (base frame ``thorax``) is at
  ``variant.map_point(p)`` in the variant's base frame
  (``base * (M p if mirrored else p)``, with ``M = diag(1, -1, 1)``);
* the variant's hand pose is ``variant.expected_hand_pose(default_hand)``
  (``base * mirror(default_hand) * hand_offset``);
* segment lengths are unchanged; ``up`` is ``-gravity / |gravity|``.

Each factory returns a :class:`Variant`, which also unpacks as
``path, kwargs, description = variant`` (``kwargs`` for
``ArmModel.from_urdf(path, **kwargs)``).

Usage in tests: ``from urdf_variants import all_variants, y_up, ...``
(``tests/conftest.py`` puts this folder on ``sys.path``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from armik_pin.model.anthropometry import JOINT_NAMES, ArmParameters, generate_urdf

#: Mirror y -> -y (right arm <-> left arm).
MIRROR = np.diag([1.0, -1.0, 1.0])

#: Base rotation of the y-up variants: maps the default z (up) to y.
Y_UP = pin.SE3(pin.rpy.rpyToMatrix(-math.pi / 2.0, 0.0, 0.0), np.zeros(3))

#: Base placement of the shoulder-offset variants (thorax in the new root).
SHOULDER_OFFSET = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.7), np.array([0.4, -0.3, 1.3]))

#: Extra transform of the hand frame (default hand -> variant hand).
HAND_OFFSET = pin.SE3(pin.rpy.rpyToMatrix(0.4, -0.3, 0.9), np.array([0.03, 0.02, -0.09]))

#: Fixed rpy [rad] given to each revolute joint origin in the unaligned variant.
UNALIGNED_RPY = {
    "shoulder_flexion": (0.3, -0.2, 0.5),
    "shoulder_abduction": (-0.4, 0.25, 0.1),
    "shoulder_rotation": (0.7, 0.1, -0.6),
    "elbow_flexion": (0.2, 0.45, -0.3),
    "forearm_pronation": (-0.5, -0.3, 0.8),
    "wrist_flexion": (0.15, -0.6, 0.35),
    "wrist_deviation": (-0.25, 0.4, -0.55),
}

#: Torso height of the whole-body variant: thorax above the pelvis [m].
TORSO_HEIGHT = 0.45


@dataclass
class Variant:
    """A variant URDF and what it must give.

    Attributes:
        name: Short name.
        path: The URDF file.
        kwargs: Keyword arguments for ``ArmModel.from_urdf(path, **kwargs)``.
        description: One line saying what is special.
        base: Placement of the default arm's base (``thorax``) in the
            variant's base frame (after mirroring for left arms).
        mirrored: The arm is the mirror image (y -> -y) of the default arm.
        hand_offset: Default hand frame -> variant hand frame.
        link_names: Default link name -> link name in the variant.
        link_corrections: Default link name -> ``C`` with
            ``variant_link_frame = default_link_frame * C`` (unaligned joints
            rotate the child link frames).
        offending: For broken (non-S-R-S) variants, the joints the error must name.
    """

    name: str
    path: Path
    kwargs: dict
    description: str
    base: pin.SE3 = field(default_factory=pin.SE3.Identity)
    mirrored: bool = False
    hand_offset: pin.SE3 = field(default_factory=pin.SE3.Identity)
    link_names: dict = field(default_factory=dict)
    link_corrections: dict = field(default_factory=dict)
    offending: tuple = ()

    def __iter__(self):
        return iter((self.path, self.kwargs, self.description))

    @property
    def gravity(self) -> np.ndarray:
        """Gravity of the variant in its base frame [m/s²]."""
        return np.asarray(self.kwargs.get("gravity", (0.0, 0.0, -9.81)), dtype=float)

    def map_point(self, p: np.ndarray) -> np.ndarray:
        """A point of the default arm (thorax frame) in the variant's base frame [m]."""
        p = np.asarray(p, dtype=float)
        return self.base.act(MIRROR @ p if self.mirrored else p)

    def map_direction(self, d: np.ndarray) -> np.ndarray:
        """A (polar) direction of the default arm in the variant's base frame."""
        d = np.asarray(d, dtype=float)
        return self.base.rotation @ (MIRROR @ d if self.mirrored else d)

    def expected_hand_pose(self, default_hand: pin.SE3) -> pin.SE3:
        """The variant's hand pose for the default arm's hand pose at the same q."""
        h = default_hand
        if self.mirrored:
            h = pin.SE3(MIRROR @ h.rotation @ MIRROR, MIRROR @ h.translation)
        return self.base * h * self.hand_offset

    def link(self, name: str) -> str:
        """Name in the variant of a link of the default arm."""
        return self.link_names.get(name, name)


# ------------------------------------------------------------------ XML tools
def _floats(text: str | None, default=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.array([float(x) for x in text.split()]) if text else np.array(default, dtype=float)


def _fmt(values) -> str:
    return " ".join(repr(float(v) + 0.0) for v in values)


def get_origin(elem: ET.Element) -> pin.SE3:
    """The ``<origin>`` of a joint/visual/inertial as an SE3 (identity if absent)."""
    o = elem.find("origin")
    if o is None:
        return pin.SE3.Identity()
    return pin.SE3(pin.rpy.rpyToMatrix(*_floats(o.get("rpy"))), _floats(o.get("xyz")))


def set_origin(elem: ET.Element, m: pin.SE3) -> None:
    """Write an SE3 as ``<origin xyz rpy>`` with full float precision."""
    o = elem.find("origin")
    if o is None:
        o = ET.SubElement(elem, "origin")
    o.set("xyz", _fmt(m.translation))
    o.set("rpy", _fmt(pin.rpy.matrixToRpy(m.rotation)))


def _root(params: ArmParameters | None = None) -> ET.Element:
    return ET.fromstring(generate_urdf(params).encode("utf-8"))


def _joint(root: ET.Element, name: str) -> ET.Element:
    for j in root.findall("joint"):
        if j.get("name") == name:
            return j
    raise KeyError(name)


def _add_fixed(root: ET.Element, name: str, parent: str, child: str, m: pin.SE3, new_link: str | None = None) -> None:
    if new_link is not None:
        root.insert(0, ET.Element("link", {"name": new_link}))
    j = ET.SubElement(root, "joint", {"name": name, "type": "fixed"})
    ET.SubElement(j, "parent", {"link": parent})
    ET.SubElement(j, "child", {"link": child})
    set_origin(j, m)


def _write(root: ET.Element, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path


def _reroot(root: ET.Element, m: pin.SE3, new_root: str, joint_name: str) -> None:
    """Put the current root link ``thorax`` under ``new_root`` at placement ``m``."""
    _add_fixed(root, joint_name, new_root, "thorax", m, new_link=new_root)


def _move_hand(root: ET.Element, offset: pin.SE3, joint: str = "hand_fixed") -> None:
    j = _joint(root, joint)
    set_origin(j, get_origin(j) * offset)


def _unalign(root: ET.Element, rpy: dict[str, tuple[float, float, float]]) -> dict[str, pin.SE3]:
    """Rotate each named revolute joint's frame by R_k, keeping the kinematics.

    The joint origin becomes ``origin * R_k`` and its axis ``R_k^T axis``, so
    the child link frame becomes ``C_k R_k`` for every q; everything expressed
    in that child link (joint origins, visuals, inertials) is premultiplied by
    ``R_k^T`` so it stays where it was.

    Returns:
        Child link name -> ``R_k`` as an SE3 (the link frame correction).
    """
    corr: dict[str, pin.SE3] = {}
    for j in root.findall("joint"):
        name = j.get("name")
        if name in rpy:
            rk = pin.SE3(pin.rpy.rpyToMatrix(*rpy[name]), np.zeros(3))
            corr[j.find("child").get("link")] = rk
    for j in root.findall("joint"):
        name = j.get("name")
        parent = j.find("parent").get("link")
        m = get_origin(j)
        if parent in corr:
            m = corr[parent].inverse() * m
        if name in rpy:
            rk = corr[j.find("child").get("link")]
            m = m * rk
            axis_el = j.find("axis")
            axis = _floats(axis_el.get("xyz"))
            axis_el.set("xyz", _fmt(rk.rotation.T @ axis))
        set_origin(j, m)
    for link in root.findall("link"):
        c = corr.get(link.get("name"))
        if c is None:
            continue
        for tag in ("visual", "inertial", "collision"):
            for el in link.findall(tag):
                set_origin(el, c.inverse() * get_origin(el))
    return corr


def _prefix(root: ET.Element, prefix: str, keep: tuple[str, ...] = ()) -> None:
    """Prefix every link, joint and material name (except ``keep`` links)."""
    for link in root.findall("link"):
        if link.get("name") not in keep:
            link.set("name", prefix + link.get("name"))
    for j in root.findall("joint"):
        j.set("name", prefix + j.get("name"))
        for tag in ("parent", "child"):
            el = j.find(tag)
            if el.get("link") not in keep:
                el.set("link", prefix + el.get("link"))
    for mat in root.iter("material"):
        mat.set("name", prefix + mat.get("name"))


# ------------------------------------------------------------------- variants
def default_arm(tmp_path: Path) -> Variant:
    """The shipped arm itself, written to a file (identity relation)."""
    path = _write(_root(), Path(tmp_path) / "default.urdf")
    return Variant("default", path, {}, "the shipped right arm, z up, shoulder at (0, -w/2, 0)")


def y_up(tmp_path: Path) -> Variant:
    """The arm under a new root ``world`` rotated so the default z (up) is +y; gravity -y."""
    root = _root()
    _reroot(root, Y_UP, "world", "world_to_thorax")
    path = _write(root, Path(tmp_path) / "y_up.urdf")
    return Variant(
        "y_up", path, {"gravity": (0.0, -9.81, 0.0)}, "y up (gravity along -y), new root link 'world'", base=Y_UP
    )


def shoulder_offset(tmp_path: Path) -> Variant:
    """Thorax placed at (0.4, -0.3, 1.3) m with rpy (0.1, -0.2, 0.7) in a new root ``room``."""
    root = _root()
    _reroot(root, SHOULDER_OFFSET, "room", "room_to_thorax")
    path = _write(root, Path(tmp_path) / "shoulder_offset.urdf")
    return Variant(
        "shoulder_offset",
        path,
        {},
        "shoulder far from the origin (thorax at (0.4, -0.3, 1.3) m) and a rotated base",
        base=SHOULDER_OFFSET,
    )


def hand_offset(tmp_path: Path) -> Variant:
    """The hand frame moved by :data:`HAND_OFFSET` further from the wrist."""
    root = _root()
    _move_hand(root, HAND_OFFSET)
    path = _write(root, Path(tmp_path) / "hand_offset.urdf")
    return Variant(
        "hand_offset", path, {}, "hand frame offset and rotated from the palm", hand_offset=HAND_OFFSET
    )


def left(tmp_path: Path) -> Variant:
    """A left arm (``ArmParameters`` side='left'): the mirror image y -> -y of the default."""
    root = _root(ArmParameters.from_height(side="left"))
    path = _write(root, Path(tmp_path) / "left.urdf")
    return Variant("left", path, {}, "left arm (mirrored axes)", mirrored=True)


def unaligned(tmp_path: Path) -> Variant:
    """Every revolute joint origin rotated by :data:`UNALIGNED_RPY`, kinematics unchanged."""
    root = _root()
    corr = _unalign(root, UNALIGNED_RPY)
    path = _write(root, Path(tmp_path) / "unaligned.urdf")
    return Variant(
        "unaligned",
        path,
        {},
        "joint frames rotated (unaligned axes), same kinematics as the default arm",
        link_corrections=corr,
    )


def whole_body(tmp_path: Path, arm: str = "right") -> Variant:
    """Both arms on a torso joint plus a robot with a handle: 7 arm joints among 16.

    Root ``pelvis``; revolute ``torso_yaw`` (neutral 0) carries ``thorax``
    :data:`TORSO_HEIGHT` above; the default right arm and a left arm (names
    prefixed ``left_``) hang from ``thorax``; a prismatic ``robot_lift`` and a
    fixed ``robot_handle`` hang from ``pelvis``.

    Args:
        tmp_path: Folder to write to.
        arm: ``"right"`` selects the right arm's joints, ``"left"`` the left's.
    """
    root = _root()
    root.set("name", "whole_body")
    left_root = _root(ArmParameters.from_height(side="left"))
    _prefix(left_root, "left_", keep=("thorax",))
    for el in list(left_root):
        if el.tag == "link" and el.get("name") == "thorax":
            continue
        if el.tag == "material":
            continue
        root.append(el)
    root.insert(0, ET.Element("link", {"name": "pelvis"}))
    torso = ET.SubElement(root, "joint", {"name": "torso_yaw", "type": "revolute"})
    ET.SubElement(torso, "parent", {"link": "pelvis"})
    ET.SubElement(torso, "child", {"link": "thorax"})
    set_origin(torso, pin.SE3(np.eye(3), np.array([0.0, 0.0, TORSO_HEIGHT])))
    ET.SubElement(torso, "axis", {"xyz": "0 0 1"})
    ET.SubElement(torso, "limit", {"lower": "-1.0", "upper": "1.0", "effort": "10", "velocity": "1"})
    for name in ("robot_base", "robot_handle"):
        ET.SubElement(root, "link", {"name": name})
    lift = ET.SubElement(root, "joint", {"name": "robot_lift", "type": "prismatic"})
    ET.SubElement(lift, "parent", {"link": "pelvis"})
    ET.SubElement(lift, "child", {"link": "robot_base"})
    set_origin(lift, pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.0])))
    ET.SubElement(lift, "axis", {"xyz": "0 0 1"})
    ET.SubElement(lift, "limit", {"lower": "0.0", "upper": "1.0", "effort": "10", "velocity": "1"})
    _add_fixed(root, "robot_handle_fixed", "robot_base", "robot_handle", pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3])))
    path = _write(root, Path(tmp_path) / f"whole_body_{arm}.urdf")
    base = pin.SE3(np.eye(3), np.array([0.0, 0.0, TORSO_HEIGHT]))
    if arm == "right":
        kwargs = {"joints": list(JOINT_NAMES)}
        return Variant(
            "whole_body", path, kwargs, "right arm of a two-arm torso + robot URDF (16 joints)", base=base
        )
    if arm != "left":
        raise ValueError(f"arm {arm!r} not in ['left', 'right']")
    names = {n: "left_" + n for n in ("upper_arm", "forearm", "hand", "hand_link", "acc_a", "acc_b")}
    kwargs = {
        "joints": ["left_" + j for j in JOINT_NAMES],
        "hand_frame": "left_hand",
        "accelerometers": ["left_acc_a", "left_acc_b"],
    }
    return Variant(
        "whole_body_left",
        path,
        kwargs,
        "left arm of a two-arm torso + robot URDF (16 joints)",
        base=base,
        mirrored=True,
        link_names=names,
    )


def combined(tmp_path: Path) -> Variant:
    """y up + shoulder offset + hand offset + unaligned joint frames, all at once."""
    root = _root()
    _move_hand(root, HAND_OFFSET)
    corr = _unalign(root, UNALIGNED_RPY)
    _reroot(root, SHOULDER_OFFSET, "room", "room_to_thorax")
    _add_fixed(root, "world_to_room", "world", "room", Y_UP, new_link="world")
    path = _write(root, Path(tmp_path) / "combined.urdf")
    return Variant(
        "combined",
        path,
        {"gravity": (0.0, -9.81, 0.0)},
        "y up, shoulder offset, hand offset and unaligned joint frames together",
        base=Y_UP * SHOULDER_OFFSET,
        hand_offset=HAND_OFFSET,
        link_corrections=corr,
    )


def not_srs(tmp_path: Path, which: str = "shoulder", shift: float = 0.02) -> Variant:
    """A broken chain: one spherical joint's axes do not meet in a point.

    Args:
        tmp_path: Folder to write to.
        which: ``"shoulder"``: the ``shoulder_abduction`` origin is moved
            ``shift`` down the arm (its axis then misses the flexion axis);
            ``"wrist"``: the ``wrist_deviation`` origin is moved ``shift``
            along the forearm (its axis misses the wrist flexion axis).
        shift: Distance [m].
    """
    root = _root()
    if which == "shoulder":
        joint, offending = "shoulder_abduction", JOINT_NAMES[0:3]
    elif which == "wrist":
        joint, offending = "wrist_deviation", JOINT_NAMES[4:7]
    else:
        raise ValueError(f"which {which!r} not in ['shoulder', 'wrist']")
    j = _joint(root, joint)
    set_origin(j, get_origin(j) * pin.SE3(np.eye(3), np.array([0.0, 0.0, -shift])))
    path = _write(root, Path(tmp_path) / f"not_srs_{which}.urdf")
    return Variant(
        f"not_srs_{which}",
        path,
        {},
        f"{joint} origin shifted {shift * 100:.1f} cm: {which} axes do not meet",
        offending=tuple(offending),
    )


def all_variants(tmp_path: Path) -> list[Variant]:
    """Every usable (S-R-S) variant, written to ``tmp_path``."""
    tmp_path = Path(tmp_path)
    return [
        y_up(tmp_path),
        shoulder_offset(tmp_path),
        hand_offset(tmp_path),
        left(tmp_path),
        unaligned(tmp_path),
        whole_body(tmp_path, "right"),
        whole_body(tmp_path, "left"),
        combined(tmp_path),
    ]


# ------------------------------------------------------------ accelerometers
def off_axis_placements(
    variant: Variant | None = None,
    offset: float = 0.01,
    fractions: tuple[float, float] = (0.25, 0.80),
    upper_arm_length: float | None = None,
) -> list[dict]:
    """Accelerometer placements ``offset`` off the upper-arm axis.

    Each sensor sits on the ``upper_arm`` link at ``fraction * l_u`` from the
    shoulder along the arm and ``offset`` forward (+x of the default upper
    arm link at q = 0), with the shipped sensors' orientation (y along the
    arm towards the shoulder). For unaligned variants the placement is
    re-expressed in the rotated link frame, so it is the same physical spot.

    Args:
        variant: The variant the placements are for (``None``: the default arm).
        offset: Perpendicular distance from the shoulder-elbow line [m].
        fractions: Distances from the shoulder as fractions of l_u (A, B).
        upper_arm_length: l_u [m]; the default arm's when ``None``.

    Returns:
        Two dicts for ``ArmModel.from_urdf(..., accelerometers=...)`` (or
        ``ArmModel.default(accelerometers=...)``), names ``acc_a_off`` and
        ``acc_b_off``.
    """
    lu = upper_arm_length if upper_arm_length is not None else ArmParameters.from_height().upper_arm
    sensor_rot = pin.rpy.rpyToMatrix(math.pi / 2.0, 0.0, 0.0)
    out = []
    for name, frac in zip(("acc_a_off", "acc_b_off"), fractions):
        m = pin.SE3(sensor_rot, np.array([offset, 0.0, -frac * lu]))
        parent = "upper_arm"
        if variant is not None:
            c = variant.link_corrections.get("upper_arm")
            if c is not None:
                m = c.inverse() * m
            parent = variant.link(parent)
        out.append(
            {
                "name": name,
                "parent": parent,
                "xyz": tuple(float(x) for x in m.translation),
                "rpy": tuple(float(x) for x in pin.rpy.matrixToRpy(m.rotation)),
            }
        )
    return out


__all__ = [
    "HAND_OFFSET",
    "MIRROR",
    "SHOULDER_OFFSET",
    "TORSO_HEIGHT",
    "UNALIGNED_RPY",
    "Variant",
    "Y_UP",
    "all_variants",
    "combined",
    "default_arm",
    "get_origin",
    "hand_offset",
    "left",
    "not_srs",
    "off_axis_placements",
    "set_origin",
    "shoulder_offset",
    "unaligned",
    "whole_body",
    "y_up",
]

