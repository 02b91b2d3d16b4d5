"""The default estimator (method ``robust``): the swivel angle tracked on the whole circle.

Given the hand pose, an S-R-S arm has one free parameter, the swivel angle
``psi`` of the elbow about the shoulder-wrist line. This method estimates
``psi`` and gets the seven angles from the closed form
(:func:`~armik_pin.solvers.closed_form.analytic.angles_from_swivel`), so the estimate
reproduces the measured hand pose by construction (up to a wrist out of the
elbow's reach, status ``reach_clamped``); ``Estimate.extra`` reports the
hand-pose residual either way.

Why the whole circle: the paper's information (the elbow height from the
two radial accelerations) leaves two elbows, mirror images on the circle;
the closed form and the paper's filters keep one by continuity and, once
they hold the wrong one, stay on it. All three axes of both accelerometers
tell the two apart at almost every pose (they see the upper arm's roll, not
only its elevation; see ``shared/reference/mirror-observability.md``), and
the joint limits rule out the mirror in most poses. So:

1. **Global stage (every swivel angle in play).** ``bins`` angles on the
   circle (default 72, 5°) are scored at every sample with the full
   measurement model of both accelerometers at their real placement
   (gravity and the motion of the upper arm at constant swivel, see
   :mod:`armik_pin.solvers.robust.grid`) with a heavy-tailed (Student-t)
   likelihood, plus a soft joint-limit prior (:func:`~armik_pin.solvers.robust.global_stage.limit_log_prior`);
   samples are grouped in blocks of ``block`` seconds. A random-walk motion
   model with a small probability of a jump links the blocks (a hidden
   Markov model on the circle), and the most likely sequence is found by
   Viterbi (:mod:`armik_pin.solvers.robust.global_stage`). Both elbow candidates of the paper and every other angle are
   hypotheses here; a wrong stretch cannot persist when the data disagree,
   and after a gap the jump term re-acquires.
2. **Local stage (precision).** Near that sequence each sample's squared
   residual (a quadratic form in ``cos psi``, ``sin psi``) is minimised by a
   few Newton steps, giving a measurement of ``psi`` and its variance; a
   smoother with a white-acceleration prior smooths them, its process noise
   chosen by maximum (restricted) likelihood with the measurements
   de-weighted by their correlation time (:mod:`armik_pin.solvers.robust.smoothing`). The derivative window of the
   motion terms is chosen by the residual. Then the whole trajectory is
   solved by Gauss-Newton with the swivel's own motion in the model
   (:mod:`armik_pin.solvers.robust.path`), and a last
   Rauch-Tung-Striebel pass gives the variance.
3. **Discrete choices of the closed form** (each three-axis group's two
   decompositions, the elbow bend): the one with the smaller limit
   violation, on a tie (both inside the limits) the one nearest the
   previous sample's angles, so the estimate stays continuous through the
   shoulder's decomposition singularity (e.g. near 90° abduction for a
   Z-X-Y shoulder).

Noise levels come from the data: the hand position's noise from its
fourth differences, the accelerometer residual level (sensor noise plus
everything the model does not capture) from the residuals themselves
(robust scale, re-estimated at each pass), and the swivel's motion
bandwidth by maximum likelihood over a grid of process noises
(:data:`~armik_pin.solvers.robust.options.PROCESS_PSD`). A preset
(``accel_noise``, ``pose_noise``), when given, only enters as a prior
worth :data:`~armik_pin.solvers.robust.options.PRIOR_WEIGHT` samples: a wrong one cannot make the estimate
diverge.

Statuses: those of the closed form (``ok``, ``reach_clamped``,
``euler_singular``), ``missing`` (non-finite input: NaN out; the swivel
track continues through the gap, and a hole of at most
:data:`~armik_pin.solvers.robust.options.HOLE_TIME` does not even break the
derivative windows and the smoothing into runs: :mod:`armik_pin.solvers.robust.holes`;
samples a recording leaves out, a time step of two or more periods, are put
back as missing rows first)
and ``gated`` (an accelerometer reading
beyond :data:`~armik_pin.solvers.robust.options.ACC_LIMIT` or far off the model, :data:`~armik_pin.solvers.robust.options.GATE`: the sample's
angles come from its hand pose and the swivel track, without its
accelerometers). ``Estimate.extra``: ``"swivel"``
[rad] (from the transported reference direction), ``"swivel_std"`` [rad],
``"hand_residual_mm"`` and ``"hand_residual_deg"`` (FK of the estimate vs
the measured hand pose), ``"noise_std"`` (estimated accelerometer residual
level per axis [m/s²] and hand position noise [m], shape (2,)).
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np
import numpy.typing as npt
from threadpoolctl import ThreadpoolController

from ...result import Estimate
from ...solvers.options import option_names
from ...io.recording import Recording
from ...inputs import check_initial
from ..closed_form.analytic import angles_from_swivel
from ..closed_form.swivel import geometry
from .global_stage import global_path, swivel_angles
from .grid import poe_poses
from ...angles import wrap
from .holes import on_even_steps
from .options import HOLE_TIME, LIMIT_SLACK, PATH_ITERATIONS, STUDENT_NU, RobustOptions, combine_with_prior
from .path import refine_path
from .smoothing import local_pass
from .track import (
    Track,
    derivative_window,
    directions,
    form,
    motion_terms,
    moving,
    position_noise,
    rates,
    select_window,
    sensor_geometry,
)

__all__ = ["estimate", "RobustOptions"]


def estimate(arm, recording: Recording, initial: npt.ArrayLike | None = None, bins: int = 72,
             block: float = 0.08, passes: int = 3, accel_noise=None, pose_noise=None,
             swivel_motion: bool = True, jit: bool | None = None) -> Estimate:
    """Joint angles with the swivel tracked over the whole circle (method ``robust``, the default).

    Args:
        arm: The arm model.
        recording: Hand poses (base frame) and accelerometer readings (sensor frames).
        initial: Optional configuration [rad], shape (7,): the reference for
            the closed form's discrete choices at the first sample.
        bins: Swivel angles of the global stage (default 72: 5°).
        block: Block length of the global stage [s].
        passes: Passes of the local stage.
        accel_noise: Optional accelerometer preset (prior on the residual level).
        pose_noise: Optional hand-pose preset (prior on the position noise).
        swivel_motion: See :class:`RobustOptions`.
        jit: See :class:`RobustOptions`.

    Returns:
        The estimate (see the module docstring for ``std`` and ``extra``).
    """
    t_start = time.perf_counter()
    # One BLAS thread: the banded solves and small products here are far below the size where
    # threads pay, and OpenBLAS's threads spin against other work on a shared machine (a
    # 1000 x 21 banded Cholesky took 2-190 ms with two threads on a loaded 2-core machine,
    # 0.3 ms with one).
    with _blas_controller().limit(limits=1, user_api="blas"):
        opts = RobustOptions(bins, block, passes, accel_noise, pose_noise, swivel_motion, jit)
        return _estimate(arm, recording, initial, opts, t_start)


@functools.lru_cache(maxsize=1)
def _blas_controller() -> ThreadpoolController:
    """The process's thread pools, inspected once (finding them reads the loaded libraries: ~4 ms)."""
    return ThreadpoolController()


