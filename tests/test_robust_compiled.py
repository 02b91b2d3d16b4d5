"""The default method's fast paths: compiled kernels, derivative fits, per-sample windows.

Each fast path is checked against a second computation of the same quantity:
the compiled CasADi functions against the Python kernels they are built from
(sample by sample and over whole recordings), the correlation-based
polynomial derivatives against explicit per-sample fits, and the per-sample
window choice against the full fits of each window.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from srs_arms import random_srs_arm
from urdf_variants import off_axis_placements, y_up

import armik_pin as ap
from armik_pin.exceptions import InputError
from armik_pin.model.noise import ADXL202, NOISY_TRACKER
from armik_pin.sim.motions import sample_times
from armik_pin.sim.tasks import task_motion
from armik_pin.sim.simulate import off_axis_placements as off_axis, simulate_motion
from armik_pin.solvers.robust import global_stage
from armik_pin.solvers.robust import track as robust
from armik_pin.solvers.closed_form.analytic import angles_from_swivel
from armik_pin.solvers.jit import have_compiler
from armik_pin.solvers.backends import SCALAR
from armik_pin.solvers.robust.grid import derivative_coefficients, local_minimum, quadratic_form, second_derivative

needs_compiler = pytest.mark.skipif(not have_compiler(), reason="no C compiler (cc/gcc) on the PATH: nothing is compiled")

# The compiled functions run the Python kernels' operations on IEEE doubles (no fast-math), but
# CasADi may reassociate a sum or fold a constant: rounding of a few dozen operations on values
# of order one, carried over a recording by the filter's recursion (1000 steps).
KERNEL = 1e-12
TRACK = 1e-10


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    """The shipped arm with sensors off the axis, a y-up variant, and a general S-R-S arm (oblique axes, left, y up)."""
    tmp = tmp_path_factory.mktemp("robust_compiled_arms")
    out = [ap.ArmModel.default(accelerometers=off_axis_placements())]
    v = y_up(tmp)
    out.append(ap.ArmModel.from_urdf(v.path, **{**v.kwargs, "accelerometers": off_axis_placements(v)}))
    design = random_srs_arm(tmp, 103, "left", "y", "none")
    out.append(ap.ArmModel.from_urdf(design.path, **design.kwargs))
    return out


def _stream(arm, rec, **kw):
    est = ap.RobustEstimator(arm, rate=rec.rate, **kw)
    qs, st = [], []
    for p, x, a, b, dt in zip(rec.hand_position, rec.hand_quaternion, rec.acc_a, rec.acc_b,
                              np.diff(rec.t, prepend=rec.t[0] - 1.0 / rec.rate)):  # fmt: skip
        q, s = est.step((p, x), a, b, dt=float(dt))
        qs.append(q)
        st.append(s)
    return np.array(qs), np.array(st), est


# ------------------------------------------------------------ streaming step
@needs_compiler
def test_compiled_streaming_step_equals_the_python_kernels(arms):
    """Whole recordings (fast reaches and a throw, a time gap that restarts the track): the
    compiled step gives the Python kernels' angles, statuses, swivel and switches."""
    for i, arm in enumerate(arms):
        for task in ("random_reaches", "overhead_throw"):
            rec = ap.simulate_session(arm, task=task, seed=i, duration=4.0)
            rec.t[200:] += 1.0  # a gap longer than RESTART_GAP: re-acquisition on both paths
            fast = _stream(arm, rec, jit=True)
            slow = _stream(arm, rec, jit=False)
            assert fast[2].compiled and not slow[2].compiled
            np.testing.assert_allclose(fast[0], slow[0], atol=TRACK, rtol=0)
            assert (fast[1] == slow[1]).all()
            assert fast[2].switches == slow[2].switches
            assert abs(fast[2].swivel - slow[2].swivel) < TRACK


