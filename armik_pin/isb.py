"""ISB joint angles of the arm (Wu et al. 2005) from the model's segment geometry: :func:`isb_angles`.

G. Wu et al., "ISB recommendation on definitions of joint coordinate systems
of various joints for the reporting of human joint motion — Part II:
shoulder, elbow, wrist and hand", J. Biomech. 38 (2005) 981–992.

The angles do not depend on how a URDF names, orders, signs or zeroes its
joints: every segment frame is built from the model's geometry (points and
joint-axis lines, the same in any URDF of the same arm), in thorax
coordinates. For a left arm the geometry is first mirrored through the
thorax's sagittal plane, so left and right arms report the same anatomical
angles (as the ISB recommends).

Segment frames (all right-handed; X anterior, Y superior/proximal, Z to the
right — lateral for a right arm — in the anatomical position):

* **Thorax** ``T``: X anterior, Y superior, Z right. From ``thorax`` (a
  model frame or rotation with REP-103 body axes: x forward, y left, z up),
  by default the model's base frame with its superior axis replaced by
  ``arm.up`` (against gravity) and x made perpendicular to it.
* **Humerus** ``H`` (upper-arm segment): ``Y_h`` from the elbow point to the
  shoulder centre (Wu: from the epicondyles' midpoint to the gleno-humeral
  centre); ``X_h`` perpendicular to ``Y_h`` and to the elbow axis (Wu: to the
  epicondyle line), pointing to the side the forearm swings to when the
  elbow flexes (anterior; the sign is taken once at mid-range of the elbow
  joint, where the elbow is flexed); ``Z_h = X_h × Y_h``.
* **Forearm** ``F``: ``Y_f`` from the wrist centre to the elbow point (Wu: US
  to EM); ``Z_f`` the wrist-flexion axis (the line of the styloids, in Wu's
  plane of US, RS and EM) made perpendicular to ``Y_f``, pointing to the
  radial side (taken once at mid-range of the pronation joint, where the
  forearm is near mid-position and the radial side is anterior);
  ``X_f = Y_f × Z_f``. ``F = H`` in the anatomical position (elbow
  straight, palm forward).
* **Hand** ``K``: fixed to the hand segment, equal to ``F`` when the two
  wrist joints are at zero (the model's neutral wrist, hand in line with
  the forearm, as in the shipped arm and OpenSim's arm models).

Angles [rad]:

* humerothoracic ``T → H``, Y-X-Y (Wu 2005, §3.2.3 for the thoracohumeral
  joint): **plane of elevation** (first rotation about ``Y_t``; 0 = the
  frontal plane, abduction; 90° = forward flexion), **elevation** (about the
  floating X; reported positive when the arm is raised, i.e. minus the
  rotation angle of Wu's right-hand convention), **axial rotation** (about
  ``Y_h``; positive internal);
* elbow ``H → F``, Z-X-Y: **elbow flexion** (about ``Z_h``, positive
  flexion), the carrying angle (about the floating X, in ``extra``), and
  **pronation** (about ``Y_f``, positive pronation, 0 with the palm forward
  — so a forearm in mid-position, thumb forward, is at 90°);
* wrist ``F → K``, Z-X-Y: **wrist flexion** (about ``Z_f``, positive palmar
  flexion) and **wrist deviation** (about the floating X, positive ulnar),
  the remaining axial twist in ``extra``.

Gimbal lock: Y-X-Y is singular with the arm along the thorax's vertical
(elevation 0° or 180°), where plane of elevation and axial rotation are not
separable and an error ``δ`` of the humerus direction moves the plane by
about ``δ / sin(elevation)``; samples within :data:`GIMBAL_LOCK` of it are
flagged. At the singularity itself the plane of elevation is set to 0 and
the whole rotation about the vertical is reported as axial rotation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .exceptions import InputError, ModelError
from .model.arm import ArmModel

#: Names of the seven ISB angles, in the order of :attr:`IsbAngles.angles`.
ISB_NAMES = (
    "plane_of_elevation",
    "elevation",
    "axial_rotation",
    "elbow_flexion",
    "pronation",
    "wrist_flexion",
    "wrist_deviation",
)

#: Elevation [rad] within which of 0° or 180° a sample is flagged as in the
#: gimbal-lock region (15°: the plane of elevation and axial rotation errors
#: are then amplified by 1/sin(15°) ≈ 3.9 or more).
GIMBAL_LOCK = math.radians(15.0)

#: Smallest lateral distance [m] of the shoulder centre from the thorax
#: origin for the side (right/left) to be inferred from it.
SIDE_DISTANCE = 1e-3


@dataclass
class IsbAngles:
    """ISB angles of a sequence of configurations (see the module doc).

    Attributes:
        angles: The seven angles of :data:`ISB_NAMES` [rad], shape (N, 7)
            (or (7,) for one configuration).
        gimbal_lock: Whether the sample is in the humerothoracic gimbal-lock
            region (:data:`GIMBAL_LOCK`), shape (N,) (or ()).
        side: ``"right"`` or ``"left"`` (a left arm is mirrored first).
        names: :data:`ISB_NAMES`.
        extra: ``"carrying_angle"`` (elbow, about the floating axis) and
            ``"wrist_axial"`` (twist of the hand about its long axis) [rad].
    """

    angles: np.ndarray
    gimbal_lock: np.ndarray
    side: str
    names: tuple[str, ...] = ISB_NAMES
    extra: dict[str, np.ndarray] = field(default_factory=dict)


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        raise ModelError(f"cannot build the ISB frames: {what} is degenerate (zero length)")
    return v / n


def thorax_rotation(arm: ArmModel, thorax=None) -> tuple[np.ndarray, np.ndarray]:
    """ISB thorax frame in the base frame.

    Args:
        arm: The arm model.
        thorax: A frame name of the model, or a rotation (3, 3) base←frame,
            with REP-103 body axes (x forward, y left, z up); ``None``: the
            base frame, superior = ``arm.up``.

    Returns:
        ``(R, origin)``: columns X anterior, Y superior, Z right of the ISB
        thorax frame in the base frame, and its origin [m] (the base origin
        unless a frame is named).
    """
    origin = np.zeros(3)
    if thorax is None:
        up = np.asarray(arm.up, dtype=float)
        x = np.array([1.0, 0.0, 0.0])
        x = x - (x @ up) * up
        if np.linalg.norm(x) < 1e-6:
            raise ModelError(
                "the base frame's x axis is vertical (along gravity), so it cannot give the thorax's anterior "
                "direction; pass thorax=<frame name or rotation> (x forward, y left, z up)"
            )
        x = _unit(x, "the thorax anterior axis")
        return np.column_stack([x, up, np.cross(x, up)]), origin
    if isinstance(thorax, str):
        m = arm.frame_placement(np.clip(np.zeros(7), arm.lower, arm.upper), thorax)
        r, origin = m.rotation, m.translation.copy()
    else:
        r = np.asarray(thorax, dtype=float)
        if r.shape != (3, 3) or not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise InputError(f"thorax must be a frame name or a rotation matrix (3, 3) base←thorax, got {np.shape(thorax)}")
    return np.column_stack([r[:, 0], r[:, 2], -r[:, 1]]), origin


class IsbModel:
    """Constants of :func:`isb_angles` for one arm (thorax, side, axis signs)."""

    def __init__(self, arm: ArmModel, thorax=None, side: str | None = None) -> None:
        self.arm = arm
        self.rt, self.origin = thorax_rotation(arm, thorax)
        if side is None:
            lateral = float((arm.shoulder_position - self.origin) @ self.rt[:, 2])
            if abs(lateral) < SIDE_DISTANCE:
                raise ModelError(
                    f"cannot tell a right from a left arm: the shoulder centre is {lateral * 1000:.2f} mm from the "
                    "thorax's mid-sagittal plane; pass side='right' or side='left' (or a thorax frame at the trunk)"
                )
            side = "right" if lateral > 0 else "left"
        if side not in ("right", "left"):
            raise InputError(f"side {side!r} is not one of ['left', 'right']")
        self.side = side
        # Base → mirrored thorax coordinates (a left arm reflected through the sagittal plane).
        self.to_thorax = np.diag([1.0, 1.0, 1.0 if side == "right" else -1.0]) @ self.rt.T
        mid = 0.5 * (arm.lower + arm.upper)
        g = self._geometry(mid)
        self.elbow_sign = 1.0
        self.radial_sign = 1.0
        xh = np.cross(g["e4"], g["yh"])
        self.elbow_sign = 1.0 if float(xh @ (g["w"] - g["e"])) >= 0.0 else -1.0
        frames = self._frames(mid, g)
        self.radial_sign = 1.0 if float(frames[1][:, 2] @ frames[0][:, 0]) >= 0.0 else -1.0

    def _geometry(self, q: np.ndarray) -> dict:
        arm = self.arm
        data = arm.forward(q)
        ids = arm.joint_ids
        m = self.to_thorax
        s = m @ (arm.shoulder_position - self.origin)
        e = m @ (data.oMi[ids[2]].act(arm.elbow_in_upper_arm) - self.origin)
        w = m @ (data.oMi[ids[6]].act(arm.wrist_in_last) - self.origin)
        axes = arm.joint_axes_local
        e4 = m @ (data.oMi[ids[3]].rotation @ axes[3])
        a6 = m @ (data.oMi[ids[5]].rotation @ axes[5])
        r7 = m @ data.oMi[ids[6]].rotation
        return {"s": s, "e": e, "w": w, "e4": e4, "a6": a6, "r7": r7, "yh": _unit(s - e, "the humerus (shoulder to elbow)")}

    def _frames(self, q: np.ndarray, g: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
        g = self._geometry(q) if g is None else g
        yh = g["yh"]
        xh = self.elbow_sign * _unit(np.cross(g["e4"], yh), "the elbow axis (along the humerus)")
        h = np.column_stack([xh, yh, np.cross(xh, yh)])
        yf = _unit(g["e"] - g["w"], "the forearm (elbow to wrist)")
        zf = self.radial_sign * _unit(g["a6"] - (g["a6"] @ yf) * yf, "the wrist-flexion axis (along the forearm)")
        f = np.column_stack([np.cross(yf, zf), yf, zf])
        return h, f

    def rotations(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Humerus, forearm and hand frames in (mirrored) thorax coordinates at ``q``, each (3, 3)."""
        g = self._geometry(q)
        h, f = self._frames(q, g)
        q0 = q.copy()
        q0[5:] = 0.0
        r7_0 = self._geometry(q0)["r7"]
        # The hand frame is fixed to the last link and equals F at zero wrist angles:
        # K = R7(q) R7(q0)ᵀ F (F is the same at q and q0, it depends on q1..q5 only).
        k = g["r7"] @ r7_0.T @ f
        return h, f, k


