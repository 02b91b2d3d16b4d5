"""The two upper-arm accelerometers: how a user places them and the geometry the model derives.

- :class:`AccelerometerPlacement`: a sensor frame to add to the model (parent
  link, position [m] and URDF roll-pitch-yaw [rad] in that link's frame).
- :class:`Accelerometer`: a sensor of a built :class:`~armik_pin.model.arm.ArmModel`,
  with its distance from the shoulder, the upper-arm axis and its offset in
  the sensor frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..exceptions import InputError, ModelError


@dataclass(frozen=True)
class AccelerometerPlacement:
    """An accelerometer added to the model by placement.

    Attributes:
        name: Frame name to create.
        parent: Name of the link (URDF link / Pinocchio body frame) it is fixed to.
        xyz: Position in the parent link frame [m].
        rpy: Orientation in the parent link frame, URDF roll-pitch-yaw [rad].
    """

    name: str
    parent: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Accelerometer:
    """An accelerometer of the model (derived geometry, read-only).

    Attributes:
        name: Pinocchio frame name.
        frame_id: Pinocchio frame index in :attr:`ArmModel.model`.
        distance: Distance from the shoulder centre along the upper-arm axis,
            towards the elbow [m].
        axis: Unit vector from the elbow towards the shoulder, in the sensor
            frame (constant: the sensor is fixed to the upper arm).
        offset: Position of the sensor origin relative to the shoulder-elbow
            line, perpendicular to it, in the sensor frame [m] (zero for a
            sensor on the axis).
        position_upper_arm: Sensor origin in the upper-arm joint frame [m].
    """

    name: str
    frame_id: int
    distance: float
    axis: np.ndarray
    offset: np.ndarray
    position_upper_arm: np.ndarray


#: The fields of an :class:`AccelerometerPlacement` (and of its dict form).
PLACEMENT_FIELDS = ("name", "parent", "xyz", "rpy")


def checked_placement(spec, label: str) -> AccelerometerPlacement:
    """An accelerometer given as a placement or a dict of its fields, checked.

    Raises:
        ModelError: Another type, unknown or missing fields, or bad values
            (names accelerometer A or B and lists the valid fields).
    """
    what = f"accelerometer {label}"
    if isinstance(spec, dict):
        unknown = sorted(str(k) for k in spec if k not in PLACEMENT_FIELDS)
        if unknown:
            raise ModelError(f"{what}: unknown field(s) {unknown}; valid fields are {list(PLACEMENT_FIELDS)}")
        missing = [k for k in ("name", "parent") if k not in spec]
        if missing:
            raise ModelError(f"{what}: missing field(s) {missing}; an accelerometer needs name and parent (xyz, rpy optional)")
        spec = AccelerometerPlacement(**spec)
    if not isinstance(spec, AccelerometerPlacement):
        raise ModelError(
            f"{what} must be a frame name (str), an AccelerometerPlacement or a dict with fields "
            f"{list(PLACEMENT_FIELDS)}, got {type(spec).__name__} {spec!r}"
        )
    for key in ("name", "parent"):
        value = getattr(spec, key)
        if not isinstance(value, str) or not value:
            raise ModelError(f"{what}: {key} must be a non-empty string, got {value!r}")
    for key, unit in (("xyz", "m"), ("rpy", "rad")):
        try:
            v = np.asarray(getattr(spec, key), dtype=float).reshape(-1)
        except (TypeError, ValueError):
            v = np.array([])
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ModelError(f"{what}: {key} must be 3 finite numbers [{unit}], got {getattr(spec, key)!r}")
    return spec


def checked_sensor_list(accelerometers) -> list:
    """The ``accelerometers`` argument of an arm model as a list of two items (A, B), checked.

    Args:
        accelerometers: Two items, each a frame name, an
            :class:`AccelerometerPlacement` or a dict of its fields; ``None``
            means the frames ``acc_a`` and ``acc_b``.

    Raises:
        ModelError: Not a list of exactly two items.
    """
    if accelerometers is None:
        return ["acc_a", "acc_b"]
    if isinstance(accelerometers, (str, dict, AccelerometerPlacement)) or not hasattr(accelerometers, "__iter__"):
        raise ModelError(
            f"accelerometers must be a list of two items (A, B), each a frame name, an AccelerometerPlacement "
            f"or a dict, got {type(accelerometers).__name__} {accelerometers!r}"
        )
    accelerometers = list(accelerometers)
    if len(accelerometers) != 2:
        raise ModelError(f"the method needs exactly two accelerometers, got {len(accelerometers)}")
    return accelerometers


def sensor_geometry(name: str, frame_id: int, placement, shoulder: np.ndarray, axis_world: np.ndarray,
                    upper_arm) -> Accelerometer:  # fmt: skip
    """An accelerometer's geometry relative to the upper-arm axis.

    Args:
        name: The sensor frame's name.
        frame_id: Its Pinocchio frame index.
        placement: Its pose in the base frame (``pinocchio.SE3``) at the
            configuration where ``shoulder`` and ``axis_world`` are given.
        shoulder: The shoulder centre in the base frame [m].
        axis_world: Unit vector from the elbow towards the shoulder, base frame.
        upper_arm: The upper-arm joint frame's pose in the base frame (``pinocchio.SE3``).
    """
    p = placement.translation
    dist = float((p - shoulder) @ (-axis_world))
    perp = (p - shoulder) - (-axis_world) * dist
    return Accelerometer(
        name=name,
        frame_id=frame_id,
        distance=dist,
        axis=placement.rotation.T @ axis_world,
        offset=placement.rotation.T @ perp,
        position_upper_arm=upper_arm.actInv(p),
    )


def link_of(model: pin.Model, frame_id: int) -> pin.Frame:
    """The link (BODY frame) a frame is fixed to: the first BODY frame up the
    frame tree whose parent is a moving joint's frame.

    Args:
        model: A Pinocchio model (e.g. :attr:`ArmModel.model <armik_pin.model.arm.ArmModel.model>`).
        frame_id: The frame's index in it.

    Raises:
        InputError: The frame is not on a link moved by a joint.
    """
    frames = model.frames
    f = frames[frame_id]
    while True:
        if f.type == pin.FrameType.BODY and frames[f.parentFrame].type == pin.FrameType.JOINT:
            return f
        if f.parentFrame == 0 or frames[f.parentFrame] is f:
            break
        f = frames[f.parentFrame]
    raise InputError(f"frame {frames[frame_id].name!r} is not on a link moved by a joint")
