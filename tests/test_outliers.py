"""Corrupted samples, bad time steps, time jumps and a lost EKF: every estimator's state survives."""

from __future__ import annotations

import math
import sysconfig
import warnings
from pathlib import Path

import numpy as np
import pytest

from armik_pin.estimate import estimate
from armik_pin.exceptions import InputError
from armik_pin.model.arm import ArmModel
from armik_pin.io.recording import Recording
from armik_pin.sim.simulate import simulate_session
from armik_pin.inputs import MAX_SPECIFIC_FORCE
from armik_pin.solvers.closed_form.euler import decompositions
from armik_pin.solvers.filters.ekf import EKFEstimator
from armik_pin.solvers.filters.kalman import KalmanEstimator, restart_gap
from armik_pin.solvers.closed_form.swivel import geometry

METHODS = ["analytic", "kalman", "smoother", "ekf", "refined", "refined_window"]

#: Rows of the corrupted recording: a run longer than the EKF's max_gated (10) with an
#: accelerometer axis at ±1e300, and single rows with absurd pose values.
RUN = slice(120, 150)
SINGLE = {"hand_position": (60, 0, 1e100), "hand_quaternion": (80, 2, -1e100), "acc_b": (170, 1, 2.0 * MAX_SPECIFIC_FORCE)}


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.default()


@pytest.fixture(scope="module")
def short(arm) -> Recording:
    return simulate_session(arm, "reach_forward", seed=0, duration=3.0)


def _replace(rec: Recording, values: dict[str, np.ndarray], t=None) -> Recording:
    cols = {c: values.get(c, getattr(rec, c)) for c in ("hand_position", "hand_quaternion", "acc_a", "acc_b")}
    return Recording(rec.t if t is None else t, cols["hand_position"], cols["hand_quaternion"], cols["acc_a"],
                     cols["acc_b"], rec.reference)  # fmt: skip


def _corrupted(rec: Recording, fill=None) -> tuple[Recording, np.ndarray]:
    """The recording with absurd values (or ``fill`` instead of each) and the corrupted rows."""
    vals = {c: getattr(rec, c).copy() for c in ("hand_position", "hand_quaternion", "acc_a", "acc_b")}
    signs = np.where(np.arange(RUN.stop - RUN.start) % 2, -1.0, 1.0)
    vals["acc_a"][RUN, 0] = signs * 1e300 if fill is None else fill
    rows = list(range(RUN.start, RUN.stop))
    for col, (row, j, value) in SINGLE.items():
        vals[col][row, j] = value if fill is None else fill
        rows.append(row)
    return _replace(rec, vals), np.array(sorted(rows))


@pytest.mark.parametrize("method", METHODS)
def test_absurd_readings_are_outliers_and_the_state_survives(arm, short, method):
    """±1e300 in an accelerometer for 30 samples, 1e100 in the hand position and quaternion, a
    reading of 2000 g: the estimate is never NaN where it was not, no exception; the methods on
    the closed form treat those samples exactly as missing (NaN) ones, the EKF leaves the absurd
    block out (status 'gated') and uses the other."""
    if method.startswith("refined"):
        short = short.slice(0, RUN.stop + 30)  # the solver's cost: just past the corrupted rows
    bad, rows = _corrupted(short)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = estimate(arm, bad, method=method)
        if method != "ekf":
            nan_version, _ = _corrupted(short, fill=np.nan)
            ref = estimate(arm, nan_version, method=method)
    if method == "ekf":
        assert np.all(np.isfinite(est.q))
        acc_rows = [r for r in rows if r in range(RUN.start, RUN.stop) or r == SINGLE["acc_b"][0]]
        assert np.all(est.status[acc_rows] == "gated") and est.extra["gated_accel"][acc_rows].all()
        assert est.status[SINGLE["hand_position"][0]] == "gated" and est.extra["gated_pose"][SINGLE["hand_position"][0]]
        assert est.status[SINGLE["hand_quaternion"][0]] == "missing"  # no rotation: no pose block, and no sample
        clean = estimate(arm, short, method="ekf")
        after = slice(RUN.stop + 80, None)
        # the pose alone kept the state; once both blocks are back it is the clean one again
        assert np.degrees(np.abs(est.q[after] - clean.q[after])).max() < 0.5
    else:
        assert np.all(est.status[rows] == "missing")
        np.testing.assert_array_equal(est.status, ref.status)
        np.testing.assert_array_equal(est.q, ref.q)
        if method in ("kalman", "smoother"):
            assert np.all(np.isfinite(est.q))


@pytest.mark.parametrize("name", ["KalmanEstimator", "EKFEstimator"])
@pytest.mark.parametrize("dt", [math.nan, 0.0, -0.01, math.inf, "fast"])
def test_a_bad_time_step_is_refused_and_leaves_the_state(arm, short, name, dt):
    """step(dt=nan/0/<0/inf/'fast') is an InputError naming the sample; later steps give exactly
    what an estimator that never saw the call gives."""
    cls = {"KalmanEstimator": KalmanEstimator, "EKFEstimator": EKFEstimator}[name]
    a, b = cls(arm, rate=short.rate), cls(arm, rate=short.rate)
    pose = [(short.hand_position[k], short.hand_quaternion[k]) for k in range(80)]
    for k in range(40):
        a.step(pose[k], short.acc_a[k], short.acc_b[k], 0.01)
        b.step(pose[k], short.acc_a[k], short.acc_b[k], 0.01)
    with pytest.raises(InputError, match=r"sample 40 .*dt must be a positive finite time step"):
        a.step(pose[40], short.acc_a[40], short.acc_b[40], dt)
    for k in range(40, 80):
        qa, sa = a.step(pose[k], short.acc_a[k], short.acc_b[k], 0.01)
        qb, sb = b.step(pose[k], short.acc_a[k], short.acc_b[k], 0.01)
        np.testing.assert_array_equal(qa, qb)
        assert sa == sb