def _yxy(r: np.ndarray) -> tuple[float, float, float]:
    """``R = Ry(α) Rx(β) Ry(γ)`` with ``β = -elevation ∈ [-π, 0]``: (α, elevation, γ)."""
    elev = math.acos(max(-1.0, min(1.0, r[1, 1])))
    if math.sin(elev) < 1e-12:
        return 0.0, elev, math.atan2(r[0, 2], r[0, 0])
    return math.atan2(-r[0, 1], -r[2, 1]), elev, math.atan2(-r[1, 0], r[1, 2])


def _zxy(r: np.ndarray) -> tuple[float, float, float]:
    """``R = Rz(φ) Rx(θ) Ry(ψ)``: (φ, θ, ψ), θ ∈ [-π/2, π/2]."""
    theta = math.asin(max(-1.0, min(1.0, r[2, 1])))
    return math.atan2(-r[0, 1], r[1, 1]), theta, math.atan2(-r[2, 0], r[2, 2])


def isb_angles(
    arm: ArmModel,
    q: npt.ArrayLike,
    thorax=None,
    side: str | None = None,
    gimbal_lock: float = GIMBAL_LOCK,
) -> IsbAngles:
    """ISB angles (Wu et al. 2005) of joint configurations (see the module doc for the frames).

    Args:
        arm: The arm model.
        q: Joint angles [rad], shape (7,) or (N, 7); rows with a NaN give NaN.
        thorax: Thorax frame: a model frame name or a rotation base←frame
            with x forward, y left, z up; ``None``: the base frame with
            ``arm.up`` as superior.
        side: ``"right"`` or ``"left"``; ``None``: from the side of the
            thorax's mid-sagittal plane the shoulder is on.
        gimbal_lock: Half-width [rad] of the flagged region around elevation 0 and π.

    Returns:
        The angles [rad], the gimbal-lock flags and the side.

    Raises:
        ModelError: The side cannot be inferred, or the thorax's anterior
            axis cannot be found.
        InputError: Bad shapes or arguments.
    """
    model = IsbModel(arm, thorax, side)
    qa = np.asarray(q, dtype=float)
    single = qa.ndim == 1
    qs = np.atleast_2d(qa)
    if qs.ndim != 2 or qs.shape[1] != 7:
        raise InputError(f"q must have shape (7,) or (N, 7) [rad], got {qa.shape}")
    n = qs.shape[0]
    out = np.full((n, 7), np.nan)
    carrying = np.full(n, np.nan)
    twist = np.full(n, np.nan)
    lock = np.zeros(n, dtype=bool)
    for k in np.flatnonzero(np.all(np.isfinite(qs), axis=1)):
        h, f, hand = model.rotations(qs[k])
        a, elev, g = _yxy(h)
        flex, carry, pro = _zxy(h.T @ f)
        wflex, wdev, wtw = _zxy(f.T @ hand)
        out[k] = (a, elev, g, flex, pro, wflex, wdev)
        carrying[k], twist[k] = carry, wtw
        lock[k] = elev < gimbal_lock or elev > math.pi - gimbal_lock
    if single:
        return IsbAngles(out[0], lock[0], model.side, extra={"carrying_angle": carrying[0], "wrist_axial": twist[0]})
    return IsbAngles(out, lock, model.side, extra={"carrying_angle": carrying, "wrist_axial": twist})


