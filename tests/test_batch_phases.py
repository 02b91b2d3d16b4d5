"""The numpy batch of the closed form in blocks and phases (armik_pin.solvers.closed_form.batch, labels).

The batch must give the streaming estimator's numbers whatever the block
size and the thread count (bitwise among themselves: the blocks and the
operations are the same), and its table of the candidate choice for every
history must be the scalar rule of ``nearest_candidate`` it replaces.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_analytic import _stream

from armik_pin.exceptions import InputError
from armik_pin.inputs import plausible_rows
from armik_pin.io.recording import Recording, rotation_components, rotation_from_quaternion
from armik_pin.model.arm import ArmModel
from armik_pin.sim.simulate import recording_from_trajectory
from armik_pin.solvers.closed_form.analytic import AnalyticEstimator, estimate
from armik_pin.solvers.closed_form.branch import continuing_samples, history_samples, history_table, nearest_candidate

EXTRA = ("elbow_candidates", "branch", "swivel_angle", "elbow", "wrist", "circle_centre", "circle_normal",
         "circle_radius", "flags")  # fmt: skip


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.default()


@pytest.fixture(scope="module")
def recording(arm) -> tuple[Recording, np.ndarray]:
    """A fast full-range multi-sine (the elbow crosses the top and bottom of its circle), 100 Hz, with
    missing samples (a gap of three, single ones), implausible readings and stretches with the arm
    straight (elbow angle clipped at 0: swivel held)."""
    n = 2500
    t = np.arange(n) * 0.01
    c = 0.5 * (arm.lower + arm.upper)
    amp = 0.45 * (arm.upper - arm.lower)
    amp[3] *= 1.3
    w = 2.0 * np.array([0.7, 1.1, 1.3, 0.9, 1.7, 2.1, 1.5]) * 2.0
    arg = np.outer(t, w) + np.arange(7) * 0.5
    q = np.clip(c + amp * np.sin(arg), arm.lower, arm.upper)
    v = np.gradient(q, t, axis=0)
    rec = recording_from_trajectory(arm, t, q, v, np.gradient(v, t, axis=0), with_reference=False)
    rec.hand_position[300:303] = np.nan
    rec.acc_a[[64, 65, 1000]] = np.nan
    rec.acc_b[1500] = 1e6  # implausible: missing
    rec.hand_position[2000] += 2e3  # implausible (2 km from the shoulder): missing
    return rec, q


def _same(a, b) -> None:
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.elbow_height, b.elbow_height)
    for key in EXTRA:
        np.testing.assert_array_equal(a.extra[key], b.extra[key], err_msg=key)


def test_batch_equals_streaming_for_every_block_size_and_thread_count(arm, recording):
    rec, q = recording
    ref = estimate(arm, rec, initial=q[0])
    qs, st = _stream(arm, rec, initial=q[0], jit=False)
    np.testing.assert_array_equal(st, ref.status)
    assert np.array_equal(np.isnan(qs), np.isnan(ref.q))
    assert np.nanmax(np.abs(qs - ref.q)) <= 1e-12
    assert (ref.status == "missing").sum() == 8
    assert (ref.status == "swivel_unobservable").sum() > 20
    for chunk_size in (1, 5, 64, 1000):
        for threads in (1, 2, 3):
            _same(estimate(arm, rec, initial=q[0], chunk_size=chunk_size, threads=threads), ref)


def test_independent_batch_same_for_every_thread_count(arm, recording):
    rec, q = recording
    ref = estimate(arm, rec, initial=q, chunk_size=300)
    for threads in (2, 3):
        _same(estimate(arm, rec, initial=q, chunk_size=300, threads=threads), ref)
    for k in (0, 299, 303, 1234):
        one = AnalyticEstimator(arm, initial=q[k], jit=False)
        qk, sk = one.step((rec.hand_position[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])
        assert sk == ref.status[k]
        assert np.abs(qk - ref.q[k]).max() <= 1e-12


def test_history_table_is_the_scalar_rule():
    rng = np.random.default_rng(3)
    n = 400
    # two candidates moving on a circle, steps of random size (some comparable to the candidates' distance)
    psi = np.cumsum(rng.uniform(-0.3, 0.3, n))
    wob = rng.normal(0.0, 0.02, (3, n))
    e0 = (0.2 * np.cos(psi) + wob[0], 0.2 * np.sin(psi) + wob[1], -0.25 + wob[2])
    e1 = (0.2 * np.cos(-psi) + wob[0], 0.2 * np.sin(-psi) + wob[1], -0.25 - wob[2])
    rows = np.arange(3, n)
    table = history_table(e0, e1, rows)
    pick = lambda lab, j: tuple(float(c[j]) for c in (e1 if lab else e0))  # noqa: E731
    seen = set()
    for r, k in enumerate(rows.tolist()):
        c0, c1 = pick(0, k), pick(1, k)
        for code in range(8):
            labs = ((code >> 2) & 1, (code >> 1) & 1, code & 1)
            hist = [(k - 3 + i, pick(labs[i], k - 3 + i)) for i in range(3)]
            want = nearest_candidate(c0, c1, hist[-1][1], hist, k)
            got = (int(table[r]) >> code) & 1
            assert got == want, (k, code)
            seen.add(want)
    assert seen == {0, 1}
    # the uniform histories are those of continuing_samples
    gap = np.zeros(n, dtype=bool)
    unobs = np.zeros(n, dtype=bool)
    cont = continuing_samples(e0, e1, gap, unobs)
    t = np.concatenate(([0, 0, 0], table))
    assert np.array_equal(cont[3:], ((t[3:] & 1) == 0) & (((t[3:] >> 7) & 1) == 1))
    assert np.array_equal(history_samples(gap, unobs), np.arange(n) >= 3)


def test_plausible_rows_of_a_slice(arm, recording):
    rec, _ = recording
    whole = plausible_rows(rec, arm.shoulder_position)
    assert (~whole).sum() == 8
    for a, b in ((0, 70), (60, 310), (1990, 2500)):
        np.testing.assert_array_equal(plausible_rows(rec, arm.shoulder_position, slice(a, b)), whole[a:b])


def test_rotation_components_are_the_matrices(recording):
    rec, _ = recording
    r = rotation_from_quaternion(rec.hand_quaternion)
    comps = rotation_components(*rec.hand_quaternion.T)
    for k in range(9):
        np.testing.assert_array_equal(comps[k], r[:, k // 3, k % 3])


def test_threads_option_validated(arm, recording):
    rec, q = recording
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(InputError, match="threads"):
            estimate(arm, rec.slice(0, 10), threads=bad)
