"""Test helper: random valid S-R-S arm URDFs with general joint axes.

:func:`random_srs_arm` builds, from a seed, a 7-joint arm whose only
property is the one the method needs — three shoulder axes meeting in a
point, an elbow axis, three wrist axes meeting in a point — and nothing the
shipped arm happens to have:

* every joint axis is a random unit vector (oblique, not orthogonal to its
  neighbours, not along a frame axis), and every joint frame has a random
  orientation, so the URDF axes are arbitrary too;
* the elbow joint's origin is off the elbow point along its axis, and the
  wrist centre is off the elbow point along the elbow axis (``a``) and at a
  random in-plane angle across it (``r_f``, ``phi0``);
* optional z-y-z groups (``singular="shoulder"``/``"wrist"``/``"both"``):
  the group's first and third axes coincide at q = 0, a valid spherical
  joint that is singular (gimbal-locked) at the neutral configuration;
* right or left (the mirror image y -> -y of the same design, with axes
  flipped so that the same q gives the mirrored arm), z up or y up (a root
  link rotated so the design's up is +y, gravity along -y), the shoulder away
  from the base origin, the hand frame offset and rotated from the wrist
  centre, accelerometers on the shoulder-elbow line with random orientations.

Everything is built from world-frame points and directions at q = 0, so the
test can check what the model derives (shoulder and wrist centres, segment
lengths, elbow axial offset) against the design (:class:`SRSDesign`).

The elbow range is chosen so that the in-plane forearm angle
``phi0 + q4`` stays in ``(0, pi)`` (or in ``(-pi, 0)``) over the limits: one
elbow bend, as for a human elbow; the other bend is outside the limits.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from armik_pin.model.anthropometry import JOINT_NAMES

#: Mirror y -> -y (right arm <-> left arm).
MIRROR = np.diag([1.0, -1.0, 1.0])

#: Rotation of the y-up root: the design's z (up) becomes +y.
Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

SINGULAR_CHOICES = ("none", "shoulder", "wrist", "both")


@dataclass
class SRSDesign:
    """What a random arm was built from (base frame of the URDF, q = 0).

    Attributes:
        seed: The seed.
        path: The URDF file.
        kwargs: Keyword arguments for ``ArmModel.from_urdf(path, **kwargs)``.
        side: ``"right"`` or ``"left"``.
        up: ``"z"`` or ``"y"``.
        singular: Which groups are z-y-z (singular at q = 0).
        shoulder: Shoulder centre [m].
        elbow: Elbow point (foot of the shoulder centre on the elbow axis) [m].
        wrist: Wrist centre [m].
        axes: The seven joint axes (unit, base frame) at q = 0, (7, 3).
        upper_arm_length: |elbow - shoulder| [m].
        forearm_length: |wrist - elbow| [m].
        axial_offset: Wrist centre along the elbow axis from the elbow point [m].
    """

    seed: int
    path: Path
    kwargs: dict
    side: str
    up: str
    singular: str
    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    axes: np.ndarray
    upper_arm_length: float
    forearm_length: float
    axial_offset: float
    extra: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        return f"SRSDesign(seed={self.seed}, side={self.side}, up={self.up}, singular={self.singular})"


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _random_unit(rng: np.random.Generator) -> np.ndarray:
    return _unit(rng.normal(size=3))


def _oblique_axis(rng: np.random.Generator, avoid: list[np.ndarray], min_sin: float = 0.35) -> np.ndarray:
    """A random unit vector at least ``asin(min_sin)`` away from each of ``avoid`` (and from their negatives)
    and from the frame axes' exact orthogonality to them (|cos| >= 0.05: oblique, not perpendicular)."""
    for _ in range(1000):
        d = _random_unit(rng)
        ok = True
        for a in avoid:
            c = abs(float(d @ a))
            if math.sqrt(max(0.0, 1.0 - c * c)) < min_sin or c < 0.05:
                ok = False
        if ok:
            return d
    raise RuntimeError("no oblique axis found")


def _fmt(values) -> str:
    return " ".join(repr(float(v) + 0.0) for v in values)


def _rpy(r: np.ndarray) -> np.ndarray:
    # URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll) = extrinsic xyz
    return Rotation.from_matrix(r).as_euler("xyz")


def _origin(el: ET.Element, rot: np.ndarray, pos: np.ndarray) -> None:
    ET.SubElement(el, "origin", {"xyz": _fmt(pos), "rpy": _fmt(_rpy(rot))})


def _proper_random_rotation(rng: np.random.Generator) -> np.ndarray:
    return Rotation.from_quat(rng.normal(size=4)).as_matrix()


