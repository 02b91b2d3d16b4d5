"""Marker maps (TOML) and the anatomical landmarks they define.

A marker map names which C3D labels give the thorax frame, the shoulder,
elbow and wrist centres and the hand frame (see ``armik_pin/data/pyomeca_right_arm.toml``
and the README). :func:`compute_landmarks` turns markers into landmarks
expressed in the **thorax frame** defined here.

Thorax frame (after the ISB recommendation, Wu et al., J. Biomech. 38
(2005) 981–992, with the axes renamed to the armik-pin base convention
x forward, y left, z up):

* origin: the incisura jugularis marker ``ij`` (sternal notch);
* ISB ``Y_t`` (up): from the midpoint of ``px`` (xiphoid) and ``t8`` to the
  midpoint of ``ij`` and ``c7``;
* ISB ``Z_t`` (right): normal to the plane ``ij``, ``c7``, mid(``px``, ``t8``);
* ISB ``X_t`` (forward) = ``Y_t`` × ``Z_t``.

Base axes: x = ``X_t``, y = −``Z_t``, z = ``Y_t`` (``up = "thorax"``). With
``up = "lab"`` (the default) z is instead the laboratory vertical
``lab_up`` of the file and x the horizontal projection of ``X_t`` (y = z × x):
the frame turns and moves with the trunk, but gravity stays −z in it, so a
trunk that turns or walks does not corrupt the accelerometer model; trunk
lean then shows as shoulder motion and is reported.

Elbow centre: midpoint of the epicondyles; wrist centre: midpoint of the
styloids. Hand frame: origin at the wrist centre, z from the midpoint of the
two metacarpal markers to the wrist centre (proximal), x along the component
of (radial − ulnar metacarpal) orthogonal to z (towards the thumb), y = z × x
(towards the palm for a right arm). At the model's zero pose (arm hanging,
palm facing the body, thumb forward) these axes coincide with the base axes,
as the hand frame of :func:`armik_pin.anthropometry.generate_urdf` does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .c3d import MarkerData, fill_gaps, gap_runs
from .exceptions import InputError, RecordingError, SetupError

#: Shoulder-centre methods of a marker map.
SHOULDER_METHODS = ("functional", "marker", "score")

_ROLES = {
    "thorax": ("ij", "px", "c7", "t8"),
    "elbow": ("lateral", "medial"),
    "wrist": ("radial", "ulnar"),
    "hand": ("radial", "ulnar"),
}


@dataclass(frozen=True)
class MarkerMap:
    """Which marker labels define the landmarks (loaded from TOML).

    Attributes:
        side: ``"right"`` or ``"left"`` arm.
        prefix: Prepended to every label (e.g. ``"Daphnee:"``).
        thorax: Role → label for ``ij``, ``px``, ``c7``, ``t8``.
        up: ``"lab"`` or ``"thorax"`` (see the module docstring).
        lab_up: Laboratory vertical in the file's axes (unit vector).
        shoulder_method: ``"functional"`` (sphere fit of the elbow centre in
            the thorax frame), ``"score"`` (SCoRE with an upper-arm marker
            cluster) or ``"marker"`` (a marker plus an offset).
        shoulder_marker: Label of the acromion marker (required for
            ``"marker"``; with ``"functional"`` it is used, if given, for the
            moving-shoulder option).
        shoulder_offset: Offset from the shoulder marker to the shoulder
            centre in the thorax frame axes [m].
        shoulder_cluster: Labels of at least three upper-arm markers moving
            rigidly with the humerus (e.g. an arm cluster and the
            epicondyles), required for ``"score"``.
        elbow: Role → label for ``lateral``, ``medial`` epicondyles.
        wrist: Role → label for ``radial``, ``ulnar`` styloids.
        hand: Role → label for ``radial``, ``ulnar`` metacarpal markers.
        hand_tip: Label of a distal hand marker whose distance to the wrist
            centre is the hand length, or ``None``.
        hand_length: Hand length [m] given explicitly, or ``None``.
        max_missing_fraction: Largest fraction of frames a required marker
            may miss.
        source: The TOML file.
    """

    side: str
    prefix: str
    thorax: dict
    up: str
    lab_up: np.ndarray
    shoulder_method: str
    shoulder_marker: str | None
    shoulder_offset: np.ndarray
    elbow: dict
    wrist: dict
    hand: dict
    hand_tip: str | None = None
    hand_length: float | None = None
    max_missing_fraction: float = 0.5
    source: str | None = None
    shoulder_cluster: tuple[str, ...] = ()

    def label(self, name: str) -> str:
        """Full C3D label of a marker name of the map (prefix added)."""
        return f"{self.prefix}{name}"

    def required_labels(self) -> list[str]:
        """Every label the map needs (prefix included)."""
        names = [*self.thorax.values(), *self.elbow.values(), *self.wrist.values(), *self.hand.values()]
        if self.shoulder_method == "marker" and self.shoulder_marker:
            names.append(self.shoulder_marker)
        if self.shoulder_method == "score":
            names.extend(n for n in self.shoulder_cluster if n not in names)
        return [self.label(n) for n in names]

    def optional_labels(self) -> list[str]:
        """Labels used when present (acromion for a functional shoulder, hand tip)."""
        names = []
        if self.shoulder_method in ("functional", "score") and self.shoulder_marker:
            names.append(self.shoulder_marker)
        if self.hand_tip:
            names.append(self.hand_tip)
        return [self.label(n) for n in names]


def _vector(value, path: str, key: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise SetupError(f"expected 3 numbers, got {value!r}", path=path, key=key) from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise SetupError(f"expected 3 finite numbers, got {value!r}", path=path, key=key)
    return v


#: Marker maps shipped with the package (``armik_pin/data/<name>.toml``), by name.
SHIPPED_MARKER_MAPS = ("pyomeca_right_arm",)


def shipped_marker_map(name: str) -> Path:
    """Path of a marker map shipped with armik-pin.

    Raises:
        SetupError: ``name`` is not a shipped map (the message lists them).
    """
    if name not in SHIPPED_MARKER_MAPS:
        raise SetupError(f"marker map {name!r} not in {list(SHIPPED_MARKER_MAPS)}")
    return Path(__file__).resolve().parent / "data" / f"{name}.toml"


def load_marker_map(path: str | Path) -> MarkerMap:
    """Load a marker map TOML file.

    Args:
        path: The TOML file (format in the README), or the name of a shipped
            map (:data:`SHIPPED_MARKER_MAPS`, e.g. ``"pyomeca_right_arm"`` for
            ``armik_pin/data/pyomeca_right_arm.toml``).

    Returns:
        The marker map.

    Raises:
        SetupError: The file is missing, not TOML, or a key is missing or wrong
            (the message names the key).
    """
    if str(path) in SHIPPED_MARKER_MAPS:
        path = shipped_marker_map(str(path))
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise SetupError(f"marker map file does not exist (shipped maps: {list(SHIPPED_MARKER_MAPS)})", path=src)
    from .textfile import parse_toml, read_text

    doc = parse_toml(read_text(path, lambda m: SetupError(m, path=src), "marker map file"), lambda m: SetupError(m, path=src))
    known = {"side", "prefix", "max_missing_fraction", "thorax", "shoulder", "elbow", "wrist", "hand"}
    for k in doc:
        if k not in known:
            raise SetupError(f"unknown key; expected one of {sorted(known)}", path=src, key=k)

    def table(name: str) -> dict:
        value = doc.get(name)
        if not isinstance(value, dict):
            raise SetupError(f"missing table [{name}]", path=src, key=name)
        return value

    def labels(name: str, extra: tuple[str, ...] = ()) -> dict:
        tab = table(name)
        out = {}
        for role in _ROLES[name]:
            value = tab.get(role)
            if not isinstance(value, str) or not value:
                raise SetupError(f"missing marker label (a string) for {role!r}", path=src, key=f"{name}.{role}")
            out[role] = value
        for k in tab:
            if k not in _ROLES[name] and k not in extra:
                raise SetupError(
                    f"unknown key; expected one of {sorted(_ROLES[name] + extra)}", path=src, key=f"{name}.{k}"
                )
        return out

    side = doc.get("side", "right")
    if side not in ("right", "left"):
        raise SetupError(f"{side!r} not in ['left', 'right']", path=src, key="side")
    prefix = doc.get("prefix", "")
    if not isinstance(prefix, str):
        raise SetupError("must be a string", path=src, key="prefix")
    frac = doc.get("max_missing_fraction", 0.5)
    if not isinstance(frac, (int, float)) or not (0.0 <= frac < 1.0):
        raise SetupError(f"must be a number in [0, 1), got {frac!r}", path=src, key="max_missing_fraction")

    thorax = labels("thorax", ("up", "lab_up"))
    th = table("thorax")
    up = th.get("up", "lab")
    if up not in ("lab", "thorax"):
        raise SetupError(f"{up!r} not in ['lab', 'thorax']", path=src, key="thorax.up")
    lab_up = _vector(th.get("lab_up", [0.0, 0.0, 1.0]), src, "thorax.lab_up")
    if np.linalg.norm(lab_up) < 1e-9:
        raise SetupError("must be a non-zero vector", path=src, key="thorax.lab_up")
    lab_up = lab_up / np.linalg.norm(lab_up)

    sh = table("shoulder")
    for k in sh:
        if k not in ("method", "marker", "offset", "cluster"):
            raise SetupError(
                "unknown key; expected one of ['cluster', 'marker', 'method', 'offset']", path=src, key=f"shoulder.{k}"
            )
    method = sh.get("method", "functional")
    if method not in SHOULDER_METHODS:
        raise SetupError(f"{method!r} not in {list(SHOULDER_METHODS)}", path=src, key="shoulder.method")
    marker = sh.get("marker")
    if marker is not None and (not isinstance(marker, str) or not marker):
        raise SetupError("must be a marker label (string)", path=src, key="shoulder.marker")
    if method == "marker" and marker is None:
        raise SetupError("method 'marker' needs a marker label", path=src, key="shoulder.marker")
    offset = _vector(sh.get("offset", [0.0, 0.0, 0.0]), src, "shoulder.offset")
    cluster = sh.get("cluster", [])
    if not isinstance(cluster, list) or not all(isinstance(c, str) and c for c in cluster):
        raise SetupError("must be a list of marker labels", path=src, key="shoulder.cluster")
    if method == "score" and len(set(cluster)) < 3:
        raise SetupError(
            f"method 'score' needs at least 3 distinct upper-arm cluster markers, got {cluster}",
            path=src,
            key="shoulder.cluster",
        )

    hand = labels("hand", ("tip", "length"))
    ht = table("hand")
    tip = ht.get("tip")
    if tip is not None and (not isinstance(tip, str) or not tip):
        raise SetupError("must be a marker label (string)", path=src, key="hand.tip")
    length = ht.get("length")
    if length is not None and (not isinstance(length, (int, float)) or not (0.0 < length < 0.5)):
        raise SetupError(f"hand length must be in (0, 0.5) m, got {length!r}", path=src, key="hand.length")
    return MarkerMap(
        side=side,
        prefix=prefix,
        thorax=thorax,
        up=up,
        lab_up=lab_up,
        shoulder_method=method,
        shoulder_marker=marker,
        shoulder_offset=offset,
        elbow=labels("elbow"),
        wrist=labels("wrist"),
        hand=hand,
        hand_tip=tip,
        hand_length=None if length is None else float(length),
        max_missing_fraction=float(frac),
        source=src,
        shoulder_cluster=tuple(cluster),
    )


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


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def thorax_frames(
    ij: npt.ArrayLike,
    px: npt.ArrayLike,
    c7: npt.ArrayLike,
    t8: npt.ArrayLike,
    up: str = "lab",
    lab_up: npt.ArrayLike = (0.0, 0.0, 1.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thorax frames from the four ISB thorax markers.

    Args:
        ij: Incisura jugularis in the laboratory [m], (N, 3).
        px: Processus xiphoideus [m], (N, 3).
        c7: Spinous process of C7 (or T1) [m], (N, 3).
        t8: Spinous process of T8 (or T10) [m], (N, 3).
        up: ``"lab"`` (z = laboratory vertical) or ``"thorax"`` (z = ISB Y_t).
        lab_up: Laboratory vertical in the file's axes.

    Returns:
        (rotation laboratory←thorax (N, 3, 3), origin in the laboratory (N, 3),
        trunk tilt [rad] (N,): angle between ISB Y_t and the laboratory vertical).
    """
    ij, px, c7, t8 = (np.asarray(a, dtype=float).reshape(-1, 3) for a in (ij, px, c7, t8))
    g = np.asarray(lab_up, dtype=float)
    g = g / np.linalg.norm(g)
    y_t = _unit((ij + c7) / 2.0 - (px + t8) / 2.0)
    z_t = _unit(np.cross(ij - c7, y_t))
    x_t = np.cross(y_t, z_t)
    tilt = np.arccos(np.clip(y_t @ g, -1.0, 1.0))
    if up == "thorax":
        ex, ey, ez = x_t, -z_t, y_t
    else:
        ez = np.broadcast_to(g, x_t.shape)
        ex = _unit(x_t - (x_t @ g)[:, None] * g)
        ey = np.cross(ez, ex)
    rot = np.stack([ex, ey, ez], axis=2)
    return rot, ij, tilt


