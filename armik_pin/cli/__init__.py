"""The command-line tool ``armik-pin`` (entry point ``armik_pin.cli:main``).

- :mod:`armik_pin.cli.main`: :func:`get_argument_parser` and :func:`main` (exit
  statuses, one-line errors and warnings, SIGTERM / SIGHUP);
- :mod:`armik_pin.cli.common`: what the subcommands share — every option
  defined once (``--noise``/``--pose-noise``, ``--methods``, ``--initial``,
  ``--option``, ``--thorax``/``--side``), the one rule that hands presets
  and options to the methods that take them, the input loaders;
- :mod:`armik_pin.cli.commands`: one module per subcommand (``urdf``,
  ``simulate``, ``estimate``, ``import-c3d``, ``validate``, ``calibrate``,
  ``view``, ``plot``, ``observability``, ``demo``).
"""

from __future__ import annotations

from .main import get_argument_parser, main

__all__ = ["get_argument_parser", "main"]
