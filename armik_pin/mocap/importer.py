"""Optical motion capture → :class:`~armik_pin.io.recording.Recording`.

:func:`import_c3d` reads a C3D or TRC trial (:mod:`armik_pin.mocap.c3d`,
:mod:`armik_pin.mocap.trc`), computes the landmarks of a marker map in the thorax
(or other base) frame (:mod:`armik_pin.mocap.markers`, :mod:`armik_pin.mocap.landmarks`),
locates the shoulder centre (functionally by a sphere fit,
:mod:`armik_pin.mocap.functional`, or from a marker), scales a subject arm to the
trial, and builds a recording whose hand pose comes from the markers, whose
reference angles are the closed-form angles with the elbow known
(:func:`armik_pin.solvers.closed_form.analytic.angles_from_elbow`) and whose
accelerometer readings are synthesised from the real upper-arm motion.

Subject base frame (the base of the subject URDF and of the recording): the
axes of the thorax frame of :mod:`armik_pin.mocap.segments` (x forward, y left,
z up; with ``up = "lab"`` z is the laboratory vertical), origin translated
from the sternal notch to the point of the thorax's mid-sagittal plane
(y = 0) level with and as deep as the fixed shoulder centre, so the
shoulder centre sits at (0, ∓w/2, 0) exactly as
:func:`armik_pin.model.anthropometry.generate_urdf` places it (w = twice the
shoulder centre's lateral distance from the mid-sagittal plane through the
sternal notch).

Reference angles: :func:`armik_pin.solvers.closed_form.analytic.angles_from_elbow` on
the subject model, from the wrist centre, the hand orientation and the
elbow centre's swivel direction about the shoulder–wrist line (the model's
elbow is the point of its swivel circle in that direction, so segment
lengths that vary a little with soft-tissue artefact still give a
consistent configuration; a wrist beyond the model's reach is flagged
``reach_clamped``). The hand pose columns are the marker hand frame with the
origin placed so the model's wrist centre is the measured one.

Checks (errors and :class:`~armik_pin.exceptions.MocapWarning`): a
functional centre must give a segment within :data:`ANTHROPOMETRIC_TOLERANCE`
of Winter's height-scaled length (:class:`~armik_pin.exceptions.FunctionalFitError`);
the reference decomposition of each three-axis group is chosen with
continuity and the limits are widened to it only as far as
:mod:`armik_pin.mocap.joint_ranges` allows (warned); a segment-length sd above
:data:`~armik_pin.mocap.report.SEGMENT_SD_WARNING` and a shoulder displacement (acromion, relative
to the thorax) above :data:`~armik_pin.mocap.report.SHOULDER_MOTION_WARNING` RMS warn
(:mod:`armik_pin.mocap.report` writes the report).

Accelerometer synthesis: the upper-arm pose is the model's, at the
reference shoulder angles (direction towards the elbow, rotation about it
from the shoulder–elbow–wrist plane); each sensor's
origin and orientation are low-pass filtered with a Butterworth filter
(:mod:`armik_pin.mocap.synthesis`; order :data:`~armik_pin.mocap.synthesis.FILTER_ORDER`,
cut-off :data:`CUTOFF_HZ` Hz by default) run
forward and backward (``scipy.signal.filtfilt``, zero phase), the origin
is differentiated twice (second-order central differences), and the
specific force is ``R_sᵀ (a − g)``. With ``moving_shoulder=True`` the
sensors follow the real motion in the laboratory: the trunk's motion and
the shoulder's translation relative to the thorax (the SCoRE or marker
per-frame shoulder centre, or with a sphere fit the displacement of the
acromion marker from its median position) are added, and the reference
angles use the displaced shoulder — the estimators, which assume a fixed
shoulder, are then tested against that assumption being violated. The
accelerometer noise model of :mod:`armik_pin.model.noise`
(e.g. the paper's ADXL202) is applied last.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..constants import GRAVITY
from ..exceptions import FunctionalFitError, InputError, RecordingError
from ..io.recording import Recording, quaternion_from_rotation
from ..model.anthropometry import (
    FOREARM_FRACTION,
    HAND_FRACTION,
    SHOULDER_WIDTH_FRACTION,
    UPPER_ARM_FRACTION,
    ArmParameters,
    generate_urdf,
)
from ..model.arm import ArmModel
from ..model.noise import as_accelerometer_noise
from ..solvers.closed_form.analytic import angles_from_elbow
from .c3d import MarkerData
from .functional import ScoreFit, SphereFit, fit_score, fit_sphere
from .joint_ranges import LIMIT_MARGIN_DEG, continuous_decomposition, orthogonal_groups, widen_limits
from .landmarks import Landmarks, complete_landmarks, compute_landmarks
from .markers import MarkerMap, load_marker_map
from .report import (
    accelerometer_line,
    report_limits,
    report_samples,
    report_segments,
    report_shoulder_motion,
    report_trunk,
    report_warning,
)
from .segments import cluster_frames
from .synthesis import CUTOFF_HZ, sensor_poses, synthesize_accelerometers
from .trc import read_markers, select_frames

#: Band around the anthropometric segment length a functional centre must
#: give (fraction, ±): Winter's (2009) fractions of body height vary by
#: about ±10 % between adults, twice that is clearly a failed fit.
ANTHROPOMETRIC_TOLERANCE = 0.20
#: Sphere fit and SCoRE upper arms further apart than this fraction warn
#: (beyond :data:`ANTHROPOMETRIC_TOLERANCE` they are an error).
SCORE_DISAGREEMENT_WARNING = 0.10


@dataclass
class Spread:
    """Median and spread of a per-frame length.

    Attributes:
        median: Median over valid frames [m].
        std: Standard deviation [m].
        p05: 5th percentile [m].
        p95: 95th percentile [m].
        n: Frames used.
    """

    median: float
    std: float
    p05: float
    p95: float
    n: int

    @classmethod
    def of(cls, x: np.ndarray) -> Spread:
        x = x[np.isfinite(x)]
        if x.size == 0:
            return cls(float("nan"), float("nan"), float("nan"), float("nan"), 0)
        return cls(
            float(np.median(x)), float(np.std(x)), float(np.percentile(x, 5)), float(np.percentile(x, 95)), int(x.size)
        )

    def __str__(self) -> str:
        return (
            f"{self.median * 100:.2f} cm (sd {self.std * 100:.2f} cm, 5-95 % "
            f"{self.p05 * 100:.2f}-{self.p95 * 100:.2f} cm, {self.n} frames)"
        )


@dataclass
class SubjectScaling:
    """Segment lengths of the subject measured from the trial.

    Attributes:
        upper_arm: Shoulder centre to elbow centre.
        forearm: Elbow centre to wrist centre.
        hand: Hand length [m] used for the model (see ``hand_source``).
        hand_source: How ``hand`` was obtained.
        shoulder_width: Twice the lateral distance of the shoulder centre from
            the mid-sagittal plane through the sternal notch [m].
        shoulder_in_thorax: Fixed shoulder centre in the thorax frame
            (origin at the sternal notch) [m], (3,).
        hand_measured: Wrist centre to the hand tip marker, when there is one.
        metacarpals: Wrist centre to the midpoint of the two metacarpal markers
            (the hand frame's z axis; its spread shows the hand markers' rigidity).
    """

    upper_arm: Spread
    forearm: Spread
    hand: float
    hand_source: str
    shoulder_width: float
    shoulder_in_thorax: np.ndarray
    hand_measured: Spread | None = None
    metacarpals: Spread | None = None


@dataclass
class MocapImport:
    """Everything :func:`import_c3d` derived from a trial.

    Attributes:
        recording: Hand pose (base frame), synthesised accelerometers and ``ref_`` angles.
        arm: The subject model (built from ``urdf_xml``).
        params: Its parameters.
        urdf_xml: The subject URDF.
        scaling: Measured segment lengths.
        landmarks: Landmarks in the thorax frame.
        shoulder_fit: The functional fit (:class:`SphereFit` or :class:`ScoreFit`), if any.
        base_origin: Origin of the subject base frame in the thorax frame [m], (3,).
        shoulder_displacement: Shoulder translation relative to its fixed
            position, in the base frame [m], (N, 3) (zeros for a fixed shoulder).
        filled: Samples where a marker gap was filled, (N,) bool.
        reference_status: Status of each reference sample from the closed form.
        accelerometer_invalid: Samples without accelerometer readings (runs
            too short to filter), (N,) bool.
        cutoff: Low-pass cut-off used [Hz].
        moving_shoulder: Whether the shoulder translation was added.
        report: Human-readable lines describing the import.
        shoulder_motion: (RMS, max) shoulder displacement relative to the
            thorax (or base) frame [m], from the acromion marker, or ``None``.
        limit_changes: Joint name → :class:`armik_pin.mocap.joint_ranges.LimitChange`.
        elbow_fit: :class:`armik_pin.mocap.joint_centres.ElbowFit` of a lateral-only elbow, or ``None``.
    """

    recording: Recording
    arm: ArmModel
    params: ArmParameters
    urdf_xml: str
    scaling: SubjectScaling
    landmarks: Landmarks
    shoulder_fit: SphereFit | ScoreFit | None
    base_origin: np.ndarray
    shoulder_displacement: np.ndarray
    filled: np.ndarray
    reference_status: np.ndarray
    accelerometer_invalid: np.ndarray
    cutoff: float
    moving_shoulder: bool
    report: list[str] = field(default_factory=list)
    shoulder_motion: tuple[float, float] | None = None
    limit_changes: dict = field(default_factory=dict)
    elbow_fit: object | None = None


def _widen(params: ArmParameters, arm: ArmModel, q: np.ndarray, groups) -> dict:
    return widen_limits(params.limits_deg, arm.joint_names, q, groups, LIMIT_MARGIN_DEG)


def _scale(landmarks: Landmarks, marker_map: MarkerMap, shoulder: np.ndarray, fixed: np.ndarray) -> SubjectScaling:
    upper = Spread.of(np.linalg.norm(landmarks.elbow - shoulder, axis=1))
    fore = Spread.of(np.linalg.norm(landmarks.wrist - landmarks.elbow, axis=1))
    measured = None
    if landmarks.hand_tip is not None:
        measured = Spread.of(np.linalg.norm(landmarks.hand_tip - landmarks.wrist, axis=1))
    if marker_map.hand_length is not None:
        hand, source = marker_map.hand_length, "given in the marker map"
    elif measured is not None:
        hand, source = measured.median, f"median distance wrist centre - {marker_map.hand_tip}"
    else:
        hand = fore.median * HAND_FRACTION / FOREARM_FRACTION
        source = "forearm x 0.108/0.146 (Winter 2009 hand/forearm fractions)"
    if upper.n == 0 or fore.n == 0:
        raise RecordingError("no frame has the shoulder, elbow and wrist centres together")
    return SubjectScaling(
        upper_arm=upper,
        forearm=fore,
        hand=float(hand),
        hand_source=source,
        shoulder_width=float(2.0 * abs(fixed[1])),
        shoulder_in_thorax=np.asarray(fixed, dtype=float).copy(),
        hand_measured=measured,
        metacarpals=Spread.of(np.linalg.norm(landmarks.metacarpal_mid - landmarks.wrist, axis=1)),
    )


def reference_angles(
    arm: ArmModel, elbow: npt.ArrayLike, wrist: npt.ArrayLike, hand_rotation: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Reference joint angles from the elbow and wrist centres and the hand orientation.

    The closed form of :func:`armik_pin.solvers.closed_form.analytic.angles_from_elbow`
    (no second inverse kinematics here).

    Args:
        arm: The subject model.
        elbow: Elbow centre in the base frame [m], (N, 3).
        wrist: Wrist centre in the base frame [m], (N, 3).
        hand_rotation: Rotations base←hand, (N, 3, 3).

    Returns:
        (angles [rad] (N, 7), NaN where an input is missing; status per sample).
    """
    q, status = angles_from_elbow(arm, np.asarray(elbow), np.asarray(wrist), np.asarray(hand_rotation))
    return np.asarray(q, dtype=float), np.asarray(status)


