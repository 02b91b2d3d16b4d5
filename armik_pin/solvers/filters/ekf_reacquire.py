"""The EKF's divergence check: is the filter lost, and which discrete solution to restart at.

Used by :class:`armik_pin.solvers.filters.ekf.EKFEstimator` (option
``reacquire``): the normalised innovations squared of both measurement blocks
are summed over windows of :data:`CONSISTENCY_WINDOW`; a window far above its
chi-square band (:data:`CONSISTENCY_PROBABILITY`) means the filter may have
lost the solution, and the closed form's discrete hypotheses at the next
sample where the arm moves slowly are scored against the accelerometers
(:meth:`Reacquisition.best_hypothesis`).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ...model.arm import ArmModel, angle_wrap
from ..closed_form.analytic import AnalyticEstimator
from ..closed_form.euler import decompositions
from ..closed_form.swivel import geometry
from .mirror import MirrorTest

#: for consistency: the sum of the normalised innovations squared of both
#: blocks (12 degrees of freedom a sample) over a window is chi-square with
#: ``12 n`` degrees of freedom when the filter is right; far above its band
#: (:data:`CONSISTENCY_PROBABILITY`) the filter has lost the solution (or the
#: noise model is wrong), and it checks the closed form's discrete
#: hypotheses (:meth:`Reacquisition.best_hypothesis`).
CONSISTENCY_WINDOW = 0.25

#: Upper-tail probability of the consistency band (a right filter leaves it
#: once in 10,000 windows).
CONSISTENCY_PROBABILITY = 0.9999

#: Cap of one sample's NIS in the window sum (one glitch cannot fail a window alone).
CONSISTENCY_CAP = 1000.0

#: Score margin (sum of squared residuals over the preset variances, i.e.
#: twice a log-likelihood ratio) by which a hypothesis must beat the current
#: solution to replace it: odds of e^10 ≈ 22,000 to 1.
HYPOTHESIS_MARGIN = 20.0


class Reacquisition:
    """The consistency windows and the hypothesis test of one EKF (see the module docstring).

    Args:
        arm: The arm model.
        analytic: The filter's closed-form estimator (solved hinted here).
        mirror: The accelerometers' gravity-term test (:class:`~armik_pin.solvers.filters.mirror.MirrorTest`).
        rate: Sampling rate [Hz] (window length in samples).
        calm: Acceleration field [1/s²] (``|α| + |ω|²``) a restart at rest covers.
    """

    def __init__(self, arm: ArmModel, analytic: AnalyticEstimator, mirror: MirrorTest, rate: float, calm: float) -> None:
        from scipy.stats import chi2  # scipy.stats is slow to import: only where a filter is built

        self.arm = arm
        self._analytic = analytic
        self._mirror = mirror
        self._geometry = geometry(arm)
        self._calm = calm
        self._window_size = max(2, int(round(CONSISTENCY_WINDOW * rate)))
        # upper quantile of the window's NIS sum (12 degrees of freedom a sample)
        self._window_threshold = float(chi2.ppf(CONSISTENCY_PROBABILITY, 12 * self._window_size))
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new recording)."""
        self.restart()
        self._last_consistent = None

    def restart(self) -> None:
        """A fresh window (the filter (re)started)."""
        self._window = [0.0, 0]
        self._suspect = False

    def check(self, nis: float, q: np.ndarray, hand_pose, acc_a, acc_b, acc: np.ndarray) -> np.ndarray | None:
        """Add one sample (both blocks' NIS ``nis``, the filter's angles ``q`` [rad] before the
        update) and return the configuration [rad] (7,) to restart at, or ``None``.

        A restart is at rest (the prior's rate spread): it waits for a sample where the arm's
        acceleration field is within it (not in the middle of a throw).
        """
        verdict = self._consistency(nis, q)
        if verdict is not None:
            self._suspect = verdict
        mirror = self._mirror
        if not (self._suspect and mirror.acceleration_field(acc[:3], acc[3:], mirror.gravity_term(acc[:3], acc[3:])) <= self._calm):
            return None
        self._suspect = False
        return self.best_hypothesis(q, hand_pose, acc_a, acc_b, acc)

    def _consistency(self, nis: float, q: np.ndarray) -> bool | None:
        """Add one sample's NIS (both blocks, 12 degrees of freedom) to the consistency window.

        Returns:
            ``None`` while the window is open; when it closes, whether it is far
            above its chi-square band (see :data:`CONSISTENCY_WINDOW`).
        """
        w = self._window
        w[0] += nis if nis < CONSISTENCY_CAP else CONSISTENCY_CAP
        w[1] += 1
        if w[1] < self._window_size:
            return None
        total, count = w
        self._window = [0.0, 0]
        if total > self._window_threshold:
            return True
        self._last_consistent = q.copy()
        return False


    def best_hypothesis(self, x_q: np.ndarray, hand_pose, acc_a, acc_b, acc: np.ndarray) -> np.ndarray | None:
        """The most likely discrete solution at this sample, when it is not the current one.

        Hypotheses: both elbow candidates of the closed form at the measured
        height (hinted by the current angles), each with the other solution
        of either three-axis group where it fits the limits
        (:func:`~armik_pin.solvers.closed_form.euler.decompositions`). They all fit
        the hand pose exactly (by construction) and differ in the upper
        arm's orientation, which all six accelerometer axes measure: the
        combination of the two sensors that cancels the centripetal and
        tangential terms (:meth:`armik_pin.solvers.filters.mirror.MirrorTest.gravity_term`,
        ``Γ = Sᵀ(-g)``, noise ``σ_γ`` per axis) is compared with each
        hypothesis' and the current state's own ``Sᵀ(-g)``: ``|Γ - Sᵀ(-g)|² / σ_γ²``
        (sensors off the axis leave ``α × d + ω × (ω × d)`` in ``Γ``; the
        check runs only where the arm moves slowly, see :meth:`check`).
        (Scoring with the filter's dynamic accelerometer model needs joint
        rates, and those of a lost filter are as wrong as its angles: on
        human.urdf the true candidate then scored worse than the lost state.)
        The best candidate replaces the state when it scores better by more
        than :data:`HYPOTHESIS_MARGIN`, in the decomposition nearest the
        state at the end of the last consistent window (the decompositions
        of one pose fit every measurement alike: continuity decides, from
        before the filter was lost).

        Args:
            x_q: The filter's angles [rad] (7,).
            hand_pose, acc_a, acc_b: The sample, as given to the filter's ``step``.
            acc: Its specific forces, A then B [m/s²] (6,).

        Returns:
            The best configuration [rad] (7,), or ``None`` (keep the state).
        """
        an = self._analytic
        q = np.clip(x_q, self.arm.lower, self.arm.upper)
        hint = tuple(float(v) for v in q)
        z, status = an.step(hand_pose, acc_a, acc_b, hint=hint)
        if status == "missing":
            return None
        elbows = [z]
        if an.last is not None and an.last.branch >= 0:
            elbows.append(an.mirror_last(hand_pose, hint)[0])
        G = self._geometry
        gamma = self._mirror.gravity_term(acc[:3], acc[3:])
        var = self._mirror.variance
        down = -np.asarray(self.arm.gravity, dtype=float)
        b = [np.asarray(v, dtype=float) for v in G.b[:3]]

        def score(qq):
            # the upper arm's rotation Rot(b1, q1) Rot(b2, q2) Rot(b3, q3)
            s = pin.exp3(b[0] * qq[0]) @ pin.exp3(b[1] * qq[1]) @ pin.exp3(b[2] * qq[2])
            d = gamma - s.T @ down
            return float(d @ d) / var

        own = score(q)
        best, best_cost = None, math.inf
        for e in elbows:
            cost = score(e)
            if cost < best_cost:
                best, best_cost = decompositions(G, e), cost
        if not own - best_cost > HYPOTHESIS_MARGIN:
            return None
        # The decompositions of one pose fit every measurement alike: continuity decides,
        # from the last state the consistency test passed (the current one is lost).
        ref = q if self._last_consistent is None else self._last_consistent
        d = [float(np.sum(angle_wrap(np.asarray(o) - ref) ** 2)) for o in best]
        return np.array(best[int(np.argmin(d))])