@needs_compiler
def test_compiled_pieces_equal_their_kernels(arms):
    """Each piece on its own, on random inputs (hands in and out of reach, every swivel, references
    0.5 rad off): the outputs of the Python kernels, and the singular flag where the Python closed
    form reports an Euler singularity."""
    from armik_pin.solvers.robust.compiled import RobustKernels

    rng = np.random.default_rng(5)
    singular = 0
    for arm in arms:
        est = ap.RobustEstimator(arm, rate=100.0, jit=False)
        kern = RobustKernels(arm, robust.sensor_geometry(arm), robust.LIMIT_SLACK,
                             (robust.LOCAL_SPAN, robust.LOCAL_STEP, robust.LOCAL_NEWTON), jit=True)  # fmt: skip
        q = arm.random_configurations(40, rng)
        pos, rot = arm.hand_poses(q)
        pos = pos * rng.choice([1.0, 1.0, 1.3], size=(40, 1))  # some hands out of reach
        for k in range(40):
            r9 = tuple(rot[k].ravel())
            fa, fb = rng.normal(0.0, 8.0, 3).tolist(), rng.normal(0.0, 8.0, 3).tolist()
            prev = tuple(np.linalg.qr(rng.normal(size=(3, 3)))[0][:, 0]) if k % 3 else None
            est._x_ref = prev
            est._q_prev = tuple(q[k] + rng.normal(0.0, 0.5, 7))
            wrist, circ, x_ref, row, z = est._front_python(tuple(pos[k]), r9, fa, fb)
            o = kern.front((*pos[k], *r9, *fa, *fb, *(prev or (0.0, 0.0, 0.0)), 0.0 if prev is None else 1.0,
                            est._q_prev[3]))  # fmt: skip
            np.testing.assert_allclose(o[0:3], wrist, atol=KERNEL)
            np.testing.assert_allclose(o[3:6], circ["n"], atol=KERNEL)
            assert (o[6] > 0.5) == bool(circ["reach"])
            np.testing.assert_allclose(o[7:10], x_ref, atol=KERNEL)
            np.testing.assert_allclose(o[10:28], row, atol=KERNEL)
            np.testing.assert_allclose(o[28:34], [*z[0], *z[1]], atol=KERNEL)
            # the measurement: quadratic forms and the local minimum from a random start
            d2 = rng.normal(0.0, 5.0, 18).tolist()
            start = float(rng.uniform(-math.pi, math.pi))
            m = kern.measure((*z[0], *z[1], *circ["n"], *d2, start))
            wq = [a + b for a, b in zip(*(quadratic_form(z[i], d2[9 * i:9 * i + 3], d2[9 * i + 3:9 * i + 6],
                                                           d2[9 * i + 6:9 * i + 9], circ["n"], tuple(arm.gravity))
                                           for i in range(2)))]  # fmt: skip
            scale = max(1.0, max(abs(w) for w in wq))
            np.testing.assert_allclose(np.array(m[0:6]) / scale, np.array(wq) / scale, atol=KERNEL)
            loc = local_minimum(SCALAR, wq, start, robust.LOCAL_SPAN, robust.LOCAL_STEP, robust.LOCAL_NEWTON)
            assert m[6] == pytest.approx(loc[0], abs=1e-9)
            # the closed form at a random swivel direction, both slacks
            psi = float(rng.uniform(-math.pi, math.pi))
            direction = est._direction(circ["n"], x_ref, math.cos(psi), math.sin(psi))
            for limits in (False, True):
                f = kern.closed_limits if limits else kern.closed
                o = f((*wrist, *direction, *r9, *est._q_prev, 1e-6))
                py_q, py_singular = est._closed(wrist, circ, direction, r9, est._q_prev, limits)  # jit=False: Python
                if o[7] > 0.5:  # either bend singular: the estimator asks the Python kernels
                    singular += 1
                    continue
                assert not py_singular
                np.testing.assert_allclose(o[0:7], py_q, atol=KERNEL)
    assert singular <= 0.05 * 2 * 40 * len(arms)


@needs_compiler
def test_compiled_closed_form_batch_equals_the_numpy_kernels(arms):
    """The batch closed form of the limit prior and the standard deviations, each sample with its
    own reference, over many chunks (with a partial last one) and straight arms (direction along
    the shoulder-wrist line)."""
    rng = np.random.default_rng(11)
    for arm in arms:
        rec = ap.simulate_session(arm, task="random_reaches", seed=2, duration=6.0)
        tr = robust.Track(arm, rec)
        psi = rng.uniform(-math.pi, math.pi, len(rec))
        d = robust.directions(tr, psi)
        d[::50] = tr.n[::50]  # along the line: the closed form falls back on the circle's x_u
        ref = rec.reference_array(arm.joint_names) + rng.normal(0.0, 0.4, (len(rec), 7))
        for slack in (0.0, robust.LIMIT_SLACK):
            fast = global_stage.swivel_angles(arm, tr.wrist, d, tr.rot, ref, slack, jit=True)
            slow = angles_from_swivel(arm, tr.wrist, d, tr.rot, previous=ref, limit_slack=slack)[0]
            np.testing.assert_allclose(fast, slow, atol=KERNEL, rtol=0)


@needs_compiler
def test_offline_estimate_compiled_equals_numpy(arms):
    arm = arms[0]
    rec = ap.simulate_session(arm, task="overhead_throw", seed=3, duration=4.0)
    a = ap.estimate(arm, rec, jit=True)
    b = ap.estimate(arm, rec, jit=False)
    np.testing.assert_allclose(a.q, b.q, atol=TRACK, rtol=0)
    np.testing.assert_allclose(a.std, b.std, rtol=1e-6, atol=1e-12)
    assert (a.status == b.status).all()