def _estimate(arm, given, initial, opts: RobustOptions, t_start: float):
    """Body of :func:`estimate` (arguments as there, the options validated)."""
    init = check_initial(arm, initial)
    # samples left out by a short time step are put back as missing rows (bridged like holes)
    regridded = on_even_steps(given, HOLE_TIME)
    recording, rows = (given, None) if regridded is None else regridded

    def own(a):
        """A per-sample array at the given recording's rows."""
        return a if rows is None or a is None else a[rows]

    n = len(recording)
    tr = Track(arm, recording)
    psi = np.full(n, np.nan)
    psi_var = np.full(n, np.nan)
    sigma2 = float("nan")
    pos_std = 0.0
    if tr.runs:
        pos_std, window = _first_window(arm, tr, opts)
        u2 = motion_terms(tr, window)
        wq = form(tr, u2)
        psi, sigma2 = global_path(arm, tr, wq, opts)
        psi, psi_var, sigma2 = _local_stage(tr, psi, window, u2, wq, sigma2, opts)
    q, status, std = _angles(arm, tr, psi, psi_var, init, opts.jit)
    res_mm, res_deg = _hand_residual(arm, q, recording)
    total = time.perf_counter() - t_start
    return Estimate(
        t=given.t.copy(),
        q=own(q),
        status=own(status),
        joint_names=arm.joint_names,
        method="robust",
        std=own(std),
        timing={"total": total, "per_sample": total / max(len(given), 1)},
        extra={
            "swivel": own(psi),
            "swivel_std": own(np.sqrt(psi_var)),
            "hand_residual_mm": own(res_mm),
            "hand_residual_deg": own(res_deg),
            "noise_std": np.array([math.sqrt(sigma2) if sigma2 == sigma2 else np.nan, pos_std]),
        },
    )


