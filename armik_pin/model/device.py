"""The device that holds the hand: a robot or exoskeleton URDF, its encoders
and the grasp.

A :class:`DeviceModel` turns the device's joint readings (encoders, [rad]
for revolute and [m] for prismatic joints) into the pose of the arm's hand
frame in the arm model's base frame::

    hand = base * tool(encoders) * grasp

with ``base`` the device's URDF root in the arm's base frame, ``tool`` the
Pinocchio forward kinematics of the device's ``tool_frame`` and ``grasp``
the arm's hand frame in ``tool_frame``. Both fixed transforms are folded
into the device's Pinocchio model (the root joints' placements and an added
frame ``armik_hand``), so :meth:`DeviceModel.hand_pose` is one
``forwardKinematics`` plus one ``updateFramePlacement`` (a few µs: the
streaming helper of a control loop, see ``benchmarks/bench_calibrate.py``).

Joints of the device URDF that are not device joints (fingers, or the human
chain of a combined URDF) are locked at the values given in ``locked``
(default: neutral). :meth:`DeviceModel.inverse` is the device's inverse
kinematics (damped least squares within the joint limits), used by the
simulator to write encoder columns.

Positions in metres, angles in radians; poses in the arm model's base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..exceptions import FrameNotFound, InputError, JointNotFound, ModelError
from .meshes import prepare_visual_urdf
from .packages import package_dirs as default_dirs
from .urdf import load_urdf, lock_values

#: Name of the frame added to the device model at the arm's hand.
HAND_FRAME = "armik_hand"
#: Largest inverse-kinematics residual (position [m], orientation [rad])
#: for a pose to count as reached.
IK_TOLERANCE = 1e-9
#: Largest distance [m] by which the wrist centre given by a device pose may
#: lie beyond the arm's reach (upper arm + forearm) before the set-up is
#: refused: more means the grasp or base is wrong, not noise.
REACH_MARGIN = 0.02

_SUPPORTED = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
              "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned",
              "JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned")  # fmt: skip


@dataclass
class InverseResult:
    """Device inverse kinematics along a trajectory of hand poses.

    Attributes:
        encoders: Device joint values [rad or m], shape (N, n_joints), in
            the order of :attr:`DeviceModel.joint_names` (NaN where the
            hand pose was missing).
        position_residual: Hand position error after IK [m], shape (N,).
        orientation_residual: Hand orientation error after IK [rad], shape (N,).
        iterations: Gauss-Newton iterations per sample, shape (N,).
    """

    encoders: np.ndarray
    position_residual: np.ndarray
    orientation_residual: np.ndarray
    iterations: np.ndarray

    @property
    def max_position_residual(self) -> float:
        """Largest position residual over the finite samples [m]."""
        r = self.position_residual[np.isfinite(self.position_residual)]
        return float(r.max()) if r.size else 0.0

    @property
    def max_orientation_residual(self) -> float:
        """Largest orientation residual over the finite samples [rad]."""
        r = self.orientation_residual[np.isfinite(self.orientation_residual)]
        return float(r.max()) if r.size else 0.0


class DeviceModel:
    """A robot or exoskeleton holding the arm's hand (see the module docstring).

    Use :meth:`from_urdf` (or a setup's ``[device]`` table,
    :meth:`armik_pin.model.setup.Setup.build_device`).

    Attributes:
        model: Reduced Pinocchio model of the device joints, with ``base``
            folded in (its world is the arm model's base frame) and the
            frame :data:`HAND_FRAME` at the arm's hand.
        data: Pinocchio data of :attr:`model` (not thread-safe).
        joint_names: The device joints, in the encoder order of recordings.
        tool_frame: Name of the device frame that holds the handle.
        base: Device URDF root in the arm's base frame.
        grasp: Arm hand frame in ``tool_frame``.
        locked: Values of the other joints of the URDF [rad or m].
        lower: Lower limits of the device joints, shape (n,).
        upper: Upper limits of the device joints, shape (n,).
        urdf_xml: The URDF text.
        urdf_path: The URDF file (``None`` when built from text).
    """

    def __init__(
        self,
        full_model: pin.Model,
        urdf_xml: str,
        urdf_path: Path | None,
        joints: list[str] | tuple[str, ...],
        tool_frame: str,
        base: pin.SE3 | None = None,
        grasp: pin.SE3 | None = None,
        locked: dict[str, float] | None = None,
        where: str | None = None,
    ) -> None:
        self.urdf_xml = urdf_xml
        self.urdf_path = urdf_path
        self._full_model = full_model
        self._where = where or (str(urdf_path) if urdf_path is not None else "the device URDF")
        w = self._where
        all_joints = [full_model.names[i] for i in range(1, full_model.njoints)]
        joints = list(joints)
        if not joints:
            raise ModelError(f"the device needs at least one joint; {w} has {all_joints}")
        for j in joints:
            if j not in all_joints:
                raise JointNotFound(j, all_joints, f"{w} (device joints)")
        if len(set(joints)) != len(joints):
            dup = sorted({j for j in joints if joints.count(j) > 1})
            raise ModelError(f"device joints {dup} are named twice (in {w})")
        for j in joints:
            kind = full_model.joints[full_model.getJointId(j)].shortname()
            if kind not in _SUPPORTED:
                raise ModelError(f"device joint {j!r} in {w} is {kind}; device joints must be revolute or prismatic")
        others = [j for j in all_joints if j not in joints]
        q_ref = pin.neutral(full_model)
        locked = lock_values(full_model, q_ref, dict(locked or {}), others, joints, f"{w}, [device] locked", "a device joint")
        self.locked = locked
        self._lock_ids = [full_model.getJointId(j) for j in others]
        self._q_ref = q_ref
        reduced = pin.buildReducedModel(full_model, self._lock_ids, q_ref) if self._lock_ids else pin.Model(full_model)
        names = [f.name for f in reduced.frames]
        if tool_frame not in names:
            raise FrameNotFound(tool_frame, names, f"{w} (device tool_frame)")
        self.joint_names = tuple(joints)
        self.tool_frame = tool_frame
        self._reduced = reduced
        tool_id = reduced.getFrameId(tool_frame)
        parent = reduced.frames[tool_id].parentJoint
        if parent == 0:
            raise ModelError(
                f"tool frame {tool_frame!r} is not moved by the device joints {joints} (in {w}); "
                f"it must be on a link after them"
            )
        support = {reduced.names[i] for i in reduced.supports[parent]}
        idle = [j for j in joints if j not in support]
        if idle:
            raise ModelError(
                f"device joints {idle} do not move tool frame {tool_frame!r} (in {w}); "
                f"the joints on its chain are {[j for j in joints if j in support]}"
            )
        self.base = pin.SE3.Identity() if base is None else pin.SE3(base)
        self.grasp = pin.SE3.Identity() if grasp is None else pin.SE3(grasp)
        # Encoder -> q mapping in the reduced model (its joint order is the tree order).
        ids = [reduced.getJointId(j) for j in joints]
        self._iq = np.array([reduced.idx_qs[i] for i in ids])
        self._nq = np.array([reduced.nqs[i] for i in ids])
        self._iv = np.array([reduced.idx_vs[i] for i in ids])
        self._simple = bool(np.all(self._nq == 1))
        lo, hi = [], []
        for i, j in zip(ids, joints):
            if reduced.nqs[i] == 2:
                lo.append(-math.inf)
                hi.append(math.inf)
            else:
                lo.append(float(reduced.lowerPositionLimit[reduced.idx_qs[i]]))
                hi.append(float(reduced.upperPositionLimit[reduced.idx_qs[i]]))
        self.lower = np.array(lo)
        self.upper = np.array(hi)
        self._build_fast()

    # ---------------------------------------------------------------- building
    def _build_fast(self) -> None:
        """The model with ``base`` and ``grasp`` folded in."""
        model = pin.Model(self._reduced)
        for jid in range(1, model.njoints):
            if model.parents[jid] == 0:
                model.jointPlacements[jid] = self.base * model.jointPlacements[jid]
        for f in model.frames:
            if f.parentJoint == 0 and f.name != "universe":
                f.placement = self.base * f.placement
        tool = model.frames[model.getFrameId(self.tool_frame)]
        self.hand_frame_id = model.addFrame(
            pin.Frame(HAND_FRAME, tool.parentJoint, model.getFrameId(self.tool_frame), tool.placement * self.grasp,
                      pin.FrameType.OP_FRAME)  # fmt: skip
        )
        self.tool_frame_id = model.getFrameId(self.tool_frame)
        self.model = model
        self.data = model.createData()
        self._q = pin.neutral(model)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        joints: list[str] | tuple[str, ...],
        tool_frame: str,
        base: pin.SE3 | None = None,
        grasp: pin.SE3 | None = None,
        locked: dict[str, float] | None = None,
    ) -> DeviceModel:
        """Load a device from its URDF file.

        Args:
            path: URDF file (``package://`` meshes matter only to viewers).
            joints: The device joints whose readings recordings carry.
            tool_frame: Frame holding the handle.
            base: Device URDF root in the arm's base frame (identity if ``None``).
            grasp: Arm hand frame in ``tool_frame`` (identity if ``None``).
            locked: Values of other joints (default: neutral).

        Raises:
            ModelError: The file cannot be parsed, or a joint or frame is
                unknown (listing the valid ones) or does not move the tool.
        """
        full, xml, resolved = load_urdf(path, "device URDF")
        return cls(full, xml, resolved, joints, tool_frame, base, grasp, locked)

    def with_placements(self, base: pin.SE3 | None = None, grasp: pin.SE3 | None = None) -> DeviceModel:
        """A copy with another base and/or grasp (``None`` keeps the current one)."""
        return DeviceModel(
            self._full_model,
            self.urdf_xml,
            self.urdf_path,
            self.joint_names,
            self.tool_frame,
            self.base if base is None else base,
            self.grasp if grasp is None else grasp,
            self.locked,
            self._where,
        )

    # -------------------------------------------------------------- kinematics
    @property
    def n_joints(self) -> int:
        """Number of device joints (encoder readings per sample)."""
        return len(self.joint_names)

    def configuration(self, encoders: npt.ArrayLike) -> np.ndarray:
        """The Pinocchio configuration of :attr:`model` for one encoder vector.

        Args:
            encoders: Device joint values [rad or m], shape (n_joints,).

        Returns:
            ``q`` of :attr:`model`, shape (model.nq,) (a fresh array).
        """
        e = np.asarray(encoders, dtype=float)
        q = self._q.copy()
        if self._simple:
            q[self._iq] = e
        else:
            for k, (iq, nq) in enumerate(zip(self._iq, self._nq)):
                if nq == 1:
                    q[iq] = e[k]
                else:
                    q[iq], q[iq + 1] = math.cos(e[k]), math.sin(e[k])
        return q

    def hand_pose(self, encoders: npt.ArrayLike) -> pin.SE3:
        """Arm hand frame in the arm's base frame for one encoder vector (the streaming helper).

        One ``forwardKinematics`` and one ``updateFramePlacement``: a few µs.
        Not validated (call :meth:`check_encoders` once on the stream's
        first vector); not thread-safe (uses :attr:`data`).

        Args:
            encoders: Device joint values [rad or m], shape (n_joints,), in
                the order of :attr:`joint_names`.

        Returns:
            The pose (translation in m); a reference into :attr:`data`,
            valid until the next call (copy it to keep it).
        """
        pin.forwardKinematics(self.model, self.data, self.configuration(encoders))
        return pin.updateFramePlacement(self.model, self.data, self.hand_frame_id)

    def check_encoders(self, encoders: npt.ArrayLike, name: str = "encoders") -> np.ndarray:
        """Validate one encoder vector: shape (n_joints,), finite.

        Raises:
            InputError: Wrong shape or non-finite values (names the joints).
        """
        e = np.asarray(encoders, dtype=float)
        if e.shape != (self.n_joints,):
            raise InputError(f"{name} must have shape ({self.n_joints},) (one value per joint {list(self.joint_names)}), got {e.shape}")
        if not np.all(np.isfinite(e)):
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(e))]
            raise InputError(f"{name} is not finite at device joints {bad}")
        return e

    def hand_poses(self, encoders: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Hand poses of an encoder trajectory (NaN rows stay NaN).

        Args:
            encoders: Device joint values [rad or m], shape (N, n_joints).

        Returns:
            ``(position, rotation)``: hand origin in the arm's base frame
            [m], shape (N, 3), and orientation base←hand, shape (N, 3, 3).
        """
        e = np.asarray(encoders, dtype=float)
        if e.ndim != 2 or e.shape[1] != self.n_joints:
            raise InputError(f"encoders must have shape (N, {self.n_joints}) (joints {list(self.joint_names)}), got {e.shape}")
        n = e.shape[0]
        pos = np.full((n, 3), np.nan)
        rot = np.full((n, 3, 3), np.nan)
        ok = np.all(np.isfinite(e), axis=1)
        for k in np.flatnonzero(ok):
            m = self.hand_pose(e[k])
            pos[k] = m.translation
            rot[k] = m.rotation
        return pos, rot

    def tool_placement(self, encoders: npt.ArrayLike) -> pin.SE3:
        """Tool frame in the arm's base frame (a copy)."""
        pin.forwardKinematics(self.model, self.data, self.configuration(self.check_encoders(encoders)))
        return pin.updateFramePlacement(self.model, self.data, self.tool_frame_id).copy()

    def inverse(
        self,
        position: npt.ArrayLike,
        rotation: npt.ArrayLike,
        initial: npt.ArrayLike | None = None,
        max_iterations: int = 60,
        restarts: int = 24,
        seed: int = 0,
        stop_above: float | None = None,
    ) -> InverseResult:
        """Device inverse kinematics for a trajectory of hand poses.

        Damped least squares on the hand frame's 6-D error (``log6`` in the
        hand frame), projected onto the joint limits; each sample starts
        from the previous solution (continuity), the first from ``initial``
        and ``restarts`` seeded random configurations, the best kept. A
        sample is redone from random starts when its warm start does not
        converge.

        Args:
            position: Hand origins in the arm's base frame [m], shape (N, 3).
            rotation: Orientations base←hand, shape (N, 3, 3).
            initial: Starting encoders, shape (n_joints,) (default: the
                middle of the limits, neutral for unlimited joints).
            max_iterations: Iterations per start.
            restarts: Random starts tried when a start does not converge.
            seed: Seed of the random starts.
            stop_above: Stop at the first sample whose residual (position
                [m] or orientation [rad]) stays above this (the later
                samples are left NaN); ``None`` solves every sample.

        Returns:
            The encoders and the residual of every sample (check them: an
            unreachable pose keeps its best, non-zero residual).
        """
        p = np.asarray(position, dtype=float)
        r = np.asarray(rotation, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or r.shape != (p.shape[0], 3, 3):
            raise InputError(f"position must be (N, 3) and rotation (N, 3, 3), got {p.shape} and {r.shape}")
        n = p.shape[0]
        rng = np.random.default_rng(seed)
        lo = np.where(np.isfinite(self.lower), self.lower, -math.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, math.pi)
        if initial is None:
            prev = 0.5 * (lo + hi)
        else:
            prev = self.check_encoders(initial, "initial")
        enc = np.full((n, self.n_joints), np.nan)
        pres = np.full(n, np.nan)
        ores = np.full(n, np.nan)
        its = np.zeros(n, dtype=int)
        for k in range(n):
            if not (np.all(np.isfinite(p[k])) and np.all(np.isfinite(r[k]))):
                continue
            target = pin.SE3(r[k], p[k])
            e, pe, oe, it = self._solve(target, prev, max_iterations)
            if max(pe, oe) > IK_TOLERANCE:
                for _ in range(restarts):
                    e2, pe2, oe2, it2 = self._solve(target, rng.uniform(lo, hi), max_iterations)
                    it += it2
                    if max(pe2, oe2) < max(pe, oe):
                        e, pe, oe = e2, pe2, oe2
                    if max(pe, oe) <= IK_TOLERANCE:
                        break
            enc[k], pres[k], ores[k], its[k] = e, pe, oe, it
            prev = e
            if stop_above is not None and max(pe, oe) > stop_above:
                break
        return InverseResult(enc, pres, ores, its)

    def _error(self, e: np.ndarray, target: pin.SE3):
        """6-D error ``log6(hand⁻¹ target)`` (hand frame) at encoders ``e``, and ``hand⁻¹ target``."""
        q = self.configuration(e)
        pin.forwardKinematics(self.model, self.data, q)
        d = pin.updateFramePlacement(self.model, self.data, self.hand_frame_id).actInv(target)
        return pin.log6(d).vector, d, q

    def _solve(self, target: pin.SE3, start: np.ndarray, max_iterations: int):
        """Levenberg-Marquardt from ``start`` within the limits (steps that do not lower the error are refused)."""
        e = np.clip(start, self.lower, self.upper)
        err, d, q = self._error(e, target)
        cost = float(err @ err)
        lam = 1e-6
        it = 0
        for it in range(1, max_iterations + 1):
            if cost < 1e-26:
                break
            # d log6(hand⁻¹ T) = -Jlog6(hand⁻¹ T) J_hand(local) de
            j = pin.Jlog6(d) @ pin.computeFrameJacobian(self.model, self.data, q, self.hand_frame_id, pin.LOCAL)[:, self._iv]
            jtj = j.T @ j
            g = j.T @ err
            while True:
                step = np.linalg.solve(jtj + lam * (np.eye(len(e)) + np.diag(np.diag(jtj))), g)
                e_new = np.clip(e + step, self.lower, self.upper)
                err_new, d_new, q_new = self._error(e_new, target)
                cost_new = float(err_new @ err_new)
                if cost_new < cost:
                    e, err, d, q, cost = e_new, err_new, d_new, q_new, cost_new
                    lam = max(lam / 10.0, 1e-12)
                    break
                lam *= 10.0
                if lam > 1e8:
                    break
            if lam > 1e8:
                break
        m = pin.updateFramePlacement(self.model, self.data, self.hand_frame_id)
        self._error(e, target)
        m = self.data.oMf[self.hand_frame_id]
        pos = float(np.linalg.norm(m.translation - target.translation))
        rot = float(np.linalg.norm(pin.log3(m.rotation.T @ target.rotation)))
        return e, pos, rot, it

    # ----------------------------------------------------------------- checks
    def check_reach(self, arm, position: npt.ArrayLike, rotation: npt.ArrayLike, where: str = "") -> None:
        """Refuse device poses that put the arm's wrist out of its reach.

        Args:
            arm: The :class:`~armik_pin.model.arm.ArmModel`.
            position: Hand origins in the arm's base frame [m], shape (N, 3).
            rotation: Orientations base←hand, shape (N, 3, 3).
            where: The recording (for the message).

        Raises:
            ModelError: The wrist centre is farther from the shoulder than
                the arm's reach plus :data:`REACH_MARGIN` at some sample
                (names the first one and the set-up keys to check).
        """
        p = np.asarray(position, dtype=float)
        r = np.asarray(rotation, dtype=float)
        wrist = p + np.einsum("nij,j->ni", r, arm.wrist_in_hand)
        d = np.linalg.norm(wrist - arm.shoulder_position, axis=1)
        reach = arm.upper_arm_length + arm.forearm_length
        far = np.isfinite(d) & (d > reach + REACH_MARGIN)
        if far.any():
            k = int(np.flatnonzero(far)[0])
            loc = f"{where}: " if where else ""
            raise ModelError(
                f"{loc}sample {k + 1}: the device pose puts the wrist {d[k]:.3f} m from the shoulder, beyond the "
                f"arm's reach {reach:.3f} m (+{REACH_MARGIN:.2f} m) at {int(far.sum())} of {len(d)} samples; "
                "check [device] base_xyz/base_rpy and grasp_xyz/grasp_rpy"
            )

    def build_visual_model(self, package_dirs: list[str] | None = None) -> pin.GeometryModel:
        """Visual geometry of :attr:`model` (base folded in), for viewers.

        Meshes are resolved, decimated and, when missing, drawn as boxes with
        a warning (:func:`armik_pin.model.meshes.prepare_visual_urdf`).

        Args:
            package_dirs: Folders searched for ``package://`` meshes
                (default :func:`armik_pin.model.packages.package_dirs`).
        """
        xml = prepare_visual_urdf(self.urdf_xml, self.urdf_path)
        dirs = package_dirs if package_dirs is not None else default_dirs(self.urdf_path)
        geom = pin.buildGeomFromUrdfString(self._full_model, xml, pin.GeometryType.VISUAL, package_dirs=dirs)
        if self._lock_ids:
            _, geom = pin.buildReducedModel(self._full_model, geom, self._lock_ids, self._q_ref)
        for g in geom.geometryObjects:
            if g.parentJoint == 0:
                g.placement = self.base * g.placement
        return geom

    def __repr__(self) -> str:
        return f"DeviceModel({self._where}, joints={list(self.joint_names)}, tool_frame={self.tool_frame!r})"
