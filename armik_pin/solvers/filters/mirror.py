"""Which of the two elbow candidates the accelerometers' transverse axes favour.

The closed form (:mod:`armik_pin.solvers.closed_form.analytic`) uses one number from the
two accelerometers, the elbow height, from their readings along the upper
arm; the height leaves two elbow candidates, mirror images across the
vertical plane through the shoulder-wrist line. The paper's filter keeps
the one its prediction hints at; where the candidates merge (top or bottom
of the swivel circle, or a clamped height) the prediction cannot tell, and
the filter may leave on the mirror side and stay there for as long as the
arm rests. The readings' other axes tell the two apart (the shared-reference
note ``mirror-observability.md``); this module turns that into a sequential
test the filters run beside the paper's update.

**Gravity term in the upper-arm frame.** Both sensors ride on the upper
arm, whose rotation is ``S = Rot(b1, q1) Rot(b2, q2) Rot(b3, q3)`` (axes at
``q = 0``, base frame); sensor ``i`` at rest reads ``f_i = R_i0ᵀ Sᵀ (-g)``
with ``R_i0`` its rotation at ``q = 0``. Moving about a fixed shoulder its
origin ``p_i = r_i u`` (``u`` the upper-arm axis, ``r_i`` its distance
from the shoulder) adds ``α × p_i + ω × (ω × p_i)``, linear in ``r_i``, so
the combination the closed form uses for the height, applied to all three
axes, cancels it exactly::

    Γ = (r_b R_a0 f_a - r_a R_b0 f_b) / (r_b - r_a) = Sᵀ (-g)        [m/s², base frame at q = 0]

(sensors off the axis by ``d`` leave ``α × d + ω × (ω × d)``: about
0.5 m/s² for 1 cm at 50 rad/s²).

**What each candidate predicts.** The closed form builds
``S = W Lᵀ Eᵀ`` with ``W = [n, m, n × m]`` (shoulder-wrist direction, the
candidate's radial direction on the circle; base frame), ``L`` the same
triad in the elbow basis at ``q = 0`` (columns ``n0, m0, k0``, a function
of the elbow angle) and ``E`` that basis. Hence ``(E k0) · Sᵀ(-g) = (n × m)
· (-g)``: the component of ``Γ`` along ``κ = E k0`` (for a planar elbow
``κ = ∓ b4``, the elbow axis) is ``γ`` and a candidate predicts
``c = |g| up · (n × m)``; its mirror has ``-c`` (the reflection flips
``n × m`` across the vertical plane) and the other components are shared.
With ``σ_γ = k σ_f`` (``k`` the height's noise gain,
:func:`armik_pin.solvers.closed_form.analytic.height_noise_gain`, ``σ_f`` the
accelerometer noise per axis) the log-likelihood ratio of the mirror
against the chosen candidate is::

    λ = [(γ - c)² - (γ + c)²] / (2 σ_γ²) = -2 γ c / σ_γ²

which vanishes where the candidates merge (``c = 0``). The spread of ``c``
from the height is left out on purpose: near the merge point a height off
by a few millimetres (an accelerometer bias) moves ``|c|`` a lot, or
clamps it to 0, while ``γ`` does not depend on the height at all; with the
height's spread in the variance (``σ_c = |b/c| (l_u/ρ) σ_γ``, ``b = |g|
up·m``) the test stayed undecided for tens of samples after every rest
near the bottom of the circle, 20-30° off (reach_forward, seed 0). The
model errors ``λ`` then over-weights are handled by the test's cap and
persistence below.

**Sequential test** (a bounded CUSUM on the log-odds ``Λ`` of the mirror
against the current choice): where the readings cannot tell the
candidates apart (``|λ| <`` :data:`MERGE_EVIDENCE`: they meet at the top
or bottom of the circle, or the height was clamped there) the choice that
follows is the filter's guess from its prediction, a coin toss when the
elbow rests near the merge point; ``Λ`` restarts from 0 there and the
samples that follow add their full ``λ``: the mirror wins as soon as ``Λ``
reaches :data:`BRANCH_DECISION` (often at the first sample that separates
the candidates), and the choice is settled once ``Λ`` falls to
``-(BRANCH_EVIDENCE - BRANCH_DECISION)``. A settled choice needs
:data:`BRANCH_EVIDENCE` nats against it, each sample adding at most
``BRANCH_EVIDENCE · dt / BRANCH_PERSISTENCE``, so the readings must favour
the mirror for at least :data:`BRANCH_PERSISTENCE` seconds whatever the
rate: a short burst of unmodelled acceleration (a shoulder shrug, an
impact) cannot switch it.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ...exceptions import InputError
from ..closed_form.height import height_noise_gain
from ..closed_form.swivel import geometry

#: Log-likelihood ratio [nats] at which the mirror candidate wins (odds of
#: about 22,000 to 1).
BRANCH_EVIDENCE = 10.0

#: Log-likelihood ratio [nats] at which the mirror wins when the choice
#: was not yet settled (just after the candidates met): odds of 20 to 1.
BRANCH_DECISION = 3.0

#: Largest ``|λ|`` [nats] of a sample at which its readings count as unable
#: to tell the candidates apart (the score restarts from 0 there).
MERGE_EVIDENCE = 1.0

#: Shortest time [s] over which the readings must favour the mirror
#: candidate before it wins (a tenth of a second: longer than an impact or
#: a sensor glitch, shorter than any rest or slow movement).
BRANCH_PERSISTENCE = 0.1


class MirrorTest:
    """Sequential test of the chosen elbow candidate against its mirror (see the module).

    Args:
        arm: The arm model (sensor frames and distances, gravity).
        accel_std: Accelerometer noise per axis [m/s²] (white plus the
            per-run errors, :class:`armik_pin.solvers.filters.noise_model.SensorNoise`).
        evidence: :data:`BRANCH_EVIDENCE` [nats].
        persistence: :data:`BRANCH_PERSISTENCE` [s].

    Attributes:
        score: The test statistic ``Λ`` [nats] (negative: the readings
            favour the current choice).
        settled: Whether the current choice is settled (see the module).
    """

    def __init__(self, arm, accel_std: float, evidence: float = BRANCH_EVIDENCE,
                 persistence: float = BRANCH_PERSISTENCE) -> None:  # fmt: skip
        for name, value in (("accel_std", accel_std), ("evidence", evidence), ("persistence", persistence)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise InputError(f"{name} must be a positive finite number, got {value!r}")
        G = geometry(arm)
        data = arm.model.createData()
        pin.framesForwardKinematics(arm.model, data, np.zeros(arm.model.nq))
        sa, sb = arm.accelerometers
        ra, rb = float(sa.distance), float(sb.distance)
        wa, wb = rb / (rb - ra), -ra / (rb - ra)
        ma = wa * data.oMf[sa.frame_id].rotation
        mb = wb * data.oMf[sb.frame_id].rotation
        self._ma = tuple(tuple(float(x) for x in row) for row in ma)
        self._mb = tuple(tuple(float(x) for x in row) for row in mb)
        self._r0 = (data.oMf[sa.frame_id].rotation.copy(), data.oMf[sb.frame_id].rotation.copy())
        self._dist = (ra, rb)
        basis = np.asarray(G.basis, dtype=float)
        self._b4_rows = tuple(float(x) for x in np.concatenate([ma.T @ basis[:, 2], mb.T @ basis[:, 2]]))
        self._e2_rows = tuple(float(x) for x in np.concatenate([ma.T @ basis[:, 1], mb.T @ basis[:, 1]]))
        self._planar = G.planar
        self._rf, self._a, self._phi0 = G.r_f, G.a, G.phi0
        self._g = G.g
        self._up = G.up
        self._var = (height_noise_gain(arm) * float(accel_std)) ** 2  # σ_γ²
        self.evidence = float(evidence)
        self._floor = BRANCH_DECISION - float(evidence)
        self._cap_rate = float(evidence) / float(persistence)  # λ_max per second
        self.reset()

    @property
    def variance(self) -> float:
        """Variance [(m/s²)²] of each axis of the gravity term ``Γ`` (``σ_γ²``)."""
        return self._var

    def gravity_term(self, acc_a, acc_b) -> np.ndarray:
        """``Γ = Sᵀ(-g)`` [m/s²] (3,) measured, in the base frame at ``q = 0`` (see the module).

        Args:
            acc_a: Specific force of sensor A in its frame [m/s²] (3,).
            acc_b: Specific force of sensor B in its frame [m/s²] (3,).
        """
        return np.asarray(self._ma) @ np.asarray(acc_a, dtype=float) + np.asarray(self._mb) @ np.asarray(acc_b, dtype=float)

    def acceleration_field(self, acc_a, acc_b, gamma: np.ndarray) -> float:
        """``max_i |R_i0 f_i - Γ| / r_i`` [1/s²]: the upper arm's ``|α| + |ω|²`` as the sensors see it.

        Sensor ``i`` at ``r_i`` along the axis reads ``Γ`` plus the upper arm's
        acceleration field at its position, ``α × p + ω × (ω × p)`` (rotated
        like ``Γ``), of magnitude up to ``r_i (|α| + |ω|²)``.

        Args:
            acc_a: Specific force of sensor A [m/s²] (3,).
            acc_b: Specific force of sensor B [m/s²] (3,).
            gamma: :meth:`gravity_term` of the same readings.
        """
        return max(
            float(np.linalg.norm(r0 @ np.asarray(f, dtype=float) - gamma)) / r
            for r0, f, r in zip(self._r0, (acc_a, acc_b), self._dist)
        )

    def reset(self) -> None:
        """Forget the evidence gathered so far."""
        self.score = 0.0
        self.settled = False

    def log_ratio(self, sample, acc_a, acc_b) -> float:
        """``λ`` of one closed-form sample: log-likelihood ratio [nats] of the mirror candidate.

        Args:
            sample: The closed-form sample (``AnalyticEstimator.last``) with
                a chosen candidate (``branch >= 0``).
            acc_a: Specific force of sensor A in its frame [m/s²] (3 floats).
            acc_b: Specific force of sensor B in its frame [m/s²] (3 floats).

        Returns:
            ``λ`` (positive: the readings favour the mirror).
        """
        gamma, c = self.components(sample, acc_a, acc_b)
        return -2.0 * gamma * c / self._var

    def components(self, sample, acc_a, acc_b) -> tuple[float, float]:
        """``(γ, c)`` [m/s²] of one sample: the measured gravity term along ``κ`` and the chosen
        candidate's prediction of it (its mirror predicts ``-c``); arguments as :meth:`log_ratio`."""
        fa0, fa1, fa2 = acc_a
        fb0, fb1, fb2 = acc_b
        # Γ·b4 and Γ·e2 straight from the readings (rows of b4ᵀ M_a, b4ᵀ M_b, ...)
        a0, a1, a2, b0, b1, b2 = self._b4_rows
        g4 = a0 * fa0 + a1 * fa1 + a2 * fa2 + b0 * fb0 + b1 * fb1 + b2 * fb2
        # κ = E k0 for the chosen elbow bend (sign of sin of the elbow angle in the elbow basis)
        sigma = 1.0 if math.sin(sample.q[3] + self._phi0) >= 0.0 else -1.0
        if self._planar:
            gamma = -sigma * g4
        else:
            a0, a1, a2, b0, b1, b2 = self._e2_rows
            g2 = a0 * fa0 + a1 * fa1 + a2 * fa2 + b0 * fb0 + b1 * fb1 + b2 * fb2
            py = self._rf * sigma * sample.circ["s4"]
            gamma = (self._a * g2 - py * g4) / math.sqrt(py * py + self._a * self._a)
        nx, ny, nz = sample.circ["n"]
        mx, my, mz = sample.m
        ux, uy, uz = self._up
        g = self._g
        c = g * (ux * (ny * mz - nz * my) + uy * (nz * mx - nx * mz) + uz * (nx * my - ny * mx))
        return gamma, c

    def update(self, sample, acc_a, acc_b, dt: float) -> bool:
        """Add one sample's evidence; whether the mirror candidate has won.

        After a win the score is ``-BRANCH_DECISION`` (the evidence that
        won now backs the new choice).

        Args:
            sample: As for :meth:`log_ratio`.
            acc_a: Specific force of sensor A [m/s²] (3 floats).
            acc_b: Specific force of sensor B [m/s²] (3 floats).
            dt: Time since the previous sample [s] (sets the cap of one
                sample's evidence).
        """
        lam = self.log_ratio(sample, acc_a, acc_b)
        if -MERGE_EVIDENCE < lam < MERGE_EVIDENCE:
            self.score = 0.0
            self.settled = False
            return False
        if self.settled:
            cap = self._cap_rate * dt
            if lam > cap:
                lam = cap
            elif lam < -cap:
                lam = -cap
        s = self.score + lam
        if s >= BRANCH_DECISION:
            self.score = -BRANCH_DECISION
            return True
        if s > self._floor:
            self.score = s
        else:
            self.score = self._floor
            self.settled = True
        return False
