"""The arm model: a 7-joint S-R-S human arm loaded into Pinocchio.

:class:`ArmModel` wraps a reduced Pinocchio model of the seven arm joints
(every other joint of the URDF is locked at its neutral value) and derives,
from the model alone, everything the estimators need: shoulder centre,
segment lengths, wrist centre in the hand frame, the "up" direction and the
accelerometer geometry. Nothing assumes the paper's frame, a z-up world, a
shoulder at the origin or a hand frame at the wrist centre.

All positions are in the model's base frame (the URDF root link) in metres,
angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..constants import DEFAULT_GRAVITY
from .anthropometry import JOINT_NAMES, generate_urdf
from ..exceptions import FrameNotFound, InputError, JointNotFound, ModelError, NotSRSError

#: Largest distance [m] by which three joint axes may miss a common point and
#: still count as a spherical joint (URDF files print about 6 digits).
SRS_TOLERANCE = 1e-5

_REVOLUTE_SHORTNAMES = (
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
)


def build_pinocchio_model(xml: str, where: str) -> pin.Model:
    """A Pinocchio model from URDF text; a parse error names ``where`` and keeps urdfdom's reason.

    urdfdom prints its reasons (``link 'upper_arm' is not unique``) on the
    process's standard error; they are captured into the message instead.

    Args:
        xml: The URDF text.
        where: The file (or description) for messages.

    Raises:
        ModelError: The text is not a valid URDF model.
    """
    from ..io.textfile import native_stderr_captured

    try:
        with native_stderr_captured() as printed:
            model = pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError) as exc:
        reasons = [ln[len("Error:") :].strip() if ln.startswith("Error:") else ln for ln in printed]
        reasons = [r for r in reasons if r and not (r.startswith("at line ") and " in " in r)]
        detail = "; ".join(dict.fromkeys(reasons)) or str(exc).strip()
        raise ModelError(f"cannot parse URDF {where}: {detail}") from None
    return model


@dataclass(frozen=True)
class AccelerometerPlacement:
    """An accelerometer added to the model by placement.

    Attributes:
        name: Frame name to create.
        parent: Name of the link (URDF link / Pinocchio body frame) it is fixed to.
        xyz: Position in the parent link frame [m].
        rpy: Orientation in the parent link frame, URDF roll-pitch-yaw [rad].
    """

    name: str
    parent: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Accelerometer:
    """An accelerometer of the model (derived geometry, read-only).

    Attributes:
        name: Pinocchio frame name.
        frame_id: Pinocchio frame index in :attr:`ArmModel.model`.
        distance: Distance from the shoulder centre along the upper-arm axis,
            towards the elbow [m].
        axis: Unit vector from the elbow towards the shoulder, in the sensor
            frame (constant: the sensor is fixed to the upper arm).
        offset: Position of the sensor origin relative to the shoulder-elbow
            line, perpendicular to it, in the sensor frame [m] (zero for a
            sensor on the axis).
        position_upper_arm: Sensor origin in the upper-arm joint frame [m].
    """

    name: str
    frame_id: int
    distance: float
    axis: np.ndarray
    offset: np.ndarray
    position_upper_arm: np.ndarray


def _rpy_se3(xyz: npt.ArrayLike, rpy: npt.ArrayLike) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*np.asarray(rpy, dtype=float)), np.asarray(xyz, dtype=float))


def load_urdf(path: str | Path, what: str = "URDF") -> tuple[pin.Model, str, Path]:
    """Parse a URDF file into a Pinocchio model.

    Args:
        path: The file.
        what: What it is, for messages (``"URDF"``, ``"device URDF"``).

    Returns:
        ``(model, xml text, resolved path)``.

    Raises:
        ModelError: The file does not exist or cannot be parsed (keeps
            Pinocchio's message).
    """
    if not isinstance(path, (str, Path)):
        raise InputError(f"path must be a {what} file name (str or Path), got {type(path).__name__} {path!r}")
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{what} file {str(path)!r} does not exist" + (" (it is a directory)" if path.is_dir() else ""))
    from ..io.textfile import read_text

    xml = read_text(path, lambda m: ModelError(f"{path}: {m}"), f"{what} file")
    full = build_pinocchio_model(xml, f"{what} {str(path)!r}" if what != "URDF" else repr(str(path)))
    return full, xml, path.resolve()


def lock_values(full_model: pin.Model, q_ref: np.ndarray, locked: dict, others: list[str], joints: list[str],
                where: str, chain: str = "one of the 7 arm joints") -> dict[str, float]:  # fmt: skip
    """Write locked joints' values into ``q_ref`` (in place) and return them validated.

    Args:
        full_model: The URDF's full Pinocchio model.
        q_ref: Its configuration to write into (neutral elsewhere).
        locked: Joint name -> value [rad or m].
        others: The joints that may be locked (the model's non-chain joints).
        joints: The chain's joints (named in the error when locked).
        where: The file, for messages.
        chain: What ``joints`` are, for messages.
    """
    for j, v in locked.items():
        if j in joints:
            raise ModelError(f"joint {j!r} is {chain} and cannot be locked (in {where})")
        if j not in others:
            raise JointNotFound(j, others, f"{where} (the joints that can be locked)")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ModelError(f"locked value of joint {j!r} must be a finite number [rad or m], got {v!r} (in {where})")
        jid = full_model.getJointId(j)
        iq, nq = full_model.idx_qs[jid], full_model.nqs[jid]
        if nq == 1:
            q_ref[iq] = float(v)
        elif nq == 2:
            q_ref[iq], q_ref[iq + 1] = math.cos(v), math.sin(v)
        else:
            raise ModelError(f"joint {j!r} has {nq} coordinates; only 1-DoF joints can be locked (in {where})")
    return {j: float(v) for j, v in locked.items()}


def _intersect_lines(points: list[np.ndarray], dirs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares point nearest to lines, and each line's distance to it [m]."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for p, d in zip(points, dirs):
        proj = np.eye(3) - np.outer(d, d)
        a += proj
        b += proj @ p
    x = np.linalg.lstsq(a, b, rcond=None)[0]
    dist = np.array([np.linalg.norm((np.eye(3) - np.outer(d, d)) @ (x - p)) for p, d in zip(points, dirs)])
    return x, dist


def _srs_reason(label: str, names: list[str], points: list[np.ndarray], dirs: list[np.ndarray], tol: float) -> str:
    """Why three joint axes are not a spherical joint, in words (for :class:`NotSRSError`).

    When two of the axes meet, the third is named with its distance from
    their meeting point (e.g. an elbow-roll joint 22 cm from the wrist
    centre); otherwise the closest distances between each pair are given.
    """
    pairs = []
    for i, j in ((0, 1), (1, 2), (0, 2)):
        x, dist = _intersect_lines([points[i], points[j]], [dirs[i], dirs[j]])
        pairs.append((float(dist.max()), i, j, x))
    centre = "shoulder centre" if label == "shoulder" else "wrist centre"
    meeting = [p for p in pairs if p[0] <= tol and abs(float(np.cross(dirs[p[1]], dirs[p[2]]) @ np.cross(dirs[p[1]], dirs[p[2]]))) > 1e-12]
    if meeting:
        _, i, j, x = min(meeting, key=lambda p: p[0])
        k = 3 - i - j
        d = float(np.linalg.norm((np.eye(3) - np.outer(dirs[k], dirs[k])) @ (x - points[k])))
        where = "last three" if label == "wrist" else "first three"
        return (
            f"joint {names[k]!r} is {d * 100:.1f} cm from the {centre} (where the axes of {names[i]!r} and "
            f"{names[j]!r} meet): it is not part of a spherical {label}; an S-R-S arm needs the {where} joint axes "
            f"to meet in one point (choose the arm's joints with joints=[...], shoulder to wrist)"
        )
    gaps = ", ".join(f"{names[i]!r}-{names[j]!r} {d * 1000:.1f} mm" for d, i, j, _ in pairs)
    return f"no two of the {label} axes of joints {names} meet (closest distances {gaps}); a spherical {label} needs all three to meet in one point"


_PLACEMENT_FIELDS = ("name", "parent", "xyz", "rpy")


def _placement(spec, label: str) -> AccelerometerPlacement:
    """An accelerometer given as a placement or a dict of its fields, checked.

    Raises:
        ModelError: Another type, unknown or missing fields, or bad values
            (names accelerometer A or B and lists the valid fields).
    """
    what = f"accelerometer {label}"
    if isinstance(spec, dict):
        unknown = sorted(str(k) for k in spec if k not in _PLACEMENT_FIELDS)
        if unknown:
            raise ModelError(f"{what}: unknown field(s) {unknown}; valid fields are {list(_PLACEMENT_FIELDS)}")
        missing = [k for k in ("name", "parent") if k not in spec]
        if missing:
            raise ModelError(f"{what}: missing field(s) {missing}; an accelerometer needs name and parent (xyz, rpy optional)")
        spec = AccelerometerPlacement(**spec)
    if not isinstance(spec, AccelerometerPlacement):
        raise ModelError(
            f"{what} must be a frame name (str), an AccelerometerPlacement or a dict with fields "
            f"{list(_PLACEMENT_FIELDS)}, got {type(spec).__name__} {spec!r}"
        )
    for key in ("name", "parent"):
        value = getattr(spec, key)
        if not isinstance(value, str) or not value:
            raise ModelError(f"{what}: {key} must be a non-empty string, got {value!r}")
    for key, unit in (("xyz", "m"), ("rpy", "rad")):
        try:
            v = np.asarray(getattr(spec, key), dtype=float).reshape(-1)
        except (TypeError, ValueError):
            v = np.array([])
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ModelError(f"{what}: {key} must be 3 finite numbers [{unit}], got {getattr(spec, key)!r}")
    return spec


class ArmModel:
    """A 7-DoF S-R-S arm in Pinocchio with its derived geometry.

    Use :meth:`default`, :meth:`from_urdf` or :meth:`from_setup` to build one.

    Attributes:
        model: Reduced Pinocchio model of the seven arm joints.
        data: Pinocchio data for :attr:`model` (used by the methods here;
            not thread-safe).
        joint_names: The seven joint names, shoulder to wrist.
        lower: Lower joint limits [rad], shape (7,).
        upper: Upper joint limits [rad], shape (7,).
        gravity: Gravity in the base frame [m/s²], shape (3,).
        up: Unit vector against gravity, in the base frame.
        shoulder_position: Shoulder centre in the base frame [m] (fixed).
        upper_arm_length: Shoulder centre to elbow point [m].
        forearm_length: Elbow point to wrist centre [m].
        elbow_axial_offset: Offset of the wrist centre along the elbow axis
            from the elbow point [m] (0 for a planar elbow).
        wrist_in_hand: Wrist centre in the hand frame [m].
        hand_frame: Name of the hand frame.
        accelerometers: The two accelerometers (A nearer the shoulder
            first as given, B second).
        urdf_xml: The URDF text the model was built from.
        urdf_path: The URDF file, or ``None`` for the built-in arm.
    """

    def __init__(
        self,
        full_model: pin.Model,
        urdf_xml: str,
        urdf_path: Path | None,
        joints: list[str] | None,
        hand_frame: str,
        gravity: npt.ArrayLike,
        accelerometers: list | None,
        srs_tolerance: float = SRS_TOLERANCE,
        locked: dict[str, float] | None = None,
    ) -> None:
        self.urdf_xml = urdf_xml
        self.urdf_path = urdf_path
        self._full_model = full_model
        where = str(urdf_path) if urdf_path is not None else "the built-in arm"
        self._where = where
        self._srs_tolerance = srs_tolerance

        from ..checks import as_float_array

        gravity = as_float_array(gravity, "gravity").reshape(-1)
        if gravity.shape != (3,) or not np.all(np.isfinite(gravity)) or np.linalg.norm(gravity) < 1e-6:
            raise InputError(f"gravity must be a finite non-zero 3-vector in the base frame [m/s²], got {gravity!r}")
        self.gravity = gravity
        self.up = -gravity / np.linalg.norm(gravity)

        # --- pick the seven joints and lock the rest -------------------------
        all_joints = [full_model.names[i] for i in range(1, full_model.njoints)]
        if joints is None:
            if len(all_joints) == 7:
                joints = all_joints
            elif all(j in all_joints for j in JOINT_NAMES):
                joints = list(JOINT_NAMES)
            else:
                raise ModelError(
                    f"{where} has {len(all_joints)} moving joints; name the 7 arm joints "
                    f"(shoulder to wrist) with joints=[...]; available: {all_joints}"
                )
        joints = list(joints)
        if len(joints) != 7:
            raise ModelError(f"joints must name exactly 7 joints (shoulder to wrist), got {len(joints)}: {joints}")
        for j in joints:
            if j not in all_joints:
                raise JointNotFound(j, all_joints, where)
        if len(set(joints)) != 7:
            raise ModelError(f"joints {joints} name a joint twice")
        for j in joints:
            jm = full_model.joints[full_model.getJointId(j)]
            if jm.shortname() not in _REVOLUTE_SHORTNAMES:
                kind = "continuous (unbounded revolute)" if jm.shortname().startswith("JointModelRUB") else jm.shortname()
                raise ModelError(
                    f"joint {j!r} in {where} is {kind}; the 7 arm joints must be revolute joints with limits"
                )
        lock = [full_model.getJointId(j) for j in all_joints if j not in joints]
        q_ref = pin.neutral(full_model)
        self.locked = lock_values(full_model, q_ref, dict(locked or {}), [j for j in all_joints if j not in joints],
                                   joints, where)  # fmt: skip
        self._lock_ids = lock
        self._q_ref = q_ref
        model = pin.buildReducedModel(full_model, lock, q_ref) if lock else pin.Model(full_model)
        model.gravity = pin.Motion(gravity, np.zeros(3))
        self.joint_names = tuple(joints)
        ids = [model.getJointId(j) for j in joints]
        for k in range(1, 7):
            if model.parents[ids[k]] != ids[k - 1]:
                parent = model.names[model.parents[ids[k]]]
                raise ModelError(
                    f"joints must form a serial chain shoulder to wrist: the parent of {joints[k]!r} "
                    f"is {parent!r}, not {joints[k - 1]!r} (in {where})"
                )
        if model.nq != 7:
            raise ModelError(f"reduced model has nq={model.nq}, expected 7")
        # Joint order in the reduced model equals chain order, so q is indexed
        # like joint_names.
        self._joint_ids = ids
        self.model = model
        self.data = model.createData()
        self.nq = 7
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        for k, j in enumerate(joints):
            lo, hi = self.lower[k], self.upper[k]
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ModelError(f"joint {j!r} in {where} has no usable limits (lower={lo}, upper={hi})")

        # --- frames ------------------------------------------------------------
        self._frame_names = [f.name for f in model.frames]
        self.hand_frame = hand_frame
        self.hand_frame_id = self.frame_id(hand_frame)
        if model.frames[self.hand_frame_id].parentJoint != ids[6]:
            raise ModelError(
                f"hand frame {hand_frame!r} is moved by joint "
                f"{model.names[model.frames[self.hand_frame_id].parentJoint]!r}, not by the last arm "
                f"joint {joints[6]!r} (in {where})"
            )

        # --- S-R-S geometry at the neutral configuration ----------------------
        q0 = pin.neutral(model)
        pin.forwardKinematics(model, self.data, q0)
        pts, dirs = [], []
        for jid in ids:
            m = self.data.oMi[jid]
            pts.append(m.translation.copy())
            dirs.append(m.rotation @ self._axis_local(jid))
        self._axes_local = [self._axis_local(j) for j in ids]
        # Independence of each group's axes at generic configurations inside the
        # limits (a z-y-z group is singular at q = 0 yet a valid spherical joint).
        generic = []
        for frac in (0.3819660112501051, 0.7236067977499789):
            pin.forwardKinematics(model, self.data, self.lower + frac * (self.upper - self.lower))
            generic.append([self.data.oMi[jid].rotation @ self._axis_local(jid) for jid in ids])
        pin.forwardKinematics(model, self.data, q0)
        for group, label in (((0, 1, 2), "shoulder"), ((4, 5, 6), "wrist")):
            x, dist = _intersect_lines([pts[i] for i in group], [dirs[i] for i in group])
            names = [joints[i] for i in group]
            # Axes that miss a common point first: the more telling reason.
            if dist.max() > srs_tolerance:
                worst = names[int(np.argmax(dist))]
                reason = _srs_reason(label, names, [pts[i] for i in group], [dirs[i] for i in group], srs_tolerance)
                raise NotSRSError(
                    f"not an S-R-S arm ({where}): {reason} (the best common point misses joint {worst!r} by "
                    f"{dist.max() * 1000:.3f} mm; tolerance {srs_tolerance * 1000:.3f} mm)",
                    names,
                    float(dist.max()),
                )
            det = max(abs(np.linalg.det(np.array([g[i] for i in group]))) for g in generic)
            if det < 1e-6:
                raise NotSRSError(
                    f"the {label} axes of joints {names} in {where} are coplanar or parallel; a spherical "
                    f"{label} needs three independent axes",
                    names,
                    0.0,
                )
            if label == "shoulder":
                shoulder = x
            else:
                wrist = x
        self.shoulder_position = shoulder
        # Elbow point: foot of the shoulder centre on the elbow axis.
        p4, d4 = pts[3], dirs[3]
        elbow = p4 + d4 * float(d4 @ (shoulder - p4))
        self.upper_arm_length = float(np.linalg.norm(elbow - shoulder))
        self.forearm_length = float(np.linalg.norm(wrist - elbow))
        self.elbow_axial_offset = float(d4 @ (wrist - elbow))
        if self.upper_arm_length < 1e-4:
            raise NotSRSError(
                f"the elbow axis of joint {joints[3]!r} passes through the shoulder centre in {where}",
                [joints[3]],
                self.upper_arm_length,
            )
        if np.linalg.norm((np.eye(3) - np.outer(d4, d4)) @ (wrist - elbow)) < 1e-4:
            raise NotSRSError(
                f"the elbow axis of joint {joints[3]!r} passes through the wrist centre in {where}",
                [joints[3]],
                0.0,
            )
        o3 = self.data.oMi[ids[2]]
        o6 = self.data.oMi[ids[6]]
        self.elbow_in_upper_arm = o3.actInv(elbow)
        self.wrist_in_last = o6.actInv(wrist)
        pin.updateFramePlacements(model, self.data)
        self.wrist_in_hand = self.data.oMf[self.hand_frame_id].actInv(wrist)
        self._axes_neutral = np.array(dirs)
        self._points_neutral = np.array(pts)

        # --- accelerometers -----------------------------------------------------
        if accelerometers is None:
            accelerometers = ["acc_a", "acc_b"]
        if isinstance(accelerometers, (str, dict, AccelerometerPlacement)) or not hasattr(accelerometers, "__iter__"):
            raise ModelError(
                f"accelerometers must be a list of two items (A, B), each a frame name, an AccelerometerPlacement "
                f"or a dict, got {type(accelerometers).__name__} {accelerometers!r}"
            )
        accelerometers = list(accelerometers)
        if len(accelerometers) != 2:
            raise ModelError(f"the method needs exactly two accelerometers, got {len(accelerometers)}")
        sensor_ids = []
        for k, acc in enumerate(accelerometers):
            sensor_ids.append(
                self.frame_id(acc) if isinstance(acc, str) else self._add_frame(_placement(acc, "AB"[k]))
            )
        self.data = self.model.createData()
        self._frame_names = [f.name for f in self.model.frames]
        sensors = []
        pin.framesForwardKinematics(self.model, self.data, q0)
        axis_world = (shoulder - elbow) / self.upper_arm_length
        for fid in sensor_ids:
            frame = self.model.frames[fid]
            if frame.parentJoint != ids[2]:
                raise ModelError(
                    f"accelerometer {frame.name!r} is moved by joint {self.model.names[frame.parentJoint]!r}; "
                    f"it must be on the upper arm, moved by {joints[2]!r} (in {where})"
                )
            om = self.data.oMf[fid]
            p = om.translation
            dist = float((p - shoulder) @ (-axis_world))
            perp = (p - shoulder) - (-axis_world) * dist
            sensors.append(
                Accelerometer(
                    name=frame.name,
                    frame_id=fid,
                    distance=dist,
                    axis=om.rotation.T @ axis_world,
                    offset=om.rotation.T @ perp,
                    position_upper_arm=o3.actInv(p),
                )
            )
        self.accelerometers = tuple(sensors)

    # ------------------------------------------------------------------ builders
    @classmethod
    def default(cls, accelerometers: list | None = None) -> ArmModel:
        """The shipped right arm (``urdf/human_arm.urdf``, z up, gravity -z).

        The text is produced by :func:`armik_pin.model.anthropometry.generate_urdf`,
        which also wrote the shipped file (a test checks they are identical).

        Args:
            accelerometers: As in :meth:`from_urdf`; ``None`` means the
                shipped on-axis frames ``acc_a`` and ``acc_b``.
        """
        xml = generate_urdf()
        return cls(pin.buildModelFromXML(xml), xml, None, None, "hand", DEFAULT_GRAVITY, accelerometers)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        joints: list[str] | None = None,
        hand_frame: str = "hand",
        gravity: npt.ArrayLike = DEFAULT_GRAVITY,
        accelerometers: list | None = None,
        srs_tolerance: float = SRS_TOLERANCE,
        locked: dict[str, float] | None = None,
    ) -> ArmModel:
        """Load an arm from a URDF file.

        Args:
            path: URDF file.
            joints: The 7 arm joints, shoulder to wrist; every other joint is
                locked at its neutral value. ``None``: the URDF's joints when
                it has exactly seven, else the default joint names.
            hand_frame: Frame whose pose is measured (URDF link name).
            gravity: Gravity in the base frame [m/s²].
            accelerometers: Two items, each a frame name or an
                :class:`AccelerometerPlacement` (or a dict with its fields);
                ``None`` means the frames ``acc_a`` and ``acc_b``.
            srs_tolerance: Largest distance [m] by which the shoulder (wrist)
                axes may miss a common point.
            locked: Values [rad or m] of non-arm joints (e.g. the trunk
                posture of a whole-body model); the others stay neutral.

        Returns:
            The arm model.

        Raises:
            ModelError: The file cannot be parsed or is not an S-R-S arm.
        """
        full, xml, resolved = load_urdf(path)
        return cls(full, xml, resolved, joints, hand_frame, gravity, accelerometers, srs_tolerance, locked)

    @classmethod
    def from_setup(cls, toml_path: str | Path) -> ArmModel:
        """Load an arm from a setup TOML file (see the README).

        Args:
            toml_path: Setup file with a ``[model]`` table and two
                ``[[accelerometer]]`` tables.

        Returns:
            The arm model.
        """
        from .setup import load_setup

        setup = load_setup(toml_path)
        return setup.build_model()

    def with_accelerometers(self, accelerometers: list) -> ArmModel:
        """The same arm with other accelerometers (e.g. to compare sensor placements).

        Args:
            accelerometers: Two items, as in :meth:`from_urdf` (frame names of
                the URDF or :class:`AccelerometerPlacement`).

        Returns:
            A new model (same URDF, joints, hand frame and gravity).
        """
        return ArmModel(
            self._full_model, self.urdf_xml, self.urdf_path, list(self.joint_names), self.hand_frame, self.gravity,
            accelerometers, self._srs_tolerance,
        )  # fmt: skip

    # ------------------------------------------------------------------ helpers
    def _axis_local(self, jid: int) -> np.ndarray:
        jm = self.model.joints[jid] if hasattr(self, "model") else None
        name = jm.shortname() if jm is not None else None
        if name is None:
            raise ModelError("internal: model not built")
        if name == "JointModelRX":
            return np.array([1.0, 0.0, 0.0])
        if name == "JointModelRY":
            return np.array([0.0, 1.0, 0.0])
        if name == "JointModelRZ":
            return np.array([0.0, 0.0, 1.0])
        axis = np.asarray(jm.extract().axis, dtype=float)
        return axis / np.linalg.norm(axis)

    def _add_frame(self, acc: AccelerometerPlacement) -> int:
        bodies = [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]
        if acc.parent not in bodies:
            raise FrameNotFound(acc.parent, bodies, f"{self._where} (parent link of accelerometer {acc.name!r})")
        if acc.name in self._frame_names:
            raise ModelError(f"accelerometer frame {acc.name!r} already exists in {self._where}")
        pid = self.model.getFrameId(acc.parent, pin.FrameType.BODY)
        parent = self.model.frames[pid]
        placement = parent.placement * _rpy_se3(acc.xyz, acc.rpy)
        fid = self.model.addFrame(pin.Frame(acc.name, parent.parentJoint, pid, placement, pin.FrameType.OP_FRAME))
        self._frame_names.append(acc.name)
        return fid

    @property
    def frame_names(self) -> list[str]:
        """Names of all frames of the reduced model."""
        return list(self._frame_names)

    def frame_id(self, name: str) -> int:
        """Index of a frame by name.

        Raises:
            FrameNotFound: The frame does not exist (the message lists those that do).
        """
        if name not in self._frame_names:
            raise FrameNotFound(name, self._frame_names, self._where)
        return self.model.getFrameId(name)

    def check_q(self, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
        """Validate one configuration.

        Args:
            q: Joint angles [rad], shape (7,).
            name: Argument name for the error message.

        Returns:
            ``q`` as a float array of shape (7,).
        """
        from ..checks import as_float_array

        q = as_float_array(q, name)
        if q.shape != (7,):
            raise InputError(f"{name} must have shape (7,) (one angle per joint {list(self.joint_names)}), got {q.shape}")
        if not np.all(np.isfinite(q)):
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(q))]
            raise InputError(f"{name} is not finite at joints {bad}")
        return q

    def within_limits(self, q: npt.ArrayLike, tol: float = 0.0) -> np.ndarray:
        """Whether configurations are inside the joint limits.

        Args:
            q: Joint angles [rad], shape (7,) or (N, 7).
            tol: Margin [rad] allowed outside the limits.

        Returns:
            Boolean array, shape () or (N,).
        """
        q = np.asarray(q, dtype=float)
        return np.all((q >= self.lower - tol) & (q <= self.upper + tol), axis=-1)

    def random_configurations(self, n: int, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """Uniform random configurations inside the limits.

        Args:
            n: Number of configurations.
            rng: Seeded random generator.
            margin: Distance [rad] kept from each limit.

        Returns:
            Joint angles [rad], shape (n, 7).
        """
        return rng.uniform(self.lower + margin, self.upper - margin, size=(n, 7))

    # ------------------------------------------------------------ kinematics
    def forward(self, q: npt.ArrayLike) -> pin.Data:
        """Run ``framesForwardKinematics`` at ``q`` and return :attr:`data`."""
        pin.framesForwardKinematics(self.model, self.data, self.check_q(q))
        return self.data

    def frame_placement(self, q: npt.ArrayLike, frame: str) -> pin.SE3:
        """Pose of a frame in the base frame (translation in m)."""
        fid = self.frame_id(frame)
        return self.forward(q).oMf[fid].copy()

    def hand_pose(self, q: npt.ArrayLike) -> pin.SE3:
        """Pose of the hand frame in the base frame (translation in m)."""
        return self.forward(q).oMf[self.hand_frame_id].copy()

    def elbow_position(self, q: npt.ArrayLike) -> np.ndarray:
        """Elbow point (on the elbow axis, nearest the shoulder centre) in the base frame [m]."""
        return self.forward(q).oMi[self._joint_ids[2]].act(self.elbow_in_upper_arm)

    def wrist_position(self, q: npt.ArrayLike) -> np.ndarray:
        """Wrist centre (where the three distal axes meet) in the base frame [m]."""
        return self.forward(q).oMi[self._joint_ids[6]].act(self.wrist_in_last)

    def joint_axes(self, q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Joint axes at ``q``.

        Returns:
            (points, directions): a point on each axis [m] and its unit
            direction, both in the base frame, shape (7, 3).
        """
        data = self.forward(q)
        pts = np.array([data.oMi[j].translation for j in self._joint_ids])
        dirs = np.array([data.oMi[j].rotation @ a for j, a in zip(self._joint_ids, self._axes_local)])
        return pts, dirs

    def batch_forward(self, q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Placements of the seven joint frames for many configurations at once.

        The recursion of ``pinocchio.forwardKinematics``
        (``oMi[j] = oMi[parent(j)] · jointPlacements[j] · exp(axis_j q_j)``),
        vectorised over samples with NumPy; NaN rows give NaN placements.

        Args:
            q: Joint angles [rad], shape (N, 7) or (7,).

        Returns:
            ``(rotations, positions)``: base←joint rotations, shape (N, 7, 3, 3),
            and joint-frame origins in the base frame [m], shape (N, 7, 3).
        """
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            q = q[None]
        if q.ndim != 2 or q.shape[1] != 7:
            raise InputError(f"q must have shape (N, 7) (one angle per joint {list(self.joint_names)}), got {q.shape}")
        n = q.shape[0]
        rots = np.empty((n, 7, 3, 3))
        pos = np.empty((n, 7, 3))
        r_parent = np.broadcast_to(np.eye(3), (n, 3, 3))
        p_parent = np.zeros((n, 3))
        for k, jid in enumerate(self._joint_ids):
            placement = self.model.jointPlacements[jid]
            p_parent = p_parent + r_parent @ placement.translation
            u = self._axes_local[k]
            c, s = np.cos(q[:, k]), np.sin(q[:, k])
            # Rodrigues for a unit axis: R = c I + s [u]x + (1 - c) u u^T.
            ux = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
            rj = c[:, None, None] * np.eye(3) + s[:, None, None] * ux + (1.0 - c)[:, None, None] * np.outer(u, u)
            r_parent = (r_parent @ placement.rotation) @ rj
            rots[:, k] = r_parent
            pos[:, k] = p_parent
        return rots, pos

    def segment_rotations(self, q: npt.ArrayLike) -> dict[str, np.ndarray]:
        """Orientations of the three arm segments for many configurations.

        The segments follow from the model's chain, not from frame names:

        * ``"upper_arm"``: the frame of the third joint (the last shoulder
          joint), which every upper-arm link is fixed to;
        * ``"forearm"``: the frame of the fifth joint (moved by elbow flexion
          and pronation-supination: the radius side that carries the hand);
        * ``"hand"``: the measured hand frame (:attr:`hand_frame`).

        Args:
            q: Joint angles [rad], shape (N, 7) or (7,).

        Returns:
            Segment name → base←segment rotations, shape (N, 3, 3).
        """
        rots, _ = self.batch_forward(q)
        hand = self.model.frames[self.hand_frame_id].placement.rotation
        return {"upper_arm": rots[:, 2], "forearm": rots[:, 4], "hand": rots[:, 6] @ hand}

    def hand_poses(self, q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Hand-frame poses for many configurations.

        Args:
            q: Joint angles [rad], shape (N, 7) or (7,).

        Returns:
            ``(positions, rotations)``: hand-frame origins in the base frame
            [m], shape (N, 3), and base←hand rotations, shape (N, 3, 3).
        """
        rots, pos = self.batch_forward(q)
        m = self.model.frames[self.hand_frame_id].placement
        return pos[:, 6] + rots[:, 6] @ m.translation, rots[:, 6] @ m.rotation

    def elbow_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """Elbow points (as :meth:`elbow_position`) for many configurations, base frame [m], shape (N, 3)."""
        rots, pos = self.batch_forward(q)
        return pos[:, 2] + rots[:, 2] @ self.elbow_in_upper_arm

    def wrist_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """Wrist centres (as :meth:`wrist_position`) for many configurations, base frame [m], shape (N, 3)."""
        rots, pos = self.batch_forward(q)
        return pos[:, 6] + rots[:, 6] @ self.wrist_in_last

    @property
    def joint_axes_local(self) -> np.ndarray:
        """Each joint's axis in its own joint frame (unit vectors), shape (7, 3)."""
        return np.array(self._axes_local)

    @property
    def joint_ids(self) -> tuple[int, ...]:
        """Pinocchio joint indices of the seven joints in :attr:`model`."""
        return tuple(self._joint_ids)

    def frame_jacobian(
        self, q: npt.ArrayLike, frame: str, reference: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED
    ) -> np.ndarray:
        """Frame Jacobian (6, 7): linear [m/rad] then angular [1] rows.

        Args:
            q: Joint angles [rad].
            frame: Frame name.
            reference: Pinocchio reference frame of the result (default:
                at the frame origin, axes of the base frame).
        """
        q = self.check_q(q)
        fid = self.frame_id(frame)
        return pin.computeFrameJacobian(self.model, self.data, q, fid, reference).copy()

    def build_visual_model(self) -> pin.GeometryModel:
        """Visual geometry of the reduced model from the URDF (for viewers).

        Meshes are resolved (``package://`` too), decimated and, when
        missing, drawn as boxes with a warning
        (:func:`armik_pin.viz.meshes.prepare_visual_urdf`).
        """
        from .packages import package_dirs
        from ..viz.meshes import prepare_visual_urdf

        xml = prepare_visual_urdf(self.urdf_xml, self.urdf_path)
        geom = pin.buildGeomFromUrdfString(
            self._full_model, xml, pin.GeometryType.VISUAL, package_dirs=package_dirs(self.urdf_path)
        )
        if self._lock_ids:
            _, geom = pin.buildReducedModel(self._full_model, geom, self._lock_ids, self._q_ref)
        return geom

    def __repr__(self) -> str:
        return (
            f"ArmModel({self._where}, joints={list(self.joint_names)}, l_u={self.upper_arm_length:.4f} m, "
            f"l_f={self.forearm_length:.4f} m, hand={self.hand_frame!r}, "
            f"accelerometers={[a.name for a in self.accelerometers]})"
        )


def angle_wrap(x: npt.ArrayLike, center: npt.ArrayLike = 0.0) -> np.ndarray:
    """Wrap angles [rad] into ``[center - pi, center + pi)``."""
    x = np.asarray(x, dtype=float)
    return (x - center + math.pi) % (2.0 * math.pi) - math.pi + center
