"""One rule for the noise presets and ``--option`` items of every command (issue 17).

A preset (``--noise``, ``--pose-noise``) or option goes to each selected
method that takes it; one that no selected method takes is refused with an
error naming it and the methods that take it; when only some selected methods
take it, one line on standard error says which.
"""

from __future__ import annotations

import argparse
import importlib

import pytest

from armik_pin.cli import main
from armik_pin.cli import common
from armik_pin.cli.common import NOISE_MODEL_OPTIONS, method_options
from armik_pin.estimate import METHODS, available_methods
from armik_pin.io import write_recording
from armik_pin.model.arm import ArmModel
from armik_pin.model.noise import ACCELEROMETER_NOISE, POSE_NOISE
from armik_pin.sim.simulate import simulate_session


@pytest.fixture(scope="module")
def rec_path(tmp_path_factory):
    rec = simulate_session(ArmModel.default(), "reach_forward", duration=1.0, seed=3)
    path = tmp_path_factory.mktemp("presets") / "rec.csv"
    write_recording(rec, path)
    return path


def _users(key: str) -> list[str]:
    """The methods whose ESTIMATE_OPTIONS have ``key`` (read from the solver modules, not the CLI)."""
    return sorted(m for m in available_methods() if key in set(importlib.import_module(METHODS[m]).ESTIMATE_OPTIONS))


def _args(command: str, noise=None, pose_noise=None, option=()) -> argparse.Namespace:
    return argparse.Namespace(command=command, noise=noise, pose_noise=pose_noise, option=list(option))


def test_preset_table_is_what_the_methods_take():
    for key in ("accel_noise", "pose_noise"):
        assert sorted(m for m, keys in NOISE_MODEL_OPTIONS.items() if key in keys) == _users(key)
    assert "analytic" not in _users("accel_noise") and "kalman" in _users("accel_noise")


def test_presets_go_to_each_method_that_takes_them(capsys):
    selected = ["analytic", "kalman", "ekf"]
    opts = method_options(_args("validate", "adxl202-white", "optical", ["gate_probability=none"]), selected)
    assert opts["analytic"] == {}
    for m in ("kalman", "ekf"):
        assert opts[m]["accel_noise"] is ACCELEROMETER_NOISE["adxl202-white"]
        assert opts[m]["pose_noise"] is POSE_NOISE["optical"]
    gate = _users("gate_probability")
    assert "ekf" in gate and "analytic" not in gate  # so that the option is taken by some, not all
    for m in selected:
        assert ("gate_probability" in opts[m]) == (m in gate) and opts[m].get("gate_probability", None) is None
    err = capsys.readouterr().err.splitlines()
    # one line per preset (and per option) that some selected method does not take
    assert err == [
        "armik-pin validate: --noise applies to kalman, ekf; not to analytic",
        "armik-pin validate: --pose-noise applies to kalman, ekf; not to analytic",
        f"armik-pin validate: --option gate_probability applies to {', '.join(m for m in selected if m in gate)}; "
        f"not to {', '.join(m for m in selected if m not in gate)}",
    ]


def test_all_takers_print_nothing(capsys):
    opts = method_options(_args("validate", "none"), ["kalman", "smoother"])
    assert all(o["accel_noise"] is ACCELEROMETER_NOISE["none"] for o in opts.values())
    assert capsys.readouterr().err == ""


def test_a_preset_no_selected_method_takes_is_refused(monkeypatch):
    with pytest.raises(common.ArmikError, match=r"^--pose-noise: method 'analytic' does not use it; only (.+) do$") as e:
        method_options(_args("estimate", pose_noise="optical"), ["analytic"])
    assert e.value.args[0].endswith(f"only {', '.join(_users('pose_noise'))} do")
    # several selected methods, none of which takes it (a table where only ekf takes presets)
    monkeypatch.setattr(common, "NOISE_MODEL_OPTIONS", {"ekf": ("accel_noise", "pose_noise")})
    with pytest.raises(common.ArmikError, match=r"^--noise: none of analytic, kalman uses it; only ekf do$"):
        method_options(_args("validate", noise="adxl202"), ["analytic", "kalman"])


def test_estimate_refuses_a_preset_its_method_does_not_take(rec_path, tmp_path, capsys):
    out = tmp_path / "e.csv"
    assert main(["estimate", str(rec_path), "--method", "analytic", "--noise", "adxl202", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"armik-pin estimate: error: --noise: method 'analytic' does not use it; only {', '.join(_users('accel_noise'))} do"
    assert not out.exists()


def test_estimate_takes_a_preset_its_method_takes_silently(rec_path, tmp_path, capsys):
    out = tmp_path / "e.csv"
    assert main(["estimate", str(rec_path), "--method", "kalman", "--pose-noise", "optical", "-o", str(out)]) == 0
    assert "applies to" not in capsys.readouterr().err and out.is_file()


def test_validate_refuses_a_preset_no_selected_method_takes(rec_path, capsys):
    assert main(["validate", str(rec_path), "--methods", "analytic", "--pose-noise", "optical"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"armik-pin validate: error: --pose-noise: method 'analytic' does not use it; "
                   f"only {', '.join(_users('pose_noise'))} do")  # fmt: skip


def test_validate_says_which_methods_a_preset_skips(rec_path, capsys):
    assert main(["validate", str(rec_path), "--methods", "analytic,kalman", "--noise", "adxl202-white"]) == 0
    captured = capsys.readouterr()
    notes = [line for line in captured.err.splitlines() if "applies to" in line]
    assert notes == ["armik-pin validate: --noise applies to kalman; not to analytic"]
    assert "noise adxl202-white / encoders" in captured.out  # the bounds use the preset too
    assert "status analytic:" in captured.out and "status kalman:" in captured.out  # both methods ran
