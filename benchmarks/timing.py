"""Timing helpers shared by the benchmark scripts.

Every speed figure is a median over calls, reported also as a ratio to one
``pinocchio.framesForwardKinematics`` call measured in the same run (the
machines are shared and noisy; the ratio is the steadier number).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin


def median_seconds(fn: Callable[[int], object], n: int) -> float:
    """Median wall time [s] of ``fn(i)`` over ``i = 0 .. n-1``."""
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn(i)
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts))


def median_us(fn: Callable[[int], object], n: int) -> float:
    """Median wall time [µs] of ``fn(i)`` over ``i = 0 .. n-1``."""
    return 1e6 * median_seconds(fn, n)


def fk_us(arm, n: int = 20000, seed: int = 0) -> float:
    """Median time [µs] of one ``framesForwardKinematics`` call on ``arm`` (seeded random configurations)."""
    qs = arm.random_configurations(n, np.random.default_rng(seed))
    data = arm.model.createData()
    return median_us(lambda i: pin.framesForwardKinematics(arm.model, data, qs[i]), n)