def _anthropometric_check(scaling: SubjectScaling, mmap: MarkerMap, functional: list[str], fit_text: str,
                          src) -> tuple[float, str]:  # fmt: skip
    """Check functional centres against Winter's segment fractions; return (height [m], how it was obtained)."""
    ua, fa = scaling.upper_arm.median, scaling.forearm.median
    tol = ANTHROPOMETRIC_TOLERANCE
    if mmap.height is not None:
        height, how = mmap.height, "given in the marker map"
        checks = [("upper arm", ua, UPPER_ARM_FRACTION * height), ("forearm", fa, FOREARM_FRACTION * height)]
    else:
        # The segment not found functionally scales the other.
        if "upper arm" in functional and "forearm" in functional:
            return float("nan"), "unknown (give height = ... in the marker map to check the functional centres)"
        if "upper arm" in functional:
            height, how = fa / FOREARM_FRACTION, f"estimated from the forearm ({fa * 100:.1f} cm / {FOREARM_FRACTION})"
            checks = [("upper arm", ua, UPPER_ARM_FRACTION * height)]
        else:
            height, how = ua / UPPER_ARM_FRACTION, f"estimated from the upper arm ({ua * 100:.1f} cm / {UPPER_ARM_FRACTION})"
            checks = [("forearm", fa, FOREARM_FRACTION * height)]
    for seg, got, want in checks:
        if seg not in functional:
            continue
        if not (abs(got - want) <= tol * want):
            raise FunctionalFitError(
                f"the functional {'shoulder' if seg == 'upper arm' else 'elbow'} centre gives an {seg} of "
                f"{got * 100:.1f} cm, outside +-{tol * 100:.0f} % of the {want * 100:.1f} cm expected for a height of "
                f"{height:.2f} m ({how}; Winter 2009): the functional fit is not reliable on this trial ({fit_text}). "
                f"Move the joint through a wider range in the trial, or use a marker-based centre (for the shoulder: "
                f"[shoulder] method = \"marker\", marker = <acromion>, offset = [0, 0, -0.06])",
                path=src, segment=seg, length=got, expected=want)  # fmt: skip
    return height, how


