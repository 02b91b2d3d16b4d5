"""The S-R-S structure of an arm: which seven joints, and the checks and geometry that make them one.

An S-R-S arm is a serial chain of seven revolute joints whose first three
axes meet in one point (the shoulder centre) and whose last three meet in
another (the wrist centre), with the fourth (the elbow) passing through
neither. This module chooses the joints of a URDF, checks the structure
(naming the joint at fault) and derives the segment geometry from the axes
at the neutral configuration. Positions in the model's base frame [m].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..exceptions import JointNotFound, ModelError, NotSRSError
from .anthropometry import JOINT_NAMES

#: Largest distance [m] by which three joint axes may miss a common point and
#: still count as a spherical joint (URDF files print about 6 digits).
SRS_TOLERANCE = 1e-5

#: Pinocchio joint types an arm joint may be (revolute, bounded).
REVOLUTE_SHORTNAMES = (
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
)

#: Joint indices (0-based, shoulder to wrist) of the two spherical groups.
SHOULDER_GROUP = (0, 1, 2)
WRIST_GROUP = (4, 5, 6)

#: Fractions of the joint ranges at which the axes of each group must be
#: independent (golden-section points: generic, inside the limits; a z-y-z
#: group is singular at q = 0 yet a valid spherical joint).
_GENERIC_FRACTIONS = (0.3819660112501051, 0.7236067977499789)


class SrsGeometry(NamedTuple):
    """Segment geometry of an S-R-S arm at the neutral configuration (base frame, metres).

    Attributes:
        shoulder: Shoulder centre, shape (3,).
        elbow: Elbow point: the foot of the shoulder centre on the elbow axis, shape (3,).
        wrist: Wrist centre, shape (3,).
        upper_arm_length: Shoulder centre to elbow point [m].
        forearm_length: Elbow point to wrist centre [m].
        elbow_axial_offset: Wrist centre's offset along the elbow axis from the elbow point [m].
    """

    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    upper_arm_length: float
    forearm_length: float
    elbow_axial_offset: float


def choose_joints(full_model: pin.Model, joints: list[str] | None, where: str) -> list[str]:
    """The seven arm joints of a URDF model, checked: named, distinct, revolute with limits.

    Args:
        full_model: The URDF's full Pinocchio model.
        joints: The 7 joint names, shoulder to wrist; ``None``: the URDF's
            joints when it has exactly seven, else :data:`JOINT_NAMES`.
        where: The file, for messages.

    Raises:
        JointNotFound: A joint is not in the URDF (the message lists those that are).
        ModelError: Not seven distinct revolute joints.
    """
    all_joints = [full_model.names[i] for i in range(1, full_model.njoints)]
    if joints is None:
        if len(all_joints) == 7:
            joints = all_joints
        elif all(j in all_joints for j in JOINT_NAMES):
            joints = list(JOINT_NAMES)
        else:
            raise ModelError(
                f"{where} has {len(all_joints)} moving joints; name the 7 arm joints "
                f"(shoulder to wrist) with joints=[...]; available: {all_joints}"
            )
    joints = list(joints)
    if len(joints) != 7:
        raise ModelError(f"joints must name exactly 7 joints (shoulder to wrist), got {len(joints)}: {joints}")
    for j in joints:
        if j not in all_joints:
            raise JointNotFound(j, all_joints, where)
    if len(set(joints)) != 7:
        raise ModelError(f"joints {joints} name a joint twice")
    for j in joints:
        jm = full_model.joints[full_model.getJointId(j)]
        if jm.shortname() not in REVOLUTE_SHORTNAMES:
            kind = "continuous (unbounded revolute)" if jm.shortname().startswith("JointModelRUB") else jm.shortname()
            raise ModelError(f"joint {j!r} in {where} is {kind}; the 7 arm joints must be revolute joints with limits")
    return joints


def check_chain(model: pin.Model, joints: list[str], where: str) -> list[int]:
    """The joints' indices in the reduced model, checked to form a serial chain with usable limits.

    Args:
        model: The reduced Pinocchio model (the seven joints only).
        joints: Their names, shoulder to wrist.
        where: The file, for messages.

    Returns:
        The Pinocchio joint indices, shoulder to wrist.

    Raises:
        ModelError: A joint's parent is not the previous joint, or a joint
            has no finite lower < upper limits.
    """
    ids = [model.getJointId(j) for j in joints]
    for k in range(1, 7):
        if model.parents[ids[k]] != ids[k - 1]:
            parent = model.names[model.parents[ids[k]]]
            raise ModelError(
                f"joints must form a serial chain shoulder to wrist: the parent of {joints[k]!r} "
                f"is {parent!r}, not {joints[k - 1]!r} (in {where})"
            )
    if model.nq != 7:
        raise ModelError(f"reduced model has nq={model.nq}, expected 7")
    for k, j in enumerate(joints):
        lo, hi = model.lowerPositionLimit[k], model.upperPositionLimit[k]
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ModelError(f"joint {j!r} in {where} has no usable limits (lower={lo}, upper={hi})")
    return ids


def axis_local(joint_model) -> np.ndarray:
    """A revolute joint's unit axis in its own joint frame."""
    name = joint_model.shortname()
    if name == "JointModelRX":
        return np.array([1.0, 0.0, 0.0])
    if name == "JointModelRY":
        return np.array([0.0, 1.0, 0.0])
    if name == "JointModelRZ":
        return np.array([0.0, 0.0, 1.0])
    axis = np.asarray(joint_model.extract().axis, dtype=float)
    return axis / np.linalg.norm(axis)


