"""The ``armik-pin`` program: :func:`get_argument_parser` and :func:`main`.

Every subcommand is a module of :mod:`armik_pin.cli.commands` listed in
:data:`COMMANDS`. Errors of the project (:class:`~armik_pin.exceptions.ArmikError`)
print as one line ``armik-pin <command>: error: ...`` and exit with status 2;
Ctrl-C exits with 130, SIGTERM / SIGHUP with 128 + the signal number.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import warnings

from .. import __version__
from ..exceptions import ArmikError
from .commands import calibrate, demo, estimate, import_c3d, observability, plot, simulate, urdf, validate, view

#: The subcommands, in the order of the help.
COMMANDS = (urdf, simulate, estimate, import_c3d, validate, calibrate, view, plot, observability, demo)

#: Options whose value may start with '-' (a negative first angle).
NEGATIVE_VALUE_OPTIONS = ("--initial",)


def get_argument_parser() -> argparse.ArgumentParser:
    """The argument parser of ``armik-pin`` with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="armik-pin",
        description="Human arm joint angles from hand pose and two upper-arm accelerometers.",
    )
    parser.add_argument("--version", action="version", version=f"armik-pin {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add(sub)
    return parser


def join_negative_values(argv: list[str]) -> list[str]:
    """``--initial -0.5,0.3`` → ``--initial=-0.5,0.3`` (argparse takes ``-0.5,...`` for an option)."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in NEGATIVE_VALUE_OPTIONS and i + 1 < len(argv) and re.match(r"^-[0-9.]", argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``armik-pin: warning: ...`` on one line, without the Python source location."""
    text = " ".join(str(message).split())
    print(f"armik-pin: warning: {text}", file=sys.stderr if file is None else file, flush=True)


class _Terminated(BaseException):
    """SIGTERM or SIGHUP arrived: unwind (closing the viewer server, removing temporary files)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _on_terminate(signum, frame) -> None:
    raise _Terminated(signum)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    Args:
        argv: The arguments (default ``sys.argv[1:]``). Run as the program
            (``argv`` None), warnings print as one line ``armik-pin: warning: ...``,
            and SIGTERM / SIGHUP (``kill``, closing the terminal) unwind like
            Ctrl-C: the viewer's server process is stopped and temporary
            files are removed; the exit status is 128 + the signal number.
    """
    if argv is not None:
        return _run(list(argv))
    previous = {}
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None:
            try:
                previous[sig] = signal.signal(sig, _on_terminate)
            except ValueError:  # not the main thread
                pass
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            return _run(sys.argv[1:])
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _run(argv: list[str]) -> int:
    """Parse ``argv`` and run its subcommand, turning the project's errors and interruptions into exit statuses."""
    args = get_argument_parser().parse_args(join_negative_values(argv))
    handlers = {command.NAME: command.run for command in COMMANDS}
    try:
        return handlers[args.command](args)
    except ArmikError as exc:
        print(f"armik-pin {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"armik-pin {args.command}: interrupted", file=sys.stderr)
        return 130
    except _Terminated as exc:
        print(f"armik-pin {args.command}: stopped by {signal.Signals(exc.signum).name}", file=sys.stderr)
        return 128 + exc.signum
    except BrokenPipeError:
        # The reader of standard output went away (e.g. `| head`): not an error.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
