"""The setup file (TOML): its format, parsed and checked into :class:`SetupTables` (nothing is built here).

:mod:`armik_pin.model.setup` builds the arm, the device and recordings from it.

Example::

    [model]
    urdf = "subject.urdf"          # relative to this file; omit for the shipped arm
    joints = ["shoulder_flexion", "shoulder_abduction", "shoulder_rotation",
              "elbow_flexion", "forearm_pronation", "wrist_flexion", "wrist_deviation"]
    hand_frame = "hand"
    gravity = [0.0, 0.0, -9.81]    # [m/s²] in the URDF base frame

    [[accelerometer]]              # the first table is A
    name = "acc_a"
    parent = "upper_arm"           # a link of the URDF
    xyz = [0.0, 0.0, -0.08]        # [m] in the parent link frame
    rpy = [1.5707963267948966, 0.0, 0.0]   # [rad] URDF roll-pitch-yaw

    [[accelerometer]]              # the second is B
    frame = "acc_b"                # or: an existing URDF frame
    bias = [0.02, -0.01, 0.05]     # optional [m/s²] and scale [1] per axis (armik-pin
    scale = [0.004, 0.0, -0.002]   # calibrate writes them): removed from the readings

    [model]
    locked = { trunk_flexion = 0.2 }  # [rad or m] non-arm joints (default: neutral)

    [device]                       # optional: the robot/exoskeleton holding the hand
    urdf = "panda.urdf"            # relative to this file; omit for a combined URDF
                                   # (the device chain in [model] urdf)
    joints = ["panda_joint1", ...] # the encoder columns dev_<joint> of recordings
    tool_frame = "panda_hand"      # the device frame that holds the handle
    base_xyz = [0.55, -0.25, -0.05]  # [m] device URDF root in the arm's base frame
    base_rpy = [0.0, 0.0, 3.14159]   # [rad]
    grasp_xyz = [0.0, 0.0, 0.10]     # [m] the arm's hand frame in tool_frame
    grasp_rpy = [0.0, 0.0, 0.0]      # [rad]
    locked = { panda_finger_joint1 = 0.02 }  # other device joints (default: neutral)

Every key is optional; no ``[[accelerometer]]`` table means the URDF frames
``acc_a`` and ``acc_b``; otherwise there must be exactly two. With a
``[device]``, recordings may carry ``dev_<joint>`` encoder columns instead
of the ``hand_*`` ones (:meth:`Setup.read_recording`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..constants import DEFAULT_GRAVITY
from ..exceptions import SetupError
from ..io.textfile import parse_toml, read_text
from .device import DeviceModel
from .packages import package_dirs, resolve_package_uri
from .sensors import PLACEMENT_FIELDS, AccelerometerPlacement
from .urdf import se3_from_xyz_rpy


_TOP_KEYS = ("model", "accelerometer", "device")
_MODEL_KEYS = ("urdf", "joints", "hand_frame", "gravity", "locked")
_DEVICE_KEYS = ("urdf", "joints", "tool_frame", "base_xyz", "base_rpy", "grasp_xyz", "grasp_rpy", "locked")
_PLACEMENT_KEYS = PLACEMENT_FIELDS
_FRAME_KEYS = ("frame",)
#: Per-run errors of an accelerometer (written by ``armik-pin calibrate``):
#: reading = (1 + scale) ∘ f + bias, removed by :meth:`Setup.read_recording`.
_ERROR_KEYS = ("bias", "scale")


@dataclass(frozen=True)
class DeviceSetup:
    """The ``[device]`` table of a setup.

    Attributes:
        urdf: The device URDF (resolved); the arm's URDF for a combined file.
        joints: The device joints (encoder columns ``dev_<joint>``).
        tool_frame: Device frame holding the handle.
        base_xyz: Device URDF root in the arm's base frame [m].
        base_rpy: Its orientation, URDF roll-pitch-yaw [rad].
        grasp_xyz: The arm's hand frame in ``tool_frame`` [m].
        grasp_rpy: Its orientation [rad].
        locked: Values of the other joints of the device URDF [rad or m].
    """

    urdf: Path
    joints: tuple[str, ...]
    tool_frame: str
    base_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    base_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    grasp_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    grasp_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    locked: dict[str, float] = field(default_factory=dict)

    def build(self):
        """The :class:`~armik_pin.model.device.DeviceModel` of this table."""
        return DeviceModel.from_urdf(
            self.urdf,
            self.joints,
            self.tool_frame,
            base=se3_from_xyz_rpy(self.base_xyz, self.base_rpy),
            grasp=se3_from_xyz_rpy(self.grasp_xyz, self.grasp_rpy),
            locked=self.locked,
        )


@dataclass(frozen=True)
class SetupTables:
    """A parsed setup file: its tables, checked (nothing built; :class:`~armik_pin.model.setup.Setup` builds).

    Attributes:
        path: The setup file (``None`` when built in code).
        urdf: The URDF file (resolved), or ``None`` for the shipped arm.
        joints: The 7 arm joints, shoulder to wrist, or ``None`` (the URDF's own).
        hand_frame: Frame whose pose is measured.
        gravity: Gravity in the base frame [m/s²].
        accelerometers: Two entries (A, B): a URDF frame name or an
            :class:`AccelerometerPlacement`; ``None`` means ``acc_a``, ``acc_b``.
        locked: Values [rad or m] of the arm URDF's non-arm joints.
        device: The ``[device]`` table, or ``None``.
        accelerometer_errors: Per accelerometer (A, B), its ``(bias [m/s²],
            scale [1])`` along its axes from the ``bias``/``scale`` keys of
            its table (zeros when absent), or ``None`` when no table has them.
    """

    path: Path | None = None
    urdf: Path | None = None
    joints: tuple[str, ...] | None = None
    hand_frame: str = "hand"
    gravity: tuple[float, float, float] = DEFAULT_GRAVITY
    accelerometers: tuple[str | AccelerometerPlacement, ...] | None = None
    locked: dict[str, float] = field(default_factory=dict)
    device: DeviceSetup | None = None
    accelerometer_errors: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] | None = None

    def build_device(self):
        """The device of the ``[device]`` table (``None`` without one).

        Returns:
            A :class:`~armik_pin.model.device.DeviceModel` or ``None``.

        Raises:
            ModelError: Unknown device joints or frames (listing the valid
                ones), a tool frame the joints do not move.
        """
        return None if self.device is None else self.device.build()


def _choices(valid) -> str:
    return "[" + ", ".join(repr(v) for v in valid) + "]"


def _type_name(value) -> str:
    return type(value).__name__


def _string(value, path: str, key: str) -> str:
    if not isinstance(value, str) or value == "":
        raise SetupError(f"must be a non-empty string, got {_type_name(value)} {value!r}", path=path, key=key)
    return value


def _vector3(value, path: str, key: str, unit: str) -> tuple[float, float, float]:
    ok = (
        isinstance(value, list)
        and len(value) == 3
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )
    if not ok:
        raise SetupError(f"must be a list of 3 numbers {unit}, got {value!r}", path=path, key=key)
    out = tuple(float(v) for v in value)
    if not all(math.isfinite(v) for v in out):
        raise SetupError(f"must be finite, got {value!r}", path=path, key=key)
    return out  # type: ignore[return-value]


def _check_keys(table: dict, valid: tuple[str, ...], path: str, prefix: str) -> None:
    for k in table:
        if k not in valid:
            raise SetupError(f"unknown key; valid keys here are {_choices(valid)}", path=path, key=f"{prefix}{k}")


def _accelerometer_errors(entry: dict, index: int, path: str):
    """``(bias [m/s²], scale [1])`` of an ``[[accelerometer]]`` table (zeros when absent), or ``None``."""
    if not any(k in entry for k in _ERROR_KEYS):
        return None
    prefix = f"accelerometer[{index}]."
    bias = _vector3(entry.get("bias", [0.0, 0.0, 0.0]), path, f"{prefix}bias", "[m/s²]")
    scale = _vector3(entry.get("scale", [0.0, 0.0, 0.0]), path, f"{prefix}scale", "[1]")
    if any(x <= -1.0 for x in scale):
        raise SetupError(f"scale factors must be above -1 (the reading is (1 + scale) times the force), got {list(scale)}",
                         path=path, key=f"{prefix}scale")  # fmt: skip
    return bias, scale


def _accelerometer(entry, index: int, path: str):
    prefix = f"accelerometer[{index}]."
    if not isinstance(entry, dict):
        raise SetupError("must be a table", path=path, key=f"accelerometer[{index}]")
    entry = {k: v for k, v in entry.items() if k not in _ERROR_KEYS}
    if "frame" in entry:
        others = [k for k in entry if k != "frame"]
        if others:
            raise SetupError(
                f"give either frame = \"...\" (an existing URDF frame) or {_choices(_PLACEMENT_KEYS)}, not both "
                f"(also found {_choices(others)})",
                path=path,
                key=f"{prefix}frame",
            )
        return _string(entry["frame"], path, f"{prefix}frame")
    _check_keys(entry, _PLACEMENT_KEYS + _FRAME_KEYS + _ERROR_KEYS, path, prefix)
    for k in ("name", "parent"):
        if k not in entry:
            raise SetupError(
                "missing; an accelerometer needs name and parent (and optionally xyz, rpy), or frame",
                path=path,
                key=f"{prefix}{k}",
            )
    return AccelerometerPlacement(
        name=_string(entry["name"], path, f"{prefix}name"),
        parent=_string(entry["parent"], path, f"{prefix}parent"),
        xyz=_vector3(entry.get("xyz", [0.0, 0.0, 0.0]), path, f"{prefix}xyz", "[m]"),
        rpy=_vector3(entry.get("rpy", [0.0, 0.0, 0.0]), path, f"{prefix}rpy", "[rad]"),
    )


def _urdf_path(value, folder: Path, p: str | None, key: str) -> Path:
    text = _string(value, p, key)
    if text.startswith("package://"):
        dirs = package_dirs(folder / "setup.toml")
        found = resolve_package_uri(text, dirs)
        if found is None:
            raise SetupError(f"URDF {text!r} not found in the package folders {dirs} (set ROS_PACKAGE_PATH)", path=p,
                             key=key)  # fmt: skip
        return found.resolve()
    urdf = Path(text).expanduser()
    if not urdf.is_absolute():
        urdf = folder / urdf
    if not urdf.is_file():
        raise SetupError(f"URDF file {str(urdf)!r} does not exist", path=p, key=key)
    return urdf.resolve()


def _names(value, p: str | None, key: str, what: str) -> tuple[str, ...]:
    if not (isinstance(value, list) and value and all(isinstance(x, str) and x for x in value)):
        raise SetupError(f"must be a non-empty list of {what} names, got {value!r}", path=p, key=key)
    return tuple(value)


def _locked(value, p: str | None, key: str) -> dict[str, float]:
    if not isinstance(value, dict):
        raise SetupError(f"must be an inline table {{ joint = value }} [rad or m], got {value!r}", path=p, key=key)
    out = {}
    for j, v in value.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise SetupError(f"must be a finite number [rad or m], got {v!r}", path=p, key=f"{key}.{j}")
        out[j] = float(v)
    return out


def _device(table, folder: Path, p: str | None, model_urdf: Path | None) -> DeviceSetup:
    if not isinstance(table, dict):
        raise SetupError("must be a table [device]", path=p, key="device")
    _check_keys(table, _DEVICE_KEYS, p, "device.")
    for k in ("joints", "tool_frame"):
        if k not in table:
            raise SetupError("missing; a [device] needs joints and tool_frame", path=p, key=f"device.{k}")
    if "urdf" in table:
        urdf = _urdf_path(table["urdf"], folder, p, "device.urdf")
    elif model_urdf is not None:
        urdf = model_urdf
    else:
        raise SetupError(
            "missing: give the device URDF (or a combined URDF in [model] urdf that holds the device chain)",
            path=p,
            key="device.urdf",
        )
    vec = {k: _vector3(table[k], p, f"device.{k}", "[m]" if k.endswith("xyz") else "[rad]")
           for k in ("base_xyz", "base_rpy", "grasp_xyz", "grasp_rpy") if k in table}  # fmt: skip
    return DeviceSetup(
        urdf=urdf,
        joints=_names(table["joints"], p, "device.joints", "device joint"),
        tool_frame=_string(table["tool_frame"], p, "device.tool_frame"),
        locked=_locked(table.get("locked", {}), p, "device.locked"),
        **vec,
    )


def parse_setup_tables(data: dict, path: str | Path | None = None) -> SetupTables:
    """Validate a setup already parsed from TOML.

    Args:
        data: The TOML document as a dict.
        path: The setup file (relative URDF paths are resolved against its
            folder; the current folder when ``None``).

    Returns:
        The setup.

    Raises:
        SetupError: Unknown keys, wrong types, a missing URDF file or not
            exactly two accelerometers (names the file and the key).
    """
    p = None if path is None else str(path)
    folder = Path(path).resolve().parent if path is not None else Path.cwd()
    _check_keys(data, _TOP_KEYS, p, "")
    model = data.get("model", {})
    if not isinstance(model, dict):
        raise SetupError("must be a table [model]", path=p, key="model")
    _check_keys(model, _MODEL_KEYS, p, "model.")
    urdf = None
    if "urdf" in model:
        urdf = _urdf_path(model["urdf"], folder, p, "model.urdf")
    joints = None
    if "joints" in model:
        j = model["joints"]
        if not (isinstance(j, list) and len(j) == 7 and all(isinstance(x, str) and x for x in j)):
            raise SetupError(
                f"must be a list of the 7 arm joint names (shoulder to wrist), got {j!r}", path=p, key="model.joints"
            )
        joints = tuple(j)
    hand = _string(model["hand_frame"], p, "model.hand_frame") if "hand_frame" in model else "hand"
    gravity = _vector3(model["gravity"], p, "model.gravity", "[m/s²]") if "gravity" in model else DEFAULT_GRAVITY
    if math.sqrt(sum(g * g for g in gravity)) < 1e-6:
        raise SetupError("gravity must not be zero", path=p, key="model.gravity")
    locked = _locked(model["locked"], p, "model.locked") if "locked" in model else {}
    device = None
    if "device" in data:
        device = _device(data["device"], folder, p, None if urdf is None else urdf.resolve())
    accs = None
    acc_errors = None
    if "accelerometer" in data:
        tables = data["accelerometer"]
        if not isinstance(tables, list):
            raise SetupError("must be [[accelerometer]] tables (an array of tables)", path=p, key="accelerometer")
        if len(tables) != 2:
            raise SetupError(
                f"found {len(tables)} [[accelerometer]] tables; the method needs exactly two (the first is A, "
                "the second B)",
                path=p,
                key="accelerometer",
            )
        accs = tuple(_accelerometer(e, i + 1, p) for i, e in enumerate(tables))
        errs = [_accelerometer_errors(e, i + 1, p) for i, e in enumerate(tables)]
        if any(e is not None for e in errs):
            zero = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            acc_errors = tuple(zero if e is None else e for e in errs)
    return SetupTables(
        path=None if path is None else Path(path).resolve(),
        urdf=None if urdf is None else urdf.resolve(),
        joints=joints,
        hand_frame=hand,
        gravity=gravity,
        accelerometers=accs,
        locked=locked,
        device=device,
        accelerometer_errors=acc_errors,
    )


def load_setup_tables(path: str | Path) -> SetupTables:
    """Read a setup TOML file (format in the module docstring and the README).

    Args:
        path: The setup file.

    Returns:
        The setup's tables (:func:`armik_pin.model.setup.load_setup` gives the :class:`~armik_pin.model.setup.Setup`).

    Raises:
        SetupError: The file is missing, is not valid TOML (keeps the
            parser's message with the line) or is malformed.
    """
    if not isinstance(path, (str, Path)):
        raise SetupError(f"path must be a setup file name (str or Path), got {type(path).__name__} {path!r}")
    p = str(path)
    text = read_text(path, lambda m: SetupError(m, path=p), "setup file")
    data = parse_toml(text, lambda m: SetupError(m, path=p))
    return parse_setup_tables(data, path)