def intersect_lines(points: list[np.ndarray], dirs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares point nearest to lines, and each line's distance to it [m]."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for p, d in zip(points, dirs):
        proj = np.eye(3) - np.outer(d, d)
        a += proj
        b += proj @ p
    x = np.linalg.lstsq(a, b, rcond=None)[0]
    dist = np.array([np.linalg.norm((np.eye(3) - np.outer(d, d)) @ (x - p)) for p, d in zip(points, dirs)])
    return x, dist


def srs_reason(label: str, names: list[str], points: list[np.ndarray], dirs: list[np.ndarray], tol: float) -> str:
    """Why three joint axes are not a spherical joint, in words (for :class:`NotSRSError`).

    When two of the axes meet, the third is named with its distance from
    their meeting point (e.g. an elbow-roll joint 22 cm from the wrist
    centre); otherwise the closest distances between each pair are given.
    """
    pairs = []
    for i, j in ((0, 1), (1, 2), (0, 2)):
        x, dist = intersect_lines([points[i], points[j]], [dirs[i], dirs[j]])
        pairs.append((float(dist.max()), i, j, x))
    centre = "shoulder centre" if label == "shoulder" else "wrist centre"
    meeting = [p for p in pairs if p[0] <= tol and abs(float(np.cross(dirs[p[1]], dirs[p[2]]) @ np.cross(dirs[p[1]], dirs[p[2]]))) > 1e-12]
    if meeting:
        _, i, j, x = min(meeting, key=lambda p: p[0])
        k = 3 - i - j
        d = float(np.linalg.norm((np.eye(3) - np.outer(dirs[k], dirs[k])) @ (x - points[k])))
        where = "last three" if label == "wrist" else "first three"
        return (
            f"joint {names[k]!r} is {d * 100:.1f} cm from the {centre} (where the axes of {names[i]!r} and "
            f"{names[j]!r} meet): it is not part of a spherical {label}; an S-R-S arm needs the {where} joint axes "
            f"to meet in one point (choose the arm's joints with joints=[...], shoulder to wrist)"
        )
    gaps = ", ".join(f"{names[i]!r}-{names[j]!r} {d * 1000:.1f} mm" for d, i, j, _ in pairs)
    return f"no two of the {label} axes of joints {names} meet (closest distances {gaps}); a spherical {label} needs all three to meet in one point"


def _axes_at(model: pin.Model, data: pin.Data, ids: list[int], axes_local: list[np.ndarray], q: np.ndarray):
    """Points on the joint axes and their directions at ``q`` (base frame), as lists of (3,) arrays."""
    pin.forwardKinematics(model, data, q)
    pts = [data.oMi[jid].translation.copy() for jid in ids]
    dirs = [data.oMi[jid].rotation @ a for jid, a in zip(ids, axes_local)]
    return pts, dirs


def _group_centre(group, label, joints, pts, dirs, generic, where, tol) -> np.ndarray:
    """The point where a spherical group's three axes meet, checked (raises :class:`NotSRSError`)."""
    x, dist = intersect_lines([pts[i] for i in group], [dirs[i] for i in group])
    names = [joints[i] for i in group]
    # Axes that miss a common point first: the more telling reason.
    if dist.max() > tol:
        worst = names[int(np.argmax(dist))]
        reason = srs_reason(label, names, [pts[i] for i in group], [dirs[i] for i in group], tol)
        raise NotSRSError(
            f"not an S-R-S arm ({where}): {reason} (the best common point misses joint {worst!r} by "
            f"{dist.max() * 1000:.3f} mm; tolerance {tol * 1000:.3f} mm)",
            names,
            float(dist.max()),
        )
    det = max(abs(np.linalg.det(np.array([g[i] for i in group]))) for g in generic)
    if det < 1e-6:
        raise NotSRSError(
            f"the {label} axes of joints {names} in {where} are coplanar or parallel; a spherical "
            f"{label} needs three independent axes",
            names,
            0.0,
        )
    return x


def srs_geometry(model: pin.Model, data: pin.Data, ids: list[int], axes_local: list[np.ndarray], joints: list[str],
                 where: str, tol: float = SRS_TOLERANCE):  # fmt: skip
    """Check the S-R-S structure and derive the segment geometry at the neutral configuration.

    Args:
        model: The reduced model (seven joints, limits checked).
        data: Its data (left at the neutral configuration's joint placements).
        ids: The joint indices, shoulder to wrist.
        axes_local: Each joint's unit axis in its joint frame.
        joints: The joint names, for messages.
        where: The file, for messages.
        tol: Largest distance [m] by which a group's axes may miss a common point.

    Returns:
        ``(geometry, points, directions)``: the :class:`SrsGeometry`, and a
        point on each joint axis and its direction at the neutral
        configuration (base frame), shape (7, 3) each.

    Raises:
        NotSRSError: A group's axes do not meet or are dependent, or the
            elbow axis passes through the shoulder or wrist centre.
    """
    lower, upper = np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit)
    generic = [_axes_at(model, data, ids, axes_local, lower + f * (upper - lower))[1] for f in _GENERIC_FRACTIONS]
    pts, dirs = _axes_at(model, data, ids, axes_local, pin.neutral(model))
    shoulder = _group_centre(SHOULDER_GROUP, "shoulder", joints, pts, dirs, generic, where, tol)
    wrist = _group_centre(WRIST_GROUP, "wrist", joints, pts, dirs, generic, where, tol)
    p4, d4 = pts[3], dirs[3]
    elbow = p4 + d4 * float(d4 @ (shoulder - p4))
    geometry = SrsGeometry(
        shoulder=shoulder,
        elbow=elbow,
        wrist=wrist,
        upper_arm_length=float(np.linalg.norm(elbow - shoulder)),
        forearm_length=float(np.linalg.norm(wrist - elbow)),
        elbow_axial_offset=float(d4 @ (wrist - elbow)),
    )
    if geometry.upper_arm_length < 1e-4:
        raise NotSRSError(
            f"the elbow axis of joint {joints[3]!r} passes through the shoulder centre in {where}",
            [joints[3]],
            geometry.upper_arm_length,
        )
    if np.linalg.norm((np.eye(3) - np.outer(d4, d4)) @ (wrist - elbow)) < 1e-4:
        raise NotSRSError(f"the elbow axis of joint {joints[3]!r} passes through the wrist centre in {where}",
                          [joints[3]], 0.0)  # fmt: skip
    return geometry, np.array(pts), np.array(dirs)
