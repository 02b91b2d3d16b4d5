"""The anatomical landmarks of a trial, from its markers and a marker map.

:func:`compute_landmarks` turns markers into landmarks expressed in the
**base frame**: the thorax frame (``[thorax] frame = "isb"``, the default;
:mod:`armik_pin.mocap.segments`), the laboratory axes (``frame = "lab"``, a
named ``vertical`` and ``forward``), or the frame of three or more markers
on a fixed object (``frame = "markers"``: a chair, a table, a robot base;
its axes are the named vertical and forward at the middle frame, and it
moves with the object).

Elbow centre: midpoint of the epicondyles; wrist centre: midpoint of the
styloids; hand frame: :func:`armik_pin.mocap.segments.hand_frames`.
Layouts with fewer markers: a lateral-only elbow (the centre from the
lateral marker and the flexion axis, :mod:`armik_pin.mocap.joint_centres`; it
needs the shoulder centre first, so such landmarks are completed by
:func:`complete_landmarks`), one styloid and a width (Plug-in-Gait chord),
a hand cluster calibrated on a static trial, or one hand marker (the hand's
third axis from the forearm's radio-ulnar direction).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from ..exceptions import FunctionalFitError, InputError, RecordingError
from .c3d import MarkerData, fill_gaps, gap_runs
from .joint_centres import MAX_LATERAL_DISTANCE, chord_point, functional_elbow, plane_axis_elbow
from .markers import MarkerMap
from .segments import cluster_frames, fit_rigid, hand_frames, thorax_frames, unit_rows


@dataclass
class Landmarks:
    """Anatomical landmarks of a trial, in the thorax frame (see the module docstring).

    Attributes:
        t: Sample times [s], shape (N,).
        thorax_rotation: Laboratory←thorax rotations, shape (N, 3, 3).
        thorax_origin: Thorax-frame origin (the ``ij`` marker) in the laboratory [m], (N, 3).
        elbow: Elbow centre in the thorax frame [m], (N, 3).
        wrist: Wrist centre in the thorax frame [m], (N, 3).
        hand_rotation: Thorax←hand rotations, (N, 3, 3).
        hand_tip: Distal hand marker in the thorax frame [m], (N, 3), or ``None``.
        metacarpal_mid: Midpoint of the two metacarpal markers in the thorax frame [m], (N, 3).
        shoulder_marker: Shoulder marker (plus offset) in the thorax frame [m], (N, 3), or ``None``.
        trunk_tilt: Angle between the ISB thorax up axis and the laboratory vertical [rad], (N,).
        cluster_rotation: Thorax←cluster rotations of the upper-arm cluster, (N, 3, 3), or ``None``.
        cluster_origin: Cluster frame origin in the thorax frame [m], (N, 3), or ``None``.
        filled: Samples where any used marker was filled by the spline, (N,) bool.
        missing: Samples where any landmark is NaN, (N,) bool.
        gaps: Per label, the (start, stop) sample runs that stayed missing.
        filled_runs: Per label, the (start, stop) runs that were filled.
        elbow_lateral: Lateral epicondyle marker in the base frame [m], (N, 3),
            when there is no medial one (else ``None``).
        points: Every marker used, by label, in the base frame [m], (N, 3).
        frame_description: How the base frame was defined (for the report).
        assumptions: Assumptions the layout forces (for the report).
        elbow_fit: :class:`armik_pin.mocap.joint_centres.ElbowFit` of a lateral-only elbow.
        hand_calibration: How the hand frame was obtained (cluster / one marker), or ``None``.
        pending: The elbow (and what depends on it) waits for the shoulder
            centre (:func:`complete_landmarks`).
        hand_template: Hand cluster calibration (marker coordinates in the
            hand frame [m] (K, 3), metacarpal midpoint in it [m] (3,)), or ``None``.
        source: The marker file, for messages.
    """

    t: np.ndarray
    thorax_rotation: np.ndarray
    thorax_origin: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    hand_rotation: np.ndarray
    hand_tip: np.ndarray | None
    metacarpal_mid: np.ndarray
    shoulder_marker: np.ndarray | None
    trunk_tilt: np.ndarray
    filled: np.ndarray
    missing: np.ndarray
    gaps: dict = field(default_factory=dict)
    filled_runs: dict = field(default_factory=dict)
    cluster_rotation: np.ndarray | None = None
    cluster_origin: np.ndarray | None = None
    elbow_lateral: np.ndarray | None = None
    points: dict = field(default_factory=dict)
    frame_description: str = ""
    assumptions: list = field(default_factory=list)
    elbow_fit: object | None = None
    hand_calibration: str | None = None
    pending: bool = False
    hand_template: tuple | None = None
    source: str | None = None

    @property
    def sphere_points(self) -> np.ndarray:
        """Points a functional (sphere-fit) shoulder centre is fitted to, base frame [m], (N, 3).

        The elbow centre, or without a medial epicondyle marker the lateral
        one (fixed on the humerus too, so it turns about the same centre).
        """
        return self.elbow_lateral if self.elbow_lateral is not None else self.elbow


def _to_thorax(rot: np.ndarray, origin: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.einsum("nji,nj->ni", rot, p - origin)


#: Two roles whose markers stay closer than this in every frame are the
#: same marker under two labels [m].
COINCIDENT_DISTANCE = 1e-3


def _base_frames(traj: dict, mmap: MarkerMap, n: int, src) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Laboratory←base rotations, origins, trunk tilt and a description of the base frame."""
    if mmap.thorax_frame == "isb":
        th = mmap.thorax
        m = {r: traj[mmap.label(v)] for r, v in th.items()}
        rot, origin, tilt = thorax_frames(m["ij"], m["px"], m["c7"], m["t8"], up=mmap.up, lab_up=mmap.lab_up)
        text = (f"base frame: ISB thorax ({th['ij']}, {th['px']}, {th['c7']}, {th['t8']}), "
                f"z = {'laboratory vertical' if mmap.up == 'lab' else 'ISB Y_t'}")  # fmt: skip
        return rot, origin, tilt, text
    ez = mmap.lab_up
    ex = mmap.forward
    r0 = np.column_stack([ex, np.cross(ez, ex), ez])  # laboratory <- base at rest
    tilt = np.full(n, np.nan)
    if mmap.thorax_frame == "lab":
        rot = np.broadcast_to(r0, (n, 3, 3)).copy()
        text = (f"base frame: laboratory axes (vertical {np.round(ez, 3).tolist()}, forward "
                f"{np.round(ex, 3).tolist()} in the file's axes), no thorax markers")  # fmt: skip
        return rot, np.zeros((n, 3)), tilt, text
    pts = np.stack([traj[mmap.label(c)] for c in mmap.thorax_markers], axis=1)
    try:
        rc, oc = cluster_frames(pts)
    except InputError as exc:
        raise RecordingError(f"fixed-object markers {list(mmap.thorax_markers)}: {exc}", path=src) from None
    # Rigidity and motion of the object, reported.
    shape = np.einsum("nji,nkj->nki", rc, pts - oc[:, None, :])
    dev = np.linalg.norm(shape - np.nanmedian(shape, axis=0), axis=2)
    with np.errstate(all="ignore"):
        rms = float(np.sqrt(np.nanmean(dev**2)))
        ref = np.nanmedian(oc, axis=0)
        move = float(np.nanmax(np.linalg.norm(oc - ref, axis=1)))
        rmed = rc[np.flatnonzero(np.all(np.isfinite(rc.reshape(n, 9)), axis=1))]
        turn = np.nanmax(np.arccos(np.clip((np.einsum("nii->n", np.einsum("ij,njk->nik", rmed[len(rmed) // 2].T, rmed))
                                            - 1.0) / 2.0, -1.0, 1.0)))  # fmt: skip
    rot = np.einsum("nij,jk->nik", rc, r0)
    text = (f"base frame: markers on a fixed object {list(mmap.thorax_markers)} (axes: vertical "
            f"{np.round(ez, 3).tolist()}, forward {np.round(ex, 3).tolist()} at the middle frame; rigid to "
            f"{rms * 1000:.2f} mm RMS; moved up to {move * 100:.2f} cm and {np.degrees(turn):.1f} deg), no thorax markers")
    return rot, oc, tilt, text


def _check_coincident(traj: dict, mmap: MarkerMap, src) -> None:
    roles = [(k, mmap.label(v)) for k, v in mmap.roles().items() if mmap.label(v) in traj]
    for i, (ka, la) in enumerate(roles):
        for kb, lb in roles[i + 1:]:
            d = np.linalg.norm(traj[la] - traj[lb], axis=1)
            d = d[np.isfinite(d)]
            if d.size and np.all(d < COINCIDENT_DISTANCE):
                raise RecordingError(
                    f"markers {la!r} ({ka}) and {lb!r} ({kb}) are the same point in every frame (within "
                    f"{COINCIDENT_DISTANCE * 1000:g} mm): one marker cannot give two landmarks",
                    path=src, column=lb)  # fmt: skip


def _hand_template(static: MarkerData, mmap: MarkerMap, fill_gap: int) -> tuple[np.ndarray, np.ndarray, str]:
    """Hand cluster calibrated on a static trial: marker coordinates in the anatomical hand frame.

    Returns:
        (cluster marker coordinates in the hand frame, origin at the wrist
        centre [m] (K, 3); metacarpal midpoint in the hand frame [m] (3,);
        report text).
    """
    src = static.source
    # Only the wrist centre and the hand matter here: no shoulder markers needed.
    smap = replace(mmap, hand_cluster=(), hand_tip=None, shoulder_method="functional", shoulder_marker=None,
                   shoulder_cluster=())  # fmt: skip
    missing = [smap.label(v) for v in smap.hand.values() if smap.label(v) not in static.labels]
    missing += [smap.label(c) for c in mmap.hand_cluster if smap.label(c) not in static.labels]
    if missing:
        raise RecordingError(
            f"the static trial must show the hand cluster and the anatomical hand markers; {missing} are not in it "
            f"(its labels are {list(static.labels)})", path=src)  # fmt: skip
    lm = compute_landmarks(static, smap, fill_gap=fill_gap)
    if lm.pending:
        if smap.one_styloid_wrist:
            raise RecordingError(
                "the static calibration needs the wrist centre without the shoulder centre: give both styloids, or "
                "a medial epicondyle marker", path=src)  # fmt: skip
        p = lm.points
        lm.hand_rotation = hand_frames(lm.wrist, p[smap.label(smap.hand["radial"])], p[smap.label(smap.hand["ulnar"])])
        lm.metacarpal_mid = (p[smap.label(smap.hand["radial"])] + p[smap.label(smap.hand["ulnar"])]) / 2.0
    cl = np.stack([_to_thorax(lm.thorax_rotation, lm.thorax_origin, static.marker(mmap.label(c)))
                   for c in mmap.hand_cluster], axis=1)  # fmt: skip
    rh = lm.hand_rotation
    local = np.einsum("nji,nkj->nki", rh, cl - lm.wrist[:, None, :])
    mid = np.einsum("nji,nj->ni", rh, lm.metacarpal_mid - lm.wrist)
    ok = np.all(np.isfinite(local.reshape(len(local), -1)), axis=1) & np.all(np.isfinite(mid), axis=1)
    if ok.sum() < 1:
        raise RecordingError("no frame of the static trial shows the hand cluster and the hand markers together", path=src)
    template = np.median(local[ok], axis=0)
    spread = float(np.sqrt(np.mean(np.sum((local[ok] - template) ** 2, axis=2))))
    text = (f"hand frame: cluster {list(mmap.hand_cluster)} calibrated on the static trial {src} ({int(ok.sum())} "
            f"frames, anatomical frame from {list(mmap.hand.values())} and the wrist centre; cluster spread in it "
            f"{spread * 1000:.2f} mm RMS)")  # fmt: skip
    return template, np.median(mid[ok], axis=0), text


def compute_landmarks(
    markers: MarkerData,
    marker_map: MarkerMap,
    fill_gap: int = 0,
    static: MarkerData | None = None,
    shoulder: npt.ArrayLike | None = None,
) -> Landmarks:
    """Landmarks of a trial in the base frame.

    Args:
        markers: The markers (laboratory frame, metres).
        marker_map: Which labels give which landmark.
        fill_gap: Fill gaps of at most this many samples with a cubic spline
            (:func:`armik_pin.mocap.c3d.fill_gaps`); the samples are flagged in
            :attr:`Landmarks.filled`. 0: no filling.
        static: Static trial calibrating a hand cluster (``[hand] cluster``).
        shoulder: Shoulder centre in the base frame [m], (3,) or (N, 3), for a
            lateral-only elbow; without it such landmarks stay ``pending``
            (:func:`complete_landmarks`).

    Returns:
        The landmarks (NaN where a marker they need is missing).

    Raises:
        RecordingError: A label of the map is not in the file (lists the
            file's labels), a marker is never seen, a required marker is
            missing in more than ``max_missing_fraction`` of the frames, two
            roles are the same marker, or a hand cluster has no static trial.
    """
    src = markers.source
    n = len(markers)
    required, optional = _labels_used(markers, marker_map, static)
    traj, filled, gaps, filled_runs = _trajectories(markers, marker_map, required, optional, fill_gap)
    _check_coincident(traj, marker_map, src)

    rot, origin, tilt, frame_text = _base_frames(traj, marker_map, n, src)
    pts = {lab: _to_thorax(rot, origin, x) for lab, x in traj.items()}
    assumptions = []
    if marker_map.thorax_frame != "isb":
        assumptions.append(
            "no thorax markers: the trunk is assumed fixed in the base frame; trunk motion shows as shoulder "
            "motion (see the shoulder displacement) and the mid-sagittal plane is placed from the shoulder width"
        )
    template = None
    calib_text = None
    if marker_map.hand_cluster:
        template, mid_local, calib_text = _hand_template(static, marker_map, fill_gap)
    lm = Landmarks(
        t=markers.t.copy(),
        thorax_rotation=rot,
        thorax_origin=origin,
        elbow=np.full((n, 3), np.nan),
        wrist=np.full((n, 3), np.nan),
        hand_rotation=np.full((n, 3, 3), np.nan),
        hand_tip=None if not marker_map.hand_tip else pts[marker_map.label(marker_map.hand_tip)],
        metacarpal_mid=np.full((n, 3), np.nan),
        shoulder_marker=None,
        trunk_tilt=tilt,
        filled=filled,
        missing=np.ones(n, dtype=bool),
        gaps=gaps,
        filled_runs=filled_runs,
        points=pts,
        frame_description=frame_text,
        assumptions=assumptions,
        hand_calibration=calib_text,
        source=src,
    )
    _shoulder_and_elbow_points(lm, marker_map)
    lm.hand_template = (template, mid_local) if template is not None else None
    if marker_map.lateral_only_elbow and shoulder is None:
        lm.pending = True
        if not marker_map.one_styloid_wrist:
            lm.wrist = _wrist_centre(lm, marker_map)
        return lm
    return complete_landmarks(lm, marker_map, shoulder)


def _labels_used(markers: MarkerData, marker_map: MarkerMap, static: MarkerData | None) -> tuple[list[str], list[str]]:
    """The required and the optional labels of the map the trial has; a missing required one (or static trial) raises."""
    src = markers.source
    if marker_map.hand_cluster and static is None:
        raise RecordingError(
            f"[hand] cluster = {list(marker_map.hand_cluster)} needs a static trial (--static) showing the cluster "
            f"with the anatomical hand markers {list(marker_map.hand.values())}: without it the cluster's "
            f"orientation on the hand is unknown", path=src)  # fmt: skip
    required = [lab for lab in marker_map.required_labels()
                if not (marker_map.hand_cluster and lab in [marker_map.label(v) for v in marker_map.hand.values()])]
    labels_present = set(markers.labels)
    unknown = [lab for lab in required if lab not in labels_present]
    if unknown:
        raise RecordingError(
            f"marker map {marker_map.source or ''} names labels {unknown} that are not in the file; "
            f"the file's labels are {list(markers.labels)}",
            path=src,
        )
    optional = [lab for lab in marker_map.optional_labels() if lab in labels_present]
    if marker_map.hand_tip and marker_map.label(marker_map.hand_tip) not in labels_present:
        raise RecordingError(
            f"hand tip marker {marker_map.label(marker_map.hand_tip)!r} is not in the file; "
            f"the file's labels are {list(markers.labels)}",
            path=src,
        )
    return required, optional


def _trajectories(
    markers: MarkerData, marker_map: MarkerMap, required: list[str], optional: list[str], fill_gap: int
) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, list], dict[str, list]]:
    """Each used marker's trajectory (laboratory [m], (N, 3)), gaps filled up to ``fill_gap`` samples.

    Returns:
        (trajectories by label, samples where any was filled (N,) bool,
        runs still missing by label, runs filled by label).

    Raises:
        RecordingError: A marker is never seen, or a required one is missing
            in more than ``max_missing_fraction`` of the frames.
    """
    src = markers.source
    n = len(markers)
    traj: dict[str, np.ndarray] = {}
    filled = np.zeros(n, dtype=bool)
    gaps: dict[str, list] = {}
    filled_runs: dict[str, list] = {}
    for lab in [*required, *optional]:
        if lab in traj:
            continue
        x = markers.marker(lab)
        miss = ~np.all(np.isfinite(x), axis=1)
        if miss.all():
            raise RecordingError(f"marker {lab!r} is missing (NaN) in every frame", path=src, column=lab)
        frac = miss.mean()
        if lab in required and frac > marker_map.max_missing_fraction:
            raise RecordingError(
                f"marker {lab!r} is missing in {int(miss.sum())} of {n} frames ({100 * frac:.1f} %), more than "
                f"max_missing_fraction = {marker_map.max_missing_fraction}",
                path=src,
                column=lab,
            )
        if fill_gap:
            x, f = fill_gaps(markers.t, x, fill_gap, name=lab)
            if f.any():
                filled |= f
                filled_runs[lab] = gap_runs(f)
        still = ~np.all(np.isfinite(x), axis=1)
        if still.any():
            gaps[lab] = gap_runs(still)
        traj[lab] = x
    return traj, filled, gaps, filled_runs


def _shoulder_and_elbow_points(lm: Landmarks, marker_map: MarkerMap) -> None:
    """The shoulder marker (plus offset), the upper-arm cluster frames and the lateral epicondyle, in place."""
    pts = lm.points
    if marker_map.shoulder_marker and marker_map.label(marker_map.shoulder_marker) in pts:
        lm.shoulder_marker = pts[marker_map.label(marker_map.shoulder_marker)] + marker_map.shoulder_offset
    if marker_map.shoulder_method == "score":
        cl = np.stack([pts[marker_map.label(c)] for c in marker_map.shoulder_cluster], axis=1)
        lm.cluster_rotation, lm.cluster_origin = cluster_frames(cl)
    if marker_map.lateral_only_elbow:
        lm.elbow_lateral = pts[marker_map.label(marker_map.elbow["lateral"])]


def _wrist_centre(lm: Landmarks, mmap: MarkerMap) -> np.ndarray:
    p = lm.points
    if not mmap.one_styloid_wrist:
        return (p[mmap.label(mmap.wrist["radial"])] + p[mmap.label(mmap.wrist["ulnar"])]) / 2.0
    role, name = next(iter(mmap.wrist.items()))
    return chord_point(lm.elbow, p[mmap.label(name)], p[mmap.label(mmap.wrist_plane)], 0.5 * mmap.wrist_width)


def complete_landmarks(lm: Landmarks, marker_map: MarkerMap, shoulder: npt.ArrayLike | None = None) -> Landmarks:
    """Elbow and wrist centres and hand frame once the shoulder centre is known.

    Args:
        lm: Landmarks from :func:`compute_landmarks`.
        marker_map: The marker map.
        shoulder: Shoulder centre in the base frame [m], (3,) or (N, 3)
            (needed for a lateral-only elbow only).

    Returns:
        ``lm``, completed in place.

    Raises:
        RecordingError: The lateral-only elbow axis cannot be found.
    """
    mm = marker_map
    p = lm.points
    n = lm.t.shape[0]
    lab = mm.label
    if not mm.lateral_only_elbow:
        lm.elbow = (p[lab(mm.elbow["lateral"])] + p[lab(mm.elbow["medial"])]) / 2.0
        lm.wrist = _wrist_centre(lm, mm)
    else:
        if shoulder is None:
            raise InputError("a lateral-only elbow needs the shoulder centre")
        _lateral_only_elbow(lm, mm, np.broadcast_to(np.asarray(shoulder, dtype=float), (n, 3)))
    lm.pending = False
    _hand_frame(lm, mm)
    lm.missing = ~(
        np.all(np.isfinite(lm.elbow), axis=1)
        & np.all(np.isfinite(lm.wrist), axis=1)
        & np.all(np.isfinite(lm.hand_rotation.reshape(n, 9)), axis=1)
    )
    if mm.shoulder_method == "marker":
        lm.missing |= ~np.all(np.isfinite(lm.shoulder_marker), axis=1)
    return lm


def _lateral_only_elbow(lm: Landmarks, mm: MarkerMap, s: np.ndarray) -> None:
    """Elbow (and a one-styloid wrist) centre of a lateral-only elbow, from the shoulder centre ``s`` [m] (N, 3), in place.

    Raises:
        RecordingError: The elbow axis cannot be found.
        FunctionalFitError: The functional centre is implausibly far from the lateral marker.
    """
    p = lm.points
    lab = mm.label
    lm.wrist = _wrist_centre(lm, mm) if not mm.one_styloid_wrist else lm.wrist
    try:
        if mm.elbow_axis == "functional":
            ua = np.stack([p[lab(c)] for c in mm.upper_arm_markers], axis=1)
            lm.elbow, lm.elbow_fit = functional_elbow(s, lm.elbow_lateral, ua, lm.wrist, mm.side, mm.elbow_width)
            dist = lm.elbow_fit.lateral_distance
            if mm.elbow_width is None and dist > MAX_LATERAL_DISTANCE:
                raise FunctionalFitError(
                    f"the functional elbow centre (circle of the wrist centre in the humerus technical frame, "
                    f"RMS residual {lm.elbow_fit.hinge.rms * 1000:.1f} mm) is {dist * 100:.1f} cm from the lateral "
                    f"epicondyle marker {mm.elbow['lateral']}, more than the {MAX_LATERAL_DISTANCE * 100:.0f} cm an "
                    f"elbow allows: the fit is not reliable on this trial; give the elbow width ([elbow] width = ...)",
                    path=lm.source, segment="forearm", length=dist, expected=MAX_LATERAL_DISTANCE)  # fmt: skip
        else:
            wr = lm.wrist
            if mm.one_styloid_wrist:
                # The wrist centre needs the elbow centre and the plane axis the wrist: the styloid
                # stands in for the wrist centre at first, then both are iterated.
                wr = p[lab(next(iter(mm.wrist.values())))]
                for _ in range(10):
                    lm.elbow, lm.elbow_fit = plane_axis_elbow(s, lm.elbow_lateral, wr, mm.side, mm.elbow_width)
                    wr = _wrist_centre(lm, mm)
            lm.elbow, lm.elbow_fit = plane_axis_elbow(s, lm.elbow_lateral, wr, mm.side, mm.elbow_width)
    except InputError as exc:
        raise RecordingError(f"lateral-only elbow ({mm.elbow['lateral']}): {exc}", path=lm.source) from None
    if mm.one_styloid_wrist:
        lm.wrist = _wrist_centre(lm, mm)


def _hand_frame(lm: Landmarks, mm: MarkerMap) -> None:
    """Hand orientation and metacarpal midpoint (cluster, one marker, or two metacarpal markers), in place."""
    p = lm.points
    lab = mm.label
    template = lm.hand_template
    if template is not None:
        shape, mid_local = template
        cl = np.stack([p[lab(c)] for c in mm.hand_cluster], axis=1)
        rh, org = fit_rigid(shape, cl)
        lm.hand_rotation = rh
        lm.metacarpal_mid = np.einsum("nij,j->ni", rh, mid_local) + org
        lm.assumptions.append(
            f"hand cluster: the wrist centre it carries is {_rms(org - lm.wrist) * 1000:.1f} mm RMS from the wrist "
            "markers' (the markers' is used)"
        )
    elif mm.hand_marker:
        # One hand marker on the hand's long axis: z from it to the wrist
        # centre; x from the forearm's radio-ulnar direction (styloids)
        # orthogonalised against z — exact for a wrist that flexes about the
        # radio-ulnar axis and then deviates (the subject model's order).
        tip = p[lab(mm.hand_marker)]
        x_f = _forearm_x(lm, mm)
        lm.hand_rotation = hand_frames(lm.wrist, tip + x_f, tip - x_f)
        lm.metacarpal_mid = tip
        lm.hand_calibration = (
            f"hand frame: one marker {mm.hand_marker} (long axis to the wrist centre), third axis from the forearm's "
            "radio-ulnar direction"
        )
        lm.assumptions.append(
            f"one hand marker: {mm.hand_marker} lies on the hand's long axis and the hand turns about its long "
            "axis only with the forearm (wrist flexion about the radio-ulnar axis, then deviation)"
        )
    else:
        mid = (p[lab(mm.hand["radial"])] + p[lab(mm.hand["ulnar"])]) / 2.0
        lm.hand_rotation = hand_frames(lm.wrist, p[lab(mm.hand["radial"])], p[lab(mm.hand["ulnar"])])
        lm.metacarpal_mid = mid


def _rms(d: np.ndarray) -> float:
    with np.errstate(all="ignore"):
        return float(np.sqrt(np.nanmean(np.sum(d * d, axis=1))))


def _forearm_x(lm: Landmarks, mm: MarkerMap) -> np.ndarray:
    """Unit radio-ulnar direction (towards the radius) of the forearm, base frame, (N, 3)."""
    p = lm.points
    if not mm.one_styloid_wrist:
        d = p[mm.label(mm.wrist["radial"])] - p[mm.label(mm.wrist["ulnar"])]
    else:
        role, name = next(iter(mm.wrist.items()))
        d = (p[mm.label(name)] - lm.wrist) * (1.0 if role == "radial" else -1.0)
    return unit_rows(d)


def describe_gaps(runs: dict, rate: float) -> list[str]:
    """Human-readable lines, one per label, listing its sample runs."""
    lines = []
    for lab, rr in runs.items():
        total = sum(b - a for a, b in rr)
        spans = ", ".join(f"{a}-{b - 1}" for a, b in rr[:8]) + (" ..." if len(rr) > 8 else "")
        lines.append(f"{lab}: {total} samples ({total / rate:.2f} s) in {len(rr)} runs [{spans}]")
    return lines


__all__ = ["Landmarks", "complete_landmarks", "compute_landmarks", "describe_gaps"]
