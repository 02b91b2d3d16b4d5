"""The calibration's parameters: their names, groups, units, the named parts of θ, and which are free.

θ is the full correction vector (:data:`N_THETA` entries, :data:`NAMES`
in order, metres / radians / m/s² / 1); a calibration frees some of them
(:func:`default_free`, :func:`as_free`) and keeps the directions no session
identifies at their nominal values (:func:`structural_constraints`).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ..exceptions import InputError
from ..model.arm import ArmModel
from ..model.noise import AccelerometerNoise

#: The parameter groups, in the order of the parameter vector.
GROUPS = ("base", "grasp", "shoulder", "lengths", "sensors", "sensor_errors")

#: Parameter names by group, and their units ("m" or "rad").
PARAMETERS = {
    "base": [("base_x", "m"), ("base_y", "m"), ("base_z", "m"), ("base_rx", "rad"), ("base_ry", "rad"), ("base_rz", "rad")],
    "grasp": [("grasp_x", "m"), ("grasp_y", "m"), ("grasp_z", "m"), ("grasp_rx", "rad"), ("grasp_ry", "rad"),
              ("grasp_rz", "rad")],
    "shoulder": [("shoulder_x", "m"), ("shoulder_y", "m"), ("shoulder_z", "m")],
    "lengths": [("upper_arm_length", "m"), ("forearm_length", "m")],
    "sensors": [("acc_a_along", "m"), ("acc_b_along", "m"), ("acc_a_about", "rad"), ("acc_b_about", "rad")],
    # Per-run errors of each accelerometer (its noise model's bias, misalignment
    # and scale factor): reading = (1 + s) ∘ (exp(μ)ᵀ f) + b, in the sensor frame.
    "sensor_errors": [(f"{a}_{k}_{x}", u) for a in ("acc_a", "acc_b")
                      for k, u in (("bias", "m/s2"), ("misalign", "rad"), ("scale", "1")) for x in "xyz"],
}  # fmt: skip
NAMES = [n for g in GROUPS for n, _ in PARAMETERS[g]]
UNITS = [u for g in GROUPS for _, u in PARAMETERS[g]]
GROUP_OF = [g for g in GROUPS for _ in PARAMETERS[g]]
#: Length of the full parameter vector.
N_THETA = len(NAMES)


def _span(first: str, count: int) -> slice:
    i = NAMES.index(first)
    return slice(i, i + count)


# Named parts of the parameter vector θ (slices or indices into it), defined once.
#: Base correction: translation [m], rotation vector about the shoulder centre [rad] (arm base frame).
BASE_T, BASE_R = _span("base_x", 3), _span("base_rx", 3)
#: Grasp correction: the wrist centre's translation [m], rotation about it [rad] (tool frame).
GRASP_T, GRASP_R = _span("grasp_x", 3), _span("grasp_rx", 3)
#: The whole 6-vectors ``(dx, dy, dz, rx, ry, rz)`` of the base and the grasp.
BASE, GRASP = _span("base_x", 6), _span("grasp_x", 6)
#: Shoulder centre translation [m] (base frame).
SHOULDER = _span("shoulder_x", 3)
#: Upper-arm and forearm length changes [m].
UPPER_ARM, FOREARM = NAMES.index("upper_arm_length"), NAMES.index("forearm_length")
#: Both lengths (with the shoulder: the URDF edits).
ARM_EDITS = slice(SHOULDER.start, FOREARM + 1)
#: Each sensor's shift along the upper arm [m] and rotation about it [rad], (A, B).
ALONG, ABOUT = _span("acc_a_along", 2), _span("acc_a_about", 2)
#: Both (the sensor placement edits).
SENSOR_EDITS = slice(ALONG.start, ABOUT.stop)


def sensor_errors(i: int) -> tuple[slice, slice, slice]:
    """Slices of θ of accelerometer ``i``'s (0: A, 1: B) bias [m/s²], misalignment [rad] and scale [1]."""
    e = NAMES.index(f"{('acc_a', 'acc_b')[i]}_bias_x")
    return slice(e, e + 3), slice(e + 3, e + 6), slice(e + 6, e + 9)


#: Typical size of each kind of parameter for the identifiability test (1 mm, 0.1 deg).
SCALE = {"m": 1e-3, "rad": math.radians(0.1), "m/s2": 0.01, "1": 1e-3}
#: Motion that identifies each group (printed for non-identifiable parameters).
MOTION_HINTS = {
    "base": "raise and lower the arm in several directions and rotate the hand (varied upper-arm tilts)",
    "grasp": "rotate the hand about all three axes (pronation, wrist flexion and deviation) while moving the elbow",
    "shoulder": "move the elbow through large shoulder angles in several planes",
    "lengths": "flex and extend the elbow with the upper arm at different tilts",
    "sensors": "fast shoulder rotations and arm swings (centripetal and tangential accelerations); a rotation "
    "about the arm of a sensor on the shoulder-elbow line is the same as its misalignment",
    "sensor_errors": "hold the upper arm still in several orientations (hanging, forward, sideways, up) with "
    "the forearm in different planes",
}
#: Directions of the parameters that no session identifies: (reason, what fixes it).
STRUCTURAL = {
    "base_heading": (
        "a turn of the device base about the vertical through the shoulder centre changes no reading: the arm "
        "turns with it (the shoulder re-solves the same hand poses) and gravity is unchanged by a rotation about "
        "the vertical, so the upper-arm accelerometers read the same",
        "a measured heading of the device base relative to the thorax (e.g. a thorax marker cluster or IMU, or "
        "the base aligned with the trunk by measurement)",
    ),
    "grasp_rotation": (
        "a rotation of the grasp about the wrist centre changes no reading: the spherical wrist absorbs it (only "
        "the pronation and wrist angles change) and the accelerometers are on the upper arm",
        "a reference of the hand's orientation on the forearm (a static trial with the wrist in a measured "
        "posture, or a sensor on the hand)",
    ),
    "shoulder_and_base": (
        "moving the shoulder centre and the device base together translates the whole scene and changes no reading",
        "a measured position of one of them (free the shoulder or the base translation, not both)",
    ),
}
#: Largest ratio between the smallest and largest scaled eigenvalue before a
#: direction counts as not identifiable.
IDENTIFIABILITY_RATIO = 1e-8
#: Decrease of the cost (half the chi-square of the normalised residuals)
#: below which the fit has converged: the last step moved the estimate by
#: less than sqrt(2 * 1e-3) = 0.045 standard deviations along any direction.
CONVERGED_DECREASE = 1e-3
#: Whether the Levenberg-Marquardt steps carry the geodesic acceleration.
GEODESIC_ACCELERATION = True
#: Correlations printed above this magnitude.
CORRELATION_THRESHOLD = 0.9


