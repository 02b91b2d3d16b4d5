"""Error metrics of an estimate against reference angles and the measured hand pose.

Angle errors are wrapped to (-pi, pi] before squaring, so a 2π difference is
no error. Samples where either side is NaN are excluded and counted.

Beside the per-joint errors, which depend on how each three-axis group is
decomposed into angles, :func:`error_report` gives errors that do not: the
geodesic angle between the estimated and the reference orientation of each
segment (upper arm, forearm, hand; see
:meth:`armik_pin.model.arm.ArmModel.segment_rotations`), the elbow position
error, and the residual of the estimate against the measured hand pose
(forward kinematics of the estimate vs the pose in the recording).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .exceptions import InputError
from .model.arm import ArmModel, angle_wrap
from .io.recording import Recording, rotation_from_quaternion

#: A joint more than this far off the reference (wrapped) makes a sample "far off" [deg].
FAR_OFF_DEG = 20.0

#: Segments whose orientation errors are reported, proximal to distal.
SEGMENTS = ("upper_arm", "forearm", "hand")


@dataclass(frozen=True)
class ErrorStats:
    """Summary of a non-negative per-sample error.

    Attributes:
        rms: Root mean square (unit of the owning field).
        median: Median.
        max: Largest value.
    """

    rms: float
    median: float
    max: float

    @classmethod
    def of(cls, values: npt.ArrayLike) -> ErrorStats:
        """The statistics of per-sample errors, shape (N,) (NaN statistics for N = 0)."""
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.size == 0:
            return cls.missing()
        return cls(float(np.sqrt(np.mean(v**2))), float(np.median(v)), float(np.max(v)))

    @classmethod
    def missing(cls) -> ErrorStats:
        """All statistics NaN: the error was not computed."""
        nan = float("nan")
        return cls(nan, nan, nan)


@dataclass
class ErrorReport:
    """Errors of one estimate against a reference (and the measured hand pose).

    Attributes:
        joint_names: Joint names.
        rms_deg: RMS angle error per joint [deg], shape (7,).
        mean_rms_deg: Mean over joints of ``rms_deg`` [deg].
        elbow_rms_cm: RMS distance between estimated and reference elbow
            positions (in the base frame) [cm], or NaN when not computed.
        n_used: Samples used.
        n_excluded: Samples excluded because either side was NaN.
        far_off_fraction: Fraction (0-1) of the used samples with any joint
            more than ``far_off_deg`` off the reference (wrapped).
        far_off_deg: That threshold [deg].
        orientation_deg: Segment name (:data:`SEGMENTS`) → geodesic angle
            between estimated and reference segment orientation [deg]
            (RMS, median, max over the used samples); ``None`` without an arm.
        hand_residual_mm: Distance between the hand-frame origin of the
            estimate (forward kinematics) and the measured one, base frame
            [mm]; NaN statistics without a measured hand pose.
        hand_residual_deg: Geodesic angle between the estimate's hand
            orientation and the measured one [deg]; NaN statistics without
            a measured hand pose.
        n_residual: Samples in the hand-pose residual (estimate and
            measured pose finite; the reference is not needed).
    """

    joint_names: tuple[str, ...]
    rms_deg: np.ndarray
    mean_rms_deg: float
    elbow_rms_cm: float
    n_used: int
    n_excluded: int
    far_off_fraction: float = float("nan")
    far_off_deg: float = FAR_OFF_DEG
    orientation_deg: dict[str, ErrorStats] | None = None
    hand_residual_mm: ErrorStats = ErrorStats.missing()
    hand_residual_deg: ErrorStats = ErrorStats.missing()
    n_residual: int = 0


def angle_error(q_est: npt.ArrayLike, q_ref: npt.ArrayLike) -> np.ndarray:
    """Wrapped angle difference ``q_est - q_ref`` [rad], same shape as the inputs."""
    q_est = np.asarray(q_est, dtype=float)
    q_ref = np.asarray(q_ref, dtype=float)
    if q_est.shape != q_ref.shape:
        raise InputError(f"estimate shape {q_est.shape} differs from reference shape {q_ref.shape}")
    return angle_wrap(q_est - q_ref)


def rotation_angle(r_a: npt.ArrayLike, r_b: npt.ArrayLike) -> np.ndarray:
    """Geodesic angle between rotations, ``|log(R_aᵀ R_b)|`` [rad], in [0, π].

    Computed as ``atan2(|vee(E − Eᵀ)| / 2, (tr E − 1) / 2)`` with
    ``E = R_aᵀ R_b``, accurate for small and for large angles.

    Args:
        r_a: Rotations, shape (N, 3, 3) (or (3, 3)).
        r_b: Rotations, same shape.

    Returns:
        Angles [rad], shape (N,) (or ()).
    """
    a = np.asarray(r_a, dtype=float)
    b = np.asarray(r_b, dtype=float)
    if a.shape != b.shape or a.shape[-2:] != (3, 3):
        raise InputError(f"rotations must both have shape (N, 3, 3), got {a.shape} and {b.shape}")
    e = np.swapaxes(a, -1, -2) @ b
    cos = 0.5 * (np.trace(e, axis1=-2, axis2=-1) - 1.0)
    w = np.stack([e[..., 2, 1] - e[..., 1, 2], e[..., 0, 2] - e[..., 2, 0], e[..., 1, 0] - e[..., 0, 1]], axis=-1)
    sin = 0.5 * np.linalg.norm(w, axis=-1)
    return np.arctan2(sin, cos)


def _measured_pose(hand_pose: Recording | tuple, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(position (N, 3) [m], rotation (N, 3, 3))`` from a Recording or a pair."""
    if isinstance(hand_pose, Recording):
        p, r = hand_pose.hand_position, hand_pose.hand_rotation()
    else:
        try:
            p, r = hand_pose
        except (TypeError, ValueError):
            raise InputError(
                "hand_pose must be a Recording or a (position (N, 3) [m], rotation (N, 3, 3) or "
                f"quaternion (N, 4) x, y, z, w) pair, got {type(hand_pose).__name__}"
            ) from None
        p = np.asarray(p, dtype=float)
        r = np.asarray(r, dtype=float)
        if r.ndim == 2 and r.shape[1] == 4:
            r = rotation_from_quaternion(r)
    if p.shape != (n, 3) or r.shape != (n, 3, 3):
        raise InputError(
            f"measured hand pose must have positions ({n}, 3) [m] and rotations ({n}, 3, 3) "
            f"(or quaternions ({n}, 4)) like the estimate, got {p.shape} and {r.shape}"
        )
    return p, r


