"""Streaming white-noise level of the measurements, from their fourth differences.

The EKF (:mod:`armik_pin.solvers.filters.ekf`) needs the measurement noise of the
hand pose and the accelerometers. A preset can be wrong by orders of
magnitude (optical-tracker data with the robot-encoder preset: 0.2 mm
against 0.03 mm), and the filter's own innovations do not show it: with a
too small ``R`` the state follows the noise, the innovation covariance
``H P Hᵀ`` grows with the noisy rates it then estimates, and the
innovations stay within it (covariance matching sees no excess), while the
noisy joint accelerations spoil the accelerometer prediction, so the
accelerometers, not the hand pose, look too noisy. The level has to come
from the measurements themselves, independently of the filter.

Fourth differences ``Δ⁴z_k = z_k - 4 z_{k-1} + 6 z_{k-2} - 4 z_{k-3} +
z_{k-4}`` cancel every cubic of time, so at the sampling rates of arm
recordings the motion leaves ``z'''' dt⁴`` (about 3e-7 m for a 0.3 m reach
over 2 s at 100 Hz) and white noise of variance ``σ²`` leaves ``70 σ²`` (the
sum of the squared binomial coefficients). Per group and sample the
estimate is ``mean over the group's axes of (Δ⁴z)² / 70``:

* hand position [m²], the three base-frame coordinates;
* hand orientation [rad²], the rotation vectors of the last five
  orientations relative to the newest, ``vee(R_kᵀ R_j - R_jᵀ R_k) / 2`` (in
  the hand frame, where the simulated and the tracker noise are
  right-multiplied; equal to ``log3(R_kᵀ R_j)`` to second order in the
  angle);
* accelerometers [(m/s²)²], the six axes.

A level is the median of those values over the last :data:`NOISE_WINDOW`
seconds divided by the median of ``χ²_m / m`` (``m`` the group's axes), so
that a fast movement that fills less than half the window (the snap of a
throw) does not raise it. Noise that is not white (a low-pass filtered
accelerometer sampled far above its bandwidth, a pose held between slower
tracker samples, calibration offsets) shows less than its variance: the
level is a lower bound of the measurement noise, which is what the EKF
uses it for (:meth:`NoiseLevel.rejects`).
"""

from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np

#: Length [s] of the sliding window of the median.
NOISE_WINDOW = 0.5

#: Fewest fourth differences in the window before a level is reported.
NOISE_MIN_SAMPLES = 5

#: Variance ratio (data level / preset) above which the data reject a preset
#: (twice the standard deviation). With a right preset the window's median
#: exceeds it only if half of the values do; one value does with probability
#: ``P(χ²_m > 4 m κ_m)`` (0.024 for the three axes of a pose group, 0.0017
#: for the six accelerometer axes), so even at :data:`NOISE_MIN_SAMPLES`
#: (about 4 independent values, see :data:`CORRELATION_FACTOR`) a false
#: rejection has a probability below 0.4 %, and it falls geometrically with
#: the window.
NOISE_REJECT_RATIO = 4.0

#: ``1 + 2 Σ ρ_j²`` of consecutive fourth differences of white noise
#: (``ρ = -56/70, 28/70, -8/70, 1/70``): the squared values are correlated,
#: a window of ``n`` holds about ``n / 2.63`` independent ones.
CORRELATION_FACTOR = 1.0 + 2.0 * (56.0**2 + 28.0**2 + 8.0**2 + 1.0) / 70.0**2

_D4 = np.array([1.0, -4.0, 6.0, -4.0, 1.0])
#: Sum of the squared coefficients of the fourth difference.
D4_GAIN = float(_D4 @ _D4)  # 70

# _D4_RING[p] @ ring: the fourth difference with the newest sample at row p of the ring.
_D4_RING = np.array([np.roll(_D4, p + 1) for p in range(5)])
# mean over each group's axes of the squared differences, over D4_GAIN: position, orientation
# (its rotation vector replaces columns 3-5), specific forces
_GROUP_WEIGHTS = np.zeros((3, 18))
_GROUP_WEIGHTS[0, :3] = 1.0 / (3.0 * D4_GAIN)
_GROUP_WEIGHTS[1, 3:6] = 1.0 / (3.0 * D4_GAIN)
_GROUP_WEIGHTS[2, 12:] = 1.0 / (6.0 * D4_GAIN)