@dataclass
class _ShoulderCentre:
    """The shoulder centre of a trial (base frame, before the mid-sagittal shift).

    Attributes:
        fit: The functional fit (:class:`SphereFit` or :class:`ScoreFit`), or ``None`` (marker).
        fixed: The fixed centre [m], (3,).
        per_frame: The per-frame centre [m], (N, 3), when the method gives one.
        functional: The segments found functionally (``"upper arm"``, ``"forearm"``).
        fit_text: The fits described, for messages.
    """

    fit: SphereFit | ScoreFit | None
    fixed: np.ndarray
    per_frame: np.ndarray | None
    functional: list[str] = field(default_factory=list)
    fit_text: str = ""


def _read_trial(path, marker_map, frames, side, static) -> tuple[MarkerData, MarkerMap, MarkerData | None]:
    """The trial's markers (cut to ``frames``), the marker map (``side`` applied) and the static trial's markers."""
    markers = path if isinstance(path, MarkerData) else read_markers(path)
    if frames is not None:
        markers = select_frames(markers, *frames)
    if isinstance(marker_map, MarkerMap):
        mmap = marker_map if side is None else replace(marker_map, side=side)
    else:
        mmap = load_marker_map(marker_map, side=side)
    static_markers = None
    if static is not None:
        static_markers = static if isinstance(static, MarkerData) else read_markers(static)
    return markers, mmap, static_markers


