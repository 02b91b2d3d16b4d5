"""The hand-pose preset ``noisy-tracker`` (1 mm and 0.5° per axis) through the CLI simulator."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from armik_pin.cli import main
from armik_pin.io import read_recording
from armik_pin.model.arm import ArmModel
from armik_pin.model.noise import NOISY_TRACKER, POSE_NOISE


def test_noisy_tracker_preset_noise_levels(tmp_path):
    assert POSE_NOISE["noisy-tracker"] is NOISY_TRACKER
    out = tmp_path / "rec.npz"
    assert main(["simulate", "--task", "circle_drawing", "--duration", "6", "--pose-noise", "noisy-tracker",
                 "--noise", "none", "--seed", "4", "-o", str(out)]) == 0  # fmt: skip
    rec = read_recording(out)
    arm = ArmModel.default()
    p, r = arm.hand_poses(rec.reference_array(arm.joint_names))
    dp = rec.hand_position - p
    # Rotation noise is a rotation vector in the hand frame: log(Rᵀ R_measured).
    dr = np.array([pin.log3(a.T @ b) for a, b in zip(r, rec.hand_rotation())])
    n = dp.size
    # Sample standard deviation of n Gaussian values: relative error ~ 1/sqrt(2n); 5 sigma.
    tol = 5.0 / math.sqrt(2 * n)
    assert abs(np.sqrt(np.mean(dp**2)) / 1e-3 - 1.0) < tol
    assert abs(np.sqrt(np.mean(dr**2)) / math.radians(0.5) - 1.0) < tol
