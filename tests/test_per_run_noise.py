"""The accelerometers' per-run error variance (one formula) against the simulator's draws (seeded Monte Carlo).

:meth:`AccelerometerNoise.per_run_var` is derived from how :meth:`~AccelerometerNoise.draw`
draws the per-run errors and :meth:`~AccelerometerNoise.apply` applies them;
here the same errors are drawn many times and the reading errors measured,
an independent computation of the same second moments. The Kalman filters
use its average over orientations, the robust method its bound.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from armik_pin.constants import STANDARD_GRAVITY as G
from armik_pin.model.noise import ADXL202, AccelerometerNoise
from armik_pin.solvers.filters.noise_model import SensorNoise
from armik_pin.solvers.robust.options import RobustOptions

RUNS = 20000
#: Relative tolerance of a second moment from RUNS draws: ~5 standard errors (sqrt(2 / RUNS) each).
TOL = 5.0 * math.sqrt(2.0 / RUNS)


def _reading_errors(noise: AccelerometerNoise, f: np.ndarray, seed: int) -> np.ndarray:
    """Reading minus exact specific force (no white noise), one draw of the per-run errors per row of ``f`` (R, 3)."""
    quiet = dataclasses.replace(noise, density=0.0)
    rng = np.random.default_rng(seed)
    out = np.empty_like(f)
    for i in range(f.shape[0]):
        out[i] = quiet.apply(f[i : i + 1], quiet.draw(rng), rng)[0] - f[i]
    return out


def test_per_run_var_per_direction_matches_draws():
    """Gravity along an axis: that axis sees bias and scale, the two others bias and misalignment."""
    e = _reading_errors(ADXL202, np.tile([0.0, 0.0, G], (RUNS, 1)), seed=1)
    m2 = np.mean(e**2, axis=0)
    along = ADXL202.per_run_var(G * G, 0.0)
    across = ADXL202.per_run_var(0.0, G * G)
    assert abs(m2[2] / along - 1.0) < TOL
    assert abs(m2[0] / across - 1.0) < TOL and abs(m2[1] / across - 1.0) < TOL
    bound = ADXL202.per_run_var_bound()
    assert bound > along and bound > across


def test_per_run_var_mean_matches_draws_over_orientations():
    """Fixed and random parts together, gravity in a random direction per run: the average over the three axes."""
    noise = dataclasses.replace(ADXL202, bias=(0.05, -0.02, 0.03), scale_error=(0.004, -0.006, 0.002),
                                misalignment=(0.006, 0.0, -0.008))  # fmt: skip
    rng = np.random.default_rng(2)
    n = rng.standard_normal((RUNS, 3))
    f = G * n / np.linalg.norm(n, axis=1, keepdims=True)
    e = _reading_errors(noise, f, seed=3)
    assert abs(np.mean(e**2) / noise.per_run_var_mean() - 1.0) < TOL
    assert noise.per_run_var_mean() < noise.per_run_var_bound()


def test_estimators_use_the_one_formula():
    """The Kalman filters' measurement noise adds the mean, the robust method's priors the bound."""
    white = ADXL202.white_std**2
    kalman_var = SensorNoise.from_models(ADXL202).accel_std ** 2
    assert math.isclose(kalman_var, white + ADXL202.per_run_var_mean(), rel_tol=1e-12)
    opts = RobustOptions(accel_noise=ADXL202)
    assert math.isclose(opts.accel_prior**2, white + ADXL202.per_run_var_bound(), rel_tol=1e-12)
    assert math.isclose(opts.calibration_var, ADXL202.per_run_var_bound() / G**2 / 2.0, rel_tol=1e-12)
