"""Reading the project's text inputs (URDF, setup and marker-map TOML) with clear errors.

:func:`read_text` decodes a file as UTF-8 and names the byte offset (and
line) of the first byte that is not UTF-8; :func:`parse_toml` keeps the
TOML parser's message and, for an unclosed array or inline table, adds the
line where it opened (the parser only says "at end of document");
:func:`native_stderr_captured` collects what a C++ library (urdfdom) prints
on the process's standard error so that it ends up in our message instead
of on the terminal.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def read_text(path: str | Path, error: Callable[[str], Exception], what: str = "file") -> str:
    """The text of a UTF-8 file (a leading BOM is dropped).

    Args:
        path: The file.
        error: Builds the exception to raise from a message (it names the file).
        what: What the file is, for messages (``"URDF file"``, ...).

    Returns:
        The decoded text.

    Raises:
        Exception: ``error(message)`` when the file is missing, unreadable or
            not UTF-8 (the message gives the byte offset and line of the
            first bad byte).
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise error(f"{what} does not exist") from None
    except OSError as exc:
        raise error(f"cannot read the {what}: {exc.strerror or exc}") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        offset = exc.start
        line = raw.count(b"\n", 0, offset) + 1
        column = offset - (raw.rfind(b"\n", 0, offset) + 1) + 1
        raise error(
            f"the {what} is not UTF-8 text: byte 0x{raw[offset]:02x} at byte offset {offset} "
            f"(line {line}, column {column}) is not valid UTF-8; save the file as UTF-8"
        ) from None


def _unclosed_bracket(text: str) -> tuple[int, int, str] | None:
    """Line, column (1-based) and kind of the outermost array/inline table left open.

    A small scanner of TOML values: it skips comments and strings (basic,
    literal, multi-line) and table headers, and tracks ``[`` / ``{`` opened
    after ``=``.
    """
    stack: list[tuple[int, int, str]] = []
    i, n = 0, len(text)
    line, line_start = 1, 0
    at_line_start = True
    while i < n:
        c = text[i]
        if c == "\n":
            line, line_start = line + 1, i + 1
            at_line_start = True
            i += 1
            continue
        if c in " \t\r":
            i += 1
            continue
        if c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if c in "\"'":
            triple = text.startswith(c * 3, i)
            if triple:
                j = text.find(c * 3, i + 3)
                end = n if j < 0 else j + 3
            else:
                j = i + 1
                while j < n and text[j] != c and text[j] != "\n":
                    j += 2 if (c == '"' and text[j] == "\\") else 1
                end = min(n, j + 1)
            for k in range(i, end):
                if text[k] == "\n":
                    line, line_start = line + 1, k + 1
            i = end
            at_line_start = False
            continue
        if c == "[" and at_line_start and not stack:
            j = text.find("\n", i)  # a table header: skip it
            i = n if j < 0 else j
            continue
        at_line_start = False
        if c in "[{":
            stack.append((line, i - line_start + 1, "array" if c == "[" else "inline table"))
        elif c in "]}" and stack:
            stack.pop()
        i += 1
    return stack[0] if stack else None


def parse_toml(text: str, error: Callable[[str], Exception]) -> dict:
    """Parse TOML text; a syntax error becomes ``error(message)``.

    The message keeps the parser's own text (with its line and column) and,
    for an unclosed array or inline table, adds the line where it opened.

    Args:
        text: The TOML document.
        error: Builds the exception to raise from a message.

    Returns:
        The document.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        if message.startswith("Unclosed"):
            opened = _unclosed_bracket(text)
            if opened is not None:
                line, column, kind = opened
                message += f"; the {kind} opened at line {line}, column {column} is never closed"
        raise error(f"invalid TOML: {message}") from None


@contextlib.contextmanager
def native_stderr_captured() -> Iterator[list[str]]:
    """Redirect the process's standard error (file descriptor 2) while the block runs.

    C++ libraries (urdfdom inside Pinocchio) print their parse errors there
    directly. The yielded list receives the captured lines (stripped, empty
    lines dropped) when the block exits.
    """
    lines: list[str] = []
    fd = 2  # what C++ writes to, whatever sys.stderr is in Python
    try:
        saved = os.dup(fd)
    except OSError:  # pragma: no cover - no standard error at all
        yield lines
        return
    sys.stderr.flush()
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield lines
        finally:
            sys.stderr.flush()
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read().decode("utf-8", errors="replace")
            lines.extend(ln.strip() for ln in text.splitlines() if ln.strip())
