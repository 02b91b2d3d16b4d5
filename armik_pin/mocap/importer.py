"""Optical motion capture → :class:`~armik_pin.io.recording.Recording`.

:func:`import_c3d` reads a C3D or TRC trial (:mod:`armik_pin.mocap.c3d`,
:mod:`armik_pin.mocap.trc`), computes the landmarks of a marker map in the thorax
(or other base) frame (:mod:`armik_pin.mocap.markers`),
locates the shoulder centre (functionally by a sphere fit,
:mod:`armik_pin.mocap.functional`, or from a marker), scales a subject arm to the
trial, and builds a recording whose hand pose comes from the markers, whose
reference angles are the closed-form angles with the elbow known
(:func:`armik_pin.solvers.closed_form.analytic.angles_from_elbow`) and whose
accelerometer readings are synthesised from the real upper-arm motion.

Subject base frame (the base of the subject URDF and of the recording): the
axes of the thorax frame of :mod:`armik_pin.mocap.markers` (x forward, y left,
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
:data:`SEGMENT_SD_WARNING` and a shoulder displacement (acromion, relative
to the thorax) above :data:`SHOULDER_MOTION_WARNING` RMS warn.

Accelerometer synthesis: the upper-arm pose is the model's, at the
reference shoulder angles (direction towards the elbow, rotation about it
from the shoulder–elbow–wrist plane); each sensor's
origin and orientation are low-pass filtered with a Butterworth filter
(order :data:`FILTER_ORDER`, cut-off :data:`CUTOFF_HZ` Hz by default) run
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

import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..model.anthropometry import FOREARM_FRACTION, HAND_FRACTION, ArmParameters, generate_urdf
from .c3d import MarkerData, gap_runs
from ..exceptions import FunctionalFitError, InputError, MocapWarning, RecordingError
from .functional import ScoreFit, SphereFit, fit_score, fit_sphere
from .joint_ranges import continuous_decomposition, orthogonal_groups, widen_limits
from .markers import Landmarks, MarkerMap, complete_landmarks, compute_landmarks, describe_gaps, load_marker_map
from ..model.arm import ArmModel
from ..io.recording import Recording, quaternion_from_rotation

#: Default low-pass cut-off of the accelerometer synthesis [Hz] (Winter 2009,
#: ch. 3: 6 Hz keeps the voluntary content of arm movements, noise above).
CUTOFF_HZ = 6.0
#: Order of the Butterworth filter (applied twice by filtfilt: 8th-order
#: magnitude response, zero phase).
FILTER_ORDER = 4
#: Shortest run of valid samples that is filtered and differentiated; shorter
#: runs get NaN accelerometer readings (filtfilt needs 3 × (order + 1) samples).
MIN_SEGMENT = 3 * (FILTER_ORDER + 1) + 1
#: Standard gravity [m/s²].
GRAVITY = 9.81
#: Margin [deg] added beyond the observed reference range when the subject's
#: joint limits are widened.
LIMIT_MARGIN_DEG = 5.0
#: Band around the anthropometric segment length a functional centre must
#: give (fraction, ±): Winter's (2009) fractions of body height vary by
#: about ±10 % between adults, twice that is clearly a failed fit.
ANTHROPOMETRIC_TOLERANCE = 0.20
#: Sphere fit and SCoRE upper arms further apart than this fraction warn
#: (beyond :data:`ANTHROPOMETRIC_TOLERANCE` they are an error).
SCORE_DISAGREEMENT_WARNING = 0.10
#: A median trunk tilt above this [deg] warns that the ISB thorax markers
#: may not be on a thorax (e.g. chair markers named IJ/PX/C7/T8).
TRUNK_TILT_WARNING_DEG = 45.0
#: A segment length whose sd over the trial exceeds this warns [m]
#: (skin-marker spread: rigid segments keep their length within millimetres).
SEGMENT_SD_WARNING = 0.01
#: A shoulder that moves more than this RMS relative to the thorax warns [m].
SHOULDER_MOTION_WARNING = 0.02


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


def _lowpass(x: np.ndarray, rate: float, cutoff: float, order: int) -> np.ndarray:
    from scipy.signal import butter, filtfilt

    b, a = butter(order, cutoff / (rate / 2.0))
    return filtfilt(b, a, x, axis=0, padlen=min(3 * max(len(a), len(b)), x.shape[0] - 1))


def _orthonormalise(r: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(r)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def synthesize_accelerometers(
    arm: ArmModel,
    t: npt.ArrayLike,
    sensor_positions: npt.ArrayLike,
    sensor_rotations: npt.ArrayLike,
    gravity: npt.ArrayLike,
    cutoff: float = CUTOFF_HZ,
    order: int = FILTER_ORDER,
) -> tuple[np.ndarray, np.ndarray]:
    """Specific forces of sensors from their sampled poses.

    Each run of valid samples (at least :data:`MIN_SEGMENT` long) is filtered
    with a Butterworth low-pass run forward and backward (positions and the
    entries of the rotations, which are then re-orthonormalised), the
    positions are differentiated twice (``numpy.gradient``, second-order
    accurate), and ``f = R_sᵀ (a − g)``.

    Args:
        arm: The model (only for messages and the sensor count).
        t: Sample times [s], shape (N,), uniformly spaced.
        sensor_positions: Sensor origins in an inertial frame [m], (S, N, 3).
        sensor_rotations: Rotations inertial←sensor, (S, N, 3, 3).
        gravity: Gravity in the inertial frame [m/s²], shape (3,).
        cutoff: Cut-off frequency [Hz], below the Nyquist frequency.
        order: Filter order.

    Returns:
        (specific forces in each sensor's frame [m/s²], (S, N, 3); mask of
        samples left without a reading (NaN), (N,)).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    p = np.asarray(sensor_positions, dtype=float)
    r = np.asarray(sensor_rotations, dtype=float)
    g = np.asarray(gravity, dtype=float).reshape(3)
    n = t.shape[0]
    if p.ndim != 3 or p.shape[1:] != (n, 3) or r.shape != p.shape[:2] + (3, 3):
        raise InputError(f"sensor poses must have shapes (S, {n}, 3) and (S, {n}, 3, 3), got {p.shape}, {r.shape}")
    rate = 1.0 / float(np.median(np.diff(t)))
    if not (0.0 < cutoff < rate / 2.0):
        raise InputError(f"cut-off {cutoff!r} Hz must be in (0, {rate / 2.0:g}) Hz (the Nyquist frequency)")
    valid = np.all(np.isfinite(p.reshape(p.shape[0], n, -1)), axis=(0, 2)) & np.all(
        np.isfinite(r.reshape(r.shape[0], n, -1)), axis=(0, 2)
    )
    out = np.full(p.shape, np.nan)
    ok = np.zeros(n, dtype=bool)
    for start, stop in gap_runs(valid):  # runs of valid samples
        if stop - start < MIN_SEGMENT:
            continue
        sl = slice(start, stop)
        ts = t[sl]
        for s in range(p.shape[0]):
            pf = _lowpass(p[s, sl], rate, cutoff, order)
            rf = _orthonormalise(_lowpass(r[s, sl].reshape(-1, 9), rate, cutoff, order).reshape(-1, 3, 3))
            acc = np.gradient(np.gradient(pf, ts, axis=0, edge_order=2), ts, axis=0, edge_order=2)
            out[s, sl] = np.einsum("nji,nj->ni", rf, acc - g)
        ok[sl] = True
    return out, ~ok


