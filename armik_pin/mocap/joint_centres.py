"""Joint centres from incomplete marker sets (one epicondyle, one styloid).

Laboratories often place one marker per joint (Plug-in-Gait-like sets:
``SHO UPA ELB FRM WRA WRB FIN``). The joint centre is then the marker plus
an offset whose direction comes from the segments' motion or geometry:

* :func:`functional_elbow` — the elbow flexion axis from the motion of the
  forearm relative to the upper arm: in a humerus technical frame (the
  shoulder centre, the lateral epicondyle marker and at least one more
  upper-arm marker) the flexion axis is fixed, and in every frame it is the
  normal of the plane of the upper arm and the forearm; their mean,
  weighted by the sine of the flexion, is the functional axis (a mean
  hinge axis: the spread of the per-frame normals is reported). The elbow
  centre is the lateral marker moved half the elbow width along it, or
  without a width the centre of the circle the wrist centre (on the
  forearm's long axis: pronation does not move it) describes in that frame
  (:func:`fit_hinge`, less precise); the distance between the width-based
  centre and the circle's about the axis is the reported residual.
* :func:`plane_axis_elbow` — without upper-arm markers: the flexion axis is
  the normal of the plane through the shoulder, elbow and wrist centres
  (the upper arm and forearm of an S-R-S arm both lie in the plane normal
  to the flexion axis), solved together with the centre half the width
  medial of the lateral marker; undefined with the elbow nearly straight
  (those frames are left NaN and reported).
* :func:`chord_point` — the Plug-in-Gait chord: the joint centre at a given
  distance from a marker, in the plane of the marker, the proximal joint
  centre and a third marker, with the segment from the proximal centre at
  right angles to the marker's offset (the wrist centre from one styloid).

All points are in one frame (the base frame of :mod:`armik_pin.mocap.markers`),
in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..exceptions import InputError
from .segments import cluster_frames, unit_rows

#: Smallest elbow flexion [rad] at which the shoulder-elbow-wrist plane
#: defines the flexion axis (:func:`plane_axis_elbow`).
MIN_PLANE_FLEXION = np.radians(15.0)
#: Largest plausible distance from the lateral epicondyle marker to the
#: elbow centre [m] (half an adult elbow's width, 3-5 cm, plus a marker
#: radius and a margin): a functional circle centre further away is refused.
MAX_LATERAL_DISTANCE = 0.07
#: Smallest spread of the wrist centre's circle (standard deviation of its
#: angle about the axis) [rad] for a functional elbow axis.
MIN_HINGE_ARC = np.radians(10.0)


def _points(x: npt.ArrayLike, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a.reshape(1, 3) if a.shape == (3,) else a
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{name} must have shape (N, 3) [m], got {a.shape}")
    return a


@dataclass
class HingeFit:
    """Result of :func:`fit_hinge` (points turning about one fixed axis).

    Attributes:
        axis: Unit axis direction, shape (3,) (sign as the fit gave it).
        centre: Circle centre on the axis [m], shape (3,).
        radius: Circle radius [m].
        plane_rms: RMS distance of the points from the circle's plane [m].
        radial_rms: RMS of (distance from the centre in the plane − radius) [m].
        arc: Standard deviation of the points' angle about the axis [rad].
        n_used: Points used.
    """

    axis: np.ndarray
    centre: np.ndarray
    radius: float
    plane_rms: float
    radial_rms: float
    arc: float
    n_used: int

    @property
    def rms(self) -> float:
        """Combined RMS residual [m]."""
        return float(np.hypot(self.plane_rms, self.radial_rms))


def fit_hinge(points: npt.ArrayLike, axis: npt.ArrayLike | None = None) -> HingeFit:
    """Least-squares circle through points that turn about one axis.

    The plane is the total-least-squares plane (its normal is the axis),
    or the plane normal to a given axis; the circle in that plane is the
    algebraic (Kåsa) fit refined by Gauss–Newton on the geometric residual.

    Args:
        points: Points [m], shape (N, 3), in a frame where the axis is fixed;
            rows with a NaN are skipped.
        axis: The axis direction when known (unit not required), or ``None``.

    Returns:
        The fit.

    Raises:
        InputError: Fewer than 10 finite points, or an arc too short
            (:data:`MIN_HINGE_ARC`) to locate the axis.
    """
    p = _points(points, "points")
    p = p[np.all(np.isfinite(p), axis=1)]
    n = p.shape[0]
    if n < 10:
        raise InputError(f"a hinge (circle) fit needs at least 10 finite points, got {n}")
    mean = p.mean(axis=0)
    if axis is None:
        _, sv, vt = np.linalg.svd(p - mean, full_matrices=False)
        axis, e1, e2 = vt[2], vt[0], vt[1]
    else:
        axis = np.asarray(axis, dtype=float).reshape(3)
        axis = axis / np.linalg.norm(axis)
        e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
    q = p - mean
    h = q @ axis
    xy = np.column_stack([q @ e1, q @ e2])
    a = np.column_stack([2.0 * xy, np.ones(n)])
    sol = np.linalg.lstsq(a, np.sum(xy * xy, axis=1), rcond=None)[0]
    c = sol[:2]
    for _ in range(20):
        d = xy - c
        dist = np.linalg.norm(d, axis=1)
        jac = np.column_stack([-d / dist[:, None], -np.ones(n)])
        step = np.linalg.lstsq(jac, -(dist - dist.mean()), rcond=None)[0]
        c = c + step[:2]
        if np.linalg.norm(step[:2]) < 1e-12:
            break
    d = xy - c
    dist = np.linalg.norm(d, axis=1)
    r = float(dist.mean())
    ang = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    arc = float(np.std(ang))
    if arc < MIN_HINGE_ARC:
        raise InputError(
            f"the points turn too little about the axis for a functional hinge (angle sd "
            f"{np.degrees(arc):.1f} deg, at least {np.degrees(MIN_HINGE_ARC):.0f} deg needed): the elbow must "
            f"flex and extend during the trial"
        )
    centre = mean + c[0] * e1 + c[1] * e2 + float(h.mean()) * axis
    return HingeFit(
        axis=axis,
        centre=centre,
        radius=r,
        plane_rms=float(np.sqrt(np.mean((h - h.mean()) ** 2))),
        radial_rms=float(np.sqrt(np.mean((dist - r) ** 2))),
        arc=arc,
        n_used=n,
    )


def medial_sign(side: str) -> float:
    """Sign s such that s·(shoulder−elbow)×(wrist−elbow) points medially (towards the body) [-].

    For a right arm hanging with the forearm forward, (up) × (forward) is the
    subject's left, i.e. medial; the mirror for a left arm.
    """
    if side not in ("right", "left"):
        raise InputError(f"side {side!r} not in ['left', 'right']")
    return 1.0 if side == "right" else -1.0


@dataclass
class ElbowFit:
    """How a lateral-only elbow centre was found.

    Attributes:
        method: ``"functional"`` or ``"plane"``.
        hinge: The functional circle fit in the humerus technical frame, or ``None``.
        width: Epicondyle width used [m], or ``None`` (functional circle centre).
        centre_local: Elbow centre in the humerus technical frame [m], (3,), or ``None``.
        width_residual: Distance between the width-based centre and the
            functional circle centre [m], or ``None``.
        undefined: Frames where the centre could not be computed (plane
            method, elbow nearly straight), (N,) bool.
        axis_spread: RMS angle of the per-frame plane normals about the
            functional axis, weighted by the sine of the flexion [deg], or ``None``.
        lateral_distance: Distance from the lateral marker to the centre [m], or ``None``.
    """

    method: str
    hinge: HingeFit | None
    width: float | None
    centre_local: np.ndarray | None
    width_residual: float | None
    undefined: np.ndarray
    axis_spread: float | None = None
    lateral_distance: float | None = None

    def describe(self) -> str:
        """One report line."""
        if self.method == "functional":
            h = self.hinge
            text = (
                f"elbow centre: functional flexion axis (mean normal of the upper arm-forearm plane in the humerus "
                f"technical frame, {h.n_used} frames, normals within {self.axis_spread:.1f} deg RMS; wrist circle about "
                f"it: arc sd {np.degrees(h.arc):.0f} deg, radius {h.radius * 100:.2f} cm, RMS residual "
                f"{h.rms * 1000:.2f} mm)"
            )
            if self.width is not None:
                text += (
                    f"; lateral marker + {self.width / 2 * 100:.2f} cm (half the width {self.width * 100:.1f} cm) "
                    f"along the axis, {self.width_residual * 100:.2f} cm from the circle centre"
                )
            else:
                text += "; centre = circle centre"
            return text
        return (
            f"elbow centre: lateral marker + {self.width / 2 * 100:.2f} cm along the normal of the shoulder-elbow-wrist "
            f"plane (width {self.width * 100:.1f} cm); undefined in {int(self.undefined.sum())} frames with the elbow "
            f"flexed less than {np.degrees(MIN_PLANE_FLEXION):.0f} deg"
        )


def functional_elbow(
    shoulder: npt.ArrayLike,
    lateral: npt.ArrayLike,
    upper_arm: npt.ArrayLike,
    wrist: npt.ArrayLike,
    side: str,
    width: float | None = None,
    iterations: int = 20,
) -> tuple[np.ndarray, ElbowFit]:
    """Elbow centre from the lateral epicondyle and the functional (mean) flexion axis.

    The axis, fixed in the humerus technical frame (shoulder centre, lateral
    marker, upper-arm markers), is the mean over the trial of the normal to
    the plane of the upper arm and the forearm (shoulder, elbow and wrist
    centres), each frame weighted by the sine of its flexion (the normal is
    the flexion axis of a hinge; near full extension it is undefined and
    weighs nothing). With a width the centre is the lateral marker + half
    the width along the axis, and since the normals use that centre the two
    are iterated. Without a width the axis and the centre are those of the
    circle the wrist centre describes in the technical frame
    (:func:`fit_hinge`): exact on exact markers, but it carries the technical
    frame's noise over the forearm's length (on the real trials in
    ``../shared/data``: 4-17 cm from the epicondyle midpoint, against 1-2 cm
    with a width), so give the width.

    Args:
        shoulder: Shoulder centre [m], (N, 3) or (3,).
        lateral: Lateral epicondyle marker [m], (N, 3).
        upper_arm: Other upper-arm markers [m], (N, K >= 1, 3).
        wrist: Wrist centre [m], (N, 3).
        side: ``"right"`` or ``"left"`` (orients the axis medially).
        width: Distance between the epicondyle marker centres [m], or ``None``.
        iterations: Most iterations of the axis and the centre.

    Returns:
        (elbow centres [m] (N, 3), NaN where the technical frame is not
        seen; the fit).

    Raises:
        InputError: Too little elbow flexion for the axis, or shapes.
    """
    lat = _points(lateral, "lateral")
    n = lat.shape[0]
    s = np.broadcast_to(np.asarray(shoulder, dtype=float), (n, 3))
    ua = np.asarray(upper_arm, dtype=float)
    if ua.ndim != 3 or ua.shape[0] != n or ua.shape[2] != 3 or ua.shape[1] < 1:
        raise InputError(f"upper_arm must have shape ({n}, K >= 1, 3) [m], got {ua.shape}")
    w = _points(wrist, "wrist")
    rot, org = cluster_frames(np.concatenate([s[:, None, :], lat[:, None, :], ua], axis=1))
    local = lambda x: np.einsum("nji,nj->ni", rot, x - org)  # noqa: E731
    lat_l = np.nanmedian(local(lat), axis=0)
    sgn = medial_sign(side)
    e = lat.copy()
    axis = None
    hinge = None
    for _ in range(iterations if width is not None else 1):
        normal = np.einsum("nji,nj->ni", rot, np.cross(s - e, w - e)) * sgn  # medial, |.| ~ sin(flexion)
        ok = np.all(np.isfinite(normal), axis=1)
        if not ok.any():
            raise InputError("no frame shows the shoulder, elbow and wrist centres with the technical frame")
        total = normal[ok].sum(axis=0)
        if np.linalg.norm(total) < 1e-12:
            raise InputError("the elbow never flexes: the flexion axis is undefined")
        new = total / np.linalg.norm(total)
        done = axis is not None and np.linalg.norm(new - axis) < 1e-13
        axis = new
        if width is None:
            # No width: the circle of the wrist centre gives both the axis
            # (its plane's normal) and the centre.
            hinge = fit_hinge(local(w))
            axis = hinge.axis * (1.0 if hinge.axis @ axis >= 0 else -1.0)
            hinge.axis = axis
            c_local = hinge.centre
            break
        # The plane normals need the centre: iterate.
        hinge = fit_hinge(local(w), axis=axis)
        c_local = lat_l + 0.5 * width * axis
        e = np.einsum("nij,j->ni", rot, c_local) + org
        if done:
            break
    residual = None if width is None else float(np.linalg.norm(c_local - hinge.centre))
    centres = np.einsum("nij,j->ni", rot, c_local) + org
    # Spread of the per-frame plane normals (through the final centre) about the axis.
    normal = np.einsum("nji,nj->ni", rot, np.cross(s - centres, w - centres)) * sgn
    ok = np.all(np.isfinite(normal), axis=1) & (np.linalg.norm(normal, axis=1) > 0)
    unit = normal[ok] / np.linalg.norm(normal[ok], axis=1, keepdims=True)
    weights = np.linalg.norm(normal[ok], axis=1)
    spread = float(np.degrees(np.sqrt(np.average(np.arccos(np.clip(unit @ axis, -1.0, 1.0)) ** 2, weights=weights))))
    undefined = ~np.all(np.isfinite(centres), axis=1)
    return centres, ElbowFit("functional", hinge, width, c_local, residual, undefined, spread,
                             float(np.linalg.norm(c_local - lat_l)))  # fmt: skip


def plane_axis_elbow(
    shoulder: npt.ArrayLike,
    lateral: npt.ArrayLike,
    wrist: npt.ArrayLike,
    side: str,
    width: float,
    iterations: int = 30,
) -> tuple[np.ndarray, ElbowFit]:
    """Elbow centre half the width medial of the lateral marker, normal to the arm's plane.

    Solves ``E = L − (w/2) a`` with ``a`` the lateral unit normal of the
    plane through S, E and W (fixed-point iteration from E = L).

    Args:
        shoulder: Shoulder centre [m], (N, 3) or (3,).
        lateral: Lateral epicondyle marker [m], (N, 3).
        wrist: Wrist centre [m], (N, 3).
        side: ``"right"`` or ``"left"``.
        width: Distance between the epicondyle marker centres [m].
        iterations: Fixed-point iterations.

    Returns:
        (elbow centres [m] (N, 3), NaN where the elbow is flexed less than
        :data:`MIN_PLANE_FLEXION`; the fit).
    """
    lat = _points(lateral, "lateral")
    n = lat.shape[0]
    s = np.broadcast_to(np.asarray(shoulder, dtype=float), (n, 3))
    w = _points(wrist, "wrist")
    if not (np.isfinite(width) and width > 0):
        raise InputError(f"width must be a positive length [m], got {width!r}")
    e = lat.copy()
    sgn = medial_sign(side)
    for _ in range(iterations):
        med = unit_rows(np.cross(s - e, w - e)) * sgn
        e_new = lat + 0.5 * width * med
        if np.nanmax(np.abs(e_new - e), initial=0.0) < 1e-12:
            e = e_new
            break
        e = e_new
    u, v = unit_rows(s - e), unit_rows(w - e)
    flex = np.pi - np.arccos(np.clip(np.sum(u * v, axis=1), -1.0, 1.0))
    bad = ~(flex >= MIN_PLANE_FLEXION)
    e[bad] = np.nan
    return e, ElbowFit("plane", None, width, None, None, bad & np.all(np.isfinite(lat), axis=1))


def chord_point(
    proximal: npt.ArrayLike, marker: npt.ArrayLike, plane_point: npt.ArrayLike, distance: float
) -> np.ndarray:
    """Plug-in-Gait chord: a joint centre ``distance`` from a marker.

    The centre J lies in the plane of ``proximal``, ``marker`` and
    ``plane_point``, on ``plane_point``'s side of the line marker–proximal,
    with ``|J − marker| = distance`` and ``(J − marker) ⟂ (J − proximal)``.

    Args:
        proximal: Proximal joint centre (e.g. the elbow) [m], (N, 3).
        marker: The joint's marker (e.g. the radial styloid) [m], (N, 3).
        plane_point: A marker in the plane (e.g. a forearm marker) [m], (N, 3).
        distance: Marker to joint centre [m] (half the joint width).

    Returns:
        Joint centres [m], (N, 3); NaN where the input is missing or the
        distance exceeds the marker–proximal distance.
    """
    p, m, q = (_points(x, name) for x, name in ((proximal, "proximal"), (marker, "marker"), (plane_point, "plane_point")))
    d = np.linalg.norm(p - m, axis=1)
    u = unit_rows(p - m)
    t = q - m
    v = unit_rows(t - np.sum(t * u, axis=1, keepdims=True) * u)
    with np.errstate(invalid="ignore"):
        c = distance / d
        s = np.sqrt(1.0 - c * c)
    return m + distance * (c[:, None] * u + s[:, None] * v)


__all__ = [
    "ElbowFit",
    "HingeFit",
    "chord_point",
    "fit_hinge",
    "functional_elbow",
    "medial_sign",
    "plane_axis_elbow",
]
