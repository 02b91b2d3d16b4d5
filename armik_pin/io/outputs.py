"""Output files: checking before any work that they can be written, opening them (``"-"``: stdout), float format.

:func:`check_output_file`, :func:`make_output_folder` and
:func:`write_text_file` raise :class:`~armik_pin.exceptions.OutputError`
naming the option and the path; :func:`open_output` and
:func:`format_float` are what every text writer of the package uses.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

from ..exceptions import OutputError, RecordingError


def format_float(x: float) -> str:
    """A float as its shortest round-trip text (``repr``): written then read, it is bit-exact."""
    return repr(float(x))


@contextlib.contextmanager
def open_output(path: str | Path) -> Iterator[TextIO]:
    """Open a text file for writing (UTF-8), closed on leaving the ``with``; ``"-"`` is standard output (left open).

    Raises:
        RecordingError: The file cannot be opened (the message names it).
    """
    if str(path) == "-":
        yield sys.stdout
        return
    try:
        out = open(path, "w", newline="", encoding="utf-8")
    except OSError as exc:
        raise RecordingError(f"cannot write the file: {exc}", path=str(path)) from None
    with out:
        yield out


def check_output_file(path: str | Path, what: str = "output") -> Path:
    """Check, before any work, that a file can be written at ``path``.

    Args:
        path: The output file.
        what: The option or argument that named it (``"-o"``), for messages.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputError: Its folder does not exist or is not a folder, ``path``
            is a folder, or the folder is not writable.
    """
    p = Path(path)
    label = f"{what} {str(path)!r}" if what else repr(str(path))
    if p.is_dir():
        raise OutputError(f"{label} is a folder; give a file name", path=str(path))
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise OutputError(f"{label}: the folder {str(parent)!r} does not exist (create it first)", path=str(path))
    if not parent.is_dir():
        raise OutputError(f"{label}: {str(parent)!r} is not a folder", path=str(path))
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise OutputError(f"{label}: no permission to write there", path=str(path))
    return p


def make_output_folder(path: str | Path, what: str = "output folder") -> Path:
    """Create an output folder (and its parents) or say why it cannot be.

    Raises:
        OutputError: ``path`` exists and is not a folder, or cannot be created.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{what} {str(path)!r} exists and is a file, not a folder", path=str(path))
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {what} {str(path)!r}: {exc.strerror or exc}", path=str(path)) from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {str(path)!r}: no permission to write there", path=str(path))
    return p


def write_text_file(path: str | Path, text: str, what: str = "output") -> Path:
    """Write a UTF-8 text file; an OS error becomes :class:`OutputError` naming it."""
    p = check_output_file(path, what)
    try:
        p.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write {what} {str(path)!r}: {exc.strerror or exc}", path=str(path)) from None
    return p
