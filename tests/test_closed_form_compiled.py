"""The closed form's compiled kernels against its Python kernels: streaming and batch, several arms, fast motion.

The compiled streaming step (``AnalyticEstimator``, ``jit=True``: the step
kernel for first and hinted samples, the lean continuing kernel otherwise),
the Python step (``jit=False``), the batch's compiled loop over samples
(``estimate(..., jit=True)``) and the batch's numpy kernels
(``jit=False``) run the same formulas, so on every sample they must give
the same status and branch and angles within 1e-12 rad (the stated
tolerance: rounding of a few hundred operations, amplified at most ~10x
near a singular group), on the shipped arm, on random S-R-S arms with
oblique axes (``tests/srs_arms.py``) and on motions fast enough that the
elbow crosses the top and bottom of its circle and the Euler groups come
near their singularities; missing and implausible samples in between.
On the shipped arm the true angles (the simulator's) come back where the status is ``ok``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from srs_arms import design_matrix, random_srs_arm

from armik_pin.exceptions import InputError, SolverError
from armik_pin.model.arm import ArmModel, angle_wrap
from armik_pin.sim.simulate import recording_from_trajectory
from armik_pin.solvers.closed_form.analytic import AnalyticEstimator, estimate
from armik_pin.solvers.closed_form.state import NS, pack, unpack
from armik_pin.solvers.jit import have_compiler

pytestmark = pytest.mark.skipif(not have_compiler(), reason="no C compiler (cc/gcc) on the PATH: nothing is compiled")

#: Angles of the compiled and Python kernels agree to this [rad].
TOLERANCE = 1e-12


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.default()


@pytest.fixture(scope="module")
def arms(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("srs_arms_compiled")
    out = {"shipped": ArmModel.default()}
    for seed, side, up, singular in design_matrix(3):
        design = random_srs_arm(folder, seed, side, up, singular)
        out[f"{seed}-{side}-{up}-{singular}"] = ArmModel.from_urdf(design.path, **design.kwargs)
    return out


def _motion(arm, n: int, speed: float, scale: float = 0.45):
    """A multi-sine through ``scale`` of every joint range at ``speed`` (exact derivatives), 100 Hz."""
    t = np.arange(n) * 0.01
    c = 0.5 * (arm.lower + arm.upper)
    amp = scale * (arm.upper - arm.lower)
    w = speed * np.array([0.7, 1.1, 1.3, 0.9, 1.7, 2.1, 1.5]) * 2.0
    arg = np.outer(t, w) + np.arange(7) * 0.5
    return t, c + amp * np.sin(arg), amp * w * np.cos(arg), -amp * w**2 * np.sin(arg)


def _recording(arm, n=1500, speed=2.0):
    t, q, v, a = _motion(arm, n, speed)
    rec = recording_from_trajectory(arm, t, q, v, a)
    rec.acc_a[[40, 41, 300]] = np.nan  # missing samples (a gap of two)
    rec.acc_b[500] = 2.0e4  # implausible reading: missing
    rec.hand_position[900] = rec.hand_position[900] + 5.0e3  # implausible position: missing
    return rec, q


def _stream(arm, rec, q0, jit, loop=False):
    est = AnalyticEstimator(arm, initial=q0, jit=jit)
    est.compile_hinted(loop=loop)
    qs, st, br = [], [], []
    rot = rec.hand_rotation()
    for k in range(len(rec)):
        pose = pin.SE3(rot[k], rec.hand_position[k]) if np.isfinite(rot[k]).all() else (
            rec.hand_position[k], rec.hand_quaternion[k])  # fmt: skip
        q, s = est.step(pose, rec.acc_a[k], rec.acc_b[k])
        qs.append(q)
        st.append(s)
        br.append(est.branch if s != "missing" else -1)
    return np.array(qs), np.array(st), np.array(br), est


def test_streaming_and_batch_agree_compiled_and_python(arms):
    """Five paths, one answer: streaming with the step kernel, with the lean kernel and with the
    Python kernels; batch through the compiled loop and with the numpy kernels."""
    for name, arm in arms.items():
        rec, q = _recording(arm)
        fast, st_f, br_f, est = _stream(arm, rec, q[0], True)
        assert est._kernel and est._kernel.compiled and not est._kernel.loop, name
        lean, st_l, br_l, est = _stream(arm, rec, q[0], True, loop=True)
        assert est._kernel.loop, name
        slow, st_s, br_s, _ = _stream(arm, rec, q[0], False)
        loop = estimate(arm, rec, initial=q[0], jit=True, chunk_size=256)
        vec = estimate(arm, rec, initial=q[0], jit=False)
        for label, (qq, st, br) in {"lean": (lean, st_l, br_l), "python": (slow, st_s, br_s),
                                    "loop": (loop.q, loop.status, loop.extra["branch"]),
                                    "numpy": (vec.q, vec.status, vec.extra["branch"])}.items():  # fmt: skip
            assert np.array_equal(st, st_f), (name, label, np.flatnonzero(st != st_f)[:5])
            assert np.array_equal(br, br_f), (name, label, np.flatnonzero(br != br_f)[:5])
            np.testing.assert_allclose(qq, fast, atol=TOLERANCE, rtol=0, err_msg=f"{name} {label}")
        for key in ("elbow", "elbow_candidates", "circle_centre", "circle_normal", "circle_radius", "wrist"):
            np.testing.assert_allclose(loop.extra[key], vec.extra[key], atol=1e-12, rtol=0, err_msg=f"{name} {key}")
        np.testing.assert_allclose(loop.extra["swivel_angle"], vec.extra["swivel_angle"], atol=1e-11, rtol=0)
        np.testing.assert_allclose(loop.elbow_height, vec.elbow_height, atol=1e-15, rtol=0)
        assert np.array_equal(loop.extra["flags"], vec.extra["flags"]), name
        assert set(np.flatnonzero(st_f == "missing")) == {40, 41, 300, 500, 900}, name
        ok = st_f == "ok"
        assert ok.mean() > 0.9, (name, dict(zip(*np.unique(st_f, return_counts=True))))
        if name == "shipped":  # orthogonal groups: the true angles back (an oblique arm may pass to
            # the other exact solution of a group where the two meet, see test_general_arms)
            assert np.abs(angle_wrap(fast - q))[ok].max() < 1e-8, name


def test_compiled_loop_takes_over_at_every_chunk_and_after_python_samples(arm):
    """The loop stops at each sample it leaves to Python (first sample, held swivel) and
    goes on from the state Python leaves; chunking does not change a digit."""
    t, q, v, a = _motion(arm, 600, 1.0)
    q[200:230] = np.clip(0.0, arm.lower, arm.upper)  # hanging straight: held swivel, the Python step
    v[200:230] = a[200:230] = 0.0
    rec = recording_from_trajectory(arm, t, q, v, a)
    whole = estimate(arm, rec, initial=q[0], jit=True, chunk_size=10_000)
    assert (whole.status[200:230] == "swivel_unobservable").all()
    assert (whole.extra["branch"][200:230] == -1).all()
    for chunk in (1, 7, 64):
        part = estimate(arm, rec, initial=q[0], jit=True, chunk_size=chunk)
        assert np.array_equal(part.q, whole.q, equal_nan=True), chunk
        assert np.array_equal(part.status, whole.status), chunk
    vec = estimate(arm, rec, initial=q[0], jit=False)
    assert np.array_equal(vec.status, whole.status)
    np.testing.assert_allclose(vec.q, whole.q, atol=TOLERANCE, rtol=0)


def test_state_vector_round_trip():
    """pack and unpack are inverse (indices, elbows, angles, the empty history)."""
    rng = np.random.default_rng(5)
    s = np.zeros(NS)
    assert unpack(s) == (0, [], None, None, [])
    hist = [(3, tuple(rng.normal(size=3))), (5, tuple(rng.normal(size=3)))]
    q_hist = [(k, tuple(rng.normal(size=7))) for k in (4, 5, 6)]
    e, m = tuple(rng.normal(size=3)), tuple(rng.normal(size=3))
    pack(s, 7, hist, e, m, q_hist)
    assert unpack(s) == (7, hist, e, m, q_hist)


def test_streaming_state_survives_reset_and_mirror(arm):
    """reset() clears the compiled kernel's state as the Python one; mirror_last continues from the
    mirror in both (the next samples then agree)."""
    t, q, v, a = _motion(arm, 60, 1.0)
    rec = recording_from_trajectory(arm, t, q, v, a)
    rot = rec.hand_rotation()
    runs = {}
    for jit in (True, False):
        est = AnalyticEstimator(arm, initial=q[0], jit=jit)
        out = []
        for k in range(60):
            pose = pin.SE3(rot[k], rec.hand_position[k])
            out.append(est.step(pose, rec.acc_a[k], rec.acc_b[k])[0])
            if k == 20:
                est.reset()
            if k == 40:
                out.append(np.array(est.mirror_last(pose, q[k])[0]))
        runs[jit] = np.array(out)
    np.testing.assert_allclose(runs[True], runs[False], atol=TOLERANCE, rtol=0)


def test_jit_option_and_loop_buffers_validated(arm):
    t, q, v, a = _motion(arm, 20, 1.0)
    rec = recording_from_trajectory(arm, t, q, v, a)
    with pytest.raises(InputError, match="jit must be None, True or False"):
        estimate(arm, rec, jit="yes")
    from armik_pin.solvers.closed_form.compiled import continuing_library
    from armik_pin.solvers.closed_form.swivel import geometry

    lib = continuing_library(geometry(arm), True)
    with pytest.raises(SolverError, match="C-contiguous float64"):
        lib.run(np.zeros((4, 3)), np.zeros((4, 3)), np.zeros(NS), 0, 4)