def _shoulder_centre(lm: Landmarks, mmap: MarkerMap, src, report: list[str]) -> _ShoulderCentre:
    """The shoulder centre by the map's method: sphere fit, SCoRE, or the marker (plus offset)."""
    if mmap.shoulder_method == "functional":
        try:
            fit = fit_sphere(lm.sphere_points)
        except InputError as exc:
            raise FunctionalFitError(f"functional shoulder centre: {exc}", path=src, segment="upper arm") from None
        what = "elbow centre" if lm.elbow_lateral is None else f"lateral epicondyle marker {mmap.elbow['lateral']}"
        fit_text = f"sphere fit of the {what}: radius {fit.radius * 100:.2f} cm, RMS residual {fit.rms * 1000:.2f} mm"
        report.append(f"shoulder centre: functional {fit_text}, {fit.n_used} frames")
        return _ShoulderCentre(fit, fit.centre, None, ["upper arm"], fit_text)
    if mmap.shoulder_method == "score":
        try:
            fit = fit_score(lm.cluster_rotation, lm.cluster_origin)
        except InputError as exc:
            raise FunctionalFitError(f"SCoRE shoulder centre: {exc}", path=src, segment="upper arm") from None
        per_frame = fit.trajectory(lm.cluster_rotation, lm.cluster_origin)
        fit_text = f"SCoRE of the upper-arm cluster {list(mmap.shoulder_cluster)}: RMS residual {fit.rms * 1000:.2f} mm"
        report.append(f"shoulder centre: {fit_text}, {fit.n_used} frames")
        return _ShoulderCentre(fit, fit.centre_parent, per_frame, ["upper arm"], fit_text)
    acromion = lm.shoulder_marker
    report.append(f"shoulder centre: marker {mmap.shoulder_marker} + offset {mmap.shoulder_offset.tolist()} m")
    return _ShoulderCentre(None, np.nanmedian(acromion, axis=0), acromion)


def _complete_arm_landmarks(lm: Landmarks, mmap: MarkerMap, centre: _ShoulderCentre, report: list[str]) -> None:
    """A pending (lateral-only) elbow completed from the shoulder centre; the wrist and hand frame described."""
    if lm.pending:
        complete_landmarks(lm, mmap, centre.fixed if centre.per_frame is None else centre.per_frame)
        report.append(lm.elbow_fit.describe())
        if mmap.elbow_axis == "functional" and mmap.elbow_width is None:
            centre.functional.append("forearm")
            centre.fit_text += f"; elbow: {lm.elbow_fit.describe()}"
    if mmap.one_styloid_wrist:
        role, name = next(iter(mmap.wrist.items()))
        report.append(
            f"wrist centre: {role} styloid {name} + {mmap.wrist_width / 2 * 100:.2f} cm (half the width "
            f"{mmap.wrist_width * 100:.1f} cm), chord in the plane of the elbow centre and {mmap.wrist_plane}"
        )
    if lm.hand_calibration:
        report.append(lm.hand_calibration)


