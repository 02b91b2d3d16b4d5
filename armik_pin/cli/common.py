"""What the subcommands of ``armik-pin`` share: help formatting, the input
loaders, and every option defined once with its parsing.

- :func:`subparser`: a subcommand's parser (one-line description, defaults in the help);
- :func:`load_arm`, :func:`load_inputs`, :func:`load_device`: the arm model, the
  recording and the device of a command;
- :func:`add_noise_options`, :func:`noise_presets`: ``--noise`` / ``--pose-noise``
  (sensor-noise presets of :mod:`armik_pin.model.noise`), in the role the
  command gives them (presets for the methods, simulated noise, weights, bounds);
- :func:`method_options`: the one rule that hands the presets and ``--option``
  items to the selected methods that take them (see its docstring);
- :func:`parse_methods` (``--methods``), :func:`parse_initial` (``--initial``),
  :func:`float_list`, :func:`add_anatomy_options` (``--thorax``, ``--side``);
- :func:`status_text`, :func:`check_overlap`: summaries and checks.

Angles are in radians, positions in metres, as everywhere in armik-pin.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from typing import NamedTuple

import numpy as np

from ..estimate import METHODS, available_methods
from ..exceptions import ArmikError, MethodNotFound, RecordingError
from ..io import read_recording, validate_recording
from ..model.arm import ArmModel
from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE
from ..model.setup import load_setup


class HelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: ...)`` to an option's help unless the text already gives it."""

    def _get_help_string(self, action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" not in text
            and default is not None
            and default is not False
            and default is not argparse.SUPPRESS
            and default != []
            and action.option_strings
            and action.nargs != 0
            and not action.required
        ):
            text += f" (default: {default})"
        return text


def subparser(sub, name: str, help: str) -> argparse.ArgumentParser:
    """A subcommand parser whose page starts with its one-line description."""
    return sub.add_parser(name, help=help, description=help[0].upper() + help[1:] + ".", formatter_class=HelpFormatter)


# ---------------------------------------------------------------- inputs
def load_arm(setup: str | None) -> ArmModel:
    """The arm model of a setup TOML, or the shipped arm without one."""
    return ArmModel.from_setup(setup) if setup else ArmModel.default()


def load_inputs(setup: str | None, recording: str):
    """Arm and recording of a command: ``hand_*`` or, with the setup's ``[device]``, ``dev_*`` columns."""
    if not setup:
        arm = load_arm(None)
        rec = read_recording(recording)
        validate_recording(rec, arm)
        return arm, rec
    s = load_setup(setup)
    arm = s.build_model()
    return arm, s.read_recording(recording, arm=arm)


def load_device(setup: str | None):
    """The set-up's device (``None`` without a setup or without its ``[device]``)."""
    return load_setup(setup).build_device() if setup else None


# ----------------------------------------------------------- noise presets
class NoiseRole(NamedTuple):
    """What ``--noise`` / ``--pose-noise`` mean in a command: defaults (preset names) and help texts."""

    accel_default: str | None
    pose_default: str | None
    accel_help: str
    pose_help: str


#: The roles of the noise options (``{accel_noise}`` / ``{pose_noise}`` in a help: the methods taking it).
NOISE_ROLES = {
    # presets handed to the methods (default none: each method's own)
    "estimate": NoiseRole(None, None,
                          "accelerometer noise model the filters assume (kalman, smoother, ekf; default adxl202; a prior for robust)",
                          "hand-pose noise model the filters assume (kalman, smoother, ekf; default encoders; a prior for robust)"),
    "validate": NoiseRole(None, None, "accelerometer noise model assumed by {accel_noise} (default: each method's own, adxl202)",
                          "hand-pose noise model assumed by {pose_noise} (default: each method's own, encoders)"),
    # the noise added to a simulated recording / synthesised accelerometers
    "simulate": NoiseRole("adxl202", "encoders", "accelerometer noise model (default adxl202)",
                          "hand-pose noise model (default encoders)"),
    "synthesis": NoiseRole("adxl202", None, "accelerometer noise model (armik_pin.model.noise presets; default adxl202)", ""),
    # the weights of the calibration, the noise of the Cramér-Rao bounds
    "weights": NoiseRole("adxl202", "encoders", "accelerometer noise model (weights)", "hand-pose noise model (weights)"),
    "bounds": NoiseRole("adxl202", "encoders", "accelerometer noise (default adxl202)", "hand-pose noise (default encoders)"),
}  # fmt: skip
#: The two presets: method option, flag, argparse destination, preset table.
NOISE_PRESETS = (
    ("accel_noise", "--noise", "noise", ACCELEROMETER_NOISE),
    ("pose_noise", "--pose-noise", "pose_noise", POSE_NOISE),
)