def default_free(arm: ArmModel, device) -> tuple[str, ...]:
    """The parameters calibrated by default.

    With a device: the whole base and grasp (their directions no session
    identifies, :data:`STRUCTURAL`, are kept at their nominal values and
    reported), both lengths and the sensor errors. Without a device: the
    lengths and the sensor errors.
    """
    errors = tuple(n for n, _ in PARAMETERS["sensor_errors"])
    if device is None:
        return ("upper_arm_length", "forearm_length", *errors)
    return (*(n for g in ("base", "grasp") for n, _ in PARAMETERS[g]), "upper_arm_length", "forearm_length", *errors)


def as_free(free) -> tuple[str, ...]:
    """Parameter names from groups and/or names (a list or a comma-separated string)."""
    if isinstance(free, str):
        free = [x.strip() for x in free.split(",") if x.strip()]
    out: list[str] = []
    for item in free:
        names = [n for n, _ in PARAMETERS[item]] if item in PARAMETERS else [item] if item in NAMES else None
        if names is None:
            raise InputError(f"unknown calibration parameter or group {item!r}; valid groups are {list(GROUPS)}, "
                             f"parameters {NAMES}")  # fmt: skip
        out += [n for n in names if n not in out]
    if not out:
        raise InputError(f"no calibration parameter given; valid groups are {list(GROUPS)}")
    return tuple(sorted(out, key=NAMES.index))


def structural_constraints(names_free, up: npt.ArrayLike) -> tuple[np.ndarray, list[tuple[list[str], str, str]]]:
    """The linear constraints that keep the directions no session identifies at their nominal values.

    * Base heading: the twist about ``up`` of the base rotation correction
      ``exp(θ_r)`` (the calibration's rotation vector ``base_rx..rz`` about
      the shoulder centre, base frame) is zero exactly when ``up · θ_r = 0``
      (swing-twist decomposition: the twist quaternion is the projection of
      the rotation's axis on ``up``). A turn about the vertical through the
      shoulder multiplies the rotation by a twist, so the constraint fixes
      that direction and nothing else. Applied when ``up`` lies in the span
      of the free base rotation axes.
    * Grasp rotation about the wrist centre: ``grasp_rx..rz`` = 0.
    * Shoulder and base translation along the same axis: the shoulder's
      component is kept (``shoulder_c`` = 0).

    Args:
        names_free: Free parameter names.
        up: Unit vector against gravity in the arm's base frame.

    Returns:
        ``(C, notes)``: constraint rows ``C θ_free = 0`` (one per row) and
        ``(parameter names, reason, what fixes it)`` per direction.
    """
    idx = {n: i for i, n in enumerate(names_free)}
    nt = len(names_free)
    rows: list[np.ndarray] = []
    notes: list[tuple[list[str], str, str]] = []
    u = np.asarray(up, dtype=float)
    axes = ("base_rx", "base_ry", "base_rz")
    free_axes = [k for k in range(3) if axes[k] in idx]
    if free_axes and float(np.linalg.norm(u[free_axes])) > 1.0 - 1e-9:
        row = np.zeros(nt)
        for k in free_axes:
            row[idx[axes[k]]] = u[k]
        rows.append(row)
        notes.append(([axes[k] for k in free_axes if abs(u[k]) > 1e-9], *STRUCTURAL["base_heading"]))
    grasp = [n for n in ("grasp_rx", "grasp_ry", "grasp_rz") if n in idx]
    for n in grasp:
        row = np.zeros(nt)
        row[idx[n]] = 1.0
        rows.append(row)
    if grasp:
        notes.append((grasp, *STRUCTURAL["grasp_rotation"]))
    both = [c for c in "xyz" if f"shoulder_{c}" in idx and f"base_{c}" in idx]
    for c in both:
        row = np.zeros(nt)
        row[idx[f"shoulder_{c}"]] = 1.0
        rows.append(row)
    if both:
        notes.append(([f"shoulder_{c}" for c in both], *STRUCTURAL["shoulder_and_base"]))
    return (np.array(rows) if rows else np.zeros((0, nt))), notes


def prior_std(name: str, noise: AccelerometerNoise) -> float:
    """Prior standard deviation of a sensor error from the noise model (0: no prior)."""
    if "_bias_" in name:
        return float(noise.bias_std)
    if "_misalign_" in name:
        return float(noise.misalignment_std)
    if "_scale_" in name:
        return float(noise.scale_error_std)
    return 0.0