def _segment_errors(arm: ArmModel, q_e: np.ndarray, q_r: np.ndarray) -> tuple[float, dict[str, ErrorStats]]:
    """RMS elbow position error [cm] and segment orientation errors [deg] of two configurations (N, 7) [rad]."""
    d = np.linalg.norm(arm.elbow_positions(q_e) - arm.elbow_positions(q_r), axis=1)
    elbow = float(100.0 * np.sqrt(np.mean(np.square(d))))
    seg_e = arm.segment_rotations(q_e)
    seg_r = arm.segment_rotations(q_r)
    return elbow, {s: ErrorStats.of(np.degrees(rotation_angle(seg_e[s], seg_r[s]))) for s in SEGMENTS}


def _hand_residual(arm: ArmModel, q_all: np.ndarray, hand_pose) -> tuple[ErrorStats, ErrorStats, int]:
    """The estimate's hand pose against the measured one: position [mm] and rotation [deg] errors, samples used."""
    p_meas, r_meas = _measured_pose(hand_pose, q_all.shape[0])
    use = (
        np.all(np.isfinite(q_all), axis=1)
        & np.all(np.isfinite(p_meas), axis=1)
        & np.all(np.isfinite(r_meas), axis=(1, 2))
    )
    n_residual = int(use.sum())
    if not n_residual:
        return ErrorStats.missing(), ErrorStats.missing(), 0
    p_fk, r_fk = arm.hand_poses(q_all[use])
    residual_mm = ErrorStats.of(1000.0 * np.linalg.norm(p_fk - p_meas[use], axis=1))
    residual_deg = ErrorStats.of(np.degrees(rotation_angle(r_fk, r_meas[use])))
    return residual_mm, residual_deg, n_residual


