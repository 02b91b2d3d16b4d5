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

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..angles import wrap
from ..checks import as_float_array
from ..constants import DEFAULT_GRAVITY
from ..exceptions import ArmikError, FrameNotFound, InputError, ModelError
from .anthropometry import generate_urdf
from .meshes import prepare_visual_urdf
from .packages import package_dirs
from .setup_schema import SetupTables, load_setup_tables
from .sensors import Accelerometer, AccelerometerPlacement, checked_placement, checked_sensor_list, sensor_geometry
from .srs import SRS_TOLERANCE, axis_local, check_chain, choose_joints, srs_geometry
from .urdf import load_urdf, lock_values, se3_from_xyz_rpy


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
        self._where = str(urdf_path) if urdf_path is not None else "the built-in arm"
        self._srs_tolerance = srs_tolerance
        self._set_gravity(gravity)
        self._reduce(choose_joints(full_model, joints, self._where), locked)
        self._set_hand_frame(hand_frame)
        self._set_segments(srs_tolerance)
        self.accelerometers = self._attach_accelerometers(accelerometers)

    # ------------------------------------------------------------- construction
    def _set_gravity(self, gravity: npt.ArrayLike) -> None:
        """:attr:`gravity` and :attr:`up` from the base-frame gravity vector [m/s²], checked."""
        gravity = as_float_array(gravity, "gravity").reshape(-1)
        if gravity.shape != (3,) or not np.all(np.isfinite(gravity)) or np.linalg.norm(gravity) < 1e-6:
            raise InputError(f"gravity must be a finite non-zero 3-vector in the base frame [m/s²], got {gravity!r}")
        self.gravity = gravity
        self.up = -gravity / np.linalg.norm(gravity)

    def _reduce(self, joints: list[str], locked: dict[str, float] | None) -> None:
        """The reduced model of the seven ``joints``: every other joint locked (neutral or ``locked``)."""
        full_model = self._full_model
        others = [full_model.names[i] for i in range(1, full_model.njoints) if full_model.names[i] not in joints]
        q_ref = pin.neutral(full_model)
        self.locked = lock_values(full_model, q_ref, dict(locked or {}), others, joints, self._where)
        self._lock_ids = [full_model.getJointId(j) for j in others]
        self._q_ref = q_ref
        model = pin.buildReducedModel(full_model, self._lock_ids, q_ref) if self._lock_ids else pin.Model(full_model)
        model.gravity = pin.Motion(self.gravity, np.zeros(3))
        self.joint_names = tuple(joints)
        # Joint order in the reduced model equals chain order, so q is indexed
        # like joint_names.
        self._joint_ids = check_chain(model, joints, self._where)
        self._axes_local = [axis_local(model.joints[jid]) for jid in self._joint_ids]
        self.model = model
        self.data = model.createData()
        self.nq = 7
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self._frame_names = [f.name for f in model.frames]

    def _set_hand_frame(self, hand_frame: str) -> None:
        """The measured hand frame, checked to be moved by the last arm joint."""
        self.hand_frame = hand_frame
        self.hand_frame_id = self.frame_id(hand_frame)
        parent = self.model.frames[self.hand_frame_id].parentJoint
        if parent != self._joint_ids[6]:
            raise ModelError(
                f"hand frame {hand_frame!r} is moved by joint {self.model.names[parent]!r}, not by the last arm "
                f"joint {self.joint_names[6]!r} (in {self._where})"
            )

    def _set_segments(self, srs_tolerance: float) -> None:
        """Shoulder and wrist centres, segment lengths and their points in the joint frames."""
        geo, _, _ = srs_geometry(self.model, self.data, self._joint_ids, self._axes_local, list(self.joint_names),
                                 self._where, srs_tolerance)  # fmt: skip
        self.shoulder_position = geo.shoulder
        self.upper_arm_length = geo.upper_arm_length
        self.forearm_length = geo.forearm_length
        self.elbow_axial_offset = geo.elbow_axial_offset
        self._elbow_neutral = geo.elbow
        self.elbow_in_upper_arm = self.data.oMi[self._joint_ids[2]].actInv(geo.elbow)
        self.wrist_in_last = self.data.oMi[self._joint_ids[6]].actInv(geo.wrist)
        pin.updateFramePlacements(self.model, self.data)
        self.wrist_in_hand = self.data.oMf[self.hand_frame_id].actInv(geo.wrist)

    def _attach_accelerometers(self, accelerometers: list | None) -> tuple[Accelerometer, ...]:
        """The two sensors: existing frames or placements added as frames, checked to be on the upper arm."""
        sensor_ids = [
            self.frame_id(acc) if isinstance(acc, str) else self._add_frame(checked_placement(acc, "AB"[k]))
            for k, acc in enumerate(checked_sensor_list(accelerometers))
        ]
        self.data = self.model.createData()
        self._frame_names = [f.name for f in self.model.frames]
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        upper_arm = self.data.oMi[self._joint_ids[2]]
        axis_world = (self.shoulder_position - self._elbow_neutral) / self.upper_arm_length
        sensors = []
        for fid in sensor_ids:
            frame = self.model.frames[fid]
            if frame.parentJoint != self._joint_ids[2]:
                raise ModelError(
                    f"accelerometer {frame.name!r} is moved by joint {self.model.names[frame.parentJoint]!r}; "
                    f"it must be on the upper arm, moved by {self.joint_names[2]!r} (in {self._where})"
                )
            sensors.append(sensor_geometry(frame.name, fid, self.data.oMf[fid], self.shoulder_position, axis_world,
                                           upper_arm))  # fmt: skip
        return tuple(sensors)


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
        return cls.from_setup_tables(load_setup_tables(toml_path))

    @classmethod
    def from_setup_tables(cls, setup: SetupTables) -> ArmModel:
        """The arm a parsed setup describes (what :meth:`armik_pin.model.setup.Setup.build_model` returns).

        Args:
            setup: The setup's tables (a :class:`~armik_pin.model.setup.Setup` too).

        Returns:
            The arm model (the shipped arm when the setup names no URDF).

        Raises:
            ModelError: The URDF, joints, frames or links do not fit (the
                message lists what exists and names the setup file).
        """
        try:
            return cls._from_tables(setup)
        except ArmikError as exc:
            # Name the setup file too: its keys chose the joints and frames at fault.
            if setup.path is not None and str(setup.path) not in str(exc):
                exc.args = (f"{exc} (setup {setup.path})",) + exc.args[1:]
            raise

    @classmethod
    def _from_tables(cls, setup: SetupTables) -> ArmModel:
        accs = list(setup.accelerometers) if setup.accelerometers is not None else None
        joints = list(setup.joints) if setup.joints is not None else None
        locked = dict(setup.locked) or None
        if setup.urdf is not None:
            return cls.from_urdf(setup.urdf, joints=joints, hand_frame=setup.hand_frame, gravity=setup.gravity,
                                 accelerometers=accs, locked=locked)  # fmt: skip
        if joints is None and setup.hand_frame == "hand" and tuple(setup.gravity) == DEFAULT_GRAVITY and not locked:
            return cls.default(accelerometers=accs)
        xml = generate_urdf()
        return cls(pin.buildModelFromXML(xml), xml, None, joints, setup.hand_frame, setup.gravity, accs, locked=locked)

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
    def _add_frame(self, acc: AccelerometerPlacement) -> int:
        bodies = [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]
        if acc.parent not in bodies:
            raise FrameNotFound(acc.parent, bodies, f"{self._where} (parent link of accelerometer {acc.name!r})")
        if acc.name in self._frame_names:
            raise ModelError(f"accelerometer frame {acc.name!r} already exists in {self._where}")
        pid = self.model.getFrameId(acc.parent, pin.FrameType.BODY)
        parent = self.model.frames[pid]
        placement = parent.placement * se3_from_xyz_rpy(acc.xyz, acc.rpy)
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
        (:func:`armik_pin.model.meshes.prepare_visual_urdf`).
        """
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
    return wrap(np.asarray(x, dtype=float), center)