def hand_frames(wrist: npt.ArrayLike, radial: npt.ArrayLike, ulnar: npt.ArrayLike) -> np.ndarray:
    """Hand orientations from the wrist centre and two metacarpal markers.

    Args:
        wrist: Wrist centre [m], (N, 3).
        radial: Radial (index-side) metacarpal marker [m], (N, 3).
        ulnar: Ulnar (little-finger-side) metacarpal marker [m], (N, 3).

    Returns:
        Rotations frame←hand (the frame the inputs are in), (N, 3, 3):
        z proximal (metacarpal midpoint → wrist), x towards the radial
        marker orthogonal to z, y = z × x.
    """
    w, r, u = (np.asarray(a, dtype=float).reshape(-1, 3) for a in (wrist, radial, ulnar))
    ez = _unit(w - (r + u) / 2.0)
    d = r - u
    ex = _unit(d - np.sum(d * ez, axis=1, keepdims=True) * ez)
    ey = np.cross(ez, ex)
    return np.stack([ex, ey, ez], axis=2)


def cluster_frames(points: npt.ArrayLike, min_markers: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Poses of a (nearly) rigid marker cluster.

    The cluster's shape (marker coordinates in its own frame) is the mean
    shape over the trial: first the frame with the most markers seen gives
    it, each frame's pose is the least-squares rigid fit (Kabsch/SVD) of
    that shape to the markers seen, then the shape is re-averaged in the
    fitted frames and the poses fitted again. The cluster frame's axes are
    those of the input frame at the reference frame, its origin the shape's
    centroid.

    Args:
        points: Cluster markers [m], (N, K, 3), NaN where not seen.
        min_markers: Fewest markers (non-collinear) needed for a pose.

    Returns:
        (rotations input←cluster (N, 3, 3), origins (N, 3)); NaN where fewer
        than ``min_markers`` markers are seen.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[1] < min_markers:
        raise InputError(f"cluster points must have shape (N, K >= {min_markers}, 3), got {p.shape}")
    seen = np.all(np.isfinite(p), axis=2)
    n = p.shape[0]
    if not np.any(seen.sum(axis=1) >= min_markers):
        raise InputError(f"no frame sees {min_markers} markers of the cluster")
    ref = int(np.argmax(seen.sum(axis=1)))
    shape = p[ref] - np.nanmean(p[ref], axis=0)

    def fit(shape):
        rot = np.full((n, 3, 3), np.nan)
        org = np.full((n, 3), np.nan)
        for k in range(n):
            m = seen[k] & np.all(np.isfinite(shape), axis=1)
            if m.sum() < min_markers:
                continue
            a, b = shape[m], p[k, m]
            ca, cb = a.mean(axis=0), b.mean(axis=0)
            h = (a - ca).T @ (b - cb)
            u, sv, vt = np.linalg.svd(h)
            if sv[1] < 1e-9 * max(sv[0], 1e-300):
                continue  # collinear markers: rotation about their line unknown
            d = np.sign(np.linalg.det(vt.T @ u.T))
            r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
            rot[k] = r
            org[k] = cb - r @ ca
        return rot, org

    rot, org = fit(shape)
    local = np.einsum("nji,nkj->nki", rot, p - org[:, None, :])
    with np.errstate(all="ignore"):
        counts = np.sum(np.isfinite(local[..., 0]), axis=0)
        mean = np.nanmean(np.where(np.isfinite(local), local, np.nan), axis=0)
    shape = np.where(counts[:, None] > 0, mean, shape)
    shape = shape - shape.mean(axis=0)
    return fit(shape)


def _to_thorax(rot: np.ndarray, origin: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.einsum("nji,nj->ni", rot, p - origin)


def compute_landmarks(markers: MarkerData, marker_map: MarkerMap, fill_gap: int = 0) -> Landmarks:
    """Landmarks of a trial in the thorax frame.

    Args:
        markers: The C3D markers (laboratory frame, metres).
        marker_map: Which labels give which landmark.
        fill_gap: Fill gaps of at most this many samples with a cubic spline
            (:func:`armik_pin.c3d.fill_gaps`); the samples are flagged in
            :attr:`Landmarks.filled`. 0: no filling.

    Returns:
        The landmarks (NaN where a marker they need is missing).

    Raises:
        RecordingError: A label of the map is not in the file (lists the
            file's labels), a marker is never seen, or a required marker is
            missing in more than ``max_missing_fraction`` of the frames.
    """
    src = markers.source
    n = len(markers)
    required = marker_map.required_labels()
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

    def m(role_table: dict, role: str) -> np.ndarray:
        return traj[marker_map.label(role_table[role])]

    th = marker_map.thorax
    rot, origin, tilt = thorax_frames(
        m(th, "ij"), m(th, "px"), m(th, "c7"), m(th, "t8"), up=marker_map.up, lab_up=marker_map.lab_up
    )
    elbow_lab = (m(marker_map.elbow, "lateral") + m(marker_map.elbow, "medial")) / 2.0
    wrist_lab = (m(marker_map.wrist, "radial") + m(marker_map.wrist, "ulnar")) / 2.0
    elbow = _to_thorax(rot, origin, elbow_lab)
    wrist = _to_thorax(rot, origin, wrist_lab)
    hand_lab = hand_frames(wrist_lab, m(marker_map.hand, "radial"), m(marker_map.hand, "ulnar"))
    hand_rot = np.einsum("nji,njk->nik", rot, hand_lab)
    tip = None
    if marker_map.hand_tip:
        tip = _to_thorax(rot, origin, traj[marker_map.label(marker_map.hand_tip)])
    shoulder = None
    if marker_map.shoulder_marker and marker_map.label(marker_map.shoulder_marker) in traj:
        shoulder = _to_thorax(rot, origin, traj[marker_map.label(marker_map.shoulder_marker)])
        shoulder = shoulder + marker_map.shoulder_offset
    c_rot = c_org = None
    if marker_map.shoulder_method == "score":
        pts = np.stack([_to_thorax(rot, origin, traj[marker_map.label(c)]) for c in marker_map.shoulder_cluster], axis=1)
        c_rot, c_org = cluster_frames(pts)
    missing = ~(
        np.all(np.isfinite(elbow), axis=1)
        & np.all(np.isfinite(wrist), axis=1)
        & np.all(np.isfinite(hand_rot.reshape(n, 9)), axis=1)
    )
    if marker_map.shoulder_method == "marker":
        missing |= ~np.all(np.isfinite(shoulder), axis=1)
    return Landmarks(
        t=markers.t.copy(),
        thorax_rotation=rot,
        thorax_origin=origin,
        elbow=elbow,
        wrist=wrist,
        hand_rotation=hand_rot,
        hand_tip=tip,
        metacarpal_mid=_to_thorax(rot, origin, (m(marker_map.hand, "radial") + m(marker_map.hand, "ulnar")) / 2.0),
        shoulder_marker=shoulder,
        trunk_tilt=tilt,
        filled=filled,
        missing=missing,
        gaps=gaps,
        filled_runs=filled_runs,
        cluster_rotation=c_rot,
        cluster_origin=c_org,
    )


def describe_gaps(runs: dict, rate: float) -> list[str]:
    """Human-readable lines, one per label, listing its sample runs."""
    lines = []
    for lab, rr in runs.items():
        total = sum(b - a for a, b in rr)
        spans = ", ".join(f"{a}-{b - 1}" for a, b in rr[:8]) + (" ..." if len(rr) > 8 else "")
        lines.append(f"{lab}: {total} samples ({total / rate:.2f} s) in {len(rr)} runs [{spans}]")
    return lines


__all__ = [
    "Landmarks",
    "MarkerMap",
    "cluster_frames",
    "compute_landmarks",
    "describe_gaps",
    "hand_frames",
    "load_marker_map",
    "thorax_frames",
]