def _noise_model_options() -> dict[str, tuple[str, ...]]:
    """Method → the preset options (``accel_noise``, ``pose_noise``) its ``ESTIMATE_OPTIONS`` has."""
    out = {}
    for m in available_methods():
        takes = set(importlib.import_module(METHODS[m]).ESTIMATE_OPTIONS)
        keys = tuple(key for key, *_ in NOISE_PRESETS if key in takes)
        if keys:
            out[m] = keys
    return out


#: Sensor-noise options each method takes: ``accel_noise`` (``--noise``) and/or
#: ``pose_noise`` (``--pose-noise``); read from each method's ``ESTIMATE_OPTIONS``.
NOISE_MODEL_OPTIONS: dict[str, tuple[str, ...]] = _noise_model_options()


def noise_users(key: str) -> str:
    """The methods taking preset option ``key``, sorted, comma-separated."""
    return ", ".join(sorted(m for m, keys in NOISE_MODEL_OPTIONS.items() if key in keys))


def add_noise_options(p: argparse.ArgumentParser, role: str) -> None:
    """Add ``--noise`` and (unless the role has no pose help) ``--pose-noise`` in ``role`` (a key of :data:`NOISE_ROLES`)."""
    r = NOISE_ROLES[role]
    users = {key: noise_users(key) for key, *_ in NOISE_PRESETS}
    p.add_argument("--noise", choices=list(ACCELEROMETER_NOISE), default=r.accel_default, help=r.accel_help.format(**users))
    if r.pose_help:
        p.add_argument("--pose-noise", choices=list(POSE_NOISE), default=r.pose_default, help=r.pose_help.format(**users))


def noise_presets(args: argparse.Namespace) -> dict:
    """The presets given: ``{"accel_noise": AccelerometerNoise, "pose_noise": PoseNoise}`` (absent ones left out)."""
    out = {}
    for key, _, dest, presets in NOISE_PRESETS:
        name = getattr(args, dest, None)
        if name is not None:
            out[key] = presets[name]
    return out


# ------------------------------------------------------------ method options
INITIAL_HELP = (
    "starting configuration q1,...,q7 [rad], comma-separated (negative first value: --initial -0.5,0.3,...); "
    "default: none (the closed form picks the elbow branch)"
)
OPTION_HELP = (
    "a method option, repeatable: --option gate_probability=none (values: numbers, true/false, none, or text); "
    "see each method's ESTIMATE_OPTIONS (default: the method's own defaults)"
)


def option_value(text: str):
    """An ``--option`` value: ``none``/``null`` → None, ``true``/``false``, an int, a float, or the text."""
    low = text.strip().lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text.strip()


def _route(label: str, methods: list[str], takers: list[str], refusal: str, command: str) -> None:
    """The rule of :func:`method_options` for one preset or option taken by ``takers`` of ``methods``."""
    if not takers:
        raise ArmikError(refusal)
    if len(takers) < len(methods):
        others = [m for m in methods if m not in takers]
        print(f"armik-pin {command}: {label} applies to {', '.join(takers)}; not to {', '.join(others)}", file=sys.stderr)


