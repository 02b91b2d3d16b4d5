"""Observability analyses: swivel angle and its bound, placement map, the CLI report."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from armik_pin import ArmModel, angles_from_elbow
from armik_pin.cli import main
from armik_pin.crlb import BoundModel
from armik_pin.observability import placement_map, swivel_angle, swivel_gradient, swivel_std
from armik_pin.solvers.filters.noise_model import SensorNoise

NOISE = SensorNoise(accel_std=0.0176, position_std=1e-3, orientation_std=math.radians(0.5))


@pytest.fixture(scope="module")
def arm():
    return ArmModel.default()


def test_swivel_angle_is_the_rotation_of_the_elbow_about_the_shoulder_wrist_line(arm):
    """Elbow bent 90°, arm hanging: the elbow is at the circle's lowest point (ψ = 0). Turning the
    elbow by δ about the shoulder→wrist line (same wrist and hand) gives ψ = δ."""
    q = np.radians([0.0, 0.0, 0.0, 90.0, 0.0, 0.0, 0.0])
    assert swivel_angle(arm, q) == pytest.approx(0.0, abs=1e-12)
    q = np.radians([20.0, 15.0, 10.0, 80.0, 5.0, 5.0, 0.0])
    s, e, w = arm.shoulder_position, arm.elbow_position(q), arm.wrist_position(q)
    rot = arm.hand_pose(q).rotation
    n = (w - s) / np.linalg.norm(w - s)
    psi0 = swivel_angle(arm, q)
    for delta in (0.2, -0.35):
        e2 = s + pin.exp3(delta * n) @ (e - s)
        q2, _ = angles_from_elbow(arm, e2[None], w[None], rot[None], previous=q)
        assert swivel_angle(arm, q2[0]) == pytest.approx(psi0 + delta, abs=1e-9)


def test_swivel_gradient_and_bound(arm):
    rng = np.random.default_rng(9)
    model = BoundModel(arm, NOISE, "paper")
    for q in arm.random_configurations(3, rng, margin=0.2):
        fd = np.array([(swivel_angle(arm, q + 1e-6 * e) - swivel_angle(arm, q - 1e-6 * e)) / 2e-6 for e in np.eye(7)])
        g = swivel_gradient(arm, q, arm.model.createData())
        np.testing.assert_allclose(g, fd, atol=1e-7)
        info = model.information_matrix(q)
        assert swivel_std(model, q) == pytest.approx(math.sqrt(g @ np.linalg.solve(info, g)), rel=1e-8)


def test_placement_map_prefers_sensors_far_apart(arm):
    """With the paper's information the height noise is σ_f √(r_a² + r_b²)/|r_b − r_a| (derived in
    kalman.height_std): A at 0.2 and B at 0.9 of the upper arm beat 0.5 and 0.9 on the noise term."""
    pm = placement_map(arm, NOISE, "reach_forward", fractions=(0.2, 0.5, 0.9), offsets=(0.0,), samples=10)
    e = pm.error["paper"][0]
    assert np.isnan(e[1, 0]) and np.isnan(e[2, 2])
    assert e[0, 2] < e[1, 2]
    # the noise term alone: (0.2, 0.9) has the smallest height gain of the three pairs
    gains = {(a, b): math.hypot(a, b) / (b - a) for a, b in ((0.2, 0.5), (0.2, 0.9), (0.5, 0.9))}
    assert min(gains, key=gains.get) == (0.2, 0.9)
    assert np.all(np.isfinite(pm.error["full"][0][np.triu_indices(3, 1)]))


def test_observability_cli_writes_the_report(tmp_path, capsys):
    out = tmp_path / "report"
    code = main(["observability", "-o", str(out), "--samples", "200", "--fractions", "0.2,0.8", "--offsets", "0,3",
                 "--task", "reach_forward"])  # fmt: skip
    assert code == 0
    for name in ("workspace.png", "task.png", "placement.png"):
        assert (out / name).stat().st_size > 10000
    text = capsys.readouterr().out
    assert "recommended placement for closed form" in text and "recommended placement for ekf" in text
    assert main(["observability", "-o", str(out), "--fractions", "a,b"]) == 2
