"""URDF files into Pinocchio: parsing with urdfdom's reasons, locked joints, URDF origins.

Shared by the arm (:mod:`armik_pin.model.arm`) and the device
(:mod:`armik_pin.model.device`) models. Positions in metres, angles in
radians; a placement ``xyz``/``rpy`` is the URDF ``<origin>`` convention
(translation in the parent frame, then fixed-axis roll-pitch-yaw).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..exceptions import InputError, JointNotFound, ModelError
from ..io.textfile import native_stderr_captured, read_text


def se3_from_xyz_rpy(xyz: npt.ArrayLike, rpy: npt.ArrayLike) -> pin.SE3:
    """A placement from a translation [m] and URDF roll-pitch-yaw angles [rad]."""
    return pin.SE3(pin.rpy.rpyToMatrix(*np.asarray(rpy, dtype=float)), np.asarray(xyz, dtype=float))


def xyz_rpy_from_se3(m: pin.SE3) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Translation [m] and URDF roll-pitch-yaw [rad] of a placement."""
    xyz = tuple(float(x) for x in m.translation)
    rpy = tuple(float(x) for x in pin.rpy.matrixToRpy(m.rotation))
    return xyz, rpy  # type: ignore[return-value]


def build_pinocchio_model(xml: str, where: str) -> pin.Model:
    """A Pinocchio model from URDF text; a parse error names ``where`` and keeps urdfdom's reason.

    urdfdom prints its reasons (``link 'upper_arm' is not unique``) on the
    process's standard error; they are captured into the message instead.

    Args:
        xml: The URDF text.
        where: The file (or description) for messages.

    Raises:
        ModelError: The text is not a valid URDF model.
    """
    try:
        with native_stderr_captured() as printed:
            model = pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError) as exc:
        reasons = [ln[len("Error:") :].strip() if ln.startswith("Error:") else ln for ln in printed]
        reasons = [r for r in reasons if r and not (r.startswith("at line ") and " in " in r)]
        detail = "; ".join(dict.fromkeys(reasons)) or str(exc).strip()
        raise ModelError(f"cannot parse URDF {where}: {detail}") from None
    return model


def load_urdf(path: str | Path, what: str = "URDF") -> tuple[pin.Model, str, Path]:
    """Parse a URDF file into a Pinocchio model.

    Args:
        path: The file.
        what: What it is, for messages (``"URDF"``, ``"device URDF"``).

    Returns:
        ``(model, xml text, resolved path)``.

    Raises:
        ModelError: The file does not exist or cannot be parsed (keeps
            Pinocchio's message).
    """
    if not isinstance(path, (str, Path)):
        raise InputError(f"path must be a {what} file name (str or Path), got {type(path).__name__} {path!r}")
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{what} file {str(path)!r} does not exist" + (" (it is a directory)" if path.is_dir() else ""))
    xml = read_text(path, lambda m: ModelError(f"{path}: {m}"), f"{what} file")
    full = build_pinocchio_model(xml, f"{what} {str(path)!r}" if what != "URDF" else repr(str(path)))
    return full, xml, path.resolve()


def lock_values(full_model: pin.Model, q_ref: np.ndarray, locked: dict, others: list[str], joints: list[str],
                where: str, chain: str = "one of the 7 arm joints") -> dict[str, float]:  # fmt: skip
    """Write locked joints' values into ``q_ref`` (in place) and return them validated.

    Args:
        full_model: The URDF's full Pinocchio model.
        q_ref: Its configuration to write into (neutral elsewhere).
        locked: Joint name -> value [rad or m].
        others: The joints that may be locked (the model's non-chain joints).
        joints: The chain's joints (named in the error when locked).
        where: The file, for messages.
        chain: What ``joints`` are, for messages.
    """
    for j, v in locked.items():
        if j in joints:
            raise ModelError(f"joint {j!r} is {chain} and cannot be locked (in {where})")
        if j not in others:
            raise JointNotFound(j, others, f"{where} (the joints that can be locked)")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ModelError(f"locked value of joint {j!r} must be a finite number [rad or m], got {v!r} (in {where})")
        jid = full_model.getJointId(j)
        iq, nq = full_model.idx_qs[jid], full_model.nqs[jid]
        if nq == 1:
            q_ref[iq] = float(v)
        elif nq == 2:
            q_ref[iq], q_ref[iq + 1] = math.cos(v), math.sin(v)
        else:
            raise ModelError(f"joint {j!r} has {nq} coordinates; only 1-DoF joints can be locked (in {where})")
    return {j: float(v) for j, v in locked.items()}
