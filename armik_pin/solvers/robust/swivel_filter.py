"""The streaming swivel filter: ``(psi, psi')`` with a white-acceleration prior, its fixed-lag smoother, its bandwidth.

:class:`SwivelFilter` is the local filter of
:class:`~armik_pin.solvers.robust.streaming.RobustEstimator`: a Kalman filter on
the swivel angle ``psi`` [rad] and its rate ``psi'`` [rad/s], driven by a white
angular acceleration of density ``psd`` [rad²/s³], measured by the local minimum
of each sample's accelerometer residual (``psi`` alone, ``H = [1, 0]``).

With ``depth > 0`` it also keeps the estimates of the last ``depth``
measurement times and their cross-covariances with the current state
(the state-augmentation form of the fixed-lag smoother: each new
measurement corrects every kept estimate by ``Cov(x_i, x_k) H' / S``), so
:meth:`SwivelFilter.at` gives the smoothed swivel at a past time, which is
the Rauch-Tung-Striebel estimate of that time given the measurements up to
now. With ``depth = 0`` it is the plain filter, at the cost of a few floats.

:class:`ProcessNoiseChoice` estimates the filter's process noise density (the
swivel's motion bandwidth) online: one plain filter per candidate density on
the same measurements, each scored by the likelihood of its innovations
(the prediction-error decomposition of the measurements' marginal likelihood,
forgotten exponentially), and the best candidate chosen with a margin.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ProcessNoiseChoice", "SwivelFilter"]


class SwivelFilter:
    """A ``(psi, psi')`` Kalman filter with an optional fixed-lag smoother (see the module docstring).

    Args:
        depth: How many past measurement times to keep smoothed estimates of (0: none).

    Attributes:
        x: Current state ``[psi [rad], psi' [rad/s], p00, p01, p11]`` (covariance in rad², rad²/s, rad²/s²),
            or ``None`` before :meth:`start`.
        time: Time [s] of the current state (the estimator's clock).
    """

    def __init__(self, depth: int = 0) -> None:
        self.depth = int(depth)
        self.x: list[float] | None = None
        self.time = 0.0
        if self.depth:
            # kept estimates in a ring (entry n at row n % depth): psi and psi' of each, and their
            # covariances with the current psi (C0) and psi' (C1)
            self._X = np.zeros((self.depth, 2))
            self._C0 = np.zeros((self.depth, 2))
            self._C1 = np.zeros((self.depth, 2))
            self._T = [math.nan] * self.depth  # their times [s]
            self._count = 0  # entries kept so far
            self._first = 0  # the oldest entry still valid

    def start(self, psi: float, time: float, var_psi: float, var_rate: float, forget: bool = False) -> None:
        """(Re)start at ``psi`` [rad] with zero rate, at ``time`` [s]; the kept estimates stop being corrected.

        ``forget``: drop the kept estimates too (they were not worth keeping: a start without data).
        """
        self.x = [float(psi), 0.0, float(var_psi), 0.0, float(var_rate)]
        self.time = float(time)
        if self.depth:
            self._C0[:] = 0.0
            self._C1[:] = 0.0
            if forget:
                self._first = self._count
            self._keep()

    def predict(self, h: float, psd: float) -> None:
        """Advance the state by ``h`` [s] (process noise density ``psd`` [rad²/s³])."""
        a, b, p00, p01, p11 = self.x
        self.x = [a + h * b, b, p00 + 2 * h * p01 + h * h * p11 + psd * h**3 / 3.0, p01 + h * p11 + psd * h * h / 2.0,
                  p11 + psd * h]  # fmt: skip
        self.time += h
        if self.depth:
            # Cov(x_i, F x) = Cov(x_i, x) F': the psi column gains h times the rate column
            self._C0 += h * self._C1

    def update(self, z: float, r: float) -> None:
        """Measurement ``z`` [rad] of ``psi`` with variance ``r`` [rad²].

        The measurement is taken at the current time; the state is then kept
        (with ``depth > 0``) as this time's estimate.
        """
        a, b, p00, p01, p11 = self.x
        s = p00 + r
        y = z - a
        k0, k1 = p00 / s, p01 / s
        self.x = [a + k0 * y, b + k1 * y, p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01]
        if self.depth:
            # gain of the kept estimates Cov(x_i, psi) / s; their covariances lose gain * (p00, p01)
            c0 = self._C0
            self._X += (y / s) * c0
            self._C1 -= k1 * c0
            c0 *= 1.0 - k0
            self._keep()

    def skip(self) -> None:
        """No measurement at the current time: keep the prediction as this time's estimate."""
        if self.depth:
            self._keep()

    def _keep(self) -> None:
        a, b, p00, p01, p11 = self.x
        i = self._count % self.depth
        self._X[i] = (a, b)
        self._C0[i] = (p00, p01)
        self._C1[i] = (p01, p11)
        self._T[i] = self.time
        self._count += 1

    def at(self, time: float) -> float:
        """The swivel [rad] at ``time`` [s]: the newest kept estimate at or before it, moved on by its rate.

        At or after the current time it is the filter's state extrapolated;
        before the oldest kept time, the oldest extrapolated back.
        """
        a, b = self.x[0], self.x[1]
        if not self.depth or time >= self.time:
            return a + (time - self.time) * b
        lo = max(self._first, self._count - self.depth)  # entries lo .. count - 1 are kept, in time order
        hi = self._count
        if lo >= hi:
            return a + (time - self.time) * b
        T, d = self._T, self.depth
        if time < T[lo % d]:
            i = lo % d
        else:
            # the last entry at or before time (binary search over the entries' sequence numbers)
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if T[mid % d] <= time:
                    lo = mid
                else:
                    hi = mid
            i = lo % d
        return float(self._X[i, 0] + (time - T[i]) * self._X[i, 1])


class ProcessNoiseChoice:
    """Online choice among process noise densities [rad²/s³] by the likelihood of each one's innovations.

    Args:
        psds: Candidate densities [rad²/s³].
        forget: Time constant [s] of the scores' exponential forgetting (``inf``: none).
        margin: A candidate is chosen when its score (log-likelihood) beats the chosen one's by this much.
        start: Index of the candidate chosen before any measurement.

    Attributes:
        psd: The chosen density [rad²/s³].
        scores: Each candidate's score (log-likelihood of its innovations, forgotten, up to a constant).
    """

    def __init__(self, psds, forget: float, margin: float, start: int = 0) -> None:
        self.psds = tuple(float(q) for q in psds)
        self.forget = float(forget)
        self.margin = float(margin)
        self.scores = [0.0] * len(self.psds)
        self._chosen = int(start)
        self._filters: list[SwivelFilter] | None = None
        self._time = 0.0

    @property
    def psd(self) -> float:
        """The chosen density [rad²/s³]."""
        return self.psds[self._chosen]

    def choose_fastest(self) -> None:
        """Choose the largest density now, its score leading the others' by the margin (evidence of fast motion)."""
        j = max(range(len(self.psds)), key=self.psds.__getitem__)
        self.scores[j] = max(self.scores[j], max(self.scores) + self.margin)
        self._chosen = j

    def restart(self, psi: float, time: float, var_psi: float, var_rate: float) -> None:
        """(Re)start every candidate's filter at ``psi`` [rad] (zero rate) at ``time`` [s]; the scores are kept."""
        self._filters = []
        for _ in self.psds:
            f = SwivelFilter(0)
            f.start(psi, time, var_psi, var_rate)
            self._filters.append(f)
        self._time = float(time)

    def update(self, z: float, r: float, time: float) -> None:
        """Score and update every candidate with the measurement ``z`` [rad] (variance ``r`` [rad²]) at ``time`` [s].

        Before the first :meth:`restart` it does nothing. The innovation is taken on the circle.
        """
        if self._filters is None:
            return
        decay = math.exp(-(time - self._time) / self.forget) if math.isfinite(self.forget) else 1.0
        self._time = float(time)
        scores = self.scores
        for j, (f, q) in enumerate(zip(self._filters, self.psds)):
            f.predict(time - f.time, q)
            s = f.x[2] + r
            nu = math.remainder(z - f.x[0], 2.0 * math.pi)
            scores[j] = decay * scores[j] - 0.5 * (math.log(s) + nu * nu / s)
            f.update(f.x[0] + nu, r)
        best = max(range(len(scores)), key=scores.__getitem__)
        if scores[best] > scores[self._chosen] + self.margin:
            self._chosen = best
