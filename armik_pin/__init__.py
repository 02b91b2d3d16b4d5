"""armik-pin: human arm joint angles from the hand pose and two upper-arm
accelerometers (Mihelj & Munih), on any S-R-S URDF arm, with Pinocchio."""

from __future__ import annotations

from .anthropometry import ArmParameters, generate_urdf
from .estimate import Estimate, available_methods, estimate
from .exceptions import (
    ArmikError,
    FrameNotFound,
    InputError,
    JointNotFound,
    MethodNotFound,
    MissingSamplesWarning,
    ModelError,
    NotSRSError,
    RecordingError,
    SensorGeometryError,
    SetupError,
    SolverError,
)
from .io import read_recording, validate_recording, write_recording
from .model import Accelerometer, AccelerometerPlacement, ArmModel
from .recording import Recording
from .setup import Setup, load_setup
from .simulate import Measurements, measure, recording_from_trajectory

__version__ = "0.1.0"

__all__ = [
    "Accelerometer",
    "AccelerometerPlacement",
    "ArmModel",
    "ArmParameters",
    "ArmikError",
    "Estimate",
    "FrameNotFound",
    "InputError",
    "JointNotFound",
    "Measurements",
    "MethodNotFound",
    "MissingSamplesWarning",
    "ModelError",
    "NotSRSError",
    "Recording",
    "RecordingError",
    "SensorGeometryError",
    "Setup",
    "SetupError",
    "SolverError",
    "available_methods",
    "estimate",
    "generate_urdf",
    "load_setup",
    "measure",
    "read_recording",
    "recording_from_trajectory",
    "validate_recording",
    "write_recording",
]
