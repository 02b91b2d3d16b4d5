"""The body the arm belongs to: trunk and head (and whatever else the URDF fixes to its base).

A URDF's visual geometry splits in two (:func:`split_visual_model`): the
limb (every geometry carried by one of the seven arm joints), drawn once per
arm (reference and estimate), and the body (every geometry fixed to the base
once the other joints are locked: thorax, head, pelvis, legs and other arm
of a whole-body model such as example-robot-data's ``human.urdf``), drawn
once, static, at :data:`BODY_PATH` in :data:`BODY_COLOR` so that both arms
stand out against it.

A model whose base carries no trunk (an arm-only URDF, or one whose base has
only a small marker) gets the shipped arm's thorax and head
(:mod:`armik_pin.model.body_shapes`), scaled to the arm and placed medial to the
shoulder (:func:`generic_trunk`). All positions are in the model's base
frame [m].
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..model.anthropometry import DEFAULT_HEIGHT, SHOULDER_WIDTH_FRACTION, UPPER_ARM_FRACTION
from ..model.arm import ArmModel
from ..model.body_shapes import mesh_uri
from ..model.packages import package_dirs
from ..model.meshes import prepare_visual_urdf
from .world import display_transform

#: Path of the body (under ``/meshcat``).
BODY_PATH = "armik/body"
#: RGBA of the body (neutral grey, opaque).
BODY_COLOR = (0.74, 0.75, 0.78, 1.0)
#: A body whose bounding box is smaller than this [m] in every direction is no trunk.
TRUNK_MIN_EXTENT = 0.25


def split_visual_model(visual: pin.GeometryModel) -> tuple[pin.GeometryModel, pin.GeometryModel]:
    """``(limb, body)``: the geometries moved by the arm joints, and those fixed to the base."""
    limb, body = pin.GeometryModel(), pin.GeometryModel()
    for obj in visual.geometryObjects:
        (body if obj.parentJoint == 0 else limb).addGeometryObject(obj)
    return limb, body


def body_points(arm: ArmModel, body: pin.GeometryModel) -> np.ndarray:
    """Corners of every body geometry's bounding box, in the base frame [m], (8 N, 3)."""
    data = body.createData()
    pin.updateGeometryPlacements(arm.model, arm.forward(np.zeros(arm.model.nq)), body, data)
    signs = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)
    out = []
    for gid, obj in enumerate(body.geometryObjects):
        geom = obj.geometry
        geom.computeLocalAABB()
        lo, hi = np.asarray(geom.aabb_local.min_), np.asarray(geom.aabb_local.max_)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            continue
        corners = lo + signs * (hi - lo)
        m = data.oMg[gid]
        out.append(corners @ m.rotation.T + m.translation)
    return np.vstack(out) if out else np.zeros((0, 3))


def has_trunk(arm: ArmModel, body: pin.GeometryModel) -> bool:
    """Whether the body's geometry is at least :data:`TRUNK_MIN_EXTENT` across in some direction."""
    pts = body_points(arm, body)
    return bool(len(pts)) and float(np.max(pts.max(axis=0) - pts.min(axis=0))) >= TRUNK_MIN_EXTENT


def generic_trunk(arm: ArmModel) -> pin.GeometryModel:
    """The shipped thorax and head for an arm whose URDF has no trunk.

    Scaled so that the shoulder is half a biacromial width (Winter's ratio
    to the upper arm length) lateral to the mid-line, with the sternal notch
    at the shoulder's height; upright along the model's "up" (-gravity) and
    facing the base's forward axis (x, or y where x is vertical). The
    trunk is medial to the shoulder: toward the base origin, or toward +y
    (a right arm) when the shoulder is at the origin.
    """
    rows = display_transform(arm)[:3, :3]  # world axes (forward, left, up) in base coordinates
    fwd, left, up = rows
    s = np.asarray(arm.shoulder_position, dtype=float)
    lateral = float(left @ s)
    side = np.sign(lateral) if abs(lateral) > 1e-9 else -1.0
    half = 0.5 * SHOULDER_WIDTH_FRACTION / UPPER_ARM_FRACTION * arm.upper_arm_length
    notch = s - side * half * left
    scale = 2.0 * half / (SHOULDER_WIDTH_FRACTION * DEFAULT_HEIGHT)
    rpy = pin.rpy.matrixToRpy(np.column_stack([fwd, left, up]))
    xyz = " ".join(repr(float(x)) for x in notch)
    rpy_text = " ".join(repr(float(x)) for x in rpy)
    k = " ".join([repr(float(scale))] * 3)
    visuals = "".join(
        f'<visual><origin xyz="{xyz}" rpy="{rpy_text}"/><geometry><mesh filename="{mesh_uri(name)}" scale="{k}"/>'
        "</geometry></visual>"
        for name in ("thorax", "head")
    )
    xml = f'<robot name="armik_trunk"><link name="armik_trunk">{visuals}</link></robot>'
    xml = prepare_visual_urdf(xml, None)
    model = pin.buildModelFromXML(xml)
    return pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL, package_dirs=package_dirs(None))


def body_model(arm: ArmModel, body: pin.GeometryModel) -> tuple[pin.GeometryModel, bool]:
    """The body to draw, and whether it is the generic trunk (:func:`generic_trunk`) added to the URDF's."""
    if has_trunk(arm, body):
        return body, False
    out = pin.GeometryModel()
    for obj in body.geometryObjects:
        out.addGeometryObject(obj)
    for obj in generic_trunk(arm).geometryObjects:
        obj.name = f"armik_{obj.name}"
        out.addGeometryObject(obj)
    return out, True


def body_visualizer(arm: ArmModel, vis, body: pin.GeometryModel, root: str = BODY_PATH):
    """Load the body into a meshcat visualizer and place it (it does not move).

    Returns:
        The :class:`pinocchio.visualize.MeshcatVisualizer` of the body.
    """
    from pinocchio.visualize import MeshcatVisualizer

    viz = MeshcatVisualizer(arm.model, None, body)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=root, visual_color=list(BODY_COLOR))
    viz.display(np.zeros(arm.model.nq))
    return viz
