"""The viewer's world: where the model's base frame sits in meshcat's world, and placements in it.

meshcat's world is z up and its camera orbits the origin; :func:`display_transform`
places the model's base frame in it upright with the shoulder centre at the
origin. Both the scene (:mod:`armik_pin.viz.scene`) and the body
(:mod:`armik_pin.viz.body`, which faces the generic trunk along the world's
forward axis) build on it. Positions in metres, rotations as 3×3 matrices,
placements as 4×4 homogeneous matrices.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..model.arm import ArmModel


def homogeneous(rotation: npt.ArrayLike, translation: npt.ArrayLike) -> np.ndarray:
    """The 4×4 placement of a rotation (3×3) and a translation [m] (3,)."""
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = translation
    return m


def aligned(axis: npt.ArrayLike, direction: npt.ArrayLike) -> np.ndarray:
    """Rotation (3×3) taking the unit vector ``axis`` to the direction of ``direction`` (identity for a zero one)."""
    d = np.asarray(direction, dtype=float)
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n < 1e-12:
        return np.eye(3)
    return pin.Quaternion.FromTwoVectors(np.asarray(axis, dtype=float), d / n).toRotationMatrix()


def display_transform(arm: ArmModel) -> np.ndarray:
    """Placement of the model's base frame in the viewer's world (4×4, metres).

    meshcat's world is z up and its camera orbits the origin: the base frame
    is rotated so that the model's "up" (``-gravity``) is the world's z and
    the base x axis, made horizontal, the world's x (the base y axis where x
    is vertical), and moved so that the shoulder centre is at the origin. For
    the shipped arm (x forward, z up) that is a translation only; a y-up
    model (OpenSim's convention) is shown upright too.
    """
    up = np.asarray(arm.up, dtype=float)
    fwd = np.array([1.0, 0.0, 0.0]) - up[0] * up
    if np.linalg.norm(fwd) < 1e-6:
        fwd = np.array([0.0, 1.0, 0.0]) - up[1] * up
    fwd /= np.linalg.norm(fwd)
    rot = np.vstack([fwd, np.cross(up, fwd), up])  # rows: the world axes in base coordinates
    return homogeneous(rot, -rot @ np.asarray(arm.shoulder_position, dtype=float))


def three_position(world: npt.ArrayLike) -> list[float]:
    """A camera position in meshcat's z-up world [m] as the three.js (y up) position of its
    camera node: the "rotated" node turns three.js axes into the world's, world (x, y, z) =
    three (x, -z, y)."""
    w = np.asarray(world, dtype=float)
    return [float(w[0]), float(w[2]), float(-w[1])]
