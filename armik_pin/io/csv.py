"""Recording CSV files: :func:`read_csv` and :func:`write_csv`, and the CSV parsing the estimate reader shares.

One header row, then one row per sample (the columns in
:mod:`armik_pin.io.columns`). UTF-8 or ASCII, ``,``-separated, ``.``
decimals. Floats are written with ``repr`` (shortest round-trip form), so
write-then-read is bit-exact. Errors name the file, the row (its line
number) and the column.
"""

from __future__ import annotations

import csv
import io as _io
import math
from pathlib import Path

import numpy as np

from ..exceptions import RecordingError
from .columns import (
    check_columns,
    device_hand_columns,
    make_recording,
    recording_columns,
    valid_columns_text,
    validate_values,
    warn_missing,
)
from .outputs import format_float, open_output
from .recording import Recording


#: Longest CSV cell accepted [characters] (Python's csv module limit).
MAX_CELL_CHARS = 131_072

#: Characters a number cell may hold (plain ASCII decimal / scientific
#: notation, ``nan``/``inf`` spelled out): Python's float() also accepts
#: ``1_0`` (as 10) and non-ASCII digits, which a recording must not.
_NUMBER_CHARS = frozenset("0123456789+-.eEnNaAiIfFtTyY \t\r")


def parse_cell(text: str, path: str, line: int, column: str) -> float:
    """One CSV cell as a float (empty: NaN); a cell that is not a plain decimal number raises :class:`RecordingError` naming row and column."""
    s = text.strip()
    if s == "":
        return math.nan
    if not set(s) <= _NUMBER_CHARS:
        raise RecordingError(
            f"cell {text[:40]!r}{'...' if len(text) > 40 else ''} is not a number (write plain decimal numbers "
            "such as 0.25 or -1.5e-3)",
            path=path,
            row=line,
            column=column,
        )
    try:
        return float(s)
    except ValueError:
        raise RecordingError(
            f"cell {text[:40]!r}{'...' if len(text) > 40 else ''} is not a number", path=path, row=line, column=column
        ) from None


def read_csv_text(path: str | Path) -> str:
    """The text of a CSV file (UTF-8, a BOM dropped); a missing, unreadable or non-UTF-8 file raises :class:`RecordingError`."""
    p = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise RecordingError("file does not exist", path=p) from None
    except IsADirectoryError:
        raise RecordingError("is a directory, not a file", path=p) from None
    except OSError as exc:
        raise RecordingError(f"cannot read the file: {exc.strerror or exc}", path=p) from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise RecordingError(
            f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at byte offset {exc.start} is not valid UTF-8 "
            "(save the file as UTF-8 or ASCII)",
            path=p,
            row=line,
        ) from None


def _csv_records(text: str, path: str):
    """(first line number, cells) of each CSV record; parse errors name the row."""
    reader = csv.reader(_io.StringIO(text), strict=True)
    start = 1
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            reason = str(exc)
            if "field larger than field limit" in reason:
                reason = f"a cell is longer than {MAX_CELL_CHARS} characters"
            elif "unexpected end of data" in reason or "EOF" in reason:
                reason = "a quote (\") opened in this row is never closed"
            elif "expected after" in reason:
                reason = f"a quoted cell must be followed by a comma ({reason})"
            raise RecordingError(f"cannot parse the CSV: {reason}", path=path, row=start) from None
        yield start, row
        start = reader.line_num + 1


def _check_delimiter(names: list[str], path: str, line: int) -> None:
    """A one-column header holding ';' or tabs is a file with another delimiter: say so."""
    if len(names) != 1:
        return
    for delim, label in ((";", "semicolons (';')"), ("\t", "tabs"), ("|", "'|'")):
        if names[0].count(delim) >= 2:
            raise RecordingError(
                f"the header is separated by {label}, not commas; armik-pin reads comma-separated values with "
                "'.' as the decimal mark (in a spreadsheet, export as CSV with ',' as the list separator)",
                path=path,
                row=line,
            )


def csv_header(text: str, p: str, valid: str):
    """The stripped header names, its line, and the records after it."""
    records = _csv_records(text, p)
    try:
        header_line, header = next(records)
    except StopIteration:
        raise RecordingError(f"the file is empty; it needs a header row {valid} and samples", path=p) from None
    names = [h.strip() for h in header]
    _check_delimiter(names, p, header_line)
    return names, header_line, records


def read_csv(path: str | Path, device=None) -> Recording:
    """Read a recording CSV (format in the module docstring and the README).

    Args:
        path: The CSV file (UTF-8 or ASCII, ``,``-separated, ``.`` decimals).
        device: The set-up's :class:`~armik_pin.model.device.DeviceModel`, needed
            for ``dev_<joint>`` columns (the hand pose is its forward
            kinematics).

    Returns:
        The recording; missing samples are NaN and flagged in
        :attr:`Recording.missing` (and reported with a
        :class:`MissingSamplesWarning`).

    Raises:
        RecordingError: The file is empty or malformed (the message names
            the file, the row — its line number — and the column).
    """
    p = str(path)
    text = read_csv_text(path)
    if text.strip() == "":
        raise RecordingError(f"the file is empty; it needs a header row {valid_columns_text()} and samples", path=p)
    names, header_line, records = csv_header(text, p, valid_columns_text())
    for k, name in enumerate(names):
        if name == "":
            raise RecordingError(
                f"header cell {k + 1} is empty; valid columns are {valid_columns_text()}", path=p, row=header_line
            )
    refs, devs = check_columns(names, p, device=device)
    width = len(names)
    values: list[list[float]] = []
    lines: list[int] = []
    blank_at: int | None = None
    for line, row in records:
        if not row or (len(row) == 1 and row[0].strip() == ""):
            if blank_at is None:
                blank_at = line
            continue
        if blank_at is not None:
            raise RecordingError("blank line inside the data (every row must be a sample)", path=p, row=blank_at)
        if len(row) != width:
            raise RecordingError(f"row has {len(row)} cells, the header has {width}", path=p, row=line)
        try:
            joined = "".join(row)
            if "_" in joined or not joined.isascii():
                raise ValueError  # float() reads '1_0' and non-ASCII digits: check each cell
            vals = [float(c) if c.strip() else math.nan for c in row]
        except ValueError:
            vals = [parse_cell(c, p, line, names[k]) for k, c in enumerate(row)]
        values.append(vals)
        lines.append(line)
    if not values:
        raise RecordingError("the file has a header but no samples", path=p, row=header_line + 1)
    data = np.array(values, dtype=float)
    rows = np.array(lines)
    columns = {name: data[:, k].copy() for k, name in enumerate(names)}
    if devs:
        device_hand_columns(columns, device)
    missing = validate_values(columns, rows, p, "row")
    rec = make_recording(columns, refs, p, devs)
    warn_missing(missing, rows, p, "row")
    return rec


def write_rows(out, header: list[str], columns: list[np.ndarray]) -> None:
    """Write a header line and one comma-separated line per row of ``columns`` (each shape (N,)), floats bit-exact."""
    out.write(",".join(header) + "\n")
    for row in np.column_stack(columns).tolist():
        out.write(",".join(map(format_float, row)) + "\n")


def write_csv(rec: Recording, path: str | Path) -> None:
    """Write a recording as CSV (bit-exact floats; NaN as ``nan``).

    Args:
        rec: The recording.
        path: Output file, or ``"-"`` for standard output.
    """
    names, cols = recording_columns(rec)
    with open_output(path) as out:
        write_rows(out, names, cols)
