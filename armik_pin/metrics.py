"""Error metrics of an estimate against reference angles.

Angle errors are wrapped to (-pi, pi] before squaring, so a 2π difference is
no error. Samples where either side is NaN are excluded and counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .exceptions import InputError
from .model import ArmModel, angle_wrap


@dataclass
class ErrorReport:
    """Per-joint RMS angle error and elbow position error of one estimate.

    Attributes:
        joint_names: Joint names.
        rms_deg: RMS angle error per joint [deg], shape (7,).
        mean_rms_deg: Mean over joints of ``rms_deg`` [deg].
        elbow_rms_cm: RMS distance between estimated and reference elbow
            positions (in the base frame) [cm], or NaN when not computed.
        n_used: Samples used.
        n_excluded: Samples excluded because either side was NaN.
    """

    joint_names: tuple[str, ...]
    rms_deg: np.ndarray
    mean_rms_deg: float
    elbow_rms_cm: float
    n_used: int
    n_excluded: int


def angle_error(q_est: npt.ArrayLike, q_ref: npt.ArrayLike) -> np.ndarray:
    """Wrapped angle difference ``q_est - q_ref`` [rad], same shape as the inputs."""
    q_est = np.asarray(q_est, dtype=float)
    q_ref = np.asarray(q_ref, dtype=float)
    if q_est.shape != q_ref.shape:
        raise InputError(f"estimate shape {q_est.shape} differs from reference shape {q_ref.shape}")
    return angle_wrap(q_est - q_ref)


def error_report(q_est: npt.ArrayLike, q_ref: npt.ArrayLike, arm: ArmModel | None = None) -> ErrorReport:
    """RMS errors of estimated angles against a reference.

    Args:
        q_est: Estimated angles [rad], shape (N, 7).
        q_ref: Reference angles [rad], shape (N, 7).
        arm: When given, also the elbow position error (forward kinematics of
            both configurations, base frame).

    Returns:
        The report.
    """
    err = angle_error(q_est, q_ref)
    if err.ndim != 2 or err.shape[1] != 7:
        raise InputError(f"angles must have shape (N, 7), got {err.shape}")
    ok = np.all(np.isfinite(err), axis=1)
    n_used = int(ok.sum())
    if n_used == 0:
        raise InputError("no sample has both an estimate and a reference")
    rms = np.degrees(np.sqrt(np.mean(err[ok] ** 2, axis=0)))
    elbow = float("nan")
    if arm is not None:
        q_est = np.asarray(q_est, dtype=float)[ok]
        q_ref = np.asarray(q_ref, dtype=float)[ok]
        d = [np.linalg.norm(arm.elbow_position(a) - arm.elbow_position(b)) for a, b in zip(q_est, q_ref)]
        elbow = float(100.0 * np.sqrt(np.mean(np.square(d))))
    names = arm.joint_names if arm is not None else tuple(f"q{i + 1}" for i in range(7))
    return ErrorReport(names, rms, float(rms.mean()), elbow, n_used, int((~ok).sum()))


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
