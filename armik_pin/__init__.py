"""armik-pin: human arm joint angles from the hand pose and two upper-arm
accelerometers (Mihelj & Munih), on any S-R-S URDF arm, with Pinocchio."""

from __future__ import annotations

from .model.anthropometry import ArmParameters, generate_urdf
from .mocap.c3d import MarkerData, read_c3d
from .calibrate import CalibrationResult, calibrate
from .crlb import crlb
from .model.device import DeviceModel, InverseResult
from .estimate import DEFAULT_METHOD, available_methods, estimate
from .result import Estimate
from .exceptions import (
    ArmikError,
    CalibrationError,
    FrameNotFound,
    FunctionalFitError,
    InputError,
    JointNotFound,
    MeshNotFoundWarning,
    MethodNotFound,
    MissingSamplesWarning,
    MocapWarning,
    ModelError,
    NoiseModelWarning,
    NotSRSError,
    OutputError,
    RecordingError,
    SensorGeometryError,
    SensorGeometryWarning,
    SetupError,
    SolverError,
)
from .mocap.functional import ScoreFit, SphereFit, fit_score, fit_sphere
from .isb import ISB_NAMES, IsbAngles, isb_angles
from .io import read_estimate, read_recording, validate_recording, write_estimate, write_recording, write_trc
from .mocap.joint_centres import ElbowFit, HingeFit, fit_hinge
from .mocap.landmarks import Landmarks, compute_landmarks
from .mocap.markers import MarkerMap, load_marker_map
from .metrics import BoundReport, ErrorReport, ErrorStats, bound_report, error_report
from .mocap.importer import MocapImport, SubjectScaling, import_c3d
from .model.arm import Accelerometer, AccelerometerPlacement, ArmModel
from .sim.motions import Motion, Trajectory, minimum_jerk
from .sim.tasks import TASKS, task_motion, task_trajectory
from .model.noise import (
    ACCELEROMETER_NOISE,
    ADXL202,
    ADXL202_WHITE,
    NOISELESS_ACC,
    NOISELESS_POSE,
    NOISY_TRACKER,
    OPTICAL_TRACKER,
    POSE_NOISE,
    ROBOT_ENCODERS,
    AccelerometerNoise,
    PoseNoise,
    as_accelerometer_noise,
    as_pose_noise,
)
from .io.recording import Recording
from .model.setup import DeviceSetup, Setup, load_setup
from .sim.simulate import (
    Measurements,
    add_noise,
    apply_accelerometer_noise,
    device_recording,
    measure,
    off_axis_placements,
    recording_from_trajectory,
    simulate_motion,
    simulate_session,
)
from .solvers.closed_form.analytic import AnalyticEstimator, angles_from_elbow, angles_from_swivel
from .solvers.filters.ekf import EKFEstimator
from .solvers.filters.kalman import KalmanEstimator
from .solvers.filters.noise_model import SensorNoise
from .solvers.robust.streaming import RobustEstimator
from .mocap.trc import read_markers, read_trc

__version__ = "0.1.0"

__all__ = [
    "ACCELEROMETER_NOISE",
    "ADXL202",
    "ADXL202_WHITE",
    "Accelerometer",
    "AccelerometerNoise",
    "AccelerometerPlacement",
    "AnalyticEstimator",
    "ArmModel",
    "ArmParameters",
    "ArmikError",
    "BoundReport",
    "CalibrationError",
    "CalibrationResult",
    "DEFAULT_METHOD",
    "DeviceModel",
    "DeviceSetup",
    "EKFEstimator",
    "ElbowFit",
    "ErrorReport",
    "ErrorStats",
    "Estimate",
    "FrameNotFound",
    "FunctionalFitError",
    "HingeFit",
    "ISB_NAMES",
    "InputError",
    "InverseResult",
    "IsbAngles",
    "JointNotFound",
    "KalmanEstimator",
    "Landmarks",
    "MarkerData",
    "MarkerMap",
    "Measurements",
    "MeshNotFoundWarning",
    "MethodNotFound",
    "MissingSamplesWarning",
    "MocapImport",
    "MocapWarning",
    "ModelError",
    "Motion",
    "NOISELESS_ACC",
    "NOISELESS_POSE",
    "NOISY_TRACKER",
    "NoiseModelWarning",
    "NotSRSError",
    "OPTICAL_TRACKER",
    "OutputError",
    "POSE_NOISE",
    "PoseNoise",
    "ROBOT_ENCODERS",
    "Recording",
    "RecordingError",
    "RefineWeights",
    "RefinedEstimator",
    "RefinementProblem",
    "RobustEstimator",
    "ScoreFit",
    "SensorGeometryError",
    "SensorGeometryWarning",
    "SensorNoise",
    "Setup",
    "SetupError",
    "SolverError",
    "SphereFit",
    "SubjectScaling",
    "SymbolicArm",
    "TASKS",
    "Trajectory",
    "add_noise",
    "angles_from_elbow",
    "angles_from_swivel",
    "apply_accelerometer_noise",
    "as_accelerometer_noise",
    "as_pose_noise",
    "available_methods",
    "bound_report",
    "calibrate",
    "compute_landmarks",
    "crlb",
    "device_recording",
    "error_report",
    "estimate",
    "fit_hinge",
    "fit_score",
    "fit_sphere",
    "generate_urdf",
    "import_c3d",
    "isb_angles",
    "load_marker_map",
    "load_setup",
    "measure",
    "minimum_jerk",
    "off_axis_placements",
    "read_c3d",
    "read_estimate",
    "read_markers",
    "read_recording",
    "read_trc",
    "recording_from_trajectory",
    "simulate_motion",
    "simulate_session",
    "task_motion",
    "task_trajectory",
    "validate_recording",
    "write_estimate",
    "write_recording",
    "write_trc",
]

#: Names imported on first use (they load CasADi).
_LAZY = {
    "RefineWeights": "armik_pin.solvers.refine.pointwise",
    "RefinedEstimator": "armik_pin.solvers.refine.pointwise",
    "RefinementProblem": "armik_pin.solvers.refine.pointwise",
    "SymbolicArm": "armik_pin.solvers.refine.symbolic",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'armik_pin' has no attribute {name!r}")
