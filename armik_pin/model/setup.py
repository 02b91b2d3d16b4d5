"""A set-up: the setup file's tables with what they build (the arm, the device, corrected recordings).

The file format and its parser are in :mod:`armik_pin.model.setup_schema`
(below the arm model: :meth:`ArmModel.from_setup` reads a file through it);
this module adds the builders on top (setup → arm, never back).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

from ..io import read_recording, validate_recording
from .arm import ArmModel
from .noise import remove_bias_scale
from .setup_schema import DeviceSetup, SetupTables, load_setup_tables, parse_setup_tables

__all__ = ["DeviceSetup", "Setup", "load_setup", "parse_setup"]


@dataclass(frozen=True)
class Setup(SetupTables):
    """A parsed setup file and the models it describes.

    The fields are those of :class:`~armik_pin.model.setup_schema.SetupTables`
    (URDF, joints, hand frame, gravity [m/s²], accelerometers, locked joints,
    device, accelerometer errors).
    """

    def read_recording(self, path: str | Path, arm: ArmModel | None = None):
        """Read a recording for this set-up: ``hand_*`` or ``dev_<joint>`` columns.

        With ``dev_*`` columns the hand pose is the device's forward
        kinematics and the grasp (:meth:`DeviceModel.hand_poses`); the
        poses are then checked against the arm's reach
        (:meth:`DeviceModel.check_reach`).

        Args:
            path: The CSV or NPZ file.
            arm: The arm (built from the set-up when ``None``).

        With :attr:`accelerometer_errors` the readings are corrected:
        ``(reading − bias) / (1 + scale)`` per axis.

        Returns:
            The :class:`~armik_pin.io.recording.Recording` (its ``device``
            dict holds the encoder readings).
        """
        device = self.build_device()
        rec = read_recording(path, device=device)
        if self.accelerometer_errors is not None:
            (ba, sa), (bb, sb) = self.accelerometer_errors
            rec.acc_a = remove_bias_scale(rec.acc_a, ba, sa)
            rec.acc_b = remove_bias_scale(rec.acc_b, bb, sb)
        arm = self.build_model() if arm is None else arm
        validate_recording(rec, arm)
        if device is not None and rec.device:
            device.check_reach(arm, rec.hand_position, rec.hand_rotation(), where=str(path))
        return rec

    def build_model(self) -> ArmModel:
        """The arm model this setup describes.

        Returns:
            The :class:`ArmModel` (the shipped arm when :attr:`urdf` is ``None``).

        Raises:
            ModelError: The URDF, joints, frames or links do not fit (the
                message lists what exists).
        """
        return ArmModel.from_setup_tables(self)


def _with_builders(tables: SetupTables) -> Setup:
    return Setup(**{f.name: getattr(tables, f.name) for f in fields(SetupTables)})


def parse_setup(data: dict, path: str | Path | None = None) -> Setup:
    """Validate a setup already parsed from TOML (as :func:`~armik_pin.model.setup_schema.parse_setup_tables`).

    Args:
        data: The TOML document as a dict.
        path: The setup file (relative URDF paths are resolved against its
            folder; the current folder when ``None``).

    Raises:
        SetupError: Unknown keys, wrong types, a missing URDF file or not
            exactly two accelerometers (names the file and the key).
    """
    return _with_builders(parse_setup_tables(data, path))


def load_setup(path: str | Path) -> Setup:
    """Read a setup TOML file (format in :mod:`armik_pin.model.setup_schema` and the README).

    Args:
        path: The setup file.

    Returns:
        The setup; call :meth:`Setup.build_model` for the arm.

    Raises:
        SetupError: The file is missing, is not valid TOML (keeps the
            parser's message with the line) or is malformed.
    """
    return _with_builders(load_setup_tables(path))