def method_options(args: argparse.Namespace, methods: list[str]) -> dict[str, dict]:
    """Per-method options of a command: the noise presets and the ``--option KEY=VALUE`` items.

    One rule for every command: each preset (``--noise``, ``--pose-noise``)
    and each ``--option`` goes to every selected method that takes it. One
    that none of ``methods`` takes is refused (an error naming the option and
    the methods that take it); when only some of them take it, one line on
    standard error says which (``--noise applies to kalman, ekf; not to analytic``).

    Raises:
        ArmikError: A preset or option that no selected method takes, or an
            ``--option`` item that is not ``KEY=VALUE``.
    """
    command = args.command
    per_method: dict[str, dict] = {m: {} for m in methods}
    for key, value in noise_presets(args).items():
        flag = next(f for k, f, *_ in NOISE_PRESETS if k == key)
        takers = [m for m in methods if key in NOISE_MODEL_OPTIONS.get(m, ())]
        subject = f"method {methods[0]!r} does not use it" if len(methods) == 1 else f"none of {', '.join(methods)} uses it"
        _route(flag, methods, takers, f"{flag}: {subject}; only {noise_users(key)} do", command)
        for m in takers:
            per_method[m][key] = value
    valid = {m: set(importlib.import_module(METHODS[m]).ESTIMATE_OPTIONS) for m in methods}
    for item in getattr(args, "option", []):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ArmikError(f"--option {item!r}: expected KEY=VALUE (e.g. gate_probability=none)")
        takers = [m for m in methods if key in valid[m]]
        listing = "; ".join(f"{m}: {', '.join(sorted(valid[m])) or '(none)'}" for m in methods)
        _route(f"--option {key}", methods, takers, f"--option {key}: no selected method has this option ({listing})", command)
        for m in takers:
            per_method[m][key] = option_value(value)
    return per_method


def parse_methods(text: str | None) -> list[str]:
    """``--methods a,b`` → the method names (every available method when ``None``).

    Raises:
        ArmikError: No method given.
        MethodNotFound: An unknown method (the message lists the valid ones).
    """
    methods = available_methods() if text is None else [m.strip() for m in text.split(",") if m.strip()]
    if not methods:
        raise ArmikError("--methods: no method given")
    for m in methods:
        if m not in available_methods():
            raise MethodNotFound(m, available_methods())
    return methods


def parse_initial(text: str | None, arm: ArmModel | None = None) -> np.ndarray | None:
    """``--initial`` as 7 angles [rad]; warns when outside the arm's limits."""
    if text is None:
        return None
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise ArmikError(f"--initial {text!r}: expected 7 comma-separated angles in radians") from None
    if len(values) != 7 or not all(np.isfinite(values)):
        raise ArmikError(f"--initial {text!r}: expected 7 finite comma-separated angles in radians, got {len(values)}")
    q = np.array(values)
    if arm is not None:
        out = [
            f"{j} {q[i]:.3g} not in [{arm.lower[i]:.3g}, {arm.upper[i]:.3g}]"
            for i, j in enumerate(arm.joint_names)
            if not arm.lower[i] <= q[i] <= arm.upper[i]
        ]
        if out:
            warnings.warn(f"--initial is outside the joint limits [rad]: {'; '.join(out)}", UserWarning, stacklevel=2)
    return q


def float_list(text: str, flag: str) -> list[float]:
    """``a,b,c`` → floats; an error naming ``flag`` otherwise."""
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ArmikError(f"{flag} {text!r}: expected comma-separated numbers") from None


def add_anatomy_options(p: argparse.ArgumentParser) -> None:
    """``--thorax`` and ``--side`` (ISB angles, markers, planes)."""
    p.add_argument("--thorax", default=None,
                   help="thorax frame of the model (x forward, y left, z up) for ISB angles, markers and planes; "
                   "default: the base frame, made upright")  # fmt: skip
    p.add_argument("--side", choices=["right", "left"], default=None,
                   help="arm side (default: from the shoulder's side of the thorax)")  # fmt: skip


# ----------------------------------------------------------------- summaries
def status_text(counts: dict[str, int]) -> str:
    """Status counts as text: ``ok 598, missing 2``."""
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def check_overlap(rec, q_ref: np.ndarray, est) -> None:
    """Refuse when no sample has both an estimate and a reference (names the file and why)."""
    ref_ok = np.all(np.isfinite(q_ref), axis=1)
    est_ok = np.all(np.isfinite(est.q), axis=1)
    if np.any(ref_ok & est_ok):
        return
    n = len(rec)
    if not ref_ok.any():
        why = f"the ref_ columns are NaN (or partly NaN) in all {n} samples"
    elif not est_ok.any():
        why = f"method {est.method!r} gives no estimate on any of the {n} samples (status {status_text(est.status_counts())})"
    else:
        why = f"the {int(ref_ok.sum())} samples with a reference are the ones without an estimate"
    raise RecordingError(f"no sample has both an estimate and a reference: {why}", path=rec.source)
