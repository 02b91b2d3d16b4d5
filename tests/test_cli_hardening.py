"""The command line of issue 13: version, help and defaults, negative --initial, --option,
output paths, all-NaN recordings, one-line warnings, progress, text summaries."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from armik_pin import ArmModel, MissingSamplesWarning, __version__, simulate_session, write_recording
from armik_pin.cli import get_argument_parser, main
from armik_pin.io import read_estimate

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def arm():
    return ArmModel.default()


@pytest.fixture(scope="module")
def rec_path(arm, tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "rec.csv"
    write_recording(simulate_session(arm, task="reach_forward", duration=0.4, rate=50.0, seed=3), path)
    return path


def _subparsers():
    parser = get_argument_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, action


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"armik-pin {__version__}"


def test_every_subcommand_and_option_has_help_and_default():
    parser, action = _subparsers()
    helps = {c.dest: c.help for c in action._choices_actions}
    for name, sub in action.choices.items():
        assert helps.get(name), f"subcommand {name} has no one-line description"
        assert sub.description and "\n" not in sub.description
        fmt = sub._get_formatter()
        for a in sub._actions:
            if isinstance(a, argparse._HelpAction):
                continue
            assert a.help, f"{name} {a.option_strings or a.dest} has no help"
            if a.option_strings and a.nargs != 0 and not a.required:
                assert "default" in fmt._get_help_string(a), f"{name} {a.option_strings} does not say its default"
    text = action.choices["estimate"].format_help()
    assert "estimation method (default: robust)" in " ".join(text.split())
    # --noise/--pose-noise of validate name exactly the methods that use them.
    from armik_pin.cli.common import NOISE_MODEL_OPTIONS

    validate = " ".join(action.choices["validate"].format_help().split())
    users = ", ".join(sorted(m for m, k in NOISE_MODEL_OPTIONS.items() if "pose_noise" in k))
    assert f"hand-pose noise model assumed by {users}" in validate


def test_negative_initial_and_limit_warning(arm, rec_path, tmp_path, capsys):
    q0 = 0.5 * (arm.lower + arm.upper)
    q0[0] = -0.5
    text = ",".join(repr(float(x)) for x in q0)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["estimate", str(rec_path), "--initial", text, "-o", str(a)]) == 0
    assert main(["estimate", str(rec_path), f"--initial={text}", "-o", str(b)]) == 0
    np.testing.assert_array_equal(read_estimate(a, arm.joint_names).q, read_estimate(b, arm.joint_names).q)
    out = capsys.readouterr().out
    assert "{" not in out and "status ok" in out.replace("status height_clamped", "status ok")
    bad = q0.copy()
    bad[3] = arm.upper[3] + 0.5
    with pytest.warns(UserWarning, match=r"--initial is outside the joint limits.*elbow_flexion"):
        assert main(["estimate", str(rec_path), "--initial", ",".join(map(str, bad)), "-o", str(a)]) == 0


@pytest.mark.filterwarnings("ignore::armik_pin.NoiseModelWarning")
def test_validate_takes_initial_and_method_options(arm, rec_path, capsys):
    code = main(["validate", str(rec_path), "--methods", "analytic,ekf", "--option", "gate_probability=none",
                 "--initial", ",".join(map(str, 0.5 * (arm.lower + arm.upper)))])  # fmt: skip
    assert code == 0
    captured = capsys.readouterr()
    assert "status ekf: ok" in captured.out and "{" not in captured.out
    assert "estimating with ekf" in captured.err and "done" in captured.err  # progress
    assert main(["validate", str(rec_path), "--methods", "analytic", "--option", "gate_probability=none"]) == 2
    err = capsys.readouterr().err
    assert "--option gate_probability: no selected method has this option" in err and len(err.splitlines()) == 1
    assert main(["validate", str(rec_path), "--methods", "ekf", "--option", "nonsense"]) == 2
    assert "expected KEY=VALUE" in capsys.readouterr().err


def test_plot_shows_progress(rec_path, tmp_path, capsys):
    out = tmp_path / "p.png"
    assert main(["plot", str(rec_path), "--methods", "analytic", "-o", str(out)]) == 0
    assert out.is_file()
    err = capsys.readouterr().err
    assert "estimating with analytic" in err and "plotting" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["plot", "{rec}", "--methods", "analytic", "-o", "{tmp}/missing_dir/p.png"],
        ["view", "{rec}", "--html", "{tmp}/missing_dir/v.html"],
        ["demo", "--out", "{tmp}/a_file"],
        ["demo", "--out", "/proc/armik_x"],
        ["urdf", "-o", "{tmp}/missing_dir/a.urdf"],
        ["simulate", "-o", "{tmp}/missing_dir/r.csv"],
        ["estimate", "{rec}", "-o", "{tmp}"],
    ],
)
def test_output_paths_are_clean_errors(argv, rec_path, tmp_path, capsys):
    (tmp_path / "a_file").write_text("x")
    argv = [a.format(rec=rec_path, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"armik-pin {argv[0]}: error: ") and "\n" not in err, err
    assert "Traceback" not in err
    assert any(w in err for w in ("does not exist", "is a file", "is a folder", "cannot create")), err


def test_all_nan_recording_names_the_file(arm, tmp_path, capsys):
    rec = simulate_session(arm, task="reach_forward", duration=0.2, rate=50.0, seed=1)
    rec.hand_position[:] = np.nan
    path = tmp_path / "allnan.csv"
    write_recording(rec, path)
    for argv in (["validate", str(path), "--methods", "analytic"],
                 ["plot", str(path), "--methods", "analytic", "-o", str(tmp_path / "p.png")]):  # fmt: skip
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MissingSamplesWarning)
            assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"{path}: no sample has both an estimate and a reference: method 'analytic' gives no estimate" in err
    rec = simulate_session(arm, task="reach_forward", duration=0.2, rate=50.0, seed=1)
    for j in rec.reference:
        rec.reference[j][:] = np.nan
    write_recording(rec, path)
    assert main(["validate", str(path), "--methods", "analytic"]) == 2
    assert f"{path}: no sample has both an estimate and a reference: the ref_ columns are NaN" in capsys.readouterr().err


def test_warnings_print_as_one_line_without_source(arm, tmp_path):
    rec = simulate_session(arm, task="reach_forward", duration=0.2, rate=50.0, seed=1)
    rec.hand_position[3] = np.nan
    path = tmp_path / "gap.csv"
    write_recording(rec, path)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    run = subprocess.run(
        [sys.executable, "-m", "armik_pin", "estimate", str(path), "-o", str(tmp_path / "e.csv")],
        capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    lines = run.stderr.strip().splitlines()
    assert lines == [lines[0]] and lines[0].startswith("armik-pin: warning: ") and f"{path}: 1 of" in lines[0]
    assert ".py:" not in run.stderr and "main()" not in run.stderr