def _check_score_agreement(lm: Landmarks, mmap: MarkerMap, centre: _ShoulderCentre, src, report: list[str]) -> None:
    """SCoRE of an upper-arm cluster against the sphere fit, when the map has both: warned, or an error if far apart."""
    if not (mmap.shoulder_method == "functional" and len(mmap.shoulder_cluster) >= 3 and lm.elbow_lateral is None
            and all(mmap.label(c) in lm.points for c in mmap.shoulder_cluster)):  # fmt: skip
        return
    cl = np.stack([lm.points[mmap.label(c)] for c in mmap.shoulder_cluster], axis=1)
    try:
        other = fit_score(*cluster_frames(cl))
    except InputError:
        return
    shoulder_fixed = centre.fixed
    ua_sphere = float(np.nanmedian(np.linalg.norm(lm.elbow - shoulder_fixed, axis=1)))
    ua_score = float(np.nanmedian(np.linalg.norm(lm.elbow - other.centre_parent, axis=1)))
    report.append(
        f"check: SCoRE of the cluster gives an upper arm of {ua_score * 100:.2f} cm (sphere fit "
        f"{ua_sphere * 100:.2f} cm), centres {np.linalg.norm(other.centre_parent - shoulder_fixed) * 100:.2f} cm apart"
    )
    if SCORE_DISAGREEMENT_WARNING * ua_score < abs(ua_sphere - ua_score) <= ANTHROPOMETRIC_TOLERANCE * ua_score:
        msg = (f"{src}: the sphere fit gives an upper arm of {ua_sphere * 100:.1f} cm, SCoRE of the cluster "
               f"{ua_score * 100:.1f} cm ({abs(ua_sphere / ua_score - 1) * 100:.0f} % apart, more than "
               f"{SCORE_DISAGREEMENT_WARNING * 100:.0f} %): the functional shoulder centre is uncertain")  # fmt: skip
        report_warning(report, msg, 3, topic="shoulder", name="upper arm", value=ua_sphere - ua_score)
    if abs(ua_sphere - ua_score) > ANTHROPOMETRIC_TOLERANCE * ua_score:
        raise FunctionalFitError(
            f"the functional shoulder centre gives an upper arm of {ua_sphere * 100:.1f} cm, SCoRE of the "
            f"upper-arm cluster {ua_score * 100:.1f} cm: they differ by more than "
            f"{ANTHROPOMETRIC_TOLERANCE * 100:.0f} %, so neither can be trusted on this trial ({centre.fit_text})",
            path=src, segment="upper arm", length=ua_sphere, expected=ua_score)  # fmt: skip


def _shoulder_translation(centre: _ShoulderCentre, acromion, n: int) -> tuple[np.ndarray, str | None]:
    """Shoulder translation relative to the thorax [m] (N, 3) and its source (``None``: unknown, zeros).

    From the per-frame centre, else (sphere fit) the acromion marker's displacement from its median.
    """
    if centre.per_frame is not None:
        return centre.per_frame - centre.fixed, "per-frame shoulder centre"
    if acromion is not None:
        return acromion - np.nanmedian(acromion, axis=0), "acromion marker"
    return np.zeros((n, 3)), None


def _subject_scaling(lm: Landmarks, mmap: MarkerMap, centre: _ShoulderCentre, src, report: list[str]) -> SubjectScaling:
    """Segment lengths and shoulder width of the subject, functional centres checked against anthropometry.

    The upper arm is measured from the per-frame shoulder centre when the
    method gives one, else from the fixed functional centre.
    """
    shoulder_fixed = centre.fixed
    scaling = _scale(lm, mmap, shoulder_fixed[None, :] if centre.per_frame is None else centre.per_frame,
                     shoulder_fixed)  # fmt: skip
    height, height_how = (float("nan"), "")
    if centre.functional:
        height, height_how = _anthropometric_check(scaling, mmap, centre.functional, centre.fit_text, src)
    if mmap.thorax_frame == "isb":
        lateral = -1.0 if mmap.side == "right" else 1.0
        if shoulder_fixed[1] * lateral <= 0.0:
            raise RecordingError(
                f"the shoulder centre is {abs(shoulder_fixed[1]) * 100:.1f} cm to the subject's "
                f"{'left' if shoulder_fixed[1] > 0 else 'right'} of the sternum (thorax frame y = "
                f"{shoulder_fixed[1]:.3f} m, y to the left) but the marker map says side = {mmap.side!r}; "
                f"check the side and the thorax markers",
                path=src,
            )
    else:
        if mmap.shoulder_width is not None:
            width, how = mmap.shoulder_width, "given in the marker map"
        else:
            h = height if np.isfinite(height) else scaling.upper_arm.median / UPPER_ARM_FRACTION
            width, how = SHOULDER_WIDTH_FRACTION * h, f"{SHOULDER_WIDTH_FRACTION} x height {h:.2f} m (Winter 2009)"
        scaling = replace(scaling, shoulder_width=float(width))
        lm.assumptions.append(
            f"shoulder width {width * 100:.1f} cm ({how}) places the mid-sagittal plane; without a sternum marker "
            f"the side ({mmap.side}) is taken from the marker map unchecked"
        )
    if np.isfinite(height):
        report.append(f"subject height {height:.2f} m ({height_how}) for the anthropometric check")
    return scaling


def _subject_parameters(scaling: SubjectScaling, mmap: MarkerMap, acc_fractions, markers: MarkerData) -> ArmParameters:
    """The subject arm's parameters; segment lengths no human arm has raise naming the file."""
    try:
        return ArmParameters(
            upper_arm=scaling.upper_arm.median,
            forearm=scaling.forearm.median,
            hand=scaling.hand,
            shoulder_width=scaling.shoulder_width,
            side=mmap.side,
            acc_a_fraction=acc_fractions[0],
            acc_b_fraction=acc_fractions[1],
        )
    except InputError as exc:
        # Absurd marker coordinates (wrong units, a corrupted file) give
        # segment lengths no human arm has: say which file.
        raise RecordingError(
            f"the segment lengths measured from the markers are not those of a human arm ({exc}); check the "
            f"marker coordinates and POINT:UNITS ({markers.units})",
            path=markers.source,
        ) from None


