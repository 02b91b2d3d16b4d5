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
    ModelError,
    NotSRSError,
    RecordingError,
    SensorGeometryError,
    SetupError,
    SolverError,
)
from .model import Accelerometer, AccelerometerPlacement, ArmModel
from .recording import Recording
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
    "ModelError",
    "NotSRSError",
    "Recording",
    "RecordingError",
    "SensorGeometryError",
    "SetupError",
    "SolverError",
    "available_methods",
    "estimate",
    "generate_urdf",
    "measure",
    "recording_from_trajectory",
]