def _widen(params: ArmParameters, arm: ArmModel, q: np.ndarray, groups) -> dict:
    return widen_limits(params.limits_deg, arm.joint_names, q, groups, LIMIT_MARGIN_DEG)


def _noise_name(noise) -> str:
    from ..model.noise import ACCELEROMETER_NOISE

    if noise is None:
        return "none"
    return next((k for k, v in ACCELEROMETER_NOISE.items() if v == noise), "custom AccelerometerNoise")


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
    from ..solvers.closed_form.known_elbow import angles_from_elbow

    q, status = angles_from_elbow(arm, np.asarray(elbow), np.asarray(wrist), np.asarray(hand_rotation))
    return np.asarray(q, dtype=float), np.asarray(status)


def _sensor_poses(arm: ArmModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = q.shape[0]
    pos = np.full((2, n, 3), np.nan)
    rot = np.full((2, n, 3, 3), np.nan)
    ids = [s.frame_id for s in arm.accelerometers]
    for k in range(n):
        if not np.all(np.isfinite(q[k])):
            continue
        pin.framesForwardKinematics(arm.model, arm.data, q[k])
        for i, fid in enumerate(ids):
            pos[i, k] = arm.data.oMf[fid].translation
            rot[i, k] = arm.data.oMf[fid].rotation
    return pos, rot


def _anthropometric_check(scaling: SubjectScaling, mmap: MarkerMap, functional: list[str], fit_text: str,
                          src) -> tuple[float, str]:  # fmt: skip
    """Check functional centres against Winter's segment fractions; return (height [m], how it was obtained)."""
    from ..model.anthropometry import UPPER_ARM_FRACTION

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
    from .trc import read_markers, select_frames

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
    lm = compute_landmarks(markers, mmap, fill_gap=fill_gap, static=static_markers)
    n = len(markers)
    src = markers.source
    report = [f"marker file {src}: {n} frames at {markers.rate:g} Hz, units {markers.units}"]
    if frames is not None:
        report.append(f"frames {frames[0]}:{frames[1]} of the file (first frame number {markers.first_frame})")
    report.append(lm.frame_description)

    # --- shoulder centre (base frame, before the mid-sagittal shift) ---------
    fit = None
    acromion = lm.shoulder_marker
    per_frame = None  # per-frame shoulder centre, when the method gives one
    functional: list[str] = []
    fit_text = ""
    if mmap.shoulder_method == "functional":
        try:
            fit = fit_sphere(lm.sphere_points)
        except InputError as exc:
            raise FunctionalFitError(f"functional shoulder centre: {exc}", path=src, segment="upper arm") from None
        shoulder_fixed = fit.centre
        what = "elbow centre" if lm.elbow_lateral is None else f"lateral epicondyle marker {mmap.elbow['lateral']}"
        fit_text = f"sphere fit of the {what}: radius {fit.radius * 100:.2f} cm, RMS residual {fit.rms * 1000:.2f} mm"
        report.append(f"shoulder centre: functional {fit_text}, {fit.n_used} frames")
        functional.append("upper arm")
    elif mmap.shoulder_method == "score":
        try:
            fit = fit_score(lm.cluster_rotation, lm.cluster_origin)
        except InputError as exc:
            raise FunctionalFitError(f"SCoRE shoulder centre: {exc}", path=src, segment="upper arm") from None
        shoulder_fixed = fit.centre_parent
        per_frame = fit.trajectory(lm.cluster_rotation, lm.cluster_origin)
        fit_text = f"SCoRE of the upper-arm cluster {list(mmap.shoulder_cluster)}: RMS residual {fit.rms * 1000:.2f} mm"
        report.append(f"shoulder centre: {fit_text}, {fit.n_used} frames")
        functional.append("upper arm")
    else:
        per_frame = acromion
        shoulder_fixed = np.nanmedian(acromion, axis=0)
        report.append(f"shoulder centre: marker {mmap.shoulder_marker} + offset {mmap.shoulder_offset.tolist()} m")
    if lm.pending:
        complete_landmarks(lm, mmap, shoulder_fixed if per_frame is None else per_frame)
        report.append(lm.elbow_fit.describe())
        if mmap.elbow_axis == "functional" and mmap.elbow_width is None:
            functional.append("forearm")
            fit_text += f"; elbow: {lm.elbow_fit.describe()}"
    if mmap.one_styloid_wrist:
        role, name = next(iter(mmap.wrist.items()))
        report.append(
            f"wrist centre: {role} styloid {name} + {mmap.wrist_width / 2 * 100:.2f} cm (half the width "
            f"{mmap.wrist_width * 100:.1f} cm), chord in the plane of the elbow centre and {mmap.wrist_plane}"
        )
    if lm.hand_calibration:
        report.append(lm.hand_calibration)
    # SCoRE against the sphere fit, when the map has an upper-arm cluster for both.
    if (mmap.shoulder_method == "functional" and len(mmap.shoulder_cluster) >= 3 and lm.elbow_lateral is None
            and all(mmap.label(c) in lm.points for c in mmap.shoulder_cluster)):
        from .markers import cluster_frames

        cl = np.stack([lm.points[mmap.label(c)] for c in mmap.shoulder_cluster], axis=1)
        try:
            other = fit_score(*cluster_frames(cl))
        except InputError:
            other = None
        if other is not None:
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
                report.append("warning: " + msg.split(": ", 1)[1])
                warnings.warn(MocapWarning(msg, topic="shoulder", name="upper arm", value=ua_sphere - ua_score),
                              stacklevel=2)  # fmt: skip
            if abs(ua_sphere - ua_score) > ANTHROPOMETRIC_TOLERANCE * ua_score:
                raise FunctionalFitError(
                    f"the functional shoulder centre gives an upper arm of {ua_sphere * 100:.1f} cm, SCoRE of the "
                    f"upper-arm cluster {ua_score * 100:.1f} cm: they differ by more than "
                    f"{ANTHROPOMETRIC_TOLERANCE * 100:.0f} %, so neither can be trusted on this trial ({fit_text})",
                    path=src, segment="upper arm", length=ua_sphere, expected=ua_score)  # fmt: skip
    # Shoulder translation relative to the thorax: from the per-frame centre,
    # else (sphere fit) the acromion marker's displacement from its median.
    disp_t = np.zeros((n, 3))
    moving_source = None
    if per_frame is not None:
        disp_t = per_frame - shoulder_fixed
        moving_source = "per-frame shoulder centre"
    elif acromion is not None:
        disp_t = acromion - np.nanmedian(acromion, axis=0)
        moving_source = "acromion marker"
    if moving_shoulder and moving_source is None:
        raise RecordingError(
            "moving_shoulder needs a per-frame shoulder centre: method 'score' or 'marker', or an acromion marker "
            "in the marker map ([shoulder] marker = ...)",
            path=src,
        )

    # Upper arm: from the per-frame shoulder centre when the method gives one,
    # else from the fixed functional centre.
    scaling = _scale(lm, mmap, shoulder_fixed[None, :] if per_frame is None else per_frame, shoulder_fixed)
    height, height_how = (float("nan"), "")
    if functional:
        height, height_how = _anthropometric_check(scaling, mmap, functional, fit_text, src)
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
            from ..model.anthropometry import SHOULDER_WIDTH_FRACTION, UPPER_ARM_FRACTION

            h = height if np.isfinite(height) else scaling.upper_arm.median / UPPER_ARM_FRACTION
            width, how = SHOULDER_WIDTH_FRACTION * h, f"{SHOULDER_WIDTH_FRACTION} x height {h:.2f} m (Winter 2009)"
        scaling = replace(scaling, shoulder_width=float(width))
        lm.assumptions.append(
            f"shoulder width {width * 100:.1f} cm ({how}) places the mid-sagittal plane; without a sternum marker "
            f"the side ({mmap.side}) is taken from the marker map unchecked"
        )
    if np.isfinite(height):
        report.append(f"subject height {height:.2f} m ({height_how}) for the anthropometric check")
    try:
        params = ArmParameters(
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
    xml = generate_urdf(params)
    gravity = np.array([0.0, 0.0, -GRAVITY])
    if mmap.up == "thorax" or mmap.thorax_frame == "markers":
        up_base = np.nanmedian(np.einsum("nji,j->ni", lm.thorax_rotation, mmap.lab_up), axis=0)
        gravity = -GRAVITY * up_base / np.linalg.norm(up_base)
    arm = ArmModel(pin.buildModelFromXML(xml), xml, None, None, "hand", gravity, None)
    base_origin = shoulder_fixed - arm.shoulder_position
    if mmap.thorax_frame != "isb":
        scaling.shoulder_in_thorax = np.asarray(shoulder_fixed, dtype=float).copy()

    # --- landmarks in the base frame -------------------------------------------
    elbow = lm.elbow - base_origin
    wrist = lm.wrist - base_origin
    rh = lm.hand_rotation
    shift = disp_t if moving_shoulder else np.zeros((n, 3))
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
    if widen_limits:
        changes = _widen(params, arm, q_all[~lm.missing], groups)
        if any(c.new != c.old for c in changes.values()):
            params = replace(params, limits_deg={j: changes[j].new for j in arm.joint_names})
            xml = generate_urdf(params)
            arm = ArmModel(pin.buildModelFromXML(xml), xml, None, None, "hand", gravity, None)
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
    hand_pos = wrist - np.einsum("nij,j->ni", rh, arm.wrist_in_hand)
    hand_quat = np.full((n, 4), np.nan)
    if ok_rot.any():
        hand_quat[ok_rot] = quaternion_from_rotation(rh[ok_rot])
    hand_pos[~ok_rot] = np.nan

    # --- accelerometers --------------------------------------------------------
    q_upper = np.full((n, 7), np.nan)
    q_upper[arm_ok, :4] = q_all[arm_ok, :4]
    q_upper[arm_ok, 4:] = 0.0
    pos, rot = _sensor_poses(arm, q_upper)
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
        from ..model.noise import as_accelerometer_noise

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
    rec = Recording(
        t=markers.t,
        hand_position=hand_pos,
        hand_quaternion=hand_quat,
        acc_a=acc[0],
        acc_b=acc[1],
        reference={name: q_ref[:, i] for i, name in enumerate(arm.joint_names)},
        source=markers.source,
    )
    shoulder_disp = shift if moving_shoulder else np.zeros((n, 3))

    # --- report ------------------------------------------------------------------
    segs = [("upper arm", "shoulder centre - elbow centre", scaling.upper_arm),
            ("forearm", "elbow centre - wrist centre", scaling.forearm),
            ("hand", f"wrist centre - {mmap.hand_marker}" if mmap.hand_marker else
             "wrist centre - metacarpal midpoint" + (" carried by the cluster" if mmap.hand_cluster else ""),
             scaling.metacarpals)]  # fmt: skip
    for seg, what, spread in segs:
        report.append(f"{seg} ({what}): {spread}")
        if spread is not None and spread.std > SEGMENT_SD_WARNING:
            msg = (f"{src}: the {seg} length ({what}) varies with sd {spread.std * 100:.2f} cm over the trial (more "
                   f"than {SEGMENT_SD_WARNING * 100:g} cm): skin-marker spread or a misplaced marker; the reference "
                   f"angles of this segment are less certain")  # fmt: skip
            report.append("warning: " + msg.split(": ", 1)[1])
            warnings.warn(MocapWarning(msg, topic="segment", name=seg, value=spread.std), stacklevel=2)
    report.append(
        f"hand length {scaling.hand * 100:.2f} cm ({scaling.hand_source}); model hand frame "
        f"{(np.round(-arm.wrist_in_hand * 100, 2) + 0.0).tolist()} cm from the wrist centre, in hand axes"
    )
    for key, k in choice.switched.items():
        flips = choice.input_flips.get(key, 0)
        if k or flips:
            report.append(
                f"reference decomposition of {key}: chosen with continuity ({k} samples take the other "
                f"decomposition than the closed form's limit-based pick, which switched {flips} times)"
            )
    for name, ch in changes.items():
        if ch.new == ch.old and not ch.capped:
            continue
        text = (f"joint limits of {name} widened from {ch.old[0]:g}..{ch.old[1]:g} deg to {ch.new[0]:g}..{ch.new[1]:g} "
                f"deg (observed reference range + {LIMIT_MARGIN_DEG:g} deg: {ch.wanted[0]:g}..{ch.wanted[1]:g} deg)")
        if ch.capped:
            text += f"; {ch.capped}: {ch.outside} reference samples stay outside the limits"
        report.append(text)
        warnings.warn(MocapWarning(f"{src}: {text}", topic="limits", name=name,
                                   value=(ch.old[0] - ch.new[0]) + (ch.new[1] - ch.old[1])), stacklevel=2)  # fmt: skip
    frame_name = "thorax frame" if mmap.thorax_frame == "isb" else "base frame (before the mid-sagittal shift)"
    report.append(
        f"shoulder centre in the {frame_name} {np.round(shoulder_fixed * 100, 2).tolist()} cm; "
        f"shoulder width {scaling.shoulder_width * 100:.2f} cm"
    )
    tilt = np.degrees(lm.trunk_tilt[np.isfinite(lm.trunk_tilt)])
    if tilt.size:
        report.append(f"trunk tilt from the vertical: median {np.median(tilt):.1f} deg, max {tilt.max():.1f} deg")
        if np.median(tilt) > TRUNK_TILT_WARNING_DEG:
            msg = (f"{src}: the ISB thorax markers give a trunk tilted {np.median(tilt):.1f} deg from the vertical "
                   f"(median): are they on the thorax? Markers on a chair, table or robot base belong in "
                   f"[thorax] frame = \"markers\", markers = [...]")  # fmt: skip
            report.append("warning: " + msg.split(": ", 1)[1])
            warnings.warn(MocapWarning(msg, topic="thorax", name="trunk tilt", value=float(np.median(tilt))),
                          stacklevel=2)  # fmt: skip
    # Shoulder displacement relative to the thorax, from the acromion marker
    # (else from the per-frame centre).
    disp_src, disp = None, None
    if acromion is not None:
        disp_src, disp = f"acromion marker {mmap.shoulder_marker}", acromion - np.nanmedian(acromion, axis=0)
    elif moving_source is not None:
        disp_src, disp = moving_source, disp_t
    shoulder_motion = None
    if disp is not None:
        d = np.linalg.norm(disp, axis=1)
        d = d[np.isfinite(d)]
        if d.size:
            rms = float(np.sqrt(np.mean(d**2)))
            shoulder_motion = (rms, float(d.max()))
            rel = "the thorax" if mmap.thorax_frame == "isb" else "the base frame"
            report.append(
                f"shoulder displacement relative to {rel} ({disp_src}): RMS {rms * 100:.2f} cm, max {d.max() * 100:.2f} cm "
                f"({'added' if moving_shoulder else 'not added: fixed shoulder'})"
            )
            if rms > SHOULDER_MOTION_WARNING:
                msg = (f"{src}: the shoulder moves relative to {rel} by {rms * 100:.2f} cm RMS (max {d.max() * 100:.2f} "
                       f"cm, from the {disp_src}), more than {SHOULDER_MOTION_WARNING * 100:g} cm: the estimators "
                       f"assume a fixed shoulder (try --moving-shoulder to test against it)")  # fmt: skip
                report.append("warning: " + msg.split(": ", 1)[1])
                warnings.warn(MocapWarning(msg, topic="shoulder", name="shoulder", value=rms), stacklevel=2)
    else:
        report.append("shoulder displacement: unknown (no acromion marker: [shoulder] marker = ...)")
    for text in lm.assumptions:
        report.append(f"assumption: {text}")
    report.append(
        f"accelerometers: Butterworth order {FILTER_ORDER} low-pass at {cutoff:g} Hz, forward-backward; "
        f"noise {_noise_name(noise)}"
        + (f" (seed {seed})" if noise is not None else "")
    )
    if lm.filled_runs:
        report.append(f"filled by spline (gaps <= {fill_gap} samples), {int(lm.filled.sum())} samples:")
        report.extend("  " + line for line in describe_gaps(lm.filled_runs, markers.rate))
    if lm.gaps:
        report.append("gaps kept as NaN:")
        report.extend("  " + line for line in describe_gaps(lm.gaps, markers.rate))
    names, counts = np.unique(status, return_counts=True)
    report.append(
        "reference (closed form with the elbow known): "
        + ", ".join(f"{k} {int(c)}" for k, c in zip(names.tolist(), counts.tolist()))
        + (" (reach_clamped: the wrist is beyond the fixed-shoulder model's reach)" if "reach_clamped" in names else "")
    )
    report.append(
        f"samples: {n}, missing {int(rec.missing.sum())}, no reference {int(missing.sum())}, "
        f"no accelerometer reading {int(acc_invalid.sum())}"
    )
    return MocapImport(
        recording=rec,
        arm=arm,
        params=params,
        urdf_xml=xml,
        scaling=scaling,
        landmarks=lm,
        shoulder_fit=fit,
        base_origin=base_origin,
        shoulder_displacement=shoulder_disp,
        filled=lm.filled.copy(),
        reference_status=status,
        accelerometer_invalid=acc_invalid,
        cutoff=cutoff,
        moving_shoulder=moving_shoulder,
        report=report,
        shoulder_motion=shoulder_motion,
        limit_changes=changes,
        elbow_fit=lm.elbow_fit,
    )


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