def _base_gravity(lm: Landmarks, mmap: MarkerMap) -> np.ndarray:
    """Gravity in the subject base frame [m/s²], (3,): −z, or along the median laboratory vertical in it."""
    gravity = np.array([0.0, 0.0, -GRAVITY])
    if mmap.up == "thorax" or mmap.thorax_frame == "markers":
        up_base = np.nanmedian(np.einsum("nji,j->ni", lm.thorax_rotation, mmap.lab_up), axis=0)
        gravity = -GRAVITY * up_base / np.linalg.norm(up_base)
    return gravity


def _subject_arm(params: ArmParameters, gravity: np.ndarray) -> tuple[ArmModel, str]:
    """The subject model of ``params`` and its URDF text."""
    xml = generate_urdf(params)
    return ArmModel(pin.buildModelFromXML(xml), xml, None, None, "hand", gravity, None), xml


@dataclass
class _Reference:
    """Reference angles of a trial and the subject model they were taken on (limits widened to them).

    Attributes:
        arm, params, xml: The subject model, its parameters and URDF.
        q_all: Reference angles [rad] (N, 7) wherever computable (the accelerometers use the upper arm's).
        q_ref: ``q_all`` with NaN where a landmark is missing.
        status: Status per sample (``"missing"`` where ``q_ref`` is NaN).
        missing: Samples without a reference, (N,) bool.
        arm_ok: Samples whose upper-arm angles are known, (N,) bool.
        choice: The decomposition choice (:func:`armik_pin.mocap.joint_ranges.continuous_decomposition`).
        changes: Joint name → limit change.
    """

    arm: ArmModel
    params: ArmParameters
    xml: str
    q_all: np.ndarray
    q_ref: np.ndarray
    status: np.ndarray
    missing: np.ndarray
    arm_ok: np.ndarray
    choice: object
    changes: dict


def _reference(lm: Landmarks, arm: ArmModel, params: ArmParameters, xml: str, elbow: np.ndarray, wrist: np.ndarray,
               shift: np.ndarray, widen: bool) -> _Reference:  # fmt: skip
    """Reference angles from the landmarks in the base frame [m] (elbow, wrist (N, 3), shoulder shift (N, 3))."""
    n = elbow.shape[0]
    rh = lm.hand_rotation
    ok_rot = np.all(np.isfinite(rh.reshape(n, 9)), axis=1)
    # The upper-arm angles (q1..q4) need only the shoulder, elbow and wrist
    # centres: where the hand markers alone are missing, the identity stands
    # in for the hand orientation so that they are still computed for the
    # accelerometers (the sensors are on the upper arm); the reference itself
    # stays NaN there.
    rh_any = np.where(ok_rot[:, None, None], rh, np.eye(3))
    q_all, status = reference_angles(arm, elbow - shift, wrist - shift, rh_any)
    # One decomposition per three-axis group, chosen with continuity.
    groups = orthogonal_groups(arm)
    lower = np.radians([params.limits_deg[j][0] for j in arm.joint_names])
    upper = np.radians([params.limits_deg[j][1] for j in arm.joint_names])
    q_all, choice = continuous_decomposition(q_all, groups, lower, upper, arm.joint_names)
    changes = {}
    if widen:
        changes = _widen(params, arm, q_all[~lm.missing], groups)
        if any(c.new != c.old for c in changes.values()):
            params = replace(params, limits_deg={j: changes[j].new for j in arm.joint_names})
            arm, xml = _subject_arm(params, arm.gravity)
    arm_ok = (
        np.all(np.isfinite(elbow), axis=1)
        & np.all(np.isfinite(wrist), axis=1)
        & np.all(np.isfinite(shift), axis=1)
        & np.all(np.isfinite(q_all[:, :4]), axis=1)
    )
    q_ref = q_all.copy()
    missing = lm.missing | ~np.all(np.isfinite(q_ref), axis=1) | ~arm_ok
    q_ref[missing] = np.nan
    status = np.where(missing, "missing", status)
    return _Reference(arm, params, xml, q_all, q_ref, status, missing, arm_ok, choice, changes)


