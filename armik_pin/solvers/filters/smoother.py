"""Rauch–Tung–Striebel smoother over the joint Kalman filter (method ``smoother``).

Offline: runs the forward filter of :mod:`armik_pin.solvers.filters.kalman` over the
whole recording (same motion model, noise levels and options), then the RTS
backward pass per joint (vectorised over joints)::

    C_k   = P_k|k Fᵀ P_k+1|k⁻¹
    m_k|N = m_k|k + C_k (m_k+1|N - m_k+1|k)       (angle difference wrapped)
    P_k|N = P_k|k + C_k (P_k+1|N - P_k+1|k) C_kᵀ

The backward pass uses the forward pass's own per-step prediction covariances
(process noise adapted to the motion included), so it is the exact smoother of
the model the filter ran. Missing and degenerate samples were prediction steps in the forward pass;
the backward pass fills them from both sides, so their ``std`` is smaller
than the filter's. Samples before the filter's first update keep the
closed-form value (NaN when missing) and no ``std``. The status is the
closed-form status. Smoothed angles outside a joint's range are projected
onto it, as the forward filter does.
"""

from __future__ import annotations

import time

import numpy as np
import numpy.typing as npt

from ...result import Estimate
from ...model.arm import ArmModel, angle_wrap
from ...io.recording import Recording
from .kalman import ESTIMATE_OPTIONS as kalman_options
from .kalman import run_filter
from .motion import white_jerk_matrices


def smooth(run) -> tuple[np.ndarray, np.ndarray]:
    """RTS backward pass over a forward run.

    Args:
        run: A :class:`~armik_pin.solvers.filters.kalman.FilterRun`.

    Returns:
        ``(mean, cov)``: smoothed means (N, 7, n) and covariances (N, 7, n, n)
        (NaN before the first filtered sample).
    """
    n = run.q.shape[0]
    ms = run.mean_filt.copy()
    cs = run.cov_filt.copy()
    order = run.settings.order
    cache: dict[float, np.ndarray] = {}
    restart = run.restart
    for k in range(n - 2, run.first - 1, -1):
        if restart is not None and restart[k + 1]:
            continue  # the filter restarted at k + 1: sample k ends a segment (its filtered state)
        dt = float(run.dt[k + 1])
        if dt not in cache:
            cache[dt] = white_jerk_matrices(dt, order)[0]
        f = cache[dt]
        pf = run.cov_filt[k]
        pp = run.cov_pred[k + 1]
        # C = Pf Fᵀ Pp⁻¹  ⇔  Pp Cᵀ = F Pf  (Pp, Pf symmetric)
        c = np.swapaxes(np.linalg.solve(pp, f @ pf), 1, 2)
        d = ms[k + 1] - run.mean_pred[k + 1]
        d[:, 0] = angle_wrap(d[:, 0])
        ms[k] = run.mean_filt[k] + np.einsum("jab,jb->ja", c, d)
        cs[k] = pf + c @ (cs[k + 1] - pp) @ np.swapaxes(c, 1, 2)
    return ms, cs


#: Options of method ``smoother``: those of ``kalman`` (the forward pass).
ESTIMATE_OPTIONS = kalman_options


def estimate(arm: ArmModel, recording: Recording, initial: npt.ArrayLike | None = None, **options) -> Estimate:
    """Closed form, forward Kalman filter, RTS backward pass (method ``smoother``).

    Args:
        arm: The arm model.
        recording: The recording.
        initial: Configuration hint [rad] for the closed form's elbow branch.
        **options: As for :func:`armik_pin.solvers.filters.kalman.estimate`.

    Returns:
        The estimate with the smoothed ``std`` [rad]; ``extra`` holds
        ``"closed_form"`` and ``"filtered"`` angles (N, 7), ``"unprojected"``
        (N, 7) [rad]: the smoothed angles before their projection onto the
        joint limits (equal to ``q`` where the projection changed nothing), and the forward
        filter's ``"mirror_switch"`` and ``"restart"`` (bool (N,); the backward
        pass does not cross either).
    """
    t0 = time.perf_counter()
    run = run_filter(arm, recording, initial=initial, **options)
    ms, cs = smooth(run)
    q = run.q.copy()
    std = run.std.copy()
    sl = slice(run.first, None)
    center = 0.5 * (arm.lower + arm.upper)
    q[sl] = angle_wrap(ms[sl, :, 0], center)
    # The same projection onto the joint limits as the forward filter
    # (JointKalmanFilter): the backward pass mixes in the predictions, which
    # can leave a joint's range at its stop (e.g. a straight elbow).
    bounded = (arm.upper - arm.lower) < 2.0 * np.pi - 1e-12
    unprojected = q.copy()
    q[sl] = np.where(bounded, np.clip(q[sl], arm.lower, arm.upper), q[sl])
    std[sl] = np.sqrt(cs[sl, :, 0, 0])
    total = time.perf_counter() - t0
    return Estimate(
        t=recording.t.copy(),
        q=q,
        status=run.status.copy(),
        joint_names=arm.joint_names,
        method="smoother",
        std=std,
        timing={"total": total, "per_sample": total / len(recording)},
        extra={"closed_form": run.closed_form, "filtered": run.q, "mirror_switch": run.mirror,
               "restart": run.gap_restart, "unprojected": unprojected},  # fmt: skip
    )