@pytest.mark.parametrize("method", ["kalman", "smoother", "ekf"])
def test_a_time_jump_is_a_restart(arm, method):
    """1000 s between two samples: the prediction over the jump is meaningless (its variance is
    far above 1 rad²), so the filter restarts from the closed form there; after it the estimate is
    that of the same samples without the jump (both forget the start within a second)."""
    rec = simulate_session(arm, "reach_forward", seed=0, duration=5.0)
    k0 = 250
    t = rec.t.copy()
    t[k0:] += 1000.0
    jumped = _replace(rec, {}, t=t)
    est = estimate(arm, jumped, method=method)
    clean = estimate(arm, rec, method=method)
    assert est.extra["restart"][k0] and not est.extra["restart"][k0 + 1 :].any()
    after = slice(k0 + 100, None)
    assert np.degrees(np.abs(est.q[after] - clean.q[after])).max() < 0.5
    assert np.all(np.isfinite(est.q))


def test_restart_gap_is_where_the_prior_variance_reaches_one_rad2(arm):
    """White jerk of density s: the angle variance over a gap Δ from the prior alone is s Δ⁵/20."""
    kf = KalmanEstimator(arm)
    s = float(np.max(kf.settings.psd))
    gap = restart_gap(kf.settings)
    assert s * gap**5 / 20.0 == pytest.approx(1.0, rel=1e-12)
    assert EKFEstimator(arm).restart_gap == pytest.approx(gap, rel=1e-12)


def _human_arm() -> ArmModel:
    urdf = (Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
            / "human_description" / "robots" / "human.urdf")  # fmt: skip
    if not urdf.is_file():
        pytest.skip(f"example-robot-data's human.urdf not found at {urdf}")
    joints = [f"right_{j}" for j in ("shoulder_Z", "shoulder_X", "shoulder_Y", "elbow_Z", "elbow_Y", "wrist_Z", "wrist_X")]
    acc = [{"name": "acc_a", "parent": "right_upperarm", "xyz": [0.01, -0.08, 0.0]},
           {"name": "acc_b", "parent": "right_upperarm", "xyz": [0.0, -0.20, 0.01]}]  # fmt: skip
    return ArmModel.from_urdf(urdf, joints=joints, hand_frame="right_hand", gravity=(0, -9.81, 0), accelerometers=acc)


def test_decompositions_are_the_same_arm_pose_inside_the_limits():
    """Each alternative has the same hand pose and elbow (FK) and is inside the limits; on
    human.urdf (Z-X-Y shoulder) both decompositions often fit."""
    arm = _human_arm()
    G = geometry(arm)
    two = 0
    for q in arm.random_configurations(100, np.random.default_rng(1)):
        sols = decompositions(G, q)
        np.testing.assert_allclose(sols[0], q, atol=1e-12)
        for s in sols[1:]:
            s = np.array(s)
            assert np.all(s >= arm.lower - 1e-9) and np.all(s <= arm.upper + 1e-9)
            assert np.abs(s - q).max() > 1e-3
            np.testing.assert_allclose(arm.hand_pose(s).homogeneous, arm.hand_pose(q).homogeneous, atol=1e-12)
            np.testing.assert_allclose(arm.elbow_position(s), arm.elbow_position(q), atol=1e-12)
        two += len(sols) > 1
    assert two > 20


def test_ekf_reinitialises_only_where_the_arm_moves_slowly(arm):
    """Overhead throw (wrist ~9 m/s), sensors 1 cm off the axis: the EKF loses the solution
    during the throw; it re-initialises (at rest) only at samples where the upper arm's
    acceleration field the sensors see is within the restart's prior (σ_a0 + σ_v0²), and it is
    then better than without re-acquisition."""
    from armik_pin.metrics import error_report
    from armik_pin.sim.simulate import off_axis_placements
    from armik_pin.solvers.filters.motion import INITIAL_ACCELERATION_STD, INITIAL_VELOCITY_STD
    from armik_pin.solvers.filters.mirror import MirrorTest

    off = ArmModel.default(accelerometers=off_axis_placements(arm, 0.01))
    rec = simulate_session(off, "overhead_throw", seed=0, duration=6.0)
    ref = rec.reference_array(off.joint_names)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = estimate(off, rec, method="ekf")
        lost = estimate(off, rec, method="ekf", reacquire=False)
    ks = np.flatnonzero(est.extra["reinit"])
    assert ks.size >= 1
    test = MirrorTest(off, accel_std=0.1)
    calm = INITIAL_ACCELERATION_STD + INITIAL_VELOCITY_STD**2
    for k in ks:
        gamma = test.gravity_term(rec.acc_a[k], rec.acc_b[k])
        assert test.acceleration_field(rec.acc_a[k], rec.acc_b[k], gamma) <= calm
    assert error_report(est.q, ref).rms_deg.mean() < error_report(lost.q, ref).rms_deg.mean()