def _hand_pose(arm: ArmModel, wrist: np.ndarray, rh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand-frame origin [m] (N, 3) placing the model's wrist centre on the measured one, and quaternions (N, 4)."""
    n = wrist.shape[0]
    ok_rot = np.all(np.isfinite(rh.reshape(n, 9)), axis=1)
    hand_pos = wrist - np.einsum("nij,j->ni", rh, arm.wrist_in_hand)
    hand_quat = np.full((n, 4), np.nan)
    if ok_rot.any():
        hand_quat[ok_rot] = quaternion_from_rotation(rh[ok_rot])
    hand_pos[~ok_rot] = np.nan
    return hand_pos, hand_quat


def _accelerometers(ref: _Reference, lm: Landmarks, mmap: MarkerMap, base_origin: np.ndarray, shift: np.ndarray,
                    moving_shoulder: bool, noise, seed, markers: MarkerData, cutoff: float):  # fmt: skip
    """Synthesised readings of the two sensors [m/s²] (2, N, 3), samples without one (N,), the noise model used.

    The sensors ride on the model's upper arm at the reference shoulder
    angles (forearm and hand at zero); with ``moving_shoulder`` they follow
    the real laboratory motion (shoulder shift, trunk).
    """
    arm, arm_ok, n = ref.arm, ref.arm_ok, len(markers)
    q_upper = np.full((n, 7), np.nan)
    q_upper[arm_ok, :4] = ref.q_all[arm_ok, :4]
    q_upper[arm_ok, 4:] = 0.0
    pos, rot = sensor_poses(arm, q_upper)
    if moving_shoulder:
        pos = pos + shift[None]
        # Real laboratory motion: lab = thorax_origin + R_thorax (p + base_origin).
        rt = lm.thorax_rotation
        pos = lm.thorax_origin[None] + np.einsum("nij,snj->sni", rt, pos + base_origin)
        rot = np.einsum("nij,snjk->snik", rt, rot)
        g_in = -GRAVITY * mmap.lab_up
    else:
        g_in = arm.gravity
    errors = None
    if noise is not None:
        noise = as_accelerometer_noise(noise, "noise")
        if noise.rate is not None and abs(noise.rate - markers.rate) > 1e-9 * markers.rate:
            raise InputError(
                f"the accelerometer noise model samples at {noise.rate:g} Hz; the C3D file at {markers.rate:g} Hz "
                f"(use a model with rate=None)"
            )
        rng = np.random.default_rng(seed)
        errors = [noise.draw(rng) for _ in range(2)]
        # Placement error: the true sensor origin is displaced in the sensor frame.
        pos = pos + np.stack([np.einsum("nij,j->ni", rot[i], errors[i].placement) for i in range(2)])
    acc, acc_invalid = synthesize_accelerometers(arm, markers.t, pos, rot, g_in, cutoff=cutoff)
    if errors is not None:
        acc = np.stack([noise.apply(acc[i], errors[i], rng) for i in range(2)])
    return acc, acc_invalid, noise


def import_c3d(
    path: str | Path | MarkerData,
    marker_map: str | Path | MarkerMap,
    fill_gap: int = 0,
    moving_shoulder: bool = False,
    noise=None,
    seed: int | None = 0,
    cutoff: float = CUTOFF_HZ,
    acc_fractions: tuple[float, float] = (0.25, 0.80),
    widen_limits: bool = True,
    static: str | Path | MarkerData | None = None,
    frames: tuple[int | None, int | None] | None = None,
    side: str | None = None,
) -> MocapImport:
    """Import a C3D or TRC trial as a recording of the subject arm.

    Args:
        path: The C3D or TRC file (or markers already read).
        marker_map: The marker map TOML (or a loaded map).
        fill_gap: Fill marker gaps of at most this many samples with a cubic
            spline (flagged in :attr:`MocapImport.filled` and the report).
        moving_shoulder: Add the real trunk motion and shoulder translation to
            the accelerometer synthesis (see the module docstring).
        noise: Accelerometer noise model (:class:`armik_pin.model.noise.AccelerometerNoise`,
            e.g. :data:`armik_pin.model.noise.ADXL202`), or ``None`` for noise-free
            readings. Its per-run errors are drawn once per sensor; the
            placement error displaces the sensor origin before the
            differentiation, the rest is applied to the specific force
            (:meth:`AccelerometerNoise.apply`). The hand pose gets no extra
            noise: it is measured by the markers.
        seed: Seed of the noise generator (``numpy.random.default_rng(seed)``).
        cutoff: Low-pass cut-off of the synthesis [Hz].
        acc_fractions: Accelerometer distances from the shoulder as fractions
            of the measured upper-arm length (A, B).
        widen_limits: Widen the subject model's joint limits (AAOS normal
            ranges) to the reference angles observed in the trial plus
            :data:`LIMIT_MARGIN_DEG`, so the estimators' limits do not clip
            the subject's real motion; never narrowed below the AAOS ranges,
            never so far that two decompositions of one rotation both fit
            (:mod:`armik_pin.mocap.joint_ranges`); warned (:class:`MocapWarning`) and reported.
        static: Static trial (C3D/TRC file or markers) calibrating a hand
            cluster (``[hand] cluster``): it must show the cluster and the
            anatomical hand markers.
        frames: ``(start, stop)`` 0-based frame indices (stop exclusive,
            either ``None``) to cut the trial to.
        side: ``"right"`` or ``"left"``, overriding the marker map's side.

    Returns:
        The import (recording, subject model, scaling, report).

    Raises:
        RecordingError: Bad marker file, unknown labels, markers missing too
            often, one marker for two roles.
        FunctionalFitError: A functional centre gives a segment length
            outside the anthropometric band (or SCoRE and the sphere fit disagree).
        SetupError: Bad marker map.
    """
    markers, mmap, static_markers = _read_trial(path, marker_map, frames, side, static)
    lm = compute_landmarks(markers, mmap, fill_gap=fill_gap, static=static_markers)
    n = len(markers)
    src = markers.source
    report = [f"marker file {src}: {n} frames at {markers.rate:g} Hz, units {markers.units}"]
    if frames is not None:
        report.append(f"frames {frames[0]}:{frames[1]} of the file (first frame number {markers.first_frame})")
    report.append(lm.frame_description)
    centre = _shoulder_centre(lm, mmap, src, report)
    _complete_arm_landmarks(lm, mmap, centre, report)
    _check_score_agreement(lm, mmap, centre, src, report)
    acromion = lm.shoulder_marker
    disp_t, moving_source = _shoulder_translation(centre, acromion, n)
    if moving_shoulder and moving_source is None:
        raise RecordingError(
            "moving_shoulder needs a per-frame shoulder centre: method 'score' or 'marker', or an acromion marker "
            "in the marker map ([shoulder] marker = ...)",
            path=src,
        )
    scaling = _subject_scaling(lm, mmap, centre, src, report)
    params = _subject_parameters(scaling, mmap, acc_fractions, markers)
    arm, xml = _subject_arm(params, _base_gravity(lm, mmap))
    base_origin = centre.fixed - arm.shoulder_position
    if mmap.thorax_frame != "isb":
        scaling.shoulder_in_thorax = np.asarray(centre.fixed, dtype=float).copy()
    # Landmarks in the base frame; the shoulder shift only with moving_shoulder.
    elbow = lm.elbow - base_origin
    wrist = lm.wrist - base_origin
    shift = disp_t if moving_shoulder else np.zeros((n, 3))
    ref = _reference(lm, arm, params, xml, elbow, wrist, shift, widen_limits)
    hand_pos, hand_quat = _hand_pose(ref.arm, wrist, lm.hand_rotation)
    acc, acc_invalid, noise = _accelerometers(ref, lm, mmap, base_origin, shift, moving_shoulder, noise, seed, markers,
                                              cutoff)  # fmt: skip
    rec = Recording(t=markers.t, hand_position=hand_pos, hand_quaternion=hand_quat, acc_a=acc[0], acc_b=acc[1],
                    reference={name: ref.q_ref[:, i] for i, name in enumerate(ref.arm.joint_names)},
                    source=markers.source)  # fmt: skip
    report_segments(report, mmap, scaling, ref.arm, src, 2)
    report_limits(report, ref.choice, ref.changes, src, 2)
    report_trunk(report, lm, mmap, centre.fixed, scaling, src, 2)
    shoulder_motion = report_shoulder_motion(report, mmap, acromion, moving_source, disp_t, moving_shoulder, src, 2)
    counts = {"samples": n, "missing": int(rec.missing.sum()), "no_reference": int(ref.missing.sum()),
              "no_accelerometer": int(acc_invalid.sum())}  # fmt: skip
    report_samples(report, lm, accelerometer_line(cutoff, noise, seed), markers.rate, fill_gap, ref.status, counts)
    return MocapImport(recording=rec, arm=ref.arm, params=ref.params, urdf_xml=ref.xml, scaling=scaling, landmarks=lm,
                       shoulder_fit=centre.fit, base_origin=base_origin, shoulder_displacement=shift,
                       filled=lm.filled.copy(), reference_status=ref.status, accelerometer_invalid=acc_invalid,
                       cutoff=cutoff, moving_shoulder=moving_shoulder, report=report, shoulder_motion=shoulder_motion,
                       limit_changes=ref.changes, elbow_fit=lm.elbow_fit)  # fmt: skip


def setup_text(result: MocapImport, urdf_path: str) -> str:
    """Setup TOML text for the subject model (``[model]`` + two ``[[accelerometer]]``).

    Args:
        result: The import.
        urdf_path: Path of the subject URDF as it should appear in the setup
            (relative paths are resolved against the setup file's folder).

    Returns:
        The TOML text.
    """
    arm = result.arm
    g = [float(x) for x in arm.gravity]
    lines = [
        "# Subject setup written by armik-pin import-c3d.",
        "# Base frame: thorax frame (x forward, y left, z up), origin in the mid-sagittal plane",
        "# level with the functional shoulder centre (see armik_pin.mocap.importer).",
        "[model]",
        f'urdf = "{urdf_path}"',
        "joints = [" + ", ".join(f'"{j}"' for j in arm.joint_names) + "]",
        f'hand_frame = "{arm.hand_frame}"',
        f"gravity = [{g[0]!r}, {g[1]!r}, {g[2]!r}]",
    ]
    for acc in arm.accelerometers:
        lines += ["", "[[accelerometer]]", f'frame = "{acc.name}"']
    return "\n".join(lines) + "\n"
