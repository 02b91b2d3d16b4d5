"""``armik-pin estimate --method analytic`` end to end: CSV in, CSV out.

The recordings are simulated through Pinocchio (armik_pin.sim.simulate), so the
expected angles are the simulated ones; CSV cells are written with repr()
(full precision), so the round trip keeps 1e-8 rad.
"""

from __future__ import annotations

import numpy as np
import pytest
from urdf_variants import unaligned, y_up

from armik_pin.cli import main
from armik_pin.io import read_estimate
from armik_pin.io import write_recording
from armik_pin.model.arm import ArmModel, angle_wrap
from armik_pin.sim.simulate import recording_from_trajectory


def _motion(arm: ArmModel, n: int = 300):
    t = np.arange(n) * 0.01
    c = 0.5 * (arm.lower + arm.upper)
    amp = 0.3 * (arm.upper - arm.lower)
    w = np.array([1.1, 1.7, 1.3, 0.9, 2.3, 1.9, 1.5])
    q = c + amp * np.sin(np.outer(t, w))
    v = amp * w * np.cos(np.outer(t, w))
    a = -amp * w**2 * np.sin(np.outer(t, w))
    return t, q, v, a


def test_cli_estimate_shipped_arm(tmp_path, capsys):
    arm = ArmModel.default()
    t, q, v, a = _motion(arm)
    rec = recording_from_trajectory(arm, t, q, v, a)
    rec.hand_position[40] = np.nan  # an occluded marker
    path = tmp_path / "rec.csv"
    write_recording(rec, path)
    out = tmp_path / "est.csv"
    init = ",".join(repr(float(x)) for x in q[0])
    with pytest.warns(UserWarning):  # the reader reports the missing sample
        code = main(["estimate", str(path), "--method", "analytic", "--initial", init, "-o", str(out)])
    assert code == 0
    assert "analytic" in capsys.readouterr().out
    est = read_estimate(out, arm.joint_names)
    assert est.status[40] == "missing" and np.all(np.isnan(est.q[40]))
    ok = est.status == "ok"
    assert ok.sum() == len(t) - 1
    assert np.abs(angle_wrap(est.q[ok] - q[ok])).max() < 1e-8
    assert np.array_equal(est.t, t)


def test_cli_estimate_with_setup_toml(tmp_path):
    for variant in (y_up(tmp_path), unaligned(tmp_path)):
        arm = ArmModel.from_urdf(variant.path, **variant.kwargs)
        t, q, v, a = _motion(arm)
        rec = recording_from_trajectory(arm, t, q, v, a)
        path = tmp_path / f"{variant.name}.csv"
        write_recording(rec, path)
        g = [float(x) for x in arm.gravity]
        setup = tmp_path / f"{variant.name}.toml"
        setup.write_text(
            f'[model]\nurdf = "{variant.path.name}"\ngravity = [{g[0]!r}, {g[1]!r}, {g[2]!r}]\n'
            '\n[[accelerometer]]\nframe = "acc_a"\n\n[[accelerometer]]\nframe = "acc_b"\n'
        )
        out = tmp_path / f"{variant.name}_est.csv"
        init = ",".join(repr(float(x)) for x in q[0])
        code = main(["estimate", str(path), "--method", "analytic", "--setup", str(setup), "--initial", init, "-o", str(out)])
        assert code == 0
        est = read_estimate(out, arm.joint_names)
        assert np.all(est.status == "ok"), variant.name
        assert np.abs(angle_wrap(est.q - q)).max() < 1e-8, variant.name


def test_cli_estimate_same_distance_sensors_is_a_clear_error(tmp_path, capsys):
    arm = ArmModel.default()
    t, q, v, a = _motion(arm, 20)
    path = tmp_path / "rec.csv"
    write_recording(recording_from_trajectory(arm, t, q, v, a), path)
    setup = tmp_path / "bad.toml"
    setup.write_text(
        '[[accelerometer]]\nname = "s1"\nparent = "upper_arm"\nxyz = [0.0, 0.0, -0.1]\n'
        '\n[[accelerometer]]\nname = "s2"\nparent = "upper_arm"\nxyz = [0.01, 0.0, -0.1]\n'
    )
    code = main(["estimate", str(path), "--method", "analytic", "--setup", str(setup), "-o", str(tmp_path / "o.csv")])
    assert code == 2
    err = capsys.readouterr().err
    assert "same" in err or "both" in err
