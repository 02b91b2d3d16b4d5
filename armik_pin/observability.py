"""Will a set-up work? The Cramér–Rao bound over the workspace, a task and sensor placements.

Three analyses behind ``armik-pin observability`` (figures in
:mod:`armik_pin.viz.observability`), all from :mod:`armik_pin.crlb`:

* :func:`workspace_map` — the bound of the **swivel angle** (the elbow's
  angle about the shoulder–wrist line, 0 with the elbow lowest, the one
  direction the hand pose leaves free) over wrist positions in the sagittal
  and frontal planes through the shoulder. Seeded random configurations
  inside the joint limits are binned by their wrist centre (within
  ``slab`` of the plane); each bin shows the median over its
  configurations. Swivel bound: ``σ_ψ² = ∇ψᵀ I⁻¹ ∇ψ`` with ``∇ψ`` by central
  differences of :func:`swivel_angle`.
* :func:`task_bounds` — the per-joint bound (paper: at rest; full: at the
  task's known joint velocities and accelerations) and the swivel bound
  along a task's trajectory.
* :func:`placement_map` — expected error over a task against the two
  sensors' distances from the shoulder (fractions of the upper arm) and
  their off-axis mount (perpendicular distance, towards the lateral side of
  the humerus, :func:`armik_pin.isb.isb_angles`'s ``Z_h``). For the paper's
  closed form the expected error is ``sqrt(mean(bias² + var))`` over the
  samples and joints: ``bias`` the closed form's error on the exact
  (noise-free) measurements of the task — what its static model neglects,
  which grows with the off-axis mount — and ``var`` its propagated
  covariance (:func:`armik_pin.solvers.filters.kalman.closed_form_covariance`,
  regularised at the swivel extrema and capped). For the full information
  it is the RMS of the dynamic bound. The recommended placement is the
  minimum of each.

Positions in the model's base frame [m], angles [rad] (the figures show degrees).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .crlb import SINGULAR_TOLERANCE, BoundModel
from .estimate import estimate
from .exceptions import InputError, ModelError, SensorGeometryWarning
from .isb import IsbModel, thorax_rotation
from .metrics import angle_error
from .model.arm import ArmModel
from .angles import wrap
from .model.sensors import AccelerometerPlacement, link_of
from .sim.simulate import recording_from_trajectory
from .sim.tasks import task_trajectory
from .solvers.filters.noise_model import closed_form_covariance

#: Half-thickness [m] of the slab around each plane whose configurations a workspace bin takes.
SLAB = 0.06
#: Sensor distances from the shoulder of the placement map, as fractions of the upper arm.
PLACEMENT_FRACTIONS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
#: Off-axis mounts [m] of the placement map.
PLACEMENT_OFFSETS = (0.0, 0.02, 0.04)



def _psi(e, w, up) -> float:
    """Swivel angle of elbow ``e`` and wrist ``w`` relative to the shoulder (3-tuples of floats [m])."""
    wn = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    n0, n1, n2 = w[0] / wn, w[1] / wn, w[2] / wn
    un = up[0] * n0 + up[1] * n1 + up[2] * n2
    d0, d1, d2 = un * n0 - up[0], un * n1 - up[1], un * n2 - up[2]  # -(up ⊥ n): towards the lowest point
    en = e[0] * n0 + e[1] * n1 + e[2] * n2
    r0, r1, r2 = e[0] - en * n0, e[1] - en * n1, e[2] - en * n2
    if d0 * d0 + d1 * d1 + d2 * d2 < 1e-18 or r0 * r0 + r1 * r1 + r2 * r2 < 1e-18:
        return math.nan
    y0, y1, y2 = n1 * d2 - n2 * d1, n2 * d0 - n0 * d2, n0 * d1 - n1 * d0  # n × (lowest direction)
    return math.atan2(r0 * y0 + r1 * y1 + r2 * y2, r0 * d0 + r1 * d1 + r2 * d2)


def swivel_angle(arm: ArmModel, q: npt.ArrayLike, data: pin.Data | None = None) -> float:
    """Swivel angle [rad] of a configuration: the elbow's angle about the shoulder→wrist line
    from the circle's lowest point (``arm.up``), positive about that line; NaN when the line is
    vertical or the arm straight."""
    data = arm.data if data is None else data
    pin.forwardKinematics(arm.model, data, np.asarray(q, dtype=float))
    ids = arm.joint_ids
    s = arm.shoulder_position
    e = tuple(float(x) for x in data.oMi[ids[2]].act(arm.elbow_in_upper_arm) - s)
    w = tuple(float(x) for x in data.oMi[ids[6]].act(arm.wrist_in_last) - s)
    return _psi(e, w, tuple(float(x) for x in arm.up))


def swivel_gradient(arm: ArmModel, q: np.ndarray, data: pin.Data) -> np.ndarray:
    """``∂ψ/∂q`` [1], shape (7,): the elbow and wrist point Jacobians (Pinocchio) times
    ``∂ψ/∂e`` and ``∂ψ/∂w`` (central differences of the swivel formula, step 1e-7 m)."""
    model = arm.model
    ids = arm.joint_ids
    pin.computeJointJacobians(model, data, q)
    s = arm.shoulder_position
    e = data.oMi[ids[2]].act(arm.elbow_in_upper_arm) - s
    w = data.oMi[ids[6]].act(arm.wrist_in_last) - s
    je = pin.getFrameJacobian(model, data, ids[2], pin.SE3(np.eye(3), arm.elbow_in_upper_arm), pin.LOCAL_WORLD_ALIGNED)[:3]
    jw = pin.getFrameJacobian(model, data, ids[6], pin.SE3(np.eye(3), arm.wrist_in_last), pin.LOCAL_WORLD_ALIGNED)[:3]
    up = tuple(float(x) for x in arm.up)
    e, w = [float(x) for x in e], [float(x) for x in w]
    h = 1e-7
    ge, gw = np.empty(3), np.empty(3)
    for grad, point, other, first in ((ge, e, w, True), (gw, w, e, False)):
        for k in range(3):
            p, m = list(point), list(point)
            p[k] += h
            m[k] -= h
            a = _psi(p, other, up) if first else _psi(other, p, up)
            b = _psi(m, other, up) if first else _psi(other, m, up)
            grad[k] = wrap(a - b) / (2.0 * h)
    return ge @ je + gw @ jw


def swivel_std(model: BoundModel, q: np.ndarray, velocity=None, acceleration=None) -> float:
    """Cramér–Rao bound [rad] of the swivel angle at ``q`` (``inf`` where unobserved)."""
    grad = swivel_gradient(model.arm, q, model.data)
    if not np.all(np.isfinite(grad)):
        return math.nan
    info = model.information_matrix(q, velocity, acceleration)
    w, v = np.linalg.eigh(info)
    proj = v.T @ grad
    floor = SINGULAR_TOLERANCE * max(w[-1], 0.0)
    good = w > floor
    if np.any(np.abs(proj[~good]) > 1e-9 * max(np.linalg.norm(grad), 1e-12)):
        return math.inf
    return math.sqrt(float(np.sum(proj[good] ** 2 / w[good])))


@dataclass
class WorkspaceMap:
    """Swivel bound over wrist positions in two planes through the shoulder.

    Attributes:
        planes: ``("sagittal", "frontal")``.
        axes: Axis labels of each plane (horizontal, vertical).
        edges: Bin edges [m] relative to the shoulder, (horizontal, vertical) per plane.
        median_std: Information set → plane → median swivel bound [rad] per
            bin, shape (vertical bins, horizontal bins), NaN for bins with
            fewer than 3 configurations (``inf`` medians are kept).
        counts: Plane → configurations per bin.
        n_samples: Configurations drawn.
    """

    planes: tuple[str, str]
    axes: dict[str, tuple[str, str]]
    edges: dict[str, tuple[np.ndarray, np.ndarray]]
    median_std: dict[str, dict[str, np.ndarray]]
    counts: dict[str, np.ndarray]
    n_samples: int


def workspace_map(
    arm: ArmModel, noise=None, n: int = 20000, seed: int = 0, bins: int = 16, slab: float = SLAB, thorax=None
) -> WorkspaceMap:
    """The swivel bound over the workspace (see the module doc).

    Args:
        arm: The arm model.
        noise: Per-axis sensor noise (:class:`~armik_pin.solvers.filters.kalman.SensorNoise`; ``None``: presets).
        n: Random configurations inside the limits (seeded).
        seed: Seed.
        bins: Bins per axis.
        slab: Half-thickness [m] of each plane's slab.
        thorax: Thorax frame giving the planes (see :func:`armik_pin.isb_angles`;
            ``None``: the base frame's x made horizontal is anterior).
    """
    if n < 1 or bins < 2 or not slab > 0:
        raise InputError(f"n >= 1, bins >= 2 and slab > 0 expected, got n={n}, bins={bins}, slab={slab}")
    rt, _ = thorax_rotation(arm, thorax)
    models = {info: BoundModel(arm, noise, info) for info in ("paper", "full")}
    qs = arm.random_configurations(n, np.random.default_rng(seed))
    data = arm.model.createData()
    ids = arm.joint_ids
    reach = arm.upper_arm_length + arm.forearm_length
    edges = np.linspace(-reach, reach, bins + 1)
    planes = ("sagittal", "frontal")
    axes = {"sagittal": ("anterior [m]", "up [m]"), "frontal": ("right [m]", "up [m]")}
    cells: dict = {p: {} for p in planes}
    for q in qs:
        pin.forwardKinematics(arm.model, data, q)
        a, u, z = rt.T @ (data.oMi[ids[6]].act(arm.wrist_in_last) - arm.shoulder_position)
        where = []
        if abs(z) < slab:
            where.append(("sagittal", a, u))
        if abs(a) < slab:
            where.append(("frontal", z, u))
        if not where:
            continue
        stds = {info: swivel_std(m, q) for info, m in models.items()}
        for plane, h, v in where:
            i, j = np.searchsorted(edges, v) - 1, np.searchsorted(edges, h) - 1
            if 0 <= i < bins and 0 <= j < bins:
                cells[plane].setdefault((i, j), []).append(stds)
    median = {info: {p: np.full((bins, bins), np.nan) for p in planes} for info in models}
    counts = {p: np.zeros((bins, bins), dtype=int) for p in planes}
    for p in planes:
        for (i, j), items in cells[p].items():
            counts[p][i, j] = len(items)
            if len(items) >= 3:
                for info in models:
                    vals = np.array([it[info] for it in items])
                    vals = vals[~np.isnan(vals)]
                    if vals.size:
                        median[info][p][i, j] = float(np.median(vals))
    return WorkspaceMap(planes, axes, {p: (edges, edges) for p in planes}, median, counts, n)


@dataclass
class TaskBounds:
    """The bound along a task (see :func:`task_bounds`).

    Attributes:
        task: Task name.
        t: Times [s], (N,).
        q: True angles [rad], (N, 7).
        bound: Information set → per-joint bound [rad], (N, 7).
        swivel: Information set → swivel bound [rad], (N,).
    """

    task: str
    t: np.ndarray
    q: np.ndarray
    bound: dict[str, np.ndarray]
    swivel: dict[str, np.ndarray]


def task_bounds(arm: ArmModel, noise=None, task: str = "reach_forward", seed: int = 0, rate: float = 50.0) -> TaskBounds:
    """The per-joint and swivel bounds along a task (paper at rest, full with the task's motion).

    Args:
        arm: The arm model.
        noise: Per-axis sensor noise (``None``: presets).
        task: One of :data:`armik_pin.TASKS`.
        seed: Seed of the task's variation.
        rate: Sampling rate [Hz] of the evaluation.
    """
    traj = task_trajectory(arm, task, rate=rate, seed=seed)
    models = {info: BoundModel(arm, noise, info) for info in ("paper", "full")}
    n = len(traj)
    bound = {info: np.empty((n, 7)) for info in models}
    swivel = {info: np.empty(n) for info in models}
    for k in range(n):
        for info, m in models.items():
            v, a = (traj.v[k], traj.a[k]) if info == "full" else (None, None)
            bound[info][k] = m.std(traj.q[k], v, a)
            swivel[info][k] = swivel_std(m, traj.q[k], v, a)
    return TaskBounds(task, traj.t, traj.q, bound, swivel)


@dataclass
class PlacementMap:
    """Expected error over a task against the sensor placement (see the module doc).

    Attributes:
        fractions: Distances from the shoulder, fractions of the upper arm (F,).
        offsets: Off-axis mounts [m] (O,).
        error: ``"paper"`` (closed form) and ``"full"`` → expected RMS angle
            error [rad], shape (O, F, F) indexed ``[offset, A, B]``, NaN where
            ``A >= B``.
        best: Information set → ``(fraction A, fraction B, offset [m], error [rad])``.
        current: Information set → the expected error [rad] of the arm's own sensors.
        upper_arm_length: [m].
    """

    fractions: np.ndarray
    offsets: np.ndarray
    error: dict[str, np.ndarray]
    best: dict[str, tuple[float, float, float, float]]
    current: dict[str, float]
    upper_arm_length: float
    notes: list[str] = field(default_factory=list)


def _placements(arm: ArmModel, fa: float, fb: float, offset: float, thorax=None, side=None) -> list[AccelerometerPlacement]:
    """Sensors A and B at fractions ``fa``, ``fb`` of the upper arm, ``offset`` [m] lateral of its axis,
    oriented as the arm's sensor A."""
    mid = np.clip(0.5 * (arm.lower + arm.upper), arm.lower, arm.upper)
    try:
        isb = IsbModel(arm, thorax, side)
    except ModelError:  # the side cannot be told: "lateral" is then the thorax's right
        isb = IsbModel(arm, thorax, "right")
    h, _, _ = isb.rotations(mid)
    lateral = isb.to_thorax.T @ h[:, 2]
    data = arm.forward(mid)
    link = link_of(arm.model, arm.accelerometers[0].frame_id)
    o_link = data.oMf[arm.model.getFrameId(link.name)]
    rel = link.placement.inverse() * arm.model.frames[arm.accelerometers[0].frame_id].placement
    rpy = tuple(float(x) for x in pin.rpy.matrixToRpy(rel.rotation))
    s, e = arm.shoulder_position, arm.elbow_position(mid)
    out = []
    for name, f in (("acc_a_place", fa), ("acc_b_place", fb)):
        p = o_link.actInv(s + f * (e - s) + offset * lateral)
        out.append(AccelerometerPlacement(name, link.name, tuple(float(x) for x in p), rpy))
    return out


def _expected_errors(arm: ArmModel, noise, traj, stride: int) -> dict[str, float]:
    rec = recording_from_trajectory(arm, traj.t, traj.q, traj.v, traj.a)
    with warnings.catch_warnings():
        # the map tries sensors close together on purpose: their noise gain is what it shows
        warnings.simplefilter("ignore", SensorGeometryWarning)
        bias = angle_error(estimate(arm, rec, method="analytic", initial=traj.q[0]).q, traj.q)
    noise_model = BoundModel(arm, noise, "full")
    data = arm.model.createData()
    idx = np.arange(0, len(traj), stride)
    var = np.array([np.diagonal(closed_form_covariance(arm, traj.q[k], noise_model.noise, data)) for k in idx])
    paper = math.sqrt(float(np.nanmean(bias[idx] ** 2 + var)))
    full = np.array([noise_model.std(traj.q[k], traj.v[k], traj.a[k]) for k in idx])
    full = full[np.isfinite(full)]
    return {"paper": paper, "full": math.sqrt(float(np.mean(full**2))) if full.size else math.inf}


def placement_map(
    arm: ArmModel,
    noise=None,
    task: str = "reach_forward",
    seed: int = 0,
    fractions: npt.ArrayLike = PLACEMENT_FRACTIONS,
    offsets: npt.ArrayLike = PLACEMENT_OFFSETS,
    rate: float = 50.0,
    samples: int = 40,
    thorax=None,
    side: str | None = None,
) -> PlacementMap:
    """Expected error over a task for each sensor placement (see the module doc).

    Args:
        arm: The arm model (its sensors' orientation is kept).
        noise: Per-axis sensor noise (``None``: presets).
        task: One of :data:`armik_pin.TASKS`.
        seed: Seed of the task's variation.
        fractions: Distances from the shoulder, fractions of the upper arm, in (0, 1].
        offsets: Off-axis mounts [m], >= 0.
        rate: Sampling rate [Hz] of the simulated task.
        samples: About how many samples of the task the covariance and bound are evaluated at
            (evenly spaced; the bias uses every sample).
        thorax: Thorax frame for the lateral direction (see :func:`armik_pin.isb_angles`).
        side: ``"right"``/``"left"`` (``None``: inferred, else the thorax's right).
    """
    fr = np.asarray(fractions, dtype=float)
    off = np.asarray(offsets, dtype=float)
    if fr.ndim != 1 or fr.size < 2 or np.any(fr <= 0) or np.any(fr > 1):
        raise InputError(f"fractions must be at least two numbers in (0, 1], got {fractions!r}")
    if off.ndim != 1 or off.size < 1 or np.any(off < 0) or not np.all(np.isfinite(off)):
        raise InputError(f"offsets must be non-negative finite distances [m], got {offsets!r}")
    traj = task_trajectory(arm, task, rate=rate, seed=seed)
    stride = max(1, len(traj) // max(int(samples), 1))
    err = {info: np.full((off.size, fr.size, fr.size), np.nan) for info in ("paper", "full")}
    for o, d in enumerate(off):
        for i, fa in enumerate(fr):
            for j, fb in enumerate(fr):
                if fa >= fb:
                    continue
                candidate = arm.with_accelerometers(_placements(arm, float(fa), float(fb), float(d), thorax, side))
                for info, value in _expected_errors(candidate, noise, traj, stride).items():
                    err[info][o, i, j] = value
    best = {}
    for info, e in err.items():
        o, i, j = np.unravel_index(np.nanargmin(e), e.shape)
        best[info] = (float(fr[i]), float(fr[j]), float(off[o]), float(e[o, i, j]))
    current = _expected_errors(arm, noise, traj, stride)
    return PlacementMap(fr, off, err, best, current, arm.upper_arm_length)
