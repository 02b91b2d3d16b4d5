"""Optical motion capture → :class:`~armik_pin.recording.Recording`.

:func:`import_c3d` reads a C3D trial (:mod:`armik_pin.c3d`), computes the
landmarks of a marker map in the thorax frame (:mod:`armik_pin.markers`),
locates the shoulder centre (functionally by a sphere fit,
:mod:`armik_pin.functional`, or from a marker), scales a subject arm to the
trial, and builds a recording whose hand pose comes from the markers, whose
reference angles are the closed-form angles with the elbow known
(:func:`armik_pin.solvers.analytic.angles_from_elbow`) and whose
accelerometer readings are synthesised from the real upper-arm motion.

Subject base frame (the base of the subject URDF and of the recording): the
axes of the thorax frame of :mod:`armik_pin.markers` (x forward, y left,
z up; with ``up = "lab"`` z is the laboratory vertical), origin translated
from the sternal notch to the point of the thorax's mid-sagittal plane
(y = 0) level with and as deep as the fixed shoulder centre, so the
shoulder centre sits at (0, ∓w/2, 0) exactly as
:func:`armik_pin.anthropometry.generate_urdf` places it (w = twice the
shoulder centre's lateral distance from the mid-sagittal plane through the
sternal notch).

Reference angles: :func:`armik_pin.solvers.analytic.angles_from_elbow` on
the subject model, from the wrist centre, the hand orientation and the
elbow centre's swivel direction about the shoulder–wrist line (the model's
elbow is the point of its swivel circle in that direction, so segment
lengths that vary a little with soft-tissue artefact still give a
consistent configuration; a wrist beyond the model's reach is flagged
``reach_clamped``). The hand pose columns are the marker hand frame with the
origin placed so the model's wrist centre is the measured one.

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
accelerometer noise model of :mod:`armik_pin.noise`
(e.g. the paper's ADXL202) is applied last.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .anthropometry import FOREARM_FRACTION, HAND_FRACTION, ArmParameters, generate_urdf
from .c3d import MarkerData, gap_runs, read_c3d
from .exceptions import InputError, RecordingError
from .functional import ScoreFit, SphereFit, fit_score, fit_sphere
from .markers import Landmarks, MarkerMap, compute_landmarks, describe_gaps, load_marker_map
from .model import ArmModel
from .recording import Recording, quaternion_from_rotation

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


def _widened_limits(params: ArmParameters, joint_names, q: np.ndarray) -> tuple[dict, dict]:
    """Joint limits [deg] covering the observed angles [rad] plus the margin.

    Returns:
        (all limits by joint, the widened ones only: name → (old, new)).
    """
    limits = dict(params.limits_deg)
    widened = {}
    if q.size == 0:
        return limits, widened
    with np.errstate(all="ignore"):
        lo = np.degrees(np.nanmin(q, axis=0))
        hi = np.degrees(np.nanmax(q, axis=0))
    for i, name in enumerate(joint_names):
        a, b = limits[name]
        na, nb = a, b
        if np.isfinite(lo[i]) and lo[i] < a:
            na = float(math.floor(lo[i] - LIMIT_MARGIN_DEG))
        if np.isfinite(hi[i]) and hi[i] > b:
            nb = float(math.ceil(hi[i] + LIMIT_MARGIN_DEG))
        if (na, nb) != (a, b):
            limits[name] = (na, nb)
            widened[name] = ((a, b), (na, nb))
    return limits, widened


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


def _noise_name(noise) -> str:
    from .noise import ACCELEROMETER_NOISE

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

    The closed form of :func:`armik_pin.solvers.analytic.angles_from_elbow`
    (no second inverse kinematics here).

    Args:
        arm: The subject model.
        elbow: Elbow centre in the base frame [m], (N, 3).
        wrist: Wrist centre in the base frame [m], (N, 3).
        hand_rotation: Rotations base←hand, (N, 3, 3).

    Returns:
        (angles [rad] (N, 7), NaN where an input is missing; status per sample).
    """
    from .solvers.analytic import angles_from_elbow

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