def test_jit_option_is_checked(arms):
    with pytest.raises(InputError, match="jit"):
        ap.RobustEstimator(arms[0], rate=100.0, jit="yes")
    rec = ap.simulate_session(arms[0], task="reach_forward", seed=0, duration=1.0)
    with pytest.raises(InputError, match="jit"):
        ap.estimate(arms[0], rec, jit=1)


# ------------------------------------------------------------ derivative fits
def _direct_fit(x, w, deriv, dt):
    """The polynomial fit at every sample written out: the window clipped to the run, weights at each position."""
    n = x.shape[0]
    w = min(w, n if n % 2 else n - 1)
    order = 3 if w >= 5 else 2
    half = w // 2
    out = np.empty_like(x)
    for i in range(n):
        start = min(max(i - half, 0), n - w)
        out[i] = derivative_coefficients(w, order, i - start, deriv) @ x[start:start + w]
    return out / dt**deriv


def test_second_derivative_equals_per_sample_fits():
    """The correlation (interior) and the edge matrices give the explicit fit at every sample,
    on runs longer and shorter than the window, and NaN outside the runs."""
    rng = np.random.default_rng(2)
    x = rng.normal(size=(700, 5))
    runs = [(0, 300), (303, 310), (312, 700)]
    x[300:303] = np.nan
    x[310:312] = np.nan
    for w in (5, 11, 51, 201):
        for deriv in (1, 2):
            got = second_derivative(x, runs, w, 0.01, deriv)
            for a, b in runs:
                want = _direct_fit(x[a:b], w, deriv, 0.01)
                np.testing.assert_allclose(got[a:b], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
            assert np.isnan(got[300:303]).all() and np.isnan(got[310:312]).all()


def test_per_sample_windows_take_each_window_where_chosen():
    class Track:
        runs = [(0, 250), (260, 400)]
        dt = 0.01

    rng = np.random.default_rng(3)
    x = rng.normal(size=(400, 4))
    cands = (5, 11, 21)
    choice = np.repeat(rng.integers(0, 3, size=40), 10)
    for deriv in (1, 2):
        got = robust._fit(Track, x, (cands, choice), deriv)
        for i, w in enumerate(cands):
            full = second_derivative(x, Track.runs, w, 0.01, deriv)
            rows = (choice == i) & np.isfinite(full[:, 0])
            np.testing.assert_array_equal(got[rows], full[rows])


def test_window_choice_is_the_smallest_local_residual():
    """The per-sample window of :func:`robust.select_window` recomputed here from its rule:
    the candidate whose log residual near the path, averaged over ``SELECT_SPAN``, is smallest;
    its motion terms and quadratic forms are that window's."""
    arm = ap.ArmModel.default()
    rec = ap.simulate_session(arm, task="overhead_throw", seed=4, duration=3.0, pose_noise=NOISY_TRACKER)
    tr = robust.Track(arm, rec)
    psi = np.random.default_rng(8).uniform(-0.2, 0.2, len(rec)) + 0.4
    w0 = 11
    u2 = robust.motion_terms(tr, w0)
    window, u2_sel, wq_sel = robust.select_window(tr, psi, w0, u2, robust.form(tr, u2))
    cands, choice = window
    assert cands == tuple(sorted({w0} | {max(5, int(round(s_ * tr.rate)) | 1) for s_ in robust.WINDOWS}))
    half = max(1, int(round(0.5 * robust.SELECT_SPAN * tr.rate)))
    scores = []
    for w in cands:
        res = robust.local_measurement(robust.form(tr, robust.motion_terms(tr, w)), psi, robust.SELECT_NEWTON)[1]
        lg = np.log(res)
        scores.append([lg[max(0, t - half):t + half + 1].mean() for t in range(len(rec))])
    want = np.argmin(np.array(scores), axis=0)
    assert (choice == want).all()
    assert len(np.unique(choice)) > 1  # the throw and the rest do not share one window
    for i, w in enumerate(cands):
        rows = choice == i
        wq_w = robust.form(tr, robust.motion_terms(tr, w))
        np.testing.assert_array_equal(wq_sel[rows], wq_w[rows])


def test_fast_throw_within_the_session_bound():
    """The benchmark's worst session of the previous release (1 kHz overhead throw, 1 mm / 0.5°
    tracker, ADXL202 clipping at 2 g, sensors 2 cm off the axis): 3.1° with one derivative window
    for the whole recording; within the issue's per-session bound (3°) with the window chosen
    where it is used."""
    arm = ap.ArmModel.default(accelerometers=off_axis(ap.ArmModel.default(), offset=0.02))
    motion = task_motion(arm, "overhead_throw", 6.0, 110)
    rec = simulate_motion(arm, motion, sample_times(2.0, 1000.0), ADXL202, NOISY_TRACKER, seed=110)
    est = ap.estimate(arm, rec, accel_noise=ADXL202, pose_noise=NOISY_TRACKER)
    assert ap.error_report(est.q, rec.reference_array(arm.joint_names), arm).mean_rms_deg <= 3.0