def random_srs_arm(
    folder: Path,
    seed: int,
    side: str = "right",
    up: str = "z",
    singular: str = "none",
    degenerate: bool = False,
) -> SRSDesign:
    """Write a random valid S-R-S arm URDF and return its design.

    Args:
        folder: Where to write ``srs_<seed>_<side>_<up>_<singular>.urdf``.
        seed: Seed of the design (the same seed, side and options give the same file).
        side: ``"right"`` or ``"left"`` (the mirror image of the right arm of the same seed).
        up: ``"z"`` (gravity -z) or ``"y"`` (gravity -y, rotated root).
        singular: ``"none"``, ``"shoulder"``, ``"wrist"`` or ``"both"``: z-y-z groups.
        degenerate: Make the shoulder's third axis parallel to its second (at every q):
            NOT a spherical joint (the model must refuse it).

    Returns:
        The design (see :class:`SRSDesign`).
    """
    if side not in ("right", "left"):
        raise ValueError(f"side {side!r} not in ['left', 'right']")
    if up not in ("z", "y"):
        raise ValueError(f"up {up!r} not in ['y', 'z']")
    if singular not in SINGULAR_CHOICES:
        raise ValueError(f"singular {singular!r} not in {list(SINGULAR_CHOICES)}")
    rng = np.random.default_rng(seed)
    # ---------------------------------------------------------------- design, z up, right arm
    shoulder = np.array([rng.uniform(-0.05, 0.05), -rng.uniform(0.15, 0.22), rng.uniform(-0.05, 0.05)])
    l_u = rng.uniform(0.24, 0.34)
    # upper arm at q = 0: down, tilted up to ~35° in a random direction
    n_u = _unit(np.array([0.0, 0.0, -1.0]) + 0.7 * rng.uniform(-1.0, 1.0, 3) * np.array([1.0, 1.0, 0.0]))
    elbow = shoulder + l_u * n_u
    # shoulder axes: oblique, non-orthogonal
    d1 = _oblique_axis(rng, [n_u])
    d2 = _oblique_axis(rng, [d1])
    if degenerate:
        d3 = d2.copy()  # parallel to the second axis at every q: no spherical joint
    elif singular in ("shoulder", "both"):
        d3 = d1.copy()  # z-y-z: first and third axes coincide at q = 0
    else:
        d3 = _oblique_axis(rng, [d1, d2])
        while abs(np.linalg.det(np.array([d1, d2, d3]))) < 0.15:
            d3 = _oblique_axis(rng, [d1, d2])
    # elbow axis: perpendicular to the upper arm (the elbow point is the shoulder's foot on it),
    # at a random angle about it
    t = _unit(np.cross(n_u, _random_unit(rng)))
    d4 = t
    elbow_origin = elbow + rng.uniform(-0.03, 0.03) * d4  # joint origin off the elbow point, along the axis
    axial = rng.uniform(-0.03, 0.03) * (1.0 if rng.uniform() < 0.8 else 0.0)
    r_f = rng.uniform(0.2, 0.28)
    e1, e2 = n_u, np.cross(d4, n_u)
    # in-plane forearm angle phi = phi0 + q4 in [phi_lo, phi_hi] within (0, pi), sign sigma
    sigma = 1.0 if rng.uniform() < 0.5 else -1.0
    phi_lo, phi_hi = rng.uniform(0.08, 0.3), rng.uniform(2.2, 2.7)
    phi0 = sigma * rng.uniform(phi_lo + 0.05, 1.0)
    if sigma > 0:
        elbow_limits = (phi_lo - phi0, phi_hi - phi0)
    else:
        elbow_limits = (-phi_hi - phi0, -phi_lo - phi0)
    wrist = elbow + axial * d4 + r_f * (math.cos(phi0) * e1 + math.sin(phi0) * e2)
    l_f = float(np.linalg.norm(wrist - elbow))
    fore = _unit(wrist - elbow)
    d5 = _oblique_axis(rng, [d4], min_sin=0.3)
    d6 = _oblique_axis(rng, [d5])
    if singular in ("wrist", "both"):
        d7 = d5.copy()
    else:
        d7 = _oblique_axis(rng, [d5, d6])
        while abs(np.linalg.det(np.array([d5, d6, d7]))) < 0.15:
            d7 = _oblique_axis(rng, [d5, d6])
    axes = np.array([d1, d2, d3, d4, d5, d6, d7])
    points = [shoulder, shoulder, shoulder, elbow_origin, wrist, wrist, wrist]
    frames = [_proper_random_rotation(rng) for _ in range(7)]
    hand_pos = wrist + rng.uniform(0.02, 0.08) * _unit(fore + 0.5 * _random_unit(rng))
    hand_rot = _proper_random_rotation(rng)
    acc = [
        (shoulder + f * l_u * n_u, _proper_random_rotation(rng)) for f in (rng.uniform(0.15, 0.35), rng.uniform(0.7, 0.9))
    ]
    # joint limits [rad]: ranges of 1.5-3.5 rad around q = 0 (q = 0 inside), elbow as above
    limits = []
    for k in range(7):
        if k == 3:
            limits.append(elbow_limits)
        else:
            limits.append((-rng.uniform(0.7, 1.8), rng.uniform(0.7, 1.8)))
    # ---------------------------------------------------------------- side and up
    if side == "left":
        # mirror points, flip axes (-M d keeps the sense of rotation of each q), conjugate frames
        shoulder, elbow, wrist, elbow_origin = (MIRROR @ p for p in (shoulder, elbow, wrist, elbow_origin))
        points = [MIRROR @ p for p in points]
        axes = np.array([-MIRROR @ d for d in axes])
        frames = [MIRROR @ r @ MIRROR for r in frames]
        hand_pos, hand_rot = MIRROR @ hand_pos, MIRROR @ hand_rot @ MIRROR
        acc = [(MIRROR @ p, MIRROR @ r @ MIRROR) for p, r in acc]
    # the thorax somewhere in the room: base <- design
    base_rot = Rotation.from_rotvec([0.0, 0.0, rng.uniform(-math.pi, math.pi)]).as_matrix()
    base_pos = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(0.8, 1.4)])
    if up == "y":
        base_rot = Y_UP @ base_rot
        base_pos = Y_UP @ base_pos
    gravity = (0.0, -9.81, 0.0) if up == "y" else (0.0, 0.0, -9.81)

    def world(p):
        return base_rot @ p + base_pos

    shoulder_w, elbow_w, wrist_w = world(shoulder), world(elbow), world(wrist)
    axes_w = np.array([base_rot @ d for d in axes])
    # ---------------------------------------------------------------- URDF
    robot = ET.Element("robot", {"name": f"srs_{seed}"})
    for name in ("room", "thorax", "upper_arm_1", "upper_arm_2", "upper_arm", "elbow_link", "forearm", "hand_1",
                 "hand_link", "hand", "acc_a", "acc_b"):  # fmt: skip
        link = ET.SubElement(robot, "link", {"name": name})
        if name not in ("room", "thorax", "hand", "acc_a", "acc_b"):
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "mass", {"value": "1.0"})
            ET.SubElement(inertial, "inertia", {"ixx": "0.01", "iyy": "0.01", "izz": "0.01", "ixy": "0", "ixz": "0", "iyz": "0"})
    fixed = ET.SubElement(robot, "joint", {"name": "room_to_thorax", "type": "fixed"})
    ET.SubElement(fixed, "parent", {"link": "room"})
    ET.SubElement(fixed, "child", {"link": "thorax"})
    _origin(fixed, base_rot, base_pos)
    chain = ["thorax", "upper_arm_1", "upper_arm_2", "upper_arm", "elbow_link", "forearm", "hand_1", "hand_link"]
    parent_rot, parent_pos = np.eye(3), np.zeros(3)  # thorax frame = design frame
    for k in range(7):
        rot, pos = frames[k], points[k]
        j = ET.SubElement(robot, "joint", {"name": JOINT_NAMES[k], "type": "revolute"})
        ET.SubElement(j, "parent", {"link": chain[k]})
        ET.SubElement(j, "child", {"link": chain[k + 1]})
        _origin(j, parent_rot.T @ rot, parent_rot.T @ (pos - parent_pos))
        ET.SubElement(j, "axis", {"xyz": _fmt(rot.T @ axes[k])})
        lo, hi = limits[k]
        ET.SubElement(j, "limit", {"lower": repr(float(lo)), "upper": repr(float(hi)), "effort": "100", "velocity": "10"})
        parent_rot, parent_pos = rot, pos
        if k == 2:
            upper_rot, upper_pos = rot, pos
    for name, parent, (rot_p, pos_p), (rot, pos) in (
        ("hand", "hand_link", (parent_rot, parent_pos), (hand_rot, hand_pos)),
        ("acc_a", "upper_arm", (upper_rot, upper_pos), (acc[0][1], acc[0][0])),
        ("acc_b", "upper_arm", (upper_rot, upper_pos), (acc[1][1], acc[1][0])),
    ):
        j = ET.SubElement(robot, "joint", {"name": f"{name}_fixed", "type": "fixed"})
        ET.SubElement(j, "parent", {"link": parent})
        ET.SubElement(j, "child", {"link": name})
        _origin(j, rot_p.T @ rot, rot_p.T @ (pos - pos_p))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"srs_{seed}_{side}_{up}_{singular}{'_degenerate' if degenerate else ''}.urdf"
    ET.ElementTree(robot).write(path, encoding="utf-8", xml_declaration=True)
    return SRSDesign(
        seed=seed,
        path=path,
        kwargs={"gravity": gravity},
        side=side,
        up=up,
        singular=singular,
        shoulder=shoulder_w,
        elbow=elbow_w,
        wrist=wrist_w,
        axes=axes_w,
        upper_arm_length=float(l_u),
        forearm_length=l_f,
        axial_offset=float(axial),
        extra={"phi0": phi0, "r_f": r_f, "sigma": sigma},
    )


def design_matrix(n: int = 8, first_seed: int = 100) -> list[tuple[int, str, str, str]]:
    """``n`` (seed, side, up, singular) combinations covering every option (right/left,
    z/y up, each z-y-z choice) at least once each for ``n >= 4``."""
    sides = ("right", "left")
    ups = ("z", "y")
    out = []
    for i in range(n):
        out.append((first_seed + i, sides[i % 2], ups[(i // 2) % 2], SINGULAR_CHOICES[(i + i // 4) % 4]))
    return out


__all__ = ["MIRROR", "SINGULAR_CHOICES", "SRSDesign", "Y_UP", "design_matrix", "random_srs_arm"]
