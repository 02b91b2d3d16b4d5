"""Output of the joint Kalman filter pulled towards its measurement while the filter lags.

The paper's filter (:mod:`armik_pin.solvers.filters.kalman`) smooths the
closed-form angles with a motion prior. Its gain is right when the
closed form's errors are white with the variance the noise model gives.
They are not always: sensors a centimetre or two off the upper-arm axis,
or an elbow height just past the top of the swivel circle, give the
closed form an error that varies slowly and then moves fast, and a
filter tuned for white errors then follows the closed form a few samples
late. Its innovations show it: while the filter lags, consecutive
normalised innovations have the same sign.

**The statistic.** With ``y_k`` the joint's innovation (wrapped to
(-π, π]) and ``s_k = P_k|k-1 + R_k`` its model variance [rad²], the
normalised innovation is ``ν_k = y_k / √s_k``. Two exponential averages
with weight ``β = min(1, dt / time_constant)``,
``c_k = c_k-1 + β (ν_k ν_k-1 - c_k-1)`` and ``e_k = e_k-1 + β (ν_k² - e_k-1)``,
give the innovations' lag-one autocorrelation ``ρ_k = c_k / e_k`` over the
last ``time_constant`` seconds; it is 0 on average for the innovations
of a filter whose model is right (white innovations), and tends to 1
while the filter lags a measurement that moves steadily away from it.

**The output.** The estimate reported for the joint is
``q = x̂ + w (z - x̂)`` (difference wrapped), ``x̂`` the filter's angle,
``z`` the closed-form angle and ``w = clip(ρ, 0, 1)``: the filter's own
output while its innovations are white (or alternate), the measurement
itself while they are fully correlated, and in between in proportion.
Only an innovation within :data:`LAG_GUARD_INNOVATION` of its model std
is followed (``w = 0`` beyond it). A lag that small is what the filter
cannot tell from the measurement noise: it is also where its
process-noise adaptation (:func:`~armik_pin.solvers.filters.joint_kf._adapt_joint`)
moves slowly, since its statistic is the product of two such
innovations. A larger persistent innovation is either a lag that the
adaptation does follow or an error of the measurement itself that the
noise model does not cover (a clipped accelerometer in a throw, an
outlier), and following that would carry the error into the output: on
the throws of the benchmark, following every innovation cost up to 11 %
against the filter alone, following those within one std at most 3 %.
The filter's state, its covariance, its process-noise adaptation and the
RTS smoother (:mod:`armik_pin.solvers.filters.smoother`) are untouched:
the guard only chooses what is reported, the paper's filter runs as
before. ``std`` stays the filter's. On the 292 sessions of
``benchmarks/bench_robustness.py`` it keeps ``kalman`` at or below
``analytic`` on every session (before: three sessions with sensors 2 cm
off the axis, up to 0.39 % above).
"""

from __future__ import annotations

import math

from ...angles import wrap
from ...exceptions import InputError

#: Time constant [s] of the innovations' autocorrelation (:class:`LagGuard`):
#: the shortest phase of an arm movement, as for the filter's process-noise
#: adaptation (:data:`~armik_pin.solvers.filters.joint_kf.ADAPT_TIME`).
LAG_GUARD_TIME = 0.1

#: Largest normalised innovation ``|ν|`` [std] the guard follows (see the
#: module docstring): one standard deviation of the model's innovation.
LAG_GUARD_INNOVATION = 1.0


class LagGuard:
    """The blend of the module docstring, for the seven joints.

    Args:
        time_constant: Averaging time [s] of the innovations' lag-one
            autocorrelation (:data:`LAG_GUARD_TIME`).
        lower: Lower joint limits [rad] (7,) the blended angle is kept in
            (the filter's, :attr:`JointKalmanFilter.limits`; -inf: none).
        upper: Upper joint limits [rad] (7,) (inf: none).
        centre: Centres [rad] (7,) the filter wraps its angles about; a joint
            whose range is a full turn or more (or unlimited) is wrapped about it.

    Attributes:
        weight: The blend weights ``w`` per joint of the last sample (7 floats
            in [0, 1]; 0 after :meth:`skip`).
    """

    def __init__(self, time_constant: float, lower, upper, centre) -> None:
        if isinstance(time_constant, bool) or not (isinstance(time_constant, (int, float)) and 0.0 < time_constant < math.inf):
            raise InputError(f"lag_guard must be a positive time [s] or None, got {time_constant!r}")
        self.time_constant = float(time_constant)
        self._lower = [float(x) for x in lower]
        self._upper = [float(x) for x in upper]
        # A range of a full turn or more is a circle: the blend is wrapped about its centre.
        self._circle = [not (hi - lo < 2.0 * math.pi - 1e-12) for lo, hi in zip(self._lower, self._upper)]
        self._centre = [float(c) for c in centre]
        self.reset()

    def reset(self) -> None:
        """Forget the innovations (a filter start, restart or switch of the elbow branch)."""
        self._prev = None
        self._corr = [0.0] * 7
        self._power = [1.0] * 7
        self.weight = [0.0] * 7

    def blend(self, filtered, z, predicted, predicted_var, measurement_var, dt: float) -> list[float]:
        """The reported angles of one updated sample.

        Args:
            filtered: The filter's angles after the update [rad] (7 floats).
            z: The closed-form angles it measured [rad] (7).
            predicted: The filter's predicted angles [rad] (7).
            predicted_var: Their variances ``P_k|k-1`` [rad²] (7).
            measurement_var: The measurement variances ``R_k`` [rad²] (7).
            dt: Time since the previous sample [s].

        Returns:
            The blended angles [rad] (7 floats), within the joint limits (a
            joint whose range is a full turn or more: wrapped about its centre).
        """
        b = min(1.0, dt / self.time_constant)
        prev, corr, power = self._prev, self._corr, self._power
        out, weight, nu = list(filtered), [0.0] * 7, [0.0] * 7
        cap, pi, sqrt = LAG_GUARD_INNOVATION, math.pi, math.sqrt
        for j in range(7):
            v = wrap(z[j] - predicted[j]) / sqrt(predicted_var[j] + measurement_var[j])  # ν
            nu[j] = v
            if prev is not None:
                corr[j] += b * (v * prev[j] - corr[j])
                power[j] += b * (v * v - power[j])
            c, e = corr[j], power[j]
            if not (c > 0.0 and e > 0.0 and -cap <= v <= cap):
                continue
            w = c / e if c < e else 1.0
            weight[j] = w
            x = filtered[j] + w * wrap(z[j] - filtered[j])
            if self._circle[j]:
                centre = self._centre[j]
                x = x if centre - pi <= x < centre + pi else wrap(x, centre)
            else:
                x = min(max(x, self._lower[j]), self._upper[j])
            out[j] = x
        self._prev = nu
        self.weight = weight
        return out

    def skip(self) -> None:
        """A sample without an update: nothing blended (its :attr:`weight` is 0)."""
        self.weight = [0.0] * 7