#: Medians of χ²_m / m for the groups' axis counts (3, 3, 6), from scipy at import.
_AXES = (3, 3, 6)


def _chi2_median_ratio(m: int) -> float:
    from scipy.stats import chi2

    return float(chi2.median(m) / m)


_KAPPA = tuple(_chi2_median_ratio(m) for m in _AXES)


class NoiseLevel:
    """White-noise variance of the hand position, orientation and accelerometers.

    Feed one complete sample at a time (:meth:`update`); a missing sample
    breaks the differences (:meth:`interrupt`).

    Args:
        rate: Sampling rate [Hz] (sets the window, :data:`NOISE_WINDOW`).
        window: Window length [s].

    Attributes:
        variance: Current level per group (3,): position [m²] per base-frame
            axis, orientation [rad²] per hand-frame axis, specific force
            [(m/s²)²] per sensor axis; NaN until :data:`NOISE_MIN_SAMPLES`
            differences are in the window.
    """

    def __init__(self, rate: float, window: float = NOISE_WINDOW) -> None:
        self.size = max(NOISE_MIN_SAMPLES, int(round(window * rate)))
        self.reset()

    def reset(self) -> None:
        """Forget every sample."""
        self._buf = np.zeros((5, 18))  # ring of the last five samples: position, rotation (row-major), forces
        self._ptr = 0
        self._filled = 0
        self._fifo = [deque() for _ in _AXES]
        self._sorted: list[list[float]] = [[] for _ in _AXES]
        self.variance = np.full(3, np.nan)

    def interrupt(self) -> None:
        """A sample is missing: the next differences start afresh (the window is kept)."""
        self._filled = 0

    @property
    def count(self) -> int:
        """Fourth differences in the window."""
        return len(self._fifo[0])

    def update(self, pos: np.ndarray, rot: np.ndarray, acc: np.ndarray) -> None:
        """Add one complete sample.

        Args:
            pos: Hand position in the base frame [m], (3,).
            rot: Hand orientation base←hand, (3, 3).
            acc: Specific forces of both sensors in their frames [m/s²], (6,).
        """
        buf, ptr = self._buf, self._ptr
        buf[ptr, :3] = pos
        buf[ptr, 3:12] = rot.reshape(9)
        buf[ptr, 12:] = acc
        self._ptr = (ptr + 1) % 5
        self._filled += 1
        if self._filled < 5:
            return
        d = np.dot(_D4_RING[ptr], buf)  # newest sample at ptr (np.dot: a third of @'s overhead on tiny arrays)
        # Rotation vectors of the last five orientations relative to the newest, in its
        # (hand) frame: e_j = vee(M_j - M_jᵀ) / 2 with M_j = R_kᵀ R_j (equal to log3(M_j)
        # to second order in the angle, and smooth in j like it). Linear in R_j, so their
        # fourth difference is that of R_kᵀ (Σ c_j R_j).
        m = np.dot(rot.T, d[3:12].reshape(3, 3)).tolist()
        d[3:6] = (0.5 * (m[2][1] - m[1][2]), 0.5 * (m[0][2] - m[2][0]), 0.5 * (m[1][0] - m[0][1]))
        values = np.dot(_GROUP_WEIGHTS, d * d).tolist()
        full = len(self._fifo[0]) >= self.size
        for g, v in enumerate(values):
            if not math.isfinite(v):
                v = math.inf
            fifo, srt = self._fifo[g], self._sorted[g]
            if full:
                del srt[bisect.bisect_left(srt, fifo.popleft())]
            fifo.append(v)
            bisect.insort(srt, v)
        n = len(self._fifo[0])
        if n >= NOISE_MIN_SAMPLES:
            mid = n // 2
            for g in range(3):
                srt = self._sorted[g]
                med = srt[mid] if n % 2 else 0.5 * (srt[mid - 1] + srt[mid])
                self.variance[g] = med / _KAPPA[g]

    def rejects(self, preset: np.ndarray) -> np.ndarray:
        """Which groups' preset variances (3,) the data reject (level above
        :data:`NOISE_REJECT_RATIO` times the preset), bool (3,)."""
        v = self.variance
        return np.isfinite(v) & (v > NOISE_REJECT_RATIO * preset)
