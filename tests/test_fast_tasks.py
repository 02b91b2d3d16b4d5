"""The two fast tasks of the simulator: an overhead throw and wheelchair propulsion.

Everything is measured from the sampled trajectory through the arm's forward
kinematics (wrist speed by finite differences, push frequency by FFT), not
from the generator's parameters.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from armik_pin.model.anthropometry import RANGE_OF_MOTION_DEG, ArmParameters, generate_urdf
from armik_pin.model.arm import ArmModel
from armik_pin.sim.tasks import FAST_TASKS, LIMIT_MARGIN, TASKS, task_trajectory

from urdf_variants import left, unaligned, y_up


@pytest.fixture(scope="module")
def arm():
    return ArmModel.default()


def _wrist_speed(arm, tr) -> np.ndarray:
    """Wrist-centre speed [m/s] by central differences of forward kinematics."""
    w = arm.wrist_positions(tr.q)
    return np.linalg.norm(np.gradient(w, tr.t, axis=0), axis=1)


def _narrow_arm(tmp_path):
    """The shipped arm with shoulder rotation limited to ±40° and elbow to 20…120°."""
    limits = dict(RANGE_OF_MOTION_DEG)
    limits["shoulder_rotation"] = (-40.0, 40.0)
    limits["elbow_flexion"] = (20.0, 120.0)
    path = tmp_path / "narrow.urdf"
    params = dataclasses.replace(ArmParameters.from_height(1.75), limits_deg=limits)
    path.write_text(generate_urdf(params))
    return ArmModel.from_urdf(path)


def test_fast_tasks_are_tasks():
    assert set(FAST_TASKS) <= set(TASKS)


def test_throw_wrist_speed_at_least_8_m_s(arm, tmp_path):
    arms = {"shipped": arm, "narrow limits": _narrow_arm(tmp_path)}
    for v in (left(tmp_path), unaligned(tmp_path), y_up(tmp_path)):
        arms[v.name] = ArmModel.from_urdf(v.path, **v.kwargs)
    for name, model in arms.items():
        for seed in range(3):
            # 2 kHz: the central-difference error of a 0.17 s minimum-jerk
            # move is ~(ΔT)² q'''/6, far below 1 %.
            tr = task_trajectory(model, "overhead_throw", rate=2000.0, seed=seed)
            speed = _wrist_speed(model, tr)
            # Two throws, each above 8 m/s (and short of elite throwing, < 12 m/s).
            half = tr.t < tr.t[-1] / 2
            for part in (half, ~half):
                assert 8.0 <= speed[part].max() <= 12.0, (name, seed, speed[part].max())
            assert np.all(model.within_limits(tr.q, tol=-LIMIT_MARGIN + 1e-12)), (name, seed)
    # On the shipped arm the hand is above the shoulder before the throw and
    # the fast move is a real throw's (0.1-0.3 s from above 1 m/s to below it).
    tr = task_trajectory(arm, "overhead_throw", rate=1000.0, seed=0)
    speed = _wrist_speed(arm, tr)
    height = (arm.wrist_positions(tr.q) - arm.shoulder_position) @ arm.up
    k = int(np.argmax(speed[: len(speed) // 2]))
    fast = np.flatnonzero(speed[: len(speed) // 2] > 1.0)
    fast = fast[(fast > k - 500) & (fast < k + 500)]
    assert 0.1 <= (fast[-1] - fast[0]) / 1000.0 <= 0.3
    assert height[fast[0]] > 0.1  # wrist more than 10 cm above the shoulder when the throw starts


def test_throw_keeps_its_speed_with_a_duration(arm):
    for duration in (4.0, 12.0):
        tr = task_trajectory(arm, "overhead_throw", duration=duration, rate=2000.0, seed=1)
        assert abs(tr.t[-1] - duration) < 1e-9
        assert _wrist_speed(arm, tr).max() >= 8.0


def _dominant_frequency(x: np.ndarray, rate: float) -> float:
    """Frequency [Hz] of the largest FFT peak (mean removed, Hann window, zero-padded)."""
    x = (x - x.mean()) * np.hanning(x.shape[0])
    n = 1 << 18
    spectrum = np.abs(np.fft.rfft(x, n))
    freqs = np.fft.rfftfreq(n, 1.0 / rate)
    return float(freqs[np.argmax(spectrum)])


def test_push_fundamental_is_1_hz(arm, tmp_path):
    v = left(tmp_path)
    arms = {"shipped": arm, "left": ArmModel.from_urdf(v.path, **v.kwargs)}
    for name, model in arms.items():
        for seed, duration in ((0, None), (1, 12.0), (2, 7.5)):
            tr = task_trajectory(model, "wheelchair_push", duration=duration, rate=100.0, seed=seed)
            # The hand's forward-backward motion and the elbow angle both
            # oscillate at 1 Hz (the middle 40 % of the session: the pushes,
            # without the approach, the return and the speed-up and slow-down).
            mid = (tr.t >= 0.3 * tr.t[-1]) & (tr.t <= 0.7 * tr.t[-1])
            tr = dataclasses.replace(tr, t=tr.t[mid], q=tr.q[mid])
            wrist = model.wrist_positions(tr.q)
            forward = wrist @ np.linalg.svd(wrist - wrist.mean(0))[2][0]
            for signal in (forward, tr.q[:, 3]):
                assert _dominant_frequency(signal, 100.0) == pytest.approx(1.0, abs=0.005), (name, seed)
            assert np.all(model.within_limits(tr.q, tol=-LIMIT_MARGIN + 1e-12)), (name, seed)


def test_push_is_a_push(arm):
    tr = task_trajectory(arm, "wheelchair_push", rate=100.0, seed=0)
    rel = arm.wrist_positions(tr.q) - arm.shoulder_position
    speed = _wrist_speed(arm, tr)
    loop = speed > 0.2
    # The hand stays below the shoulder and oscillates about 20 cm forward and back.
    assert np.all(rel[loop] @ arm.up < -0.25)
    forward = rel[loop] @ np.linalg.svd(rel[loop] - rel[loop].mean(0))[2][0]
    assert 0.15 < np.ptp(forward) < 0.35
    assert 0.5 < speed.max() < 2.0