#: Half the distance between the humeral epicondyles [m] of the virtual
#: elbow markers (adult elbow width about 6–7 cm), and between the radial and
#: ulnar styloids [m] of the virtual wrist markers (wrist width about 5–6 cm).
EPICONDYLE_HALF_WIDTH = 0.032
STYLOID_HALF_WIDTH = 0.027

#: Names of the virtual markers of :func:`virtual_markers`.
VIRTUAL_MARKERS = (
    "shoulder", "elbow", "wrist", "hand", "elbow_lateral", "elbow_medial", "wrist_radial", "wrist_ulnar",
)  # fmt: skip


def virtual_markers(arm: ArmModel, q: npt.ArrayLike, thorax=None, side: str | None = None, axes: str = "base") -> dict:
    """Virtual anatomical markers of configurations, for OpenSim's inverse kinematics.

    ``shoulder`` (gleno-humeral centre), ``elbow`` (elbow point), ``wrist``
    (wrist centre), ``hand`` (origin of the hand frame), ``elbow_lateral`` /
    ``elbow_medial`` (epicondyles: the elbow point ± :data:`EPICONDYLE_HALF_WIDTH`
    along the humerus's lateral axis ``Z_h``), ``wrist_radial`` /
    ``wrist_ulnar`` (styloids: the wrist centre ± :data:`STYLOID_HALF_WIDTH`
    along the forearm's radial axis ``Z_f``), the axes of :func:`isb_angles`.

    Args:
        arm: The arm model.
        q: Joint angles [rad], shape (N, 7); NaN rows give NaN markers.
        thorax: As in :func:`isb_angles`.
        side: As in :func:`isb_angles`.
        axes: ``"base"``: positions in the base frame; ``"opensim"``: in the
            ISB thorax axes (x anterior, y up, z right, OpenSim's ground
            convention) from the thorax origin (the base origin by default).

    Returns:
        Marker name → positions [m], each shape (N, 3), in :data:`VIRTUAL_MARKERS` order.
    """
    if axes not in ("base", "opensim"):
        raise InputError(f"axes {axes!r} is not one of ['base', 'opensim']")
    model = IsbModel(arm, thorax, side)
    qs = np.asarray(q, dtype=float)
    if qs.ndim != 2 or qs.shape[1] != 7:
        raise InputError(f"q must have shape (N, 7) [rad], got {qs.shape}")
    n = qs.shape[0]
    out = {m: np.full((n, 3), np.nan) for m in VIRTUAL_MARKERS}
    back = model.to_thorax.T  # mirrored thorax coordinates → base axes (orthogonal)
    ids = arm.joint_ids
    for k in np.flatnonzero(np.all(np.isfinite(qs), axis=1)):
        h, f, _ = model.rotations(qs[k])
        data = arm.forward(qs[k])
        e = data.oMi[ids[2]].act(arm.elbow_in_upper_arm)
        w = data.oMi[ids[6]].act(arm.wrist_in_last)
        lateral = back @ h[:, 2]
        radial = back @ f[:, 2]
        pts = {
            "shoulder": arm.shoulder_position, "elbow": e, "wrist": w, "hand": data.oMf[arm.hand_frame_id].translation,
            "elbow_lateral": e + EPICONDYLE_HALF_WIDTH * lateral, "elbow_medial": e - EPICONDYLE_HALF_WIDTH * lateral,
            "wrist_radial": w + STYLOID_HALF_WIDTH * radial, "wrist_ulnar": w - STYLOID_HALF_WIDTH * radial,
        }  # fmt: skip
        for m, p in pts.items():
            out[m][k] = p if axes == "base" else model.rt.T @ (p - model.origin)
    return out
