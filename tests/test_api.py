"""The flat public API: every name in ``__all__`` exists, and the list is sorted."""

from __future__ import annotations

import armik_pin


def test_all_is_sorted_and_complete():
    assert armik_pin.__all__ == sorted(armik_pin.__all__)
    assert len(set(armik_pin.__all__)) == len(armik_pin.__all__)
    for name in armik_pin.__all__:
        assert getattr(armik_pin, name) is not None, name


def test_every_method_is_importable_and_listed():
    import importlib

    from armik_pin.estimate import METHODS

    assert armik_pin.available_methods() == sorted(METHODS)
    for name, module in METHODS.items():
        assert callable(importlib.import_module(module).estimate), name


def test_unknown_options_are_refused_for_every_method():
    """A misspelt option gets the project's InputError naming the method and listing its
    options (not Python's TypeError from deep inside a constructor); a valid option of one
    method is refused by a method that does not have it."""
    import numpy as np
    import pytest

    from armik_pin.sim.simulate import recording_from_trajectory

    arm = armik_pin.ArmModel.default()
    rec = recording_from_trajectory(arm, [0.0, 0.01], np.tile(0.5 * (arm.lower + arm.upper), (2, 1)))
    for method in armik_pin.available_methods():
        with pytest.raises(armik_pin.InputError, match=rf"unknown option\(s\) \['gate_prob'\] of method '{method}'; valid: \["):
            armik_pin.estimate(arm, rec, method=method, gate_prob=0.9)
    with pytest.raises(armik_pin.InputError, match="of method 'kalman'.*'measurement_std'"):
        armik_pin.estimate(arm, rec, method="kalman", gate_probability=0.9)  # an ekf option
    est = armik_pin.estimate(arm, rec, method="ekf", gate_probability=0.9)
    assert est.method == "ekf"