def _of_file(source: str | None, fn, *args):
    """``fn(*args)``; an :class:`InputError` about the data becomes a RecordingError naming the file."""
    try:
        return fn(*args)
    except InputError as exc:
        raise RecordingError(str(exc), path=source) from None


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
) -> MocapImport:
    """Import a C3D trial as a recording of the subject arm.

    Args:
        path: The C3D file (or markers already read).
        marker_map: The marker map TOML (or a loaded map).
        fill_gap: Fill marker gaps of at most this many samples with a cubic
            spline (flagged in :attr:`MocapImport.filled` and the report).
        moving_shoulder: Add the real trunk motion and shoulder translation to
            the accelerometer synthesis (see the module docstring).
        noise: Accelerometer noise model (:class:`armik_pin.noise.AccelerometerNoise`,
            e.g. :data:`armik_pin.noise.ADXL202`), or ``None`` for noise-free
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
            the subject's real motion (reported); never narrowed.

    Returns:
        The import (recording, subject model, scaling, report).

    Raises:
        RecordingError: Bad C3D file, unknown labels, markers missing too often.
        SetupError: Bad marker map.
    """
    markers = path if isinstance(path, MarkerData) else read_c3d(path)
    mmap = marker_map if isinstance(marker_map, MarkerMap) else load_marker_map(marker_map)
    lm = compute_landmarks(markers, mmap, fill_gap=fill_gap)
    n = len(markers)
    report = [f"C3D {markers.source}: {n} frames at {markers.rate:g} Hz, units {markers.units}"]

    # --- shoulder centre (thorax frame, origin at the sternal notch) ----------
    fit = None
    acromion = lm.shoulder_marker
    per_frame = None  # per-frame shoulder centre, when the method gives one
    if mmap.shoulder_method == "functional":
        fit = _of_file(markers.source, fit_sphere, lm.elbow)
        shoulder_fixed = fit.centre
        report.append(
            f"shoulder centre: functional sphere fit of the elbow centre over {fit.n_used} frames, "
            f"radius {fit.radius * 100:.2f} cm, RMS residual {fit.rms * 1000:.2f} mm"
        )
    elif mmap.shoulder_method == "score":
        fit = _of_file(markers.source, fit_score, lm.cluster_rotation, lm.cluster_origin)
        shoulder_fixed = fit.centre_parent
        per_frame = fit.trajectory(lm.cluster_rotation, lm.cluster_origin)
        report.append(
            f"shoulder centre: SCoRE of the upper-arm cluster {list(mmap.shoulder_cluster)} over {fit.n_used} "
            f"frames, RMS residual {fit.rms * 1000:.2f} mm"
        )
    else:
        per_frame = acromion
        shoulder_fixed = np.nanmedian(acromion, axis=0)
        report.append(f"shoulder centre: marker {mmap.shoulder_marker} + offset {mmap.shoulder_offset.tolist()} m")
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
            path=markers.source,
        )

    lateral = -1.0 if mmap.side == "right" else 1.0
    if shoulder_fixed[1] * lateral <= 0.0:
        raise RecordingError(
            f"the shoulder centre is {abs(shoulder_fixed[1]) * 100:.1f} cm to the subject's "
            f"{'left' if shoulder_fixed[1] > 0 else 'right'} of the sternum (thorax frame y = "
            f"{shoulder_fixed[1]:.3f} m, y to the left) but the marker map says side = {mmap.side!r}; "
            f"check the side and the thorax markers",
            path=markers.source,
        )
    # Upper arm: from the per-frame shoulder centre when the method gives one,
    # else from the fixed functional centre (the sphere's radius).
    scaling = _scale(lm, mmap, shoulder_fixed[None, :] if per_frame is None else per_frame, shoulder_fixed)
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
    if mmap.up == "thorax":
        up_base = np.nanmedian(np.einsum("nji,j->ni", lm.thorax_rotation, mmap.lab_up), axis=0)
        gravity = -GRAVITY * up_base / np.linalg.norm(up_base)
    arm = ArmModel(pin.buildModelFromXML(xml), xml, None, None, "hand", gravity, None)
    base_origin = shoulder_fixed - arm.shoulder_position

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
    widened = {}
    if widen_limits:
        limits, widened = _widened_limits(params, arm.joint_names, q_all[~lm.missing])
        if widened:
            params = replace(params, limits_deg=limits)
            xml = generate_urdf(params)
            arm = ArmModel(pin.buildModelFromXML(xml), xml, None, None, "hand", gravity, None)
            q_all, status = reference_angles(arm, elbow - shift, wrist - shift, rh_any)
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
        from .noise import as_accelerometer_noise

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
    report.append(f"upper arm (shoulder centre - elbow centre): {scaling.upper_arm}")
    report.append(f"forearm (elbow centre - wrist centre): {scaling.forearm}")
    report.append(f"wrist centre - metacarpal midpoint: {scaling.metacarpals}")
    report.append(
        f"hand length {scaling.hand * 100:.2f} cm ({scaling.hand_source}); model hand frame "
        f"{(np.round(-arm.wrist_in_hand * 100, 2) + 0.0).tolist()} cm from the wrist centre, in hand axes"
    )
    for name, (old_lim, new_lim) in widened.items():
        report.append(
            f"joint limits of {name} widened from {old_lim[0]:g}..{old_lim[1]:g} deg to "
            f"{new_lim[0]:g}..{new_lim[1]:g} deg (observed reference range + {LIMIT_MARGIN_DEG:g} deg)"
        )
    report.append(
        f"shoulder centre in the thorax frame {np.round(shoulder_fixed * 100, 2).tolist()} cm; "
        f"shoulder width {scaling.shoulder_width * 100:.2f} cm"
    )
    tilt = np.degrees(lm.trunk_tilt[np.isfinite(lm.trunk_tilt)])
    if tilt.size:
        report.append(f"trunk tilt from the vertical: median {np.median(tilt):.1f} deg, max {tilt.max():.1f} deg")
    if moving_source is not None:
        d = np.linalg.norm(disp_t, axis=1)
        d = d[np.isfinite(d)]
        if d.size:
            report.append(
                f"shoulder translation relative to the thorax ({moving_source}): RMS {np.sqrt(np.mean(d**2)) * 100:.2f} cm, "
                f"max {d.max() * 100:.2f} cm ({'added' if moving_shoulder else 'not added: fixed shoulder'})"
            )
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
        "# level with the functional shoulder centre (see armik_pin.mocap).",
        "[model]",
        f'urdf = "{urdf_path}"',
        "joints = [" + ", ".join(f'"{j}"' for j in arm.joint_names) + "]",
        f'hand_frame = "{arm.hand_frame}"',
        f"gravity = [{g[0]!r}, {g[1]!r}, {g[2]!r}]",
    ]
    for acc in arm.accelerometers:
        lines += ["", "[[accelerometer]]", f'frame = "{acc.name}"']
    return "\n".join(lines) + "\n"
