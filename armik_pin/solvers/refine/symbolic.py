"""CasADi expressions of the arm's kinematics, built from the Pinocchio model.

``pinocchio.casadi`` is not part of the PyPI wheels, so the kinematics are
composed here from the reduced Pinocchio model of :class:`~armik_pin.model.arm.ArmModel`:
for every joint ``j`` (in chain order)

    oMi[j] = oMi[parent(j)] * jointPlacements[j] * exp(axis_j * q_j)

and every frame is ``oMi[frame.parentJoint] * frame.placement`` — the same
recursion as ``pinocchio.forwardKinematics``/``updateFramePlacements``.
Revolute joints about the x, y or z axis and revolute joints about an
arbitrary (unaligned) unit axis are supported; any other joint type raises
:class:`~armik_pin.exceptions.ModelError`.

All positions are in the model's base frame [m], rotations are base←frame
(3×3), angles in radians. The expressions are CasADi ``SX`` (scalar,
already expanded), so the :class:`casadi.Function` objects built from them
are cheap to call, to differentiate and to ``map`` over many samples.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from ...exceptions import InputError, ModelError
from ...model.arm import ArmModel

#: Below this squared sine of the rotation angle the log map uses its Taylor series.
_LOG_SERIES_S2 = 1e-12

_REFERENCES = ("LOCAL_WORLD_ALIGNED", "LOCAL", "WORLD")


def _dm(a: np.ndarray) -> ca.DM:
    return ca.DM(np.asarray(a, dtype=float))


def joint_rotation(joint: pin.JointModel, angle: ca.SX, name: str = "") -> ca.SX:
    """Rotation of a revolute joint's child frame relative to its parent, as SX.

    Args:
        joint: The Pinocchio joint model (``JointModelRX/RY/RZ`` or
            ``JointModelRevoluteUnaligned``).
        angle: The joint angle [rad] (scalar SX).
        name: Joint name for the error message.

    Returns:
        The 3×3 rotation (joint frame at ``q`` ← joint frame at 0).

    Raises:
        ModelError: The joint is not a revolute joint of a supported kind.
    """
    kind = joint.shortname()
    c, s = ca.cos(angle), ca.sin(angle)
    if kind == "JointModelRX":
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    if kind == "JointModelRY":
        return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    if kind == "JointModelRZ":
        return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
    if kind == "JointModelRevoluteUnaligned":
        a = np.asarray(joint.extract().axis, dtype=float)
        a = a / np.linalg.norm(a)
        k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        # Rodrigues, as pinocchio::toRotationMatrix: c I + s [a]x + (1 - c) a a^T.
        return c * _dm(np.eye(3)) + s * _dm(k) + (1 - c) * _dm(np.outer(a, a))
    label = f" {name!r}" if name else ""
    raise ModelError(
        f"joint{label} is {kind}; the symbolic kinematics support revolute joints only "
        "(JointModelRX, JointModelRY, JointModelRZ, JointModelRevoluteUnaligned)"
    )


def log3(rot: ca.SX) -> ca.SX:
    """Rotation log map (axis times angle) [rad] of a 3×3 rotation, as SX.

    Uses ``theta = atan2(|v|, (tr R - 1) / 2)`` with ``v = vee(R - R^T) / 2``
    and the Taylor series of ``theta / sin(theta)`` near the identity, so
    value and derivatives are finite at ``R = I`` (the point that matters:
    a perfectly matched hand pose). Valid for angles below pi.

    Args:
        rot: A 3×3 rotation (SX).

    Returns:
        The 3-vector log map [rad].
    """
    v = 0.5 * ca.vertcat(rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1])
    s2 = ca.dot(v, v)
    cth = 0.5 * (rot[0, 0] + rot[1, 1] + rot[2, 2] - 1.0)
    s_safe = ca.sqrt(ca.fmax(s2, _LOG_SERIES_S2))
    exact = ca.atan2(s_safe, cth) / s_safe
    series = 1.0 + s2 / 6.0
    return ca.if_else(s2 < _LOG_SERIES_S2, series, exact) * v


def se3_residual(rot: ca.SX, pos: ca.SX, rot_meas: ca.SX, pos_meas: ca.SX) -> ca.SX:
    """Pose error on SE(3) split as position [m] and rotation log map [rad].

    Args:
        rot: Model rotation base←frame (3×3).
        pos: Model position in the base frame [m] (3).
        rot_meas: Measured rotation base←frame (3×3).
        pos_meas: Measured position in the base frame [m] (3).

    Returns:
        ``[pos - pos_meas; log3(rot_meas^T rot)]`` (6): position error in the
        base frame [m], rotation error in the frame itself [rad].
    """
    return ca.vertcat(pos - pos_meas, log3(rot_meas.T @ rot))


class SymbolicArm:
    """Kinematics of an :class:`ArmModel` as CasADi expressions and Functions.

    Every function takes ``q`` (7,) [rad] in the order of ``arm.joint_names``.

    Attributes:
        arm: The arm model.
        q: The symbolic configuration (SX, 7×1).
        joint_rotations: Per joint, the rotation base←joint frame (SX 3×3).
        joint_positions: Per joint, the joint frame origin in the base frame [m] (SX 3).
        hand_pose: ``Function('hand_pose', [q], [R, p])``: hand rotation base←hand
            and hand position [m] in the base frame.
        elbow: ``Function('elbow', [q], [p])``: elbow point in the base frame [m].
        wrist: ``Function('wrist', [q], [p])``: wrist centre in the base frame [m].
        elbow_height: ``Function('elbow_height', [q], [h])``: elbow height above
            the shoulder centre along ``arm.up`` [m].
        elbow_jacobian: ``Function('elbow_jacobian', [q], [J])``: d elbow / dq (3×7) [m/rad].
        wrist_jacobian: ``Function('wrist_jacobian', [q], [J])``: d wrist / dq (3×7) [m/rad].
    """

    def __init__(self, arm: ArmModel) -> None:
        self.arm = arm
        model = arm.model
        q = ca.SX.sym("q", arm.nq)
        self.q = q
        ids = list(arm.joint_ids)
        rots: dict[int, ca.SX] = {0: _dm(np.eye(3))}
        poss: dict[int, ca.SX] = {0: _dm(np.zeros(3))}
        for k, jid in enumerate(ids):
            parent = model.parents[jid]
            if parent not in rots:
                raise ModelError(
                    f"joint {model.names[jid]!r}: its parent {model.names[parent]!r} is not in the arm chain"
                )
            idx = model.idx_qs[jid]
            if model.nqs[jid] != 1:
                raise ModelError(f"joint {model.names[jid]!r} has {model.nqs[jid]} coordinates; revolute joints have one")
            placement = model.jointPlacements[jid]
            r_fixed = rots[parent] @ _dm(placement.rotation)
            poss[jid] = rots[parent] @ _dm(placement.translation) + poss[parent]
            rots[jid] = r_fixed @ joint_rotation(model.joints[jid], q[idx], model.names[jid])
            if idx != k:
                raise ModelError(f"joint {model.names[jid]!r} has configuration index {idx}, expected {k}")
        self._rots = rots
        self._poss = poss
        self.joint_rotations = [rots[j] for j in ids]
        self.joint_positions = [poss[j] for j in ids]

        r_hand, p_hand = self.frame_expr(arm.hand_frame)
        self.hand_pose = ca.Function("hand_pose", [q], [r_hand, p_hand], ["q"], ["R", "p"])
        self.elbow_expr = rots[ids[2]] @ _dm(arm.elbow_in_upper_arm) + poss[ids[2]]
        self.wrist_expr = rots[ids[6]] @ _dm(arm.wrist_in_last) + poss[ids[6]]
        self.elbow_height_expr = ca.dot(_dm(arm.up), self.elbow_expr - _dm(arm.shoulder_position))
        self.elbow = ca.Function("elbow", [q], [self.elbow_expr], ["q"], ["p"])
        self.wrist = ca.Function("wrist", [q], [self.wrist_expr], ["q"], ["p"])
        self.elbow_height = ca.Function("elbow_height", [q], [self.elbow_height_expr], ["q"], ["h"])
        self.elbow_jacobian = ca.Function("elbow_jacobian", [q], [ca.jacobian(self.elbow_expr, q)], ["q"], ["J"])
        self.wrist_jacobian = ca.Function("wrist_jacobian", [q], [ca.jacobian(self.wrist_expr, q)], ["q"], ["J"])
        self._frames: dict[str, ca.Function] = {}

    # ------------------------------------------------------------ expressions
    def frame_expr(self, name: str) -> tuple[ca.SX, ca.SX]:
        """Rotation base←frame (3×3) and position [m] (3) of a model frame, as SX.

        Raises:
            FrameNotFound: No frame of that name in the model.
        """
        fid = self.arm.frame_id(name)
        frame = self.arm.model.frames[fid]
        jid = frame.parentJoint
        if jid not in self._rots:
            raise ModelError(f"frame {name!r} is moved by joint {self.arm.model.names[jid]!r}, outside the arm chain")
        rot = self._rots[jid] @ _dm(frame.placement.rotation)
        pos = self._rots[jid] @ _dm(frame.placement.translation) + self._poss[jid]
        return rot, pos

    # -------------------------------------------------------------- functions
    def frame(self, name: str) -> ca.Function:
        """``Function(name, [q], [R, p])``: pose of a frame in the base frame.

        Args:
            name: A frame of ``arm.model`` (e.g. ``"hand"``, ``"acc_a"``).

        Returns:
            The function; ``R`` is base←frame, ``p`` in metres.
        """
        if name not in self._frames:
            r, p = self.frame_expr(name)
            self._frames[name] = ca.Function(f"frame_{name}", [self.q], [r, p], ["q"], ["R", "p"])
        return self._frames[name]

    def frame_jacobian(self, name: str, reference: str = "LOCAL_WORLD_ALIGNED") -> ca.Function:
        """``Function('J_<name>', [q], [J])``: frame Jacobian (6×7), Pinocchio's convention.

        Rows 0–2 are the linear velocity [m/rad], rows 3–5 the angular
        velocity [1] per unit joint velocity; derived by CasADi's automatic
        differentiation of the frame pose (angular part from
        ``vee(dR/dq_i R^T)``).

        Args:
            name: Frame name.
            reference: ``"LOCAL_WORLD_ALIGNED"`` (frame origin, base axes),
                ``"LOCAL"`` (frame origin, frame axes) or ``"WORLD"`` (base
                origin, base axes), as ``pinocchio.ReferenceFrame``.

        Raises:
            InputError: Unknown ``reference``.
        """
        if reference not in _REFERENCES:
            raise InputError(f"reference must be one of {list(_REFERENCES)}, got {reference!r}")
        rot, pos = self.frame_expr(name)
        q = self.q
        jac_lin = ca.jacobian(pos, q)
        cols = []
        for i in range(self.arm.nq):
            w = ca.jacobian(ca.vec(rot), q[i])
            w = ca.reshape(w, 3, 3) @ rot.T
            cols.append(ca.vertcat(w[2, 1], w[0, 2], w[1, 0]))
        jac_ang = ca.horzcat(*cols)
        if reference == "LOCAL":
            jac_lin, jac_ang = rot.T @ jac_lin, rot.T @ jac_ang
        elif reference == "WORLD":
            skew = ca.vertcat(
                ca.horzcat(0, -pos[2], pos[1]), ca.horzcat(pos[2], 0, -pos[0]), ca.horzcat(-pos[1], pos[0], 0)
            )
            jac_lin = jac_lin + skew @ jac_ang
        return ca.Function(f"J_{name}_{reference}", [q], [ca.vertcat(jac_lin, jac_ang)], ["q"], ["J"])


def numeric(fun: ca.Function, q: np.ndarray) -> list[np.ndarray]:
    """Evaluate a one-input :class:`casadi.Function` at ``q`` and return numpy arrays.

    Vectors come back with shape (n,), matrices with their 2-D shape.
    """
    out = fun(np.asarray(q, dtype=float))
    if not isinstance(out, (list, tuple)):
        out = [out]
    res = []
    for o in out:
        a = np.asarray(o.full() if hasattr(o, "full") else o, dtype=float)
        res.append(a.reshape(-1) if a.shape[1:] == (1,) else a)
    return res


__all__ = ["SymbolicArm", "joint_rotation", "log3", "numeric", "se3_residual"]
