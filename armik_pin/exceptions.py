"""Exceptions raised by armik-pin.

Every error the library raises on bad input derives from :class:`ArmikError`
and names what is at fault (file, row, column, frame or joint) and, where it
applies, the valid choices.
"""

from __future__ import annotations

from collections.abc import Iterable


def _choices(valid: Iterable[str]) -> str:
    return "[" + ", ".join(repr(v) for v in valid) + "]"


class ArmikError(Exception):
    """Base class of every armik-pin error."""


class ModelError(ArmikError):
    """The arm model (URDF, joint list, frames) cannot be used."""


class FrameNotFound(ModelError):
    """A frame name does not exist in the model.

    Attributes:
        frame: The name that was asked for.
        valid: The frame names that exist.
    """

    def __init__(self, frame: str, valid: Iterable[str], where: str = "") -> None:
        self.frame = frame
        self.valid = sorted(valid)
        loc = f" in {where}" if where else ""
        super().__init__(f"frame {frame!r} not in {_choices(self.valid)}{loc}")


class JointNotFound(ModelError):
    """A joint name does not exist in the model.

    Attributes:
        joint: The name that was asked for.
        valid: The joint names that exist.
    """

    def __init__(self, joint: str, valid: Iterable[str], where: str = "") -> None:
        self.joint = joint
        self.valid = list(valid)
        loc = f" in {where}" if where else ""
        super().__init__(f"joint {joint!r} not in {_choices(self.valid)}{loc}")


class NotSRSError(ModelError):
    """The 7-joint chain is not shoulder(3)-elbow(1)-wrist(3).

    Attributes:
        joints: The joints whose axes are at fault.
        distance: How far the axes miss a common point [m].
    """

    def __init__(self, message: str, joints: Iterable[str], distance: float) -> None:
        self.joints = list(joints)
        self.distance = float(distance)
        super().__init__(message)


class RecordingError(ArmikError):
    """A recording (CSV, NPZ, C3D) is malformed.

    Attributes:
        path: The file at fault, if any.
        row: 1-based data row (CSV: the line number in the file), if any.
        column: The column at fault, if any.
    """

    def __init__(
        self,
        message: str,
        path: str | None = None,
        row: int | None = None,
        column: str | None = None,
    ) -> None:
        self.path = None if path is None else str(path)
        self.row = row
        self.column = column
        parts = []
        if self.path is not None:
            parts.append(f"{self.path}")
        if row is not None:
            parts.append(f"row {row}")
        if column is not None:
            parts.append(f"column {column!r}")
        prefix = ", ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class SetupError(ArmikError):
    """A setup TOML file is malformed.

    Attributes:
        path: The setup file.
        key: The TOML key at fault, if any.
    """

    def __init__(self, message: str, path: str | None = None, key: str | None = None) -> None:
        self.path = None if path is None else str(path)
        self.key = key
        parts = [p for p in (self.path, f"key {key!r}" if key else None) if p]
        prefix = ", ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class OutputError(ArmikError):
    """An output file or folder cannot be written (missing folder, a folder
    where a file is wanted, no permission).

    Attributes:
        path: The output path.
    """

    def __init__(self, message: str, path: str | None = None) -> None:
        self.path = None if path is None else str(path)
        super().__init__(message if self.path is None or self.path in message else f"{self.path}: {message}")


class MethodNotFound(ArmikError):
    """An estimation method name is not known.

    Attributes:
        method: The name that was asked for.
        valid: The available methods.
    """

    def __init__(self, method: str, valid: Iterable[str]) -> None:
        self.method = method
        self.valid = sorted(valid)
        super().__init__(f"method {method!r} not in {_choices(self.valid)}")


class SensorGeometryError(ModelError):
    """The accelerometer placement makes the method impossible (e.g. both at the
    same distance from the shoulder)."""


class SensorGeometryWarning(UserWarning):
    """The accelerometer placement works but amplifies reading noise strongly
    (e.g. the two sensors close together along the upper arm)."""


class SolverError(ArmikError):
    """A numerical backend (CasADi, IPOPT, qrqp) failed.

    Attributes:
        solver: The backend's name.
        backend_message: The backend's own message, kept verbatim.
    """

    def __init__(self, message: str, solver: str = "", backend_message: str = "") -> None:
        self.solver = solver
        self.backend_message = backend_message
        text = message
        if solver:
            text = f"{solver}: {text}"
        if backend_message:
            text = f"{text} (backend said: {backend_message})"
        super().__init__(text)


