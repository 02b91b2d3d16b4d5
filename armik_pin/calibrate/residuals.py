"""The calibration's residuals as CasADi functions of one sample (built from the model, compiled once).

The hand's and both sensors' forward kinematics as functions of the joint
angles ``q`` and the parameters θ (:mod:`.parameters`), and the 12
residuals of a sample (hand pose 6, accelerometers 6) in noise standard
deviations, with their exact Jacobians. The layouts of the functions' inputs
and outputs are named below, once.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from ..exceptions import InputError
from ..model.arm import ArmModel
from ..solvers.refine.symbolic import joint_rotation, log3
from .parameters import ABOUT, ALONG, BASE_R, BASE_T, FOREARM, GRASP_R, GRASP_T, N_THETA, SHOULDER, UPPER_ARM, sensor_errors

# Layout of a sample's measurement vector ``meas``.
#: Tool pose M_k: rotation (column-major 3 × 3) and translation [m].
MEAS_ROT, MEAS_POS = slice(0, 9), slice(9, 12)
#: Readings of accelerometers A and B [m/s²] (sensor frames).
MEAS_ACC = (slice(12, 15), slice(15, 18))
#: Time steps to the previous and next sample [s], weights of the pose and accelerometer residuals.
MEAS_H1, MEAS_H2, MEAS_W_POSE, MEAS_W_ACC = 18, 19, 20, 21
N_MEAS = 22

# Layout of the fixed set-up vector ``fixed``.
#: The given base (rotation column-major, translation [m]).
FIXED_BASE_ROT, FIXED_BASE_POS = slice(0, 9), slice(9, 12)
#: The given grasp (rotation column-major, translation [m]).
FIXED_GRASP_ROT, FIXED_GRASP_POS = slice(12, 21), slice(21, 24)
#: Shoulder centre (base rotations turn about it) and wrist centre in the tool frame [m].
FIXED_SHOULDER, FIXED_WRIST = slice(24, 27), slice(27, 30)
N_FIXED = 30

#: Rows of a sample's residual vector: hand pose (position, rotation) and accelerometers (A, B).
RES_POSE, RES_ACC = slice(0, 6), slice(6, 12)
N_RES = 12

#: Columns of the ``PJ`` output: p, dp/dq (7), then dp/dθ_free.
PJ_P, PJ_Q, PJ_THETA = 0, slice(1, 8), 8
#: Columns of the ``RJ`` output: r, dr/dp_{k-1}, dr/dp_k, dr/dp_{k+1} (6 each), dr/dq_k (7), then dr/dθ_free.
RJ_R, RJ_PM, RJ_P0, RJ_PP, RJ_Q0, RJ_THETA = 0, slice(1, 7), slice(7, 13), slice(13, 19), slice(19, 26), 26


def _skew(v):
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


def _exp3(w):
    """Rotation of a rotation vector [rad] (CasADi, smooth at zero)."""
    th2 = ca.dot(w, w)
    th = ca.sqrt(th2 + 1e-300)
    a = ca.if_else(th2 < 1e-12, 1 - th2 / 6, ca.sin(th) / th)
    b = ca.if_else(th2 < 1e-12, 0.5 - th2 / 24, (1 - ca.cos(th)) / th2)
    k = _skew(w)
    return ca.DM.eye(3) + a * k + b * (k @ k)


def _rot_axis(u: np.ndarray, angle):
    k = ca.DM(np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]]))
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


class Geometry:
    """Where each parameter acts in the reduced arm model (constants from the model)."""

    def __init__(self, arm: ArmModel) -> None:
        model = arm.model
        ids = list(arm.joint_ids)
        if model.parents[ids[0]] != 0:
            raise InputError("the first arm joint must hang from the base frame in the reduced model")
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        o3, o5 = data.oMi[ids[2]], data.oMi[ids[4]]
        elbow = o3.act(arm.elbow_in_upper_arm)
        self.u_upper = o3.rotation.T @ ((elbow - arm.shoulder_position) / arm.upper_arm_length)  # joint-3 frame
        self.shoulder_in_3 = o3.actInv(arm.shoulder_position)
        a5 = arm.joint_axes_local[4]  # joint-5 frame
        wrist = data.oMi[ids[6]].act(arm.wrist_in_last)
        if a5 @ (o5.rotation.T @ (wrist - elbow)) < 0:
            a5 = -a5
        self.u_forearm = a5
        self.ids = ids


def _fk_builder(arm: ArmModel, geom: Geometry):
    """CasADi FK of the hand and both sensors as a function of q and θ (:data:`N_THETA` parameters)."""
    model = arm.model
    q = ca.SX.sym("q", 7)
    th = ca.SX.sym("theta", N_THETA)
    ds, dlu, dlf = th[SHOULDER], th[UPPER_ARM], th[FOREARM]
    rots = {0: ca.DM.eye(3)}
    poss = {0: ca.DM.zeros(3)}
    for k, jid in enumerate(geom.ids):
        pl = model.jointPlacements[jid]
        t = ca.DM(pl.translation)
        if k == 0:
            t = t + ds
        elif k == 3:
            t = t + dlu * ca.DM(geom.u_upper)
        elif k == 5:
            t = t + dlf * ca.DM(geom.u_forearm)
        parent = model.parents[jid]
        poss[jid] = rots[parent] @ t + poss[parent]
        rots[jid] = rots[parent] @ ca.DM(pl.rotation) @ joint_rotation(model.joints[jid], q[k], model.names[jid])
    hf = model.frames[arm.hand_frame_id]
    r_hand = rots[hf.parentJoint] @ ca.DM(hf.placement.rotation)
    p_hand = rots[hf.parentJoint] @ ca.DM(hf.placement.translation) + poss[hf.parentJoint]
    j3 = geom.ids[2]
    sensors = []
    for i, acc in enumerate(arm.accelerometers):
        f = model.frames[acc.frame_id]
        along, about = th[ALONG.start + i], th[ABOUT.start + i]
        rot_u = _rot_axis(geom.u_upper, about)
        c = ca.DM(geom.shoulder_in_3)
        p_local = rot_u @ (ca.DM(f.placement.translation) - c) + c + along * ca.DM(geom.u_upper)
        r_local = rot_u @ ca.DM(f.placement.rotation)
        sensors.append((rots[j3] @ r_local, rots[j3] @ p_local + poss[j3]))
    return q, th, (r_hand, p_hand), sensors


def sample_functions(arm: ArmModel, geom: Geometry, sig_p: float, sig_r: float, sig_a: float, free_idx):
    """CasADi functions of one sample, in two stages so that each sample's
    forward kinematics is evaluated once.

    * ``P(q, θ) -> p`` (both sensors' positions, 6) and ``PJ(q, θ) ->
      [p, dp/dq, dp/dθ_free]`` (one 6 × (8 + n_free) matrix);
    * ``R(pm, p0, pp, q0, θ, meas, fixed) -> r`` (12 residuals of sample k
      from the sensor positions at k-1, k, k+1 and q_k) and ``RJ(...) -> [r,
      dr/dpm, dr/dp0, dr/dpp, dr/dq0, dr/dθ_free]`` (one 12 × (26 + n_free)
      matrix; the partial derivatives, p held fixed).

    ``meas`` holds the tool pose M (rotation column-major, translation), both
    sensors' readings, the two time steps and the pose/accelerometer
    weights; ``fixed`` the given base and grasp, the shoulder centre (base
    rotations turn about it) and the wrist centre in the tool frame (grasp
    rotations turn about it). Outputs are dense (the buffers of the mapped
    functions hold every entry).
    """
    q, th, (r_hand, p_hand), sensors = _fk_builder(arm, geom)
    th_free = ca.vertcat(*[th[int(i)] for i in free_idx]) if len(free_idx) else ca.SX(0, 1)
    pos = ca.vertcat(sensors[0][1], sensors[1][1])
    pos_fun = ca.Function("calib_p", [q, th], [ca.densify(pos)])
    pos_jac = ca.Function("calib_pj", [q, th], [ca.densify(ca.horzcat(pos, ca.jacobian(pos, q), ca.jacobian(pos, th_free)))])
    sens_rot = ca.Function("sr", [q, th], [s[0] for s in sensors])
    hand = ca.Function("hand", [q, th], [r_hand, p_hand])
    pm, p0, pp = ca.SX.sym("pm", 6), ca.SX.sym("p0", 6), ca.SX.sym("pp", 6)
    q0 = ca.SX.sym("q0", 7)
    meas = ca.SX.sym("meas", N_MEAS)
    fixed = ca.SX.sym("fixed", N_FIXED)
    m_rot = ca.reshape(meas[MEAS_ROT], 3, 3)
    m_pos = meas[MEAS_POS]
    h1, h2, w_pose, w_acc = meas[MEAS_H1], meas[MEAS_H2], meas[MEAS_W_POSE], meas[MEAS_W_ACC]
    base_r, base_t = ca.reshape(fixed[FIXED_BASE_ROT], 3, 3), fixed[FIXED_BASE_POS]
    grasp_r, grasp_t = ca.reshape(fixed[FIXED_GRASP_ROT], 3, 3), fixed[FIXED_GRASP_POS]
    centre, wrist_t = fixed[FIXED_SHOULDER], fixed[FIXED_WRIST]
    eb, eg = _exp3(th[BASE_R]), _exp3(th[GRASP_R])
    r_b = eb @ base_r
    t_b = eb @ (base_t - centre) + centre + th[BASE_T]
    r_g = eg @ grasp_r
    t_g = eg @ (grasp_t - wrist_t) + wrist_t + th[GRASP_T]
    meas_rot = r_b @ m_rot @ r_g
    meas_pos = r_b @ (m_rot @ t_g + m_pos) + t_b
    rh, ph = hand(q0, th)
    res = [ca.vertcat((ph - meas_pos) / sig_p, log3(meas_rot.T @ rh) / sig_r) * w_pose]
    g = ca.DM(arm.gravity)
    srot = sens_rot(q0, th)
    for i in range(2):
        sl = slice(3 * i, 3 * i + 3)
        acc = 2.0 * ((pp[sl] - p0[sl]) / h2 - (p0[sl] - pm[sl]) / h1) / (h1 + h2)
        bias, misalign, scale = sensor_errors(i)
        f_true = srot[i].T @ (acc - g)
        f_read = (1 + th[scale]) * (_exp3(th[misalign]).T @ f_true) + th[bias]
        res.append((f_read - meas[MEAS_ACC[i]]) / sig_a * w_acc)
    r = ca.vertcat(*res)
    args = [pm, p0, pp, q0, th, meas, fixed]
    res_fun = ca.Function("calib_r", args, [ca.densify(r)])
    jac_fun = ca.Function(
        "calib_j", args, [ca.densify(ca.horzcat(r, ca.jacobian(r, pm), ca.jacobian(r, p0), ca.jacobian(r, pp),
                                                ca.jacobian(r, q0), ca.jacobian(r, th_free)))],  # fmt: skip
    )
    return (pos_fun, pos_jac), (res_fun, jac_fun)
