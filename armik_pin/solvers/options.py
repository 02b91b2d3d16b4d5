"""The keyword options a solver module declares (``ESTIMATE_OPTIONS``): :func:`option_names`."""

from __future__ import annotations

import inspect


def option_names(fn, exclude: tuple[str, ...] = ()) -> tuple[str, ...]:
    """Keyword options of a method's ``estimate`` or estimator class, sorted (for ``ESTIMATE_OPTIONS``).

    Every named parameter of ``fn`` but ``self``, ``*args``/``**kwargs`` and ``exclude``.
    """
    skip = {inspect.Parameter.VAR_KEYWORD, inspect.Parameter.VAR_POSITIONAL}
    params = inspect.signature(fn).parameters.values()
    return tuple(sorted(p.name for p in params if p.kind not in skip and p.name != "self" and p.name not in exclude))