class InputError(ArmikError):
    """An argument has the wrong shape, type or value (names the argument)."""


class NoiseModelWarning(UserWarning):
    """The data disagree with the EKF's assumed sensor noise.

    The innovations show a noise level well above the preset's (the filter
    then uses the data's own level, ``adaptive_noise``), or the innovation
    gate rejected the block on many samples (status ``"gated"``): the preset
    is too optimistic for these data (e.g. the robot-encoder preset for a hand
    pose from motion capture), or the model does not fit the subject. The
    message names the block, both noise levels, the gated share and first
    samples, and the preset to try.

    Attributes:
        block: ``"hand pose"`` or ``"accelerometers"``.
        count: Samples on which the gate rejected the block.
        total: Samples with measurements.
        samples: Indices (0-based) of the first rejected samples.
        assumed_std: The preset's noise per axis (hand pose: position [m],
            orientation [rad]; accelerometers: [m/s²]).
        data_std: The level the data showed (median over the samples), same units.
    """

    def __init__(self, message: str, block: str = "", count: int = 0, total: int = 0, samples: Iterable[int] = (),
                 assumed_std: Iterable[float] = (), data_std: Iterable[float] = ()) -> None:  # fmt: skip
        self.block = block
        self.count = int(count)
        self.total = int(total)
        self.samples = [int(k) for k in samples]
        self.assumed_std = [float(x) for x in assumed_std]
        self.data_std = [float(x) for x in data_std]
        super().__init__(message)


class MissingSamplesWarning(UserWarning):
    """A recording has missing samples (NaN or empty cells, e.g. occluded
    markers); they are kept as NaN and flagged in ``Recording.missing``.

    Attributes:
        path: The file, if any.
        count: Number of missing samples.
        rows: Rows of the first missing samples (CSV: line numbers in the
            file; NPZ: 1-based sample numbers).
    """

    def __init__(self, message: str, path: str | None = None, count: int = 0, rows: Iterable[int] = ()) -> None:
        self.path = None if path is None else str(path)
        self.count = int(count)
        self.rows = list(rows)
        super().__init__(message)


class FunctionalFitError(RecordingError):
    """A functional joint centre (sphere fit, SCoRE, hinge axis) gives an
    implausible arm: a segment length outside the anthropometric band, or
    two functional methods that disagree.

    Attributes:
        segment: ``"upper arm"`` or ``"forearm"``.
        length: The length the fit gives [m].
        expected: The anthropometric (or other method's) value [m].
    """

    def __init__(self, message: str, path: str | None = None, segment: str = "", length: float = float("nan"),
                 expected: float = float("nan")) -> None:  # fmt: skip
        self.segment = segment
        self.length = float(length)
        self.expected = float(expected)
        super().__init__(message, path=path)


class MocapWarning(UserWarning):
    """An optical-capture import succeeded with something the user should check.

    Attributes:
        topic: ``"limits"`` (a joint limit widened or capped), ``"segment"``
            (skin-marker spread of a segment length above 1 cm),
            ``"shoulder"`` (the shoulder moved more than 2 cm relative to the
            thorax, or the sphere fit and SCoRE disagree by more than 10 %) or
            ``"thorax"`` (the thorax markers are far from upright).
        name: The joint or segment concerned.
        value: The amount (limits: [deg] widened; segment: sd [m]; shoulder:
            RMS [m] or the upper-arm difference [m]; thorax: tilt [deg]).
    """

    def __init__(self, message: str, topic: str = "", name: str = "", value: float = float("nan")) -> None:
        self.topic = topic
        self.name = name
        self.value = float(value)
        super().__init__(message)


class CalibrationError(ArmikError):
    """The calibration cannot give a trustworthy set-up.

    Attributes:
        parameters: The parameters at fault (not identifiable or not converged).
        result: The :class:`~armik_pin.calibrate.CalibrationResult` as far as it got (``None``
            when the fit could not start).
    """

    def __init__(self, message: str, parameters=(), result=None) -> None:
        self.parameters = list(parameters)
        self.result = result
        super().__init__(message)


class MeshNotFoundWarning(UserWarning):
    """A URDF visual mesh cannot be found or read; the viewer draws a box instead
    (the message names the file and the link)."""