def _first_window(arm, tr: Track, opts: RobustOptions) -> tuple[float, int]:
    """The hand position's noise [m] (from the data, the preset as a prior) and the derivative window it allows [samples]."""
    pos_std, n_pos = position_noise(tr.wrist, tr.pose_runs)
    pos_std = math.sqrt(max(combine_with_prior(pos_std**2, n_pos, opts.pose_prior), 0.0))
    lever = max(math.hypot(*d) for d, _ in sensor_geometry(arm)) / max(geometry(arm).l_u, 1e-6)
    return pos_std, derivative_window(tr.rate, pos_std, lever)


def _local_stage(tr: Track, psi: np.ndarray, window: int, u2, wq: np.ndarray, sigma2: float,
                 opts: RobustOptions) -> tuple[np.ndarray, np.ndarray, float]:
    """The local stage from the global path ``psi`` [rad]: (swivel [rad], its variance [rad²], residual variance [m²/s⁴]).

    The derivative window chosen per sample (:func:`~armik_pin.solvers.robust.track.select_window`),
    ``passes - 1`` smoothed passes, the trajectory with the swivel's own motion
    (:func:`~armik_pin.solvers.robust.path.refine_path`, option ``swivel_motion``), and one
    last pass at the final path for the variance (and the gated samples).
    """
    window, u2, wq = select_window(tr, psi, window, u2, wq)
    for it in range(opts.passes - 1):
        psi, _, sigma2 = local_pass(tr, psi, wq, opts, False)
    if opts.swivel_motion:
        d1s = rates(tr, window)
        terms = [(t, d1, d2) for t, d1, d2 in zip(tr.terms, d1s, u2)]
        psi, sigma2 = refine_path(terms, tr.z, tr.nc, tr.gravity, psi, tr.runs, tr.dt, sigma2, tr.psd,
                                  tr.valid & ~tr.absurd, STUDENT_NU, PATH_ITERATIONS)  # fmt: skip
        wq = form(tr, moving(tr, u2, psi, window, d1s))
    # the variance (and the gated samples) from one last local pass at the final path
    psi_last, psi_var, sigma2 = local_pass(tr, psi, wq, opts, True)
    if not opts.swivel_motion:
        psi = psi_last
    return psi, psi_var, sigma2


def _angles(arm, tr: Track, psi: np.ndarray, psi_var: np.ndarray, init, jit: bool | None):
    """The seven angles of the swivel ``psi`` [rad] by the closed form: (q [rad] (N, 7), status (N,), std [rad] or None).

    The standard deviations are ``|dq/dpsi|`` (a finite difference) times the swivel's.
    """
    direction = directions(tr, np.where(np.isfinite(psi), psi, 0.0))
    wrist = np.where(tr.missing[:, None], np.nan, tr.wrist)
    q, status = angles_from_swivel(arm, wrist, direction, tr.rot, previous=init, limit_slack=LIMIT_SLACK)
    status[tr.gated & (status == "ok")] = "gated"
    std = None
    if np.any(np.isfinite(psi_var)):
        eps = 1e-4
        ref = np.where(np.isfinite(q), q, 0.0)
        q_eps = swivel_angles(arm, wrist, directions(tr, np.where(np.isfinite(psi), psi + eps, 0.0)), tr.rot, ref,
                              LIMIT_SLACK, jit)  # fmt: skip
        dq = wrap(q_eps - q) / eps
        std = np.abs(dq) * np.sqrt(np.where(np.isfinite(psi_var), psi_var, np.nan))[:, None]
    return q, status, std


def _hand_residual(arm, q: np.ndarray, recording: Recording) -> tuple[np.ndarray, np.ndarray]:
    """Hand position [mm] and orientation [deg] error of FK(q) against the measured hand pose (base frame)."""
    axes, points, r0, p0 = _hand_chain(arm)
    ok = np.all(np.isfinite(q), axis=1)
    rot, pos = poe_poses(axes, points, np.where(ok[:, None], q, 0.0), r0, p0)
    mm = 1e3 * np.linalg.norm(pos - recording.hand_position, axis=1)
    err = np.einsum("nji,njk->nik", rot, recording.hand_rotation())
    cos = np.clip(0.5 * (np.trace(err, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    deg = np.degrees(np.arccos(cos))
    mm[~ok] = np.nan
    deg[~ok] = np.nan
    return mm, deg


def _hand_chain(arm):
    """Joint axes and axis points at q = 0, and the hand frame at q = 0 (base frame), from Pinocchio."""
    points, axes = arm.joint_axes(np.zeros(7))
    axes = np.array([a / np.linalg.norm(a) for a in axes])
    hand = arm.hand_pose(np.zeros(7))
    return axes, points, np.array(hand.rotation), np.array(hand.translation)


ESTIMATE_OPTIONS = option_names(estimate, exclude=("arm", "recording", "initial"))
