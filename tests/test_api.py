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
