"""Method ``analytic``: the closed-form estimator of Mihelj & Munih, for any S-R-S URDF arm.

This module is the method's entry (:data:`armik_pin.estimate.METHODS`): the
batch :func:`estimate`, the streaming :class:`AnalyticEstimator` and the
closed form's public functions, each implemented in the module of its
concept (see :mod:`armik_pin.solvers.closed_form`).

Method (every formula derived again from the model; see
``shared/reference/NOTES.md`` for the paper's misprints):

1. **Elbow height** from the two accelerometers. For a sensor on the
   shoulder-elbow line at distance ``r`` from a fixed shoulder, the specific
   force along its axis (unit elbow → shoulder) is
   ``f = g (up·axis) + r |omega_perp|²`` exactly, and ``up·axis = -h / l_u``
   with ``h`` the elbow height above the shoulder along ``arm.up``. Two
   sensors cancel the centripetal term:
   ``G = (r_b f_a - r_a f_b) / (r_b - r_a) = -g h / l_u``, so
   ``h = -l_u G / g`` (:func:`elbow_height`, :mod:`~armik_pin.solvers.closed_form.height`). Independent reading noise
   ``sigma`` on both sensors gives ``sigma_G = k sigma`` with
   ``k = sqrt(r_a² + r_b²) / |r_b - r_a|`` (:func:`height_noise_gain`).
2. **Elbow on the swivel circle** (:mod:`armik_pin.solvers.closed_form.swivel`): two
   candidates at that height (mirror images about the vertical plane through
   the shoulder-wrist line). The branch is chosen by continuity — the
   candidate nearest the elbow extrapolated (quadratically, in sample index)
   from the last three chosen elbows, so passes through the top or bottom of
   the circle, where the candidates meet, are followed — else by the hint
   ``initial`` (the candidate whose full solution has the smaller limit
   violation, then is nearest the hint), else the same with the limits'
   centre as hint. Sampling is assumed uniform; missing samples count as
   steps of the extrapolation (up to :data:`~armik_pin.solvers.closed_form.branch.HISTORY_SPAN` samples back).
3. **Seven angles** in the product-of-exponentials form of the URDF,
   ``R(q) = Rot(b1, q1) ... Rot(b7, q7) R(0)`` with ``b_i`` the joint axes
   at ``q = 0`` in the base frame: the elbow angle from the law of cosines
   on ``|w - s|`` (two bends ``±``), the shoulder rotation ``S`` as the
   rotation taking the ``q = 0`` triad (shoulder→wrist, shoulder-wrist
   line→elbow) onto the measured one, ``q1..q3`` from ``S`` and
   ``q5..q7`` from ``Rot(b4, -q4) S^T R_hand R_hand(0)^T`` by a general
   three-axis decomposition for arbitrary unit axes (two solutions each).

Choices among the discrete solutions (elbow bend, each Euler pair, the 2π
representative): each angle is wrapped into its joint's limit range (the
representative nearest the range); among solutions, the one with the
smaller limit violation wins; on a tie (e.g. both inside the limits) the one
nearest the reference — the previous estimates extrapolated to this sample
(quadratically from three consecutive ones, linearly from two, see
:func:`~armik_pin.solvers.closed_form.branch.sequence_reference`: where the two solutions of a non-orthogonal
three-axis group meet, only the motion's continuation tells them apart),
else the previous estimate, else ``initial``, else the limits' centre.

Statuses (first that applies): ``missing`` (non-finite or implausible
input, see :func:`armik_pin.inputs.plausible_sample`: NaN out, the state is kept so the
next valid sample continues), ``reach_clamped`` (wrist
out of the elbow's reach: clamped along the shoulder-wrist line; or, on an
arm with non-orthogonal shoulder or wrist axes, the hand's rotation out of
the reach of a three-axis group for the chosen elbow, see :func:`~armik_pin.solvers.closed_form.euler.euler_solutions`:
the nearest reachable middle angle is used),
``swivel_unobservable`` (half vertical range of the circle below
``swivel_tolerance``: shoulder-wrist line near vertical or arm straight —
the previous elbow direction is carried over to the new circle),
``height_clamped`` (measured height outside the circle's vertical range:
the nearest point, top or bottom, is used), ``euler_singular`` (first and
third axis of a three-axis group aligned within ``singular_tolerance``: the
free first angle keeps its value of the previous estimate, else of the
hint). ``Estimate.extra`` has every flag as a bit of ``"flags"`` (1 reach,
2 swivel unobservable, 4 height, 8 shoulder singular, 16 distal singular,
32 missing, 64 rotation out of reach: :mod:`~armik_pin.solvers.closed_form.flags`).
Among the discrete solutions, one that meets the hand rotation wins over one
that cannot (the missed angle counts as a limit violation).

The batch :func:`estimate` runs a sequence either through the compiled loop
over samples (``jit``; the continuing kernel the streaming step runs, with
the same Python step for the samples it leaves to Python: a first sample, a
held swivel, a bend tie, a singularity) or vectorised with numpy over
samples (blocks of ``chunk_size``; the few samples whose result depends on
the previous one in a way the vectorised pass cannot know are redone one by
one with the same scalar kernel that :class:`AnalyticEstimator` uses), so
batch and streaming agree to rounding (the tests hold them to 1e-12 rad).

Per-sample estimation: ``estimate(arm, recording, initial=Q)`` with ``Q`` of
shape (N, 7) (or ``independent=True``) treats every sample on its own with
its own hint. One sample has two exact solutions (the two candidates); the
hint decides, so near the top or bottom of the circle a hint far from the
truth can select the mirror solution (exact for the measurements as well).
"""

from __future__ import annotations

from .batch import ESTIMATE_OPTIONS, estimate
from .bend import SINGULAR_TOLERANCE, elbow_bend, shoulder_rotation_for
from .height import elbow_height, height_noise_gain
from .known_elbow import angles_from_elbow, angles_from_swivel, solve_swivel_sample
from .streaming import AnalyticEstimator
from .swivel import SwivelCircle, elbow_candidates, swivel_circle, wrist_from_hand

__all__ = [
    "ESTIMATE_OPTIONS",
    "SINGULAR_TOLERANCE",
    "AnalyticEstimator",
    "SwivelCircle",
    "angles_from_elbow",
    "angles_from_swivel",
    "elbow_bend",
    "elbow_candidates",
    "elbow_height",
    "estimate",
    "height_noise_gain",
    "shoulder_rotation_for",
    "solve_swivel_sample",
    "swivel_circle",
    "wrist_from_hand",
]
