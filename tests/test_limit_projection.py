"""The joint limits' projections and clips change nothing on data inside the limits.

Every method keeps its output inside the joint limits (the filters project
their state after each update, the smoother clips, the refinement keeps its
iterates in the box, the closed form and ``robust`` choose among exact
solutions by limit violation, ``robust`` adds a soft limit prior). That the
output is inside the limits is then guaranteed by construction, so testing
it cannot fail; what can fail is that the projection does something where it
must not. So each method runs on data strictly inside the limits (truth 5°
or more from every limit, the estimate too) and is compared with the same
method with its projection disabled, or its value before the projection is
checked; a second run on data at a limit shows that the projection is
active there (the comparison is not vacuous). (The refinement's bounds:
``test_refine.py::test_refinement_bounds_change_nothing_inside_the_limits``,
next to its compiled problems.)
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from armik_pin.estimate import estimate
from armik_pin.model.arm import ArmModel, angle_wrap
from armik_pin.model.noise import ADXL202, ROBOT_ENCODERS
from armik_pin.io.recording import Recording
from armik_pin.sim.simulate import recording_from_trajectory, simulate_session
from armik_pin.solvers.robust import global_stage as robust_mod
from armik_pin.solvers.filters.ekf import EKFEstimator
from armik_pin.solvers.filters.joint_kf import JointKalmanFilter
from armik_pin.solvers.filters.kalman import KalmanEstimator

#: Distance [rad] of the data from every joint limit (the tasks' own margin, 5°).
MARGIN = math.radians(5.0)


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.default()


#: Distance [rad] from the limits of the noise-free multi-sine, which passes near every limit but the elbow's.
NEAR = 0.01


@pytest.fixture(scope="module")
def noisy(arm) -> tuple[Recording, float]:
    """A noisy task recording whose true angles are all 5° or more inside the limits, and the
    distance from the limits its estimates keep (half that: the filters' errors stay below 2.5°)."""
    rec = simulate_session(arm, "reach_forward", duration=3.0, accel_noise=ADXL202, pose_noise=ROBOT_ENCODERS, seed=4)
    ref = rec.reference_array(arm.joint_names)
    assert arm.within_limits(ref, tol=-MARGIN + 1e-9).all()
    return rec, 0.5 * MARGIN


@pytest.fixture(scope="module")
def near(arm) -> tuple[Recording, float]:
    """A noise-free slow multi-sine whose angles come within 0.01 rad of the limits of six joints
    (0.02 for shoulder rotation; the elbow stays bent), and the distance its estimates keep (half that)."""
    t = np.arange(0.0, 4.0, 0.01)
    c, amp = 0.5 * (arm.lower + arm.upper), 0.5 * (arm.upper - arm.lower) - NEAR
    amp[3] *= 0.6
    w = np.array([0.7, 1.1, 1.3, 0.9, 1.7, 2.1, 1.5]) * 0.5
    arg = np.outer(t, w) + np.arange(7) * 0.5 + 1.0
    q, v, a = c + amp * np.sin(arg), amp * w * np.cos(arg), -amp * w**2 * np.sin(arg)
    d = np.minimum(q - arm.lower, arm.upper - q)
    assert d.min() > NEAR - 1e-9 and np.all(d[:, [0, 1, 2, 4, 5, 6]].min(axis=0) < 2.0 * NEAR)
    return recording_from_trajectory(arm, t, q, v, a), 0.5 * NEAR


@pytest.fixture(scope="module", params=["noisy", "near"])
def inside(request) -> tuple[Recording, float]:
    """Data strictly inside the limits: :func:`noisy` and :func:`near`."""
    return request.getfixturevalue(request.param)


@pytest.fixture(scope="module")
def at_the_stop(arm) -> Recording:
    """The elbow extends fast to straight (its lower limit) and is held there with the wrist 1 cm
    beyond reach: the filters' updates push the elbow past the stop."""
    n, dt = 120, 0.01
    t = np.arange(n) * dt
    q = np.tile(np.radians([40.0, 30.0, 10.0, 0.0, 10.0, 5.0, 0.0]), (n, 1))
    s = np.clip(t / 0.3, 0.0, 1.0)
    q[:, 3] = arm.lower[3] + np.radians(60.0) * (1.0 - (10 * s**3 - 15 * s**4 + 6 * s**5))
    v = np.gradient(q, dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    rec = recording_from_trajectory(arm, t, q, v, a)
    pos = rec.hand_position.copy()
    s0 = np.asarray(arm.shoulder_position)
    hold = t > 0.35
    d = pos[hold] - s0
    pos[hold] = s0 + d * (1.0 + 0.01 / np.linalg.norm(d, axis=1))[:, None]
    return Recording(rec.t, pos, rec.hand_quaternion, rec.acc_a, rec.acc_b, rec.reference)


def _to_a_stop(arm, upper: bool) -> Recording:
    """Shoulder rotation moves fast (up to 4 rad/s) onto its upper (or lower) limit and stays
    there, the arm bent (every sample ``ok``): the filters' lag carries the state past the stop."""
    n, dt = 100, 0.01
    t = np.arange(n) * dt
    q = np.tile(np.radians([40.0, 30.0, 0.0, 60.0, 10.0, 5.0, 0.0]), (n, 1))
    s = np.clip(t / 0.3, 0.0, 1.0)
    sign = 1.0 if upper else -1.0
    stop = arm.upper[2] if upper else arm.lower[2]
    q[:, 2] = stop - sign * 0.6 * (1.0 - (10 * s**3 - 15 * s**4 + 6 * s**5))
    v = np.gradient(q, dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    return recording_from_trajectory(arm, t, q, v, a)


@pytest.fixture(scope="module")
def to_the_upper_stop(arm) -> Recording:
    return _to_a_stop(arm, True)


@pytest.fixture(scope="module")
def to_the_lower_stop(arm) -> Recording:
    return _to_a_stop(arm, False)


def _without_kalman_limits(monkeypatch) -> None:
    """JointKalmanFilter built without limits (``lower=upper=None``: no projection), wherever built."""
    init = JointKalmanFilter.__init__

    def no_limits(self, *args, lower=None, upper=None, **kwargs):
        init(self, *args, **kwargs)

    monkeypatch.setattr(JointKalmanFilter, "__init__", no_limits)


def _stream_kalman(arm, rec) -> KalmanEstimator:
    kf = KalmanEstimator(arm, rate=rec.rate)
    for k in range(len(rec)):
        kf.step((rec.hand_position[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])
    return kf


# ------------------------------------------------------------------ kalman, smoother
def test_kalman_and_smoother_projection_change_nothing_inside_the_limits(arm, inside, monkeypatch):
    """Inside the limits: the filter's projection never moved its state (``overshoot`` 0), the
    estimates equal those of the filter built without limits (bit for bit), and the smoother's
    angles equal its values before the clip."""
    inside, keep = inside
    kal = estimate(arm, inside, method="kalman")
    smo = estimate(arm, inside, method="smoother")
    assert arm.within_limits(kal.q, tol=-keep).all()  # the estimate too is inside, by a margin
    np.testing.assert_array_equal(smo.q, smo.extra["unprojected"])
    assert np.all(_stream_kalman(arm, inside).filter.overshoot == 0.0)
    _without_kalman_limits(monkeypatch)
    free_kal = estimate(arm, inside, method="kalman")
    free_smo = estimate(arm, inside, method="smoother")
    np.testing.assert_array_equal(kal.q, free_kal.q)
    np.testing.assert_array_equal(kal.std, free_kal.std)
    np.testing.assert_array_equal(smo.q, free_smo.q)


@pytest.mark.parametrize("case", ["at_the_stop", "to_the_upper_stop", "to_the_lower_stop"])
def test_kalman_projection_acts_at_the_stop_and_the_state_stays_near_it(arm, case, request, monkeypatch):
    """At the stop the projection is active (the comparison above is not vacuous), it leaves no
    velocity pointing further out, and what it projects is near the stop: the updates leave the elbow at most two steps of its fastest true
    motion beyond the limit before the projection (the first version predicted it 150° past;
    its output, projected, was inside the limits all the same). Without the projection the
    estimate goes past the stop."""
    rec = request.getfixturevalue(case)
    ref = rec.reference_array(arm.joint_names)
    j, lim = {"at_the_stop": (3, arm.lower[3]), "to_the_upper_stop": (2, arm.upper[2]),
              "to_the_lower_stop": (2, arm.lower[2])}[case]  # fmt: skip
    out = 1.0 if lim == arm.upper[j] else -1.0  # the direction beyond the stop
    # streamed: after every projection onto the stop no velocity or acceleration points further
    # out (else the next prediction pushes the state through the stop again)
    kf = KalmanEstimator(arm, rate=rec.rate)
    pinned = 0
    for k in range(len(rec)):
        qk, _ = kf.step((rec.hand_position[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])
        if kf.filter.mean[j, 0] == lim:  # projected onto the stop at this sample
            pinned += 1
            assert np.all(out * kf.filter.mean[j, 1:] <= 0.0), (k, kf.filter.mean[j])
    assert pinned >= 1
    over = kf.filter.overshoot
    fastest = np.abs(np.diff(ref[:, j])).max()  # [rad] per sample
    assert 0.0 < over[j] < 2.0 * fastest, (over[j], fastest)
    # the filter's own angles (lag_guard=None): the guard would pull them to the closed form,
    # which is at the stop here, and hide what the projection does
    est = estimate(arm, rec, method="kalman", lag_guard=None)
    smo = estimate(arm, rec, method="smoother")
    _without_kalman_limits(monkeypatch)
    free = estimate(arm, rec, method="kalman", lag_guard=None)
    assert (out * (free.q[:, j] - lim)).max() > 0.0  # past the stop without the projection
    assert not np.array_equal(est.q, free.q)
    # the smoother's clip acts here too
    assert (out * (smo.extra["unprojected"][:, j] - lim)).max() > 0.0
    np.testing.assert_array_equal(smo.q, np.clip(smo.extra["unprojected"], arm.lower, arm.upper))


# ------------------------------------------------------------------ ekf
def _ekf_spy(monkeypatch, arm, disable: bool = False) -> list[float]:
    """Record, at every projection of the EKF's state, how far [rad] it was beyond the limits
    (``disable``: and do not project)."""
    seen: list[float] = []
    project = EKFEstimator._project

    def spy(self, *args, **kwargs):
        x = self.x[:7]
        seen.append(float(np.max(np.maximum(arm.lower - x, x - arm.upper))))
        if not disable:
            project(self, *args, **kwargs)

    monkeypatch.setattr(EKFEstimator, "_project", spy)
    return seen


def test_ekf_projection_changes_nothing_inside_the_limits(arm, inside, monkeypatch):
    """Inside the limits the EKF's state is never beyond a limit when projected, and the
    estimate equals the one with the projection disabled (bit for bit)."""
    inside, keep = inside
    seen = _ekf_spy(monkeypatch, arm)
    est = estimate(arm, inside, method="ekf")
    assert len(seen) >= len(inside) and max(seen) < -keep
    _ekf_spy(monkeypatch, arm, disable=True)
    free = estimate(arm, inside, method="ekf")
    np.testing.assert_array_equal(est.q, free.q)
    np.testing.assert_array_equal(est.std, free.std)


def test_ekf_projection_acts_at_the_stop(arm, at_the_stop, monkeypatch):
    """At the stop the EKF projects (the state was beyond the limit before it), by at most two
    steps of the fastest true elbow motion once the filter has followed the extension (0.1 s
    after the stop is reached)."""
    rec = at_the_stop
    ref = rec.reference_array(arm.joint_names)
    fastest = np.abs(np.diff(ref[:, 3])).max()
    seen = _ekf_spy(monkeypatch, arm)
    EKF_STEPS_PER_SAMPLE_MAX = 2  # the start and at most one update per sample
    ekf = EKFEstimator(arm, rate=rec.rate)
    worst_late = 0.0
    for k in range(len(rec)):
        before = len(seen)
        ekf.step((rec.hand_position[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])
        assert len(seen) - before <= EKF_STEPS_PER_SAMPLE_MAX
        if rec.t[k] > 0.4 and len(seen) > before:
            worst_late = max(worst_late, max(seen[before:]))
    assert max(seen) > 0.0  # it did project
    assert worst_late < 2.0 * fastest, (worst_late, fastest)


# ------------------------------------------------------------------ closed form
def _wide_limits(arm: ArmModel, tmp_path) -> ArmModel:
    """The same arm with every joint's range wider than a turn: no limit decides any choice."""
    text = arm.urdf_xml
    for name in arm.joint_names:
        pat = re.compile(r'(<joint name="%s".*?<limit[^>]*?)lower="[^"]*"([^>]*?)upper="[^"]*"' % name, re.S)
        text, count = pat.subn(r'\1lower="-3.5"\2upper="3.5"', text)
        assert count == 1, name
    path = tmp_path / "wide.urdf"
    path.write_text(text)
    return ArmModel.from_urdf(path, gravity=arm.gravity)


def test_closed_form_limit_choices_change_nothing_inside_the_limits(arm, tmp_path):
    """The closed form chooses among its exact solutions by limit violation first: inside the
    limits that rule must agree with continuity. On a smooth trajectory inside the limits the
    estimate with the limits equals the one of the same arm whose ranges exceed a turn (every
    choice by continuity, no limit), and both are the truth."""
    from armik_pin.solvers.closed_form.analytic import estimate as analytic_estimate

    wide = _wide_limits(arm, tmp_path)
    assert np.all(wide.upper - wide.lower > 2.0 * math.pi)
    t = np.arange(0.0, 3.0, 0.01)
    c, amp = 0.5 * (arm.lower + arm.upper), 0.5 * (arm.upper - arm.lower) - MARGIN
    w = np.array([0.7, 1.1, 1.3, 0.9, 1.7, 2.1, 1.5]) * 2.0
    q = c + amp * np.sin(np.outer(t, w) + np.arange(7) * 0.5)
    rec = recording_from_trajectory(arm, t, q)
    lim = analytic_estimate(arm, rec, initial=q[0])
    free = analytic_estimate(wide, rec, initial=q[0])
    ok = (lim.status == "ok") & (free.status == "ok")
    assert ok.mean() > 0.95
    assert np.abs(angle_wrap(lim.q - q))[ok].max() < 1e-8
    assert np.abs(angle_wrap(free.q - lim.q))[ok].max() < 1e-8


# ------------------------------------------------------------------ robust
def test_robust_limit_prior_changes_nothing_inside_the_limits(arm, inside, monkeypatch):
    """``robust``'s soft joint-limit prior scores every swivel angle of the circle; inside the
    limits it must not move the estimate: the estimate equals the one with the prior set to
    zero (bit for bit), though the prior is not zero (it rules out swivels whose solution
    leaves the limits)."""
    seen = []
    prior = robust_mod._limit_prior

    def spy(*args):
        out = prior(*args)
        seen.append(float(np.abs(out).max()))
        return out

    inside, _ = inside
    monkeypatch.setattr(robust_mod, "_limit_prior", spy)
    est = estimate(arm, inside, method="robust")
    assert seen and max(seen) > 0.0
    monkeypatch.setattr(robust_mod, "_limit_prior", lambda arm_, tr, starts, per, k, *_: np.zeros((starts.shape[0], k)))
    free = estimate(arm, inside, method="robust")
    np.testing.assert_array_equal(est.q, free.q)
