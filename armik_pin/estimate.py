"""One entry point for every estimator: :func:`estimate`.

Each method lives in its own module under :mod:`armik_pin.solvers` and
exposes ``estimate(arm, recording, initial=None, **options) -> Estimate``.
Methods are listed in :data:`METHODS` (name → module) and imported lazily,
so heavy backends (CasADi) load only when used.
"""

from __future__ import annotations

import importlib
import inspect
import numbers
import sys
import time

import numpy as np
import numpy.typing as npt

from .checks import as_float_array
from .crlb import crlb_along
from .exceptions import InputError, MethodNotFound
from .io.recording import Recording
from .model.arm import ArmModel
from .result import Estimate
from .solvers.filters.noise_model import SensorNoise

#: Estimation methods: name → module implementing ``estimate(arm, recording, initial=None, **options)``.
METHODS: dict[str, str] = {
    "analytic": "armik_pin.solvers.closed_form.analytic",
    "ekf": "armik_pin.solvers.filters.ekf",
    "kalman": "armik_pin.solvers.filters.kalman",
    "refined": "armik_pin.solvers.refine.pointwise",
    "refined_window": "armik_pin.solvers.refine.window",
    "robust": "armik_pin.solvers.robust.offline",
    "smoother": "armik_pin.solvers.filters.smoother",
}

#: The method :func:`estimate` and ``armik-pin estimate`` use when none is named: the swivel
#: tracked over the whole circle with every accelerometer axis (:mod:`armik_pin.solvers.robust.offline`).
DEFAULT_METHOD = "robust"

#: Filters whose estimates carry ``extra["crlb"]``: method → information set of
#: :func:`armik_pin.crlb.crlb` matching the measurements the method uses (the
#: closed-form filters see the hand pose and the elbow height, the EKF all
#: accelerometer axes). A method module may also declare it itself with a
#: module constant ``BOUND_INFORMATION = "paper"`` or ``"full"``.
FILTER_BOUNDS: dict[str, str] = {"ekf": "full", "kalman": "paper", "smoother": "paper"}

def available_methods() -> list[str]:
    """Names of the estimation methods, sorted."""
    return sorted(METHODS)


def estimate(
    arm: ArmModel,
    recording: Recording,
    method: str = DEFAULT_METHOD,
    initial: npt.ArrayLike | None = None,
    **options,
) -> Estimate:
    """Estimate the seven joint angles of a recording.

    Args:
        arm: The arm model.
        recording: Hand poses (base frame) and accelerometer readings (sensor frames).
        method: One of :func:`available_methods` (default :data:`DEFAULT_METHOD`).
        initial: Optional configuration hint [rad], shape (7,), used to pick
            the elbow branch (and to initialise filters).
        **options: Method-specific options (see each solver module).

    Returns:
        The estimate. For the filters (:data:`FILTER_BOUNDS`) ``extra["crlb"]``
        holds the per-sample Cramér–Rao bound [rad], shape (N, 7), at the
        estimated angles, at rest, for the sensor noise the method assumes
        (its ``noise`` option, or ``accel_noise``/``pose_noise``, or the
        default presets); NaN where the sample has no estimate, ``inf`` for
        a joint the sample cannot observe (its cost in ``timing["crlb"]`` [s]).

    Raises:
        MethodNotFound: Unknown method (the message lists the valid ones).
        InputError: An option the method does not have (the message lists its options).
    """
    if not isinstance(method, str) or method not in METHODS:
        raise MethodNotFound(method if isinstance(method, str) else repr(method), METHODS)
    if not isinstance(arm, ArmModel):
        raise InputError(f"arm must be an ArmModel, got {type(arm).__name__}")
    if not isinstance(recording, Recording):
        raise InputError(f"recording must be a Recording (see armik_pin.read_recording), got {type(recording).__name__}")
    if initial is not None:
        hint = as_float_array(initial, "initial")
        if hint.shape not in ((7,), (len(recording), 7)):
            raise InputError(
                f"initial must have shape (7,) or ({len(recording)}, 7) (angles [rad] of {list(arm.joint_names)}), "
                f"got {hint.shape}"
            )
    module = importlib.import_module(METHODS[method])
    valid = sorted(module.ESTIMATE_OPTIONS)
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise InputError(f"unknown option(s) {unknown} of method {method!r}; valid: {valid}")
    check_option_types(_option_defaults(module), options, method)
    est = module.estimate(arm, recording, initial=initial, **options)
    information = getattr(module, "BOUND_INFORMATION", FILTER_BOUNDS.get(method))
    if information is not None:
        t0 = time.perf_counter()
        est.extra["crlb"] = _bound(arm, est, information, options)
        est.timing["crlb"] = time.perf_counter() - t0
    return est


def _bound(arm: ArmModel, est: Estimate, information: str, options: dict) -> np.ndarray:
    """``extra["crlb"]`` of a filter's estimate (see :func:`estimate`)."""
    noise = options.get("noise")
    if not isinstance(noise, SensorNoise):
        noise = SensorNoise.from_models(options.get("accel_noise"), options.get("pose_noise"))
    return crlb_along(arm, est.q, noise, information)


def _option_defaults(module) -> dict:
    """Default value of each option of a solver module.

    From its ``ESTIMATE_OPTIONS`` when that is a dict, the signature of its
    ``estimate`` and of the estimator classes (``*Estimator``) of the solver
    modules it is built on (itself and those it imports functions from, e.g.
    ``smoother`` runs ``kalman``'s filter with its options).
    """
    defaults: dict = {}
    modules = {module.__name__}
    for obj in vars(module).values():
        owner = getattr(obj, "__module__", None)
        if callable(obj) and isinstance(owner, str) and owner.startswith("armik_pin.solvers."):
            modules.add(owner)
    sources = [module.estimate] + [
        obj.__init__
        for m in sorted(modules)
        for name, obj in vars(sys.modules[m]).items()
        if inspect.isclass(obj) and name.endswith("Estimator") and obj.__module__ == m
    ]
    for fn in sources:
        for p in inspect.signature(fn).parameters.values():
            if p.default is not inspect.Parameter.empty:
                defaults.setdefault(p.name, p.default)
    if isinstance(module.ESTIMATE_OPTIONS, dict):
        defaults.update(module.ESTIMATE_OPTIONS)
    return defaults


def check_option_types(defaults: dict, options: dict, method: str) -> None:
    """Refuse an option whose default is a number (or bool) but whose value is not.

    The default tells the type: a number default wants a real number, a
    ``bool`` default a ``bool`` (options whose default is ``None`` or an
    object are checked by the method itself).

    Args:
        defaults: Option name -> default value.
        options: The options given.
        method: The method's name, for messages.

    Raises:
        InputError: Names the option, the method, the value and the expected type.
    """
    for key, value in options.items():
        default = defaults.get(key)
        if default is None:
            continue
        if isinstance(default, bool):
            ok, want = isinstance(value, (bool, np.bool_)), "True or False"
        elif isinstance(default, numbers.Real):
            ok = value is None or (isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)))
            if isinstance(default, numbers.Integral) and ok and value is not None and float(value) != int(value):
                ok = False
            want = "an integer" if isinstance(default, numbers.Integral) else "a number"
        else:
            continue
        if not ok:
            raise InputError(f"option {key}={value!r} of method {method!r} must be {want} (default {default!r})")
