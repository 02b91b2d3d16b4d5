"""Segment frames from markers: the thorax (ISB), the hand, rigid clusters (Kabsch/SVD).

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

Hand frame: origin at the wrist centre, z from the midpoint of the two
metacarpal markers to the wrist centre (proximal), x along the component of
(radial − ulnar metacarpal) orthogonal to z (towards the thumb), y = z × x
(towards the palm for a right arm). At the model's zero pose (arm hanging,
palm facing the body, thumb forward) these axes coincide with the base axes,
as the hand frame of :func:`armik_pin.model.anthropometry.generate_urdf` does.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..exceptions import InputError


def unit_rows(v: np.ndarray) -> np.ndarray:
    """Each row of ``v`` (shape (..., 3)) divided by its norm (NaN for a zero or NaN row, no warning)."""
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
    y_t = unit_rows((ij + c7) / 2.0 - (px + t8) / 2.0)
    z_t = unit_rows(np.cross(ij - c7, y_t))
    x_t = np.cross(y_t, z_t)
    tilt = np.arccos(np.clip(y_t @ g, -1.0, 1.0))
    if up == "thorax":
        ex, ey, ez = x_t, -z_t, y_t
    else:
        ez = np.broadcast_to(g, x_t.shape)
        ex = unit_rows(x_t - (x_t @ g)[:, None] * g)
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
    ez = unit_rows(w - (r + u) / 2.0)
    d = r - u
    ex = unit_rows(d - np.sum(d * ez, axis=1, keepdims=True) * ez)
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
    if not np.any(seen.sum(axis=1) >= min_markers):
        raise InputError(f"no frame sees {min_markers} markers of the cluster")
    ref = int(np.argmax(seen.sum(axis=1)))
    shape = p[ref] - np.nanmean(p[ref], axis=0)
    rot, org = fit_rigid(shape, p, min_markers)
    local = np.einsum("nji,nkj->nki", rot, p - org[:, None, :])
    with np.errstate(all="ignore"):
        counts = np.sum(np.isfinite(local[..., 0]), axis=0)
        mean = np.nanmean(np.where(np.isfinite(local), local, np.nan), axis=0)
    shape = np.where(counts[:, None] > 0, mean, shape)
    shape = shape - shape.mean(axis=0)
    return fit_rigid(shape, p, min_markers)


def fit_rigid(shape: npt.ArrayLike, points: npt.ArrayLike, min_markers: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid poses (Kabsch/SVD) of a known marker shape.

    Args:
        shape: Marker coordinates in the body's own frame [m], (K, 3).
        points: Observed markers [m], (N, K, 3), NaN where not seen.
        min_markers: Fewest (non-collinear) markers seen for a pose.

    Returns:
        (rotations input←body (N, 3, 3), origins (N, 3)) with
        ``points[k, i] ≈ R_k shape[i] + o_k``; NaN where fewer than
        ``min_markers`` markers are seen or they are collinear.
    """
    shape = np.asarray(shape, dtype=float)
    p = np.asarray(points, dtype=float)
    if p.ndim != 3 or p.shape[1:] != shape.shape or shape.ndim != 2 or shape.shape[1] != 3:
        raise InputError(f"points must have shape (N, {shape.shape[0]}, 3) for a shape {shape.shape}, got {p.shape}")
    n = p.shape[0]
    seen = np.all(np.isfinite(p), axis=2)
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