def error_report(
    q_est: npt.ArrayLike,
    q_ref: npt.ArrayLike,
    arm: ArmModel | None = None,
    hand_pose: Recording | tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
    far_off_deg: float = FAR_OFF_DEG,
) -> ErrorReport:
    """Errors of estimated angles against a reference.

    Args:
        q_est: Estimated angles [rad], shape (N, 7).
        q_ref: Reference angles [rad], shape (N, 7).
        arm: When given, also the elbow position error and the segment
            orientation errors (forward kinematics of both configurations,
            base frame).
        hand_pose: The measured hand pose, to report the estimate's residual
            against it: the :class:`~armik_pin.io.recording.Recording` the
            estimate was made from, or a pair ``(position, rotation)`` with
            positions in the base frame [m], shape (N, 3), and base←hand
            rotations, shape (N, 3, 3) (or quaternions x, y, z, w, shape
            (N, 4)). Needs ``arm``.
        far_off_deg: Threshold of the far-off fraction [deg].

    Returns:
        The report.

    Raises:
        InputError: Shapes differ, no sample has both sides, or
            ``hand_pose`` is given without ``arm``.
    """
    err = angle_error(q_est, q_ref)
    if err.ndim != 2 or err.shape[1] != 7:
        raise InputError(f"angles must have shape (N, 7), got {err.shape}")
    if not (math.isfinite(far_off_deg) and far_off_deg > 0):
        raise InputError(f"far_off_deg must be a positive angle [deg], got {far_off_deg!r}")
    ok = np.all(np.isfinite(err), axis=1)
    n_used = int(ok.sum())
    if n_used == 0:
        raise InputError("no sample has both an estimate and a reference")
    rms = np.degrees(np.sqrt(np.mean(err[ok] ** 2, axis=0)))
    far = float(np.mean(np.any(np.abs(err[ok]) > math.radians(far_off_deg), axis=1)))
    elbow = float("nan")
    orientation = None
    residual_mm = residual_deg = ErrorStats.missing()
    n_residual = 0
    q_all = np.asarray(q_est, dtype=float)
    if hand_pose is not None and arm is None:
        raise InputError("the hand-pose residual needs the arm model: pass arm= with hand_pose=")
    if arm is not None:
        elbow, orientation = _segment_errors(arm, q_all[ok], np.asarray(q_ref, dtype=float)[ok])
    if hand_pose is not None:
        residual_mm, residual_deg, n_residual = _hand_residual(arm, q_all, hand_pose)
    names = arm.joint_names if arm is not None else tuple(f"q{i + 1}" for i in range(7))
    return ErrorReport(
        names,
        rms,
        float(rms.mean()),
        elbow,
        n_used,
        int((~ok).sum()),
        far_off_fraction=far,
        far_off_deg=float(far_off_deg),
        orientation_deg=orientation,
        hand_residual_mm=residual_mm,
        hand_residual_deg=residual_deg,
        n_residual=n_residual,
    )


@dataclass
class BoundReport:
    """Errors of an estimate beside a per-sample bound (e.g. :func:`armik_pin.crlb`).

    Attributes:
        joint_names: Joint names.
        rms_deg: RMS angle error per joint [deg], shape (7,).
        bound_median_deg: Median over the samples of the bound per joint [deg], (7,).
        bound_rms_deg: RMS of the bound over the samples where it is finite [deg], (7,).
        ratio: ``rms_deg / bound_rms_deg`` per joint (1: the error of an
            efficient per-sample estimator; below 1 for a filter whose
            motion prior adds information), shape (7,).
        normalised_rms: RMS over the samples of ``error / bound`` per joint
            (samples with an infinite bound count 0), shape (7,).
        n_unbounded: Samples where the bound of some joint is infinite.
        n_used: Samples with an estimate, a reference and a bound.
    """

    joint_names: tuple[str, ...]
    rms_deg: np.ndarray
    bound_median_deg: np.ndarray
    bound_rms_deg: np.ndarray
    ratio: np.ndarray
    normalised_rms: np.ndarray
    n_unbounded: int
    n_used: int


def bound_report(
    q_est: npt.ArrayLike, q_ref: npt.ArrayLike, bound: npt.ArrayLike, joint_names: tuple[str, ...] | None = None
) -> BoundReport:
    """Compare an estimate's errors with a per-sample standard-deviation bound.

    Args:
        q_est: Estimated angles [rad], shape (N, 7).
        q_ref: Reference angles [rad], shape (N, 7).
        bound: Standard-deviation bound per sample and joint [rad], shape
            (N, 7) (``inf`` where unobserved, NaN where unknown).
        joint_names: Names for the report (default ``q1..q7``).

    Returns:
        The report (samples where any side is NaN are left out).
    """
    err = angle_error(q_est, q_ref)
    b = np.asarray(bound, dtype=float)
    if err.ndim != 2 or err.shape[1] != 7 or b.shape != err.shape:
        raise InputError(f"angles and bound must have the same shape (N, 7), got {err.shape} and {b.shape}")
    ok = np.all(np.isfinite(err), axis=1) & ~np.any(np.isnan(b), axis=1)
    if not ok.any():
        raise InputError("no sample has an estimate, a reference and a bound")
    e, b = err[ok], b[ok]
    finite = np.isfinite(b)
    rms = np.sqrt(np.mean(e**2, axis=0))
    b_rms = np.array([np.sqrt(np.mean(b[finite[:, j], j] ** 2)) if finite[:, j].any() else np.inf for j in range(7)])
    z = np.where(finite, e / np.where(finite, b, 1.0), 0.0)
    names = joint_names if joint_names is not None else tuple(f"q{i + 1}" for i in range(7))
    return BoundReport(
        joint_names=tuple(names),
        rms_deg=np.degrees(rms),
        bound_median_deg=np.degrees(np.median(b, axis=0)),
        bound_rms_deg=np.degrees(b_rms),
        ratio=rms / b_rms,
        normalised_rms=np.sqrt(np.mean(z**2, axis=0)),
        n_unbounded=int(np.sum(~finite.all(axis=1))),
        n_used=int(ok.sum()),
    )
