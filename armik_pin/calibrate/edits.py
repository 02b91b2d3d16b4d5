"""The calibrated set-up: corrected base and grasp, the edited URDF and sensors, the setup file written.

Also the helpers that compare a base with a reference (:func:`heading`,
:func:`base_error_split`) and perturb a device (:func:`perturbed_device`) the
way the calibration parametrises it. Lengths in metres, angles in radians.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..model.anthropometry import generate_urdf
from ..model.arm import ArmModel
from ..model.sensors import AccelerometerPlacement, link_of
from ..angles import wrap
from ..model.urdf import xyz_rpy_from_se3
from .parameters import (
    ABOUT, ALONG, ARM_EDITS, BASE, FOREARM, GRASP, GROUP_OF, NAMES, SENSOR_EDITS, SHOULDER, UPPER_ARM, sensor_errors,
)  # fmt: skip
from .residuals import Geometry
from .result import CalibrationResult


def corrected_placements(theta_base, theta_grasp, base0: pin.SE3, grasp0: pin.SE3, shoulder, wrist_in_tool):
    """Base and grasp after a correction (the calibration's parametrisation).

    Args:
        theta_base: ``(dx, dy, dz [m], rx, ry, rz [rad])``: rotation vector
            about the shoulder centre and translation, in the arm's base frame.
        theta_grasp: The same for the grasp, in the tool frame, the
            rotation about the wrist centre.
        base0: Base before the correction.
        grasp0: Grasp before the correction.
        shoulder: Shoulder centre in the arm's base frame [m].
        wrist_in_tool: Wrist centre in the tool frame under ``grasp0`` [m].
    """
    tb, tg = np.asarray(theta_base, dtype=float), np.asarray(theta_grasp, dtype=float)
    eb, eg = pin.exp3(tb[3:]), pin.exp3(tg[3:])
    c, w = np.asarray(shoulder, dtype=float), np.asarray(wrist_in_tool, dtype=float)
    base = pin.SE3(eb @ base0.rotation, eb @ (base0.translation - c) + c + tb[:3])
    grasp = pin.SE3(eg @ grasp0.rotation, eg @ (grasp0.translation - w) + w + tg[:3])
    return base, grasp


def apply_correction(result: CalibrationResult, theta, arm, device, geom, base0, grasp0) -> None:
    """Set ``result``'s calibrated arm (URDF edits) and device from θ, and the setup values to write."""
    changes: dict = {}
    if device is not None:
        base, grasp = corrected_placements(theta[BASE], theta[GRASP], base0, grasp0, arm.shoulder_position,
                                           grasp0.act(arm.wrist_in_hand))  # fmt: skip
        result.device = device.with_placements(base=base, grasp=grasp)
        changes["base"] = base
        changes["grasp"] = grasp
    xml = None
    if np.any(theta[ARM_EDITS] != 0.0):
        xml = _edited_urdf(arm, geom, theta[SHOULDER], theta[UPPER_ARM], theta[FOREARM])
        changes["urdf_xml"] = xml
    placements = None
    misalign = [theta[sensor_errors(i)[1]] for i in range(2)]
    if np.any(theta[SENSOR_EDITS] != 0.0) or np.any(np.array(misalign) != 0.0):
        placements = _sensor_placements(arm, geom, theta[ALONG], theta[ABOUT], misalign)
        changes["accelerometers"] = placements
    # Bias and scale: written to the set-up, whose reader removes them from the readings.
    if any(GROUP_OF[i] == "sensor_errors" and ("_bias_" in NAMES[i] or "_scale_" in NAMES[i])
           for i in np.flatnonzero(theta != 0.0)):  # fmt: skip
        changes["accelerometer_errors"] = [
            (tuple(float(x) for x in theta[sensor_errors(i)[0]]), tuple(float(x) for x in theta[sensor_errors(i)[2]]))
            for i in range(2)
        ]  # fmt: skip
    result.changes = changes
    if xml is not None or placements is not None:
        result.arm = _rebuild_arm(arm, xml, placements)


def _sensor_placements(arm: ArmModel, geom, along, about, misalign):
    out = []
    for i, acc in enumerate(arm.accelerometers):
        f = arm.model.frames[acc.frame_id]
        u = geom.u_upper
        rot_u = pin.AngleAxis(float(about[i]), u).toRotationMatrix()
        c = geom.shoulder_in_3
        p = rot_u @ (f.placement.translation - c) + c + along[i] * u
        r = rot_u @ f.placement.rotation @ pin.exp3(np.asarray(misalign[i], dtype=float))
        link = link_of(arm.model, acc.frame_id)
        m = link.placement.inverse() * pin.SE3(r, p)
        name = acc.name if acc.name not in _urdf_link_names(arm) else f"{acc.name}_calibrated"
        out.append(
            AccelerometerPlacement(
                name=name,
                parent=link.name,
                xyz=tuple(float(x) for x in m.translation),
                rpy=tuple(float(x) for x in pin.rpy.matrixToRpy(m.rotation)),
            )
        )
    return out


def _urdf_link_names(arm: ArmModel) -> set[str]:
    root = ET.fromstring(arm.urdf_xml.encode("utf-8"))
    return {el.get("name") for el in root.iter("link")} | {el.get("name") for el in root.iter("joint")}


def _edited_urdf(arm: ArmModel, geom, d_shoulder, d_upper, d_forearm) -> str:
    """The arm's URDF with the first, elbow and second wrist joints' origins moved."""
    root = ET.fromstring(arm.urdf_xml.encode("utf-8"))
    model = arm.model
    joints = {el.get("name"): el for el in root.iter("joint")}
    for k, delta in ((0, d_shoulder), (3, d_upper * geom.u_upper), (5, d_forearm * geom.u_forearm)):
        name = arm.joint_names[k]
        el = joints[name]
        origin = el.find("origin")
        if origin is None:
            origin = ET.SubElement(el, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
        xyz = np.array([float(x) for x in (origin.get("xyz") or "0 0 0").split()])
        rpy = np.array([float(x) for x in (origin.get("rpy") or "0 0 0").split()])
        o = pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)
        # jointPlacements = (parent joint frame -> parent link) * origin; delta is in the parent joint frame.
        to_link = model.jointPlacements[geom.ids[k]] * o.inverse()
        xyz = xyz + to_link.rotation.T @ np.asarray(delta, dtype=float)
        origin.set("xyz", " ".join(repr(float(x)) for x in xyz))
    return ET.tostring(root, encoding="unicode")


def edited_arm(arm: ArmModel, shoulder: npt.ArrayLike = (0.0, 0.0, 0.0), upper_arm: float = 0.0,
               forearm: float = 0.0) -> ArmModel:  # fmt: skip
    """The arm with its shoulder centre moved and segments lengthened, as the calibration edits it.

    Args:
        arm: The arm model.
        shoulder: Shoulder centre translation in the base frame [m].
        upper_arm: Upper-arm length change [m] (the elbow joint moves along the upper arm).
        forearm: Forearm length change [m] (the wrist joints move along the pronation axis).

    Returns:
        A new :class:`ArmModel` (sensors and hand frame where they were on their links).
    """
    xml = _edited_urdf(arm, Geometry(arm), np.asarray(shoulder, dtype=float), float(upper_arm), float(forearm))
    return _rebuild_arm(arm, xml, None)


def _rebuild_arm(arm: ArmModel, xml: str | None, placements) -> ArmModel:
    accs = placements
    if accs is None:
        accs = [_placement_or_name(arm, a) for a in arm.accelerometers]
    text = xml if xml is not None else arm.urdf_xml
    return ArmModel(
        pin.buildModelFromXML(text), text, arm.urdf_path, list(arm.joint_names), arm.hand_frame, arm.gravity,
        accs, locked=dict(arm.locked) or None,
    )  # fmt: skip


def _placement_or_name(arm: ArmModel, acc):
    if acc.name in _urdf_link_names(arm):
        return acc.name
    f = arm.model.frames[acc.frame_id]
    link = link_of(arm.model, acc.frame_id)
    m = link.placement.inverse() * f.placement
    return AccelerometerPlacement(acc.name, link.name, tuple(m.translation), tuple(pin.rpy.matrixToRpy(m.rotation)))


def write_calibrated_setup(result: CalibrationResult, setup, path: str | Path) -> list[Path]:
    """Write the calibrated set-up (and the edited URDF next to it when the arm changed).

    Args:
        result: From :func:`calibrate`.
        setup: The :class:`~armik_pin.model.setup.Setup` calibrated (its other keys are kept).
        path: The TOML to write; the URDF goes to ``<stem>.urdf`` beside it.

    Returns:
        The files written.
    """
    path = Path(path)
    folder = path.resolve().parent
    written = []
    lines = [f"# Calibrated by armik-pin calibrate ({', '.join(result.names)})"]

    def rel(p: Path) -> str:
        try:
            return Path(p).resolve().relative_to(folder).as_posix()
        except ValueError:
            return Path(p).resolve().as_posix()

    lines.append("[model]")
    if "urdf_xml" in result.changes:
        urdf_out = path.with_suffix(".urdf")
        urdf_out.write_text(result.changes["urdf_xml"])
        written.append(urdf_out)
        lines.append(f'urdf = "{rel(urdf_out)}"')
    elif setup.urdf is not None:
        lines.append(f'urdf = "{rel(setup.urdf)}"')
    elif setup.urdf is None:
        urdf_out = path.with_suffix(".urdf")
        urdf_out.write_text(generate_urdf())
        written.append(urdf_out)
        lines.append(f'urdf = "{rel(urdf_out)}"')
    lines.append("joints = [" + ", ".join(f'"{j}"' for j in result.arm.joint_names) + "]")
    lines.append(f'hand_frame = "{setup.hand_frame}"')
    lines.append("gravity = [" + ", ".join(repr(float(g)) for g in setup.gravity) + "]")
    if setup.locked:
        lines.append("locked = { " + ", ".join(f"{k} = {float(v)!r}" for k, v in setup.locked.items()) + " }")
    accs = result.changes.get("accelerometers")
    if accs is None and setup.accelerometers is not None:
        accs = list(setup.accelerometers)
    errors = result.changes.get("accelerometer_errors")
    if errors is not None and accs is None:
        accs = ["acc_a", "acc_b"]  # the URDF frames the set-up uses without tables
    for i, a in enumerate(accs or []):
        lines.append("")
        lines.append("[[accelerometer]]")
        if isinstance(a, AccelerometerPlacement):
            lines.append(f'name = "{a.name}"')
            lines.append(f'parent = "{a.parent}"')
            lines.append("xyz = [" + ", ".join(repr(float(x)) for x in a.xyz) + "]")
            lines.append("rpy = [" + ", ".join(repr(float(x)) for x in a.rpy) + "]")
        else:
            lines.append(f'frame = "{a}"')
        if errors is not None:
            bias, scale = errors[i]
            lines.append("bias = [" + ", ".join(repr(float(x)) for x in bias) + "]   # [m/s²]")
            lines.append("scale = [" + ", ".join(repr(float(x)) for x in scale) + "]")
    if setup.device is not None:
        d = setup.device
        dev = result.device
        bxyz, brpy = xyz_rpy_from_se3(dev.base)
        gxyz, grpy = xyz_rpy_from_se3(dev.grasp)
        lines += ["", "[device]", f'urdf = "{rel(d.urdf)}"', "joints = [" + ", ".join(f'"{j}"' for j in d.joints) + "]",
                  f'tool_frame = "{d.tool_frame}"']  # fmt: skip
        for key, vals in (("base_xyz", bxyz), ("base_rpy", brpy), ("grasp_xyz", gxyz), ("grasp_rpy", grpy)):
            lines.append(f"{key} = [" + ", ".join(repr(float(x)) for x in vals) + "]")
        if d.locked:
            lines.append("locked = { " + ", ".join(f"{k} = {float(v)!r}" for k, v in d.locked.items()) + " }")
    path.write_text("\n".join(lines) + "\n")
    written.insert(0, path)
    return written


def heading(rotation: npt.ArrayLike, up: npt.ArrayLike) -> float:
    """Twist angle [rad] of a rotation about ``up`` (swing-twist decomposition), in (-π, π].

    The rotation is ``T · S`` (equally ``S' · T``) with ``T`` a turn about
    ``up`` and ``S``, ``S'`` turns about axes perpendicular to it; this is
    the angle of ``T`` (its quaternion is the rotation's quaternion with the
    vector part projected on ``up``). It is zero exactly when the rotation
    vector is perpendicular to ``up``.
    """
    quat = pin.Quaternion(np.asarray(rotation, dtype=float))
    u = np.asarray(up, dtype=float)
    ang = 2.0 * math.atan2(float(quat.vec() @ u), quat.w)
    return wrap(ang)


def base_error_split(estimated: pin.SE3, reference: pin.SE3, arm: ArmModel) -> dict[str, float]:
    """A device base's error split into what a session identifies and the heading it cannot.

    The error ``E = estimated · reference⁻¹`` (arm base frame) is a turn
    about the vertical through the shoulder centre by ``heading`` (the
    twist about ``arm.up`` of its rotation, :func:`heading`) followed by the
    rest; the rest is what calibration can recover.

    Args:
        estimated: Device base in the arm's base frame (e.g. calibrated).
        reference: The true (or measured) base.
        arm: The arm model (its ``up`` and shoulder centre).

    Returns:
        ``heading`` [rad] (not identifiable), ``rotation`` [rad] (angle of
        the rest of the rotation error) and ``translation`` [m] (distance
        of the base origins once the heading is turned back about the
        shoulder), plus ``rotation_total`` [rad] and ``translation_total`` [m]
        of the whole error.
    """
    u = np.asarray(arm.up, dtype=float)
    c = np.asarray(arm.shoulder_position, dtype=float)
    r_err = estimated.rotation @ reference.rotation.T
    psi = heading(r_err, u)
    back = pin.AngleAxis(-psi, u).toRotationMatrix()
    rest = back @ r_err
    t_rest = back @ (estimated.translation - c) + c - reference.translation
    return {
        "heading": psi,
        "rotation": float(np.linalg.norm(pin.log3(rest))),
        "translation": float(np.linalg.norm(t_rest)),
        "rotation_total": float(np.linalg.norm(pin.log3(r_err))),
        "translation_total": float(np.linalg.norm(estimated.translation - reference.translation)),
    }


def perturbed_device(device, arm: ArmModel, base_error: npt.ArrayLike, grasp_error: npt.ArrayLike):
    """A device with its base and grasp moved by 6-vectors ``(dx, dy, dz [m], rx, ry, rz [rad])``.

    The calibration's parametrisation (:func:`corrected_placements`).
    """
    base, grasp = corrected_placements(base_error, grasp_error, device.base, device.grasp, arm.shoulder_position,
                                       device.grasp.act(arm.wrist_in_hand))  # fmt: skip
    return device.with_placements(base=base, grasp=grasp)
