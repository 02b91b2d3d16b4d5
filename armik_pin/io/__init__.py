"""Reading and writing recordings (CSV, NPZ) and estimates (CSV, both ways).

Recording CSV: one header row, then one row per sample, SI units::

    t, hand_x, hand_y, hand_z, hand_qx, hand_qy, hand_qz, hand_qw,
    acc_a_x, acc_a_y, acc_a_z, acc_b_x, acc_b_y, acc_b_z[, ref_<joint>...]

``t`` [s] strictly increasing; ``hand_x..z`` [m] hand-frame origin in the
base frame; ``hand_qx..qw`` unit quaternion base←hand (x, y, z, w order);
``acc_a_*``, ``acc_b_*`` [m/s²] specific force in each sensor's own frame;
optional ``ref_<joint name>`` [rad] reference angles. Instead of the seven
``hand_*`` columns a recording may carry one ``dev_<joint>`` column per
joint of the set-up's ``[device]`` (encoder readings, rad or m): the hand
pose is then the device's forward kinematics and the grasp
(:class:`~armik_pin.model.device.DeviceModel`; pass ``device=`` to the readers).
An empty cell or
``nan`` in a measurement column is a missing sample: kept as NaN, flagged in
:attr:`Recording.missing` and reported with a :class:`MissingSamplesWarning`.
NPZ holds the same names as keys, each a 1-D float array of length N.

Floats are written with ``repr`` (shortest round-trip form), so
write-then-read is bit-exact.
"""

from __future__ import annotations

import csv
import io as _io
import math
import struct
import sys
import warnings
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..exceptions import InputError, JointNotFound, MissingSamplesWarning, OutputError, RecordingError
from .recording import QUATERNION_TOLERANCE, Recording

if TYPE_CHECKING:
    from ..result import Estimate

#: Time column [s].
TIME_COLUMN = "t"
#: Hand-frame origin in the base frame [m].
HAND_POSITION_COLUMNS = ("hand_x", "hand_y", "hand_z")
#: Unit quaternion base←hand, (x, y, z, w) order.
HAND_QUATERNION_COLUMNS = ("hand_qx", "hand_qy", "hand_qz", "hand_qw")
#: Specific force of accelerometer A in its frame [m/s²].
ACC_A_COLUMNS = ("acc_a_x", "acc_a_y", "acc_a_z")
#: Specific force of accelerometer B in its frame [m/s²].
ACC_B_COLUMNS = ("acc_b_x", "acc_b_y", "acc_b_z")
#: Measurement columns (a NaN in any of them makes the sample missing).
MEASUREMENT_COLUMNS = HAND_POSITION_COLUMNS + HAND_QUATERNION_COLUMNS + ACC_A_COLUMNS + ACC_B_COLUMNS
#: Every column a recording must have, in file order.
REQUIRED_COLUMNS = (TIME_COLUMN,) + MEASUREMENT_COLUMNS
#: Prefix of the optional reference-angle columns [rad].
REFERENCE_PREFIX = "ref_"
#: Prefix of the device encoder columns [rad or m] (instead of ``hand_*``).
DEVICE_PREFIX = "dev_"
#: The hand-pose columns a device recording replaces.
HAND_COLUMNS = HAND_POSITION_COLUMNS + HAND_QUATERNION_COLUMNS
#: How many rows a missing-sample warning lists.
_LIST_ROWS = 10

_QUAT_LABEL = "hand_qx..hand_qw"


def _valid_columns_text() -> str:
    return "[" + ", ".join(REQUIRED_COLUMNS) + ", ref_<joint name>...]"


def _check_columns(names: list[str], path: str, what: str = "column", device=None) -> tuple[list[str], list[str]]:
    """Validate header names; returns the reference and the device joint names in order.

    ``device`` (a :class:`~armik_pin.model.device.DeviceModel` or ``None``) makes
    ``dev_<joint>`` columns valid in place of the ``hand_*`` ones.
    """
    seen: set[str] = set()
    refs: list[str] = []
    devs: list[str] = []
    row = 1 if what == "column" else None
    for name in names:
        if name in seen:
            raise RecordingError(f"duplicate {what} {name!r}", path=path, row=row, column=name)
        seen.add(name)
        if name in REQUIRED_COLUMNS:
            continue
        if name.startswith(REFERENCE_PREFIX) and len(name) > len(REFERENCE_PREFIX):
            refs.append(name[len(REFERENCE_PREFIX) :])
            continue
        if name.startswith(DEVICE_PREFIX) and len(name) > len(DEVICE_PREFIX):
            devs.append(name[len(DEVICE_PREFIX) :])
            continue
        raise RecordingError(
            f"unknown {what} {name!r}; valid {what}s are {_valid_columns_text()} (or dev_<device joint> "
            "instead of hand_*)",
            path=path,
            row=row,
            column=name,
        )
    if devs:
        _check_device_columns(devs, seen, path, what, row, device)
        required = [c for c in REQUIRED_COLUMNS if c not in HAND_COLUMNS]
    else:
        required = list(REQUIRED_COLUMNS)
    missing = [c for c in required if c not in seen]
    if missing:
        raise RecordingError(
            f"missing {what}s {missing}; a recording needs {_valid_columns_text()}",
            path=path,
            row=row,
            column=missing[0],
        )
    return refs, devs


def _check_device_columns(devs: list[str], seen: set[str], path: str, what: str, row, device) -> None:
    """``dev_*`` columns: a device is given, none is mixed with ``hand_*``, none missing or extra."""
    first = DEVICE_PREFIX + devs[0]
    hand = [c for c in HAND_COLUMNS if c in seen]
    if hand:
        raise RecordingError(
            f"{what}s dev_* (device encoders) and {hand} (hand pose) are mixed; give either the hand pose "
            f"{list(HAND_COLUMNS)} or one dev_<joint> per device joint",
            path=path,
            row=row,
            column=first,
        )
    if device is None:
        raise RecordingError(
            f"{what} {first!r} is a device encoder reading: the hand pose needs the set-up's [device] "
            "(armik-pin ... --setup setup.toml; read_recording(path, device=setup.build_device()))",
            path=path,
            row=row,
            column=first,
        )
    valid = list(device.joint_names)
    extra = [j for j in devs if j not in valid]
    if extra:
        raise RecordingError(
            f"{what}s {[DEVICE_PREFIX + j for j in extra]} name no device joint; valid are "
            f"{[DEVICE_PREFIX + j for j in valid]}",
            path=path,
            row=row,
            column=DEVICE_PREFIX + extra[0],
        )
    absent = [j for j in valid if j not in devs]
    if absent:
        raise RecordingError(
            f"device {what}s {[DEVICE_PREFIX + j for j in absent]} missing; the device has joints {valid}",
            path=path,
            row=row,
            column=DEVICE_PREFIX + absent[0],
        )


def _device_hand_columns(columns: dict[str, np.ndarray], device) -> None:
    """Add the ``hand_*`` columns computed from the ``dev_*`` ones (in place)."""
    from .recording import quaternion_from_rotation

    enc = np.column_stack([columns[DEVICE_PREFIX + j] for j in device.joint_names])
    pos, rot = device.hand_poses(enc)
    ok = np.all(np.isfinite(pos), axis=1)
    quat = np.full((len(pos), 4), np.nan)
    if ok.any():
        quat[ok] = quaternion_from_rotation(rot[ok])
    for i, c in enumerate(HAND_POSITION_COLUMNS):
        columns[c] = pos[:, i]
    for i, c in enumerate(HAND_QUATERNION_COLUMNS):
        columns[c] = quat[:, i]


def _validate_values(
    columns: dict[str, np.ndarray], rows: np.ndarray, path: str, sample_word: str
) -> np.ndarray:
    """Checks shared by CSV and NPZ: time, finiteness, quaternion norms.

    Args:
        columns: Name -> values, shape (N,).
        rows: Row label of each sample (CSV line numbers or sample numbers).
        path: File name for messages.
        sample_word: ``"row"`` or ``"sample"`` for the warning text.

    Returns:
        Missing-sample mask, shape (N,).
    """
    t = columns[TIME_COLUMN]
    bad = ~np.isfinite(t)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise RecordingError(
            f"time is {'missing' if math.isnan(t[k]) else 'not finite'} ({t[k]!r}); every sample needs a time [s]",
            path=path,
            row=int(rows[k]),
            column=TIME_COLUMN,
        )
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0]) + 1
        raise RecordingError(
            f"time does not increase: {t[k]!r} s after {t[k - 1]!r} s ({sample_word} {int(rows[k - 1])})",
            path=path,
            row=int(rows[k]),
            column=TIME_COLUMN,
        )
    for name, values in columns.items():
        inf = np.isinf(values)
        if inf.any():
            k = int(np.flatnonzero(inf)[0])
            raise RecordingError(
                f"value {values[k]!r} is infinite (use an empty cell or nan for a missing sample)",
                path=path,
                row=int(rows[k]),
                column=name,
            )
    quat = np.column_stack([columns[c] for c in HAND_QUATERNION_COLUMNS])
    known = np.all(np.isfinite(quat), axis=1)
    norm = np.linalg.norm(quat, axis=1)
    off = known & (np.abs(norm - 1.0) > QUATERNION_TOLERANCE)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise RecordingError(
            f"hand quaternion {quat[k].tolist()} has norm {norm[k]!r}, not 1 within {QUATERNION_TOLERANCE:g} "
            "(it must be a unit quaternion base←hand in x, y, z, w order)",
            path=path,
            row=int(rows[k]),
            column=_QUAT_LABEL,
        )
    meas = np.column_stack([columns[c] for c in MEASUREMENT_COLUMNS])
    return ~np.all(np.isfinite(meas), axis=1)


def _warn_missing(missing: np.ndarray, rows: np.ndarray, path: str, sample_word: str) -> None:
    count = int(missing.sum())
    if count == 0:
        return
    first = [int(r) for r in rows[missing][:_LIST_ROWS]]
    more = ", ..." if count > _LIST_ROWS else ""
    msg = (
        f"{path}: {count} of {missing.size} samples have missing measurements ({sample_word}s "
        f"{', '.join(map(str, first))}{more}); kept as NaN and flagged in Recording.missing"
    )
    warnings.warn(MissingSamplesWarning(msg, path=path, count=count, rows=first), stacklevel=_caller_level())


def _caller_level() -> int:
    """``stacklevel`` that points the warning at the first caller outside armik_pin."""
    package = str(Path(__file__).resolve().parent.parent)
    frame = sys._getframe(1)
    level = 1
    while frame is not None and str(Path(frame.f_code.co_filename).resolve()).startswith(package):
        frame = frame.f_back
        level += 1
    return level


def _make_recording(columns: dict[str, np.ndarray], refs: list[str], path: str, devs: list[str] = ()) -> Recording:
    return Recording(
        t=columns[TIME_COLUMN],
        hand_position=np.column_stack([columns[c] for c in HAND_POSITION_COLUMNS]),
        hand_quaternion=np.column_stack([columns[c] for c in HAND_QUATERNION_COLUMNS]),
        acc_a=np.column_stack([columns[c] for c in ACC_A_COLUMNS]),
        acc_b=np.column_stack([columns[c] for c in ACC_B_COLUMNS]),
        reference={j: columns[REFERENCE_PREFIX + j] for j in refs},
        source=path,
        device={j: columns[DEVICE_PREFIX + j] for j in devs},
    )


# ------------------------------------------------------------------------ CSV
#: Longest CSV cell accepted [characters] (Python's csv module limit).
MAX_CELL_CHARS = 131_072

#: Characters a number cell may hold (plain ASCII decimal / scientific
#: notation, ``nan``/``inf`` spelled out): Python's float() also accepts
#: ``1_0`` (as 10) and non-ASCII digits, which a recording must not.
_NUMBER_CHARS = frozenset("0123456789+-.eEnNaAiIfFtTyY \t\r")


def _parse_cell(text: str, path: str, line: int, column: str) -> float:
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


def _read_csv_text(path: str | Path) -> str:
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


def _csv_header(text: str, p: str, valid: str):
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
    text = _read_csv_text(path)
    if text.strip() == "":
        raise RecordingError(f"the file is empty; it needs a header row {_valid_columns_text()} and samples", path=p)
    names, header_line, records = _csv_header(text, p, _valid_columns_text())
    for k, name in enumerate(names):
        if name == "":
            raise RecordingError(
                f"header cell {k + 1} is empty; valid columns are {_valid_columns_text()}", path=p, row=header_line
            )
    refs, devs = _check_columns(names, p, device=device)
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
            vals = [_parse_cell(c, p, line, names[k]) for k, c in enumerate(row)]
        values.append(vals)
        lines.append(line)
    if not values:
        raise RecordingError("the file has a header but no samples", path=p, row=header_line + 1)
    data = np.array(values, dtype=float)
    rows = np.array(lines)
    columns = {name: data[:, k].copy() for k, name in enumerate(names)}
    if devs:
        _device_hand_columns(columns, device)
    missing = _validate_values(columns, rows, p, "row")
    rec = _make_recording(columns, refs, p, devs)
    _warn_missing(missing, rows, p, "row")
    return rec


def _format_float(x: float) -> str:
    return repr(float(x))


def _write_rows(out, header: list[str], columns: list[np.ndarray]) -> None:
    out.write(",".join(header) + "\n")
    for row in np.column_stack(columns).tolist():
        out.write(",".join(map(_format_float, row)) + "\n")


def _recording_columns(rec: Recording) -> tuple[list[str], list[np.ndarray]]:
    # A device recording is written with its encoders in place of the hand
    # pose (the hand pose is their forward kinematics, recomputed on reading).
    names = [TIME_COLUMN] + ([] if rec.device else list(HAND_COLUMNS))
    cols = [rec.t]
    if not rec.device:
        cols += [rec.hand_position[:, i] for i in range(3)]
        cols += [rec.hand_quaternion[:, i] for i in range(4)]
    for j, v in rec.device.items():
        names.append(DEVICE_PREFIX + j)
        cols.append(v)
    names += list(ACC_A_COLUMNS + ACC_B_COLUMNS)
    cols += [rec.acc_a[:, i] for i in range(3)]
    cols += [rec.acc_b[:, i] for i in range(3)]
    for j, v in rec.reference.items():
        names.append(REFERENCE_PREFIX + j)
        cols.append(v)
    return names, cols


def _open_out(path: str | Path):
    if str(path) == "-":
        return sys.stdout, False
    try:
        return open(path, "w", newline="", encoding="utf-8"), True
    except OSError as exc:
        raise RecordingError(f"cannot write the file: {exc}", path=str(path)) from None


def write_csv(rec: Recording, path: str | Path) -> None:
    """Write a recording as CSV (bit-exact floats; NaN as ``nan``).

    Args:
        rec: The recording.
        path: Output file, or ``"-"`` for standard output.
    """
    names, cols = _recording_columns(rec)
    out, close = _open_out(path)
    try:
        _write_rows(out, names, cols)
    finally:
        if close:
            out.close()


# ------------------------------------------------------------------------ NPZ
def read_npz(path: str | Path, device=None) -> Recording:
    """Read a recording NPZ: the CSV column names as keys, each a 1-D float array.

    Args:
        path: The NPZ file.
        device: As in :func:`read_csv` (for ``dev_<joint>`` keys).

    Returns:
        The recording (missing samples flagged and warned as for CSV; rows
        in messages are 1-based sample numbers).

    Raises:
        RecordingError: Not an NPZ file, missing/unknown keys, wrong shapes
            or types, or bad values.
    """
    p = str(path)
    if not Path(path).is_file():
        raise RecordingError("file does not exist", path=p)
    try:
        with open(path, "rb") as fh:
            magic = fh.read(6)
    except OSError as exc:
        raise RecordingError(f"cannot read the file: {exc.strerror or exc}", path=p) from None
    if magic == b"\x93NUMPY":
        raise RecordingError(
            "this is a single NumPy array (.npy), not an NPZ archive; save the columns with "
            "numpy.savez(path, t=..., hand_x=..., ...)",
            path=p,
        )
    if not magic.startswith(b"PK"):
        raise RecordingError("not an NPZ file (an NPZ file is a zip archive of .npy arrays)", path=p)
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as npz:
            keys = list(npz.files)
            _, devs = _check_columns(keys, p, what="key", device=device)
            arrays = {}
            for k in keys:
                try:
                    arrays[k] = npz[k]
                except ValueError as exc:
                    raise RecordingError(f"array cannot be read without pickle ({exc})", path=p, column=k) from None
    except RecordingError:
        raise
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError, KeyError, TypeError, struct.error,
            NotImplementedError, RuntimeError, UnicodeDecodeError) as exc:  # fmt: skip
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise RecordingError(f"not an NPZ file, or a damaged one ({reason})", path=p) from None
    n = None
    columns: dict[str, np.ndarray] = {}
    for k in [TIME_COLUMN] + [k for k in keys if k != TIME_COLUMN]:
        a = arrays[k]
        if a.ndim != 1:
            raise RecordingError(f"must be a 1-D array (one value per sample), got shape {a.shape}", path=p, column=k)
        if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
            raise RecordingError(f"must hold numbers, got dtype {a.dtype}", path=p, column=k)
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise RecordingError(f"has {a.shape[0]} samples, 't' has {n}", path=p, column=k)
        columns[k] = a.astype(float)
    if n == 0:
        raise RecordingError("the recording has no samples", path=p, column=TIME_COLUMN)
    rows = np.arange(1, n + 1)
    if devs:
        _device_hand_columns(columns, device)
    missing = _validate_values(columns, rows, p, "sample")
    refs = [k[len(REFERENCE_PREFIX) :] for k in keys if k.startswith(REFERENCE_PREFIX)]
    rec = _make_recording(columns, refs, p, devs)
    _warn_missing(missing, rows, p, "sample")
    return rec


def write_npz(rec: Recording, path: str | Path) -> None:
    """Write a recording as NPZ (uncompressed; keys are the CSV column names).

    Args:
        rec: The recording.
        path: Output file (``.npz``).
    """
    names, cols = _recording_columns(rec)
    try:
        with open(path, "wb") as f:
            np.savez(f, **{n: np.asarray(c, dtype=float) for n, c in zip(names, cols)})
    except OSError as exc:
        raise RecordingError(f"cannot write the file: {exc}", path=str(path)) from None


# ----------------------------------------------------------------- dispatch
_READERS = {".csv": read_csv, ".npz": read_npz}
_WRITERS = {".csv": write_csv, ".npz": write_npz}


def _suffix(path: str | Path, table: dict) -> str:
    if not isinstance(path, (str, Path)):
        raise InputError(f"path must be a file name (str or Path), got {type(path).__name__} {path!r}")
    suffix = Path(path).suffix.lower()
    if suffix not in table:
        raise RecordingError(
            f"unknown recording format {suffix or '(no extension)'!r}; valid extensions are {sorted(table)}",
            path=str(path),
        )
    return suffix


def read_recording(path: str | Path, device=None) -> Recording:
    """Read a recording, CSV or NPZ by the file extension.

    Args:
        path: A ``.csv`` or ``.npz`` file (formats in the README).
        device: The set-up's :class:`~armik_pin.model.device.DeviceModel`, for
            ``dev_<joint>`` columns (see also
            :meth:`armik_pin.model.setup.Setup.read_recording`).

    Returns:
        The recording (missing samples kept as NaN, flagged and warned).

    Raises:
        RecordingError: Unknown extension or malformed file.
    """
    return _READERS[_suffix(path, _READERS)](path, device=device)


def write_recording(rec: Recording, path: str | Path) -> None:
    """Write a recording, CSV or NPZ by the file extension (``"-"``: CSV to stdout).

    Args:
        rec: The recording.
        path: A ``.csv`` or ``.npz`` file, or ``"-"``.
    """
    if str(path) == "-":
        write_csv(rec, path)
        return
    _WRITERS[_suffix(path, _WRITERS)](rec, path)


def validate_recording(rec: Recording, arm) -> None:
    """Check a recording's reference columns against an arm's joint names.

    Args:
        rec: The recording.
        arm: The :class:`~armik_pin.model.arm.ArmModel` it will be used with.

    Raises:
        JointNotFound: A ``ref_<joint>`` column names no joint of the arm
            (the message lists the arm's joints and the file).
    """
    names = list(arm.joint_names)
    for j in rec.reference:
        if j not in names:
            where = f"{rec.source}, column {REFERENCE_PREFIX + j!r}" if rec.source else f"column {REFERENCE_PREFIX + j!r}"
            raise JointNotFound(j, names, where)


# ------------------------------------------------------------------ estimates
def write_estimate(est, path: str | Path, with_std: bool = False) -> None:
    """Write an estimate as CSV: ``t``, one column per joint [rad], ``status``.

    Args:
        est: The :class:`~armik_pin.estimate.Estimate`.
        path: Output file, or ``"-"`` for standard output.
        with_std: Also write ``std_<joint>`` columns [rad] (one standard
            deviation); only for methods that provide it.

    Raises:
        InputError: ``with_std`` but the method has no standard deviation.
    """
    names = [TIME_COLUMN] + list(est.joint_names)
    cols = [np.asarray(est.t, dtype=float)] + [np.asarray(est.q, dtype=float)[:, i] for i in range(len(est.joint_names))]
    if with_std:
        if est.std is None:
            raise InputError(
                f"method {est.method!r} gives no standard deviation; std_<joint> columns need a method that has one"
            )
        std = np.asarray(est.std, dtype=float)
        std_names = ["std_" + j for j in est.joint_names]
    out, close = _open_out(path)
    try:
        header = names + ["status"] + (std_names if with_std else [])
        out.write(",".join(header) + "\n")
        q_rows = np.column_stack(cols).tolist()
        std_rows = std.tolist() if with_std else None
        status = [str(s) for s in np.asarray(est.status).tolist()]
        for i, row in enumerate(q_rows):
            cells = [_format_float(v) for v in row] + [status[i]]
            if std_rows is not None:
                cells += [_format_float(v) for v in std_rows[i]]
            out.write(",".join(cells) + "\n")
    finally:
        if close:
            out.close()


def read_estimate(path: str | Path, joint_names: Sequence[str], method: str | None = None) -> Estimate:
    """Read an estimate CSV written by ``armik-pin estimate``.

    Args:
        path: The CSV file.
        joint_names: The model's joint names; the file must have one column
            per joint (any order).
        method: Name to give the estimate (default: ``file:<name>``).

    Returns:
        The estimate (``std`` when the file has every ``std_`` column).

    Raises:
        RecordingError: Missing or unknown columns, non-numeric cells, a
            row of the wrong width (the message names file, row and column).
    """
    p = str(path)
    text = _read_csv_text(path)
    names, header_line, records = _csv_header(text, p, str([TIME_COLUMN, *joint_names, "status"]))
    std_names = ["std_" + j for j in joint_names]
    valid = [TIME_COLUMN, *joint_names, "status", *std_names]
    for name in names:
        if name not in valid:
            raise RecordingError(f"unknown column; valid columns are {valid}", path=p, row=header_line, column=name)
    for name in [TIME_COLUMN, *joint_names, "status"]:
        if name not in names:
            raise RecordingError(f"column missing; the file has {names}", path=p, row=header_line, column=name)
    if len(set(names)) != len(names):
        raise RecordingError(f"a column appears twice in {names}", path=p, row=header_line)
    with_std = all(s in names for s in std_names)
    numeric = [TIME_COLUMN, *joint_names] + (std_names if with_std else [])
    index = {n: k for k, n in enumerate(names)}
    values, status = [], []
    for line, row in records:
        if not row:
            continue
        if len(row) != len(names):
            raise RecordingError(f"row has {len(row)} cells, the header has {len(names)}", path=p, row=line)
        values.append([_parse_cell(row[index[n]], p, line, n) for n in numeric])
        status.append(row[index["status"]].strip())
    if not values:
        raise RecordingError("the file has a header but no samples", path=p, row=header_line + 1)
    data = np.array(values, dtype=float)
    from ..result import Estimate

    return Estimate(
        t=data[:, 0],
        q=data[:, 1:8],
        status=np.array(status),
        joint_names=tuple(joint_names),
        method=method if method is not None else f"file:{Path(path).name}",
        std=data[:, 8:15] if with_std else None,
    )


# ------------------------------------------------- estimates: NPZ, OpenSim, TRC
#: Keys of an estimate NPZ besides ``timing_<name>`` and ``extra_<name>``.
ESTIMATE_NPZ_KEYS = ("t", "q", "status", "joint_names", "method", "std", "elbow_height")


def write_estimate_npz(est, path: str | Path) -> None:
    """Write every array of an estimate as NPZ (uncompressed, no pickled objects).

    Keys: ``t`` [s] (N,), ``q`` [rad] (N, 7), ``status`` (N,) strings,
    ``joint_names`` (7,) strings, ``method`` (0-d string), ``std`` [rad]
    (N, 7) and ``elbow_height`` [m] (N,) when the estimate has them,
    ``timing_<name>`` [s] (0-d) per timing entry and ``extra_<name>`` per
    method-specific array (units as the method documents them).

    Args:
        est: The :class:`~armik_pin.estimate.Estimate`.
        path: Output file (``.npz``).

    Raises:
        InputError: An ``extra`` entry is not a numeric, boolean or string array.
        RecordingError: The file cannot be written.
    """
    arrays = {
        "t": np.asarray(est.t, dtype=float),
        "q": np.asarray(est.q, dtype=float),
        "status": np.asarray([str(s) for s in np.asarray(est.status).tolist()], dtype=str),
        "joint_names": np.asarray(list(est.joint_names), dtype=str),
        "method": np.asarray(str(est.method), dtype=str),
    }
    if est.std is not None:
        arrays["std"] = np.asarray(est.std, dtype=float)
    if est.elbow_height is not None:
        arrays["elbow_height"] = np.asarray(est.elbow_height, dtype=float)
    for k, v in est.timing.items():
        arrays[f"timing_{k}"] = np.asarray(float(v))
    for k, v in est.extra.items():
        a = np.asarray(v)
        if a.dtype == object:
            try:
                a = a.astype(str) if all(isinstance(x, str) for x in a.ravel()) else a.astype(float)
            except (TypeError, ValueError):
                raise InputError(f"Estimate.extra[{k!r}] is not a numeric, boolean or string array (dtype object)") from None
        arrays[f"extra_{k}"] = a
    try:
        with open(path, "wb") as f:
            np.savez(f, **arrays)
    except OSError as exc:
        raise RecordingError(f"cannot write the file: {exc}", path=str(path)) from None


def read_estimate_npz(path: str | Path) -> Estimate:
    """Read an estimate NPZ written by :func:`write_estimate_npz`.

    Raises:
        RecordingError: Not an NPZ file, or a required key missing or of the wrong shape.
    """
    from ..result import Estimate

    p = str(path)
    if not Path(path).is_file():
        raise RecordingError("file does not exist", path=p)
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise RecordingError(f"not an estimate NPZ file ({exc})", path=p) from None
    for k in ("t", "q", "status", "joint_names", "method"):
        if k not in arrays:
            raise RecordingError(f"key missing; an estimate NPZ has {list(ESTIMATE_NPZ_KEYS)}", path=p, column=k)
    n = arrays["t"].shape[0] if arrays["t"].ndim == 1 else -1
    if n < 1 or arrays["q"].shape != (n, len(arrays["joint_names"])) or arrays["status"].shape != (n,):
        raise RecordingError(
            f"shapes do not match: t {arrays['t'].shape}, q {arrays['q'].shape}, status {arrays['status'].shape}", path=p
        )
    return Estimate(
        t=arrays["t"].astype(float),
        q=arrays["q"].astype(float),
        status=arrays["status"].astype(str),
        joint_names=tuple(str(j) for j in arrays["joint_names"]),
        method=str(arrays["method"]),
        std=arrays.get("std"),
        elbow_height=arrays.get("elbow_height"),
        timing={k[len("timing_"):]: float(v) for k, v in arrays.items() if k.startswith("timing_")},
        extra={k[len("extra_"):]: v for k, v in arrays.items() if k.startswith("extra_")},
    )


def _storage_float(x: float) -> str:
    return "nan" if math.isnan(x) else repr(float(x))


def write_storage(
    path: str | Path, t, names: Sequence[str], values, name: str = "armik-pin", in_degrees: bool = True,
) -> None:  # fmt: skip
    """Write an OpenSim Storage file (``.sto`` / ``.mot``, version 1).

    Layout (OpenSim's Storage format): a first line with the name, then
    ``version=1``, ``nRows=<N>``, ``nColumns=<columns including time>``,
    ``inDegrees=yes|no``, ``endheader``; then one tab-separated line of
    column labels starting with ``time`` and ``N`` tab-separated rows.

    Args:
        path: Output file.
        t: Times [s], shape (N,).
        names: Column labels (no white space), one per column of ``values``.
        values: Values, shape (N, len(names)) (degrees for angles when ``in_degrees``).
        name: The first header line.
        in_degrees: The ``inDegrees`` flag.
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(values, dtype=float)
    if v.shape != (t.shape[0], len(names)):
        raise InputError(f"values must have shape ({t.shape[0]}, {len(names)}), got {v.shape}")
    for label in names:
        if not label or any(ch.isspace() for ch in label):
            raise InputError(f"column label {label!r} is empty or contains white space")
    lines = [name.replace("\n", " "), "version=1", f"nRows={t.shape[0]}", f"nColumns={len(names) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(["time", *names])]  # fmt: skip
    for ti, row in zip(t.tolist(), v.tolist()):
        lines.append("\t".join([repr(float(ti))] + [_storage_float(x) for x in row]))
    out, close = _open_out(path)
    try:
        out.write("\n".join(lines) + "\n")
    finally:
        if close:
            out.close()


def estimate_angle_table(
    est, arm=None, angles: str = "joints", coordinate_map=None, thorax=None, side: str | None = None
) -> tuple[list[str], np.ndarray]:
    """Columns of an estimate for OpenSim: names and values [deg].

    Args:
        est: The estimate.
        arm: The arm model (needed for ISB angles).
        angles: ``"joints"`` (the estimate's joint angles) or ``"isb"``
            (:func:`armik_pin.isb_angles` of them); ignored with a map.
        coordinate_map: A :class:`~armik_pin.coordinates.CoordinateMap`: its
            OpenSim coordinates from its angle set, instead.
        thorax: Thorax frame of the ISB angles (see :func:`armik_pin.isb_angles`).
        side: ``"right"``/``"left"`` for the ISB angles (``None``: inferred).

    Returns:
        ``(names, values)``: column names and values [deg], shape (N, columns).
    """
    from ..coordinates import ANGLE_SETS

    which = coordinate_map.angles if coordinate_map is not None else angles
    if which not in ANGLE_SETS:
        raise InputError(f"angles {which!r} is not one of {list(ANGLE_SETS)}")
    if which == "isb":
        if arm is None:
            raise InputError("ISB angles need the arm model (arm=...)")
        from ..isb import ISB_NAMES, isb_angles

        names, rad = list(ISB_NAMES), isb_angles(arm, est.q, thorax=thorax, side=side).angles
    else:
        names, rad = list(est.joint_names), np.asarray(est.q, dtype=float)
    if coordinate_map is None:
        return names, np.degrees(rad)
    return coordinate_map.names, coordinate_map.apply(names, rad)


def write_estimate_storage(
    est, path: str | Path, arm=None, angles: str = "joints", coordinate_map=None, thorax=None, side: str | None = None
) -> None:
    """Write an estimate as an OpenSim Storage file (``.mot`` or ``.sto``), angles in degrees.

    Args:
        est: The estimate.
        path: Output file.
        arm: The arm model (for ISB angles).
        angles: ``"joints"`` or ``"isb"`` (see :func:`estimate_angle_table`).
        coordinate_map: Optional :class:`~armik_pin.coordinates.CoordinateMap`.
        thorax: Thorax frame of the ISB angles (see :func:`armik_pin.isb_angles`).
        side: ``"right"``/``"left"`` for the ISB angles (``None``: inferred).
    """
    names, values = estimate_angle_table(est, arm, angles, coordinate_map, thorax, side)
    label = f"armik-pin {est.method}" + (f" -> {coordinate_map.model}" if coordinate_map is not None and coordinate_map.model else "")
    write_storage(path, est.t, names, values, name=label, in_degrees=True)


def write_trc(path: str | Path, t, markers: dict, rate: float | None = None, units: str = "m") -> None:
    """Write marker trajectories as a TRC file (Motion Analysis / OpenSim, ``PathFileType 4``).

    Layout: ``PathFileType	4	(X/Y/Z)	<file>``; the line ``DataRate CameraRate
    NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame
    OrigNumFrames`` and its values; ``Frame#	Time	<marker>			...``;
    ``		X1	Y1	Z1	X2...``; a blank line; then one row per frame
    (frame number from 1, time [s], x y z per marker; a missing marker is
    left empty). Tab-separated.

    Args:
        path: Output file.
        t: Times [s], shape (N,).
        markers: Marker name → positions, each (N, 3) in ``units``.
        rate: Data rate [Hz] (default: from the median time step).
        units: ``"m"`` or ``"mm"``.
    """
    t = np.asarray(t, dtype=float)
    n = t.shape[0]
    if units not in ("m", "mm"):
        raise InputError(f"units must be 'm' or 'mm', got {units!r}")
    names = list(markers)
    pos = [np.asarray(markers[m], dtype=float) for m in names]
    for m, p in zip(names, pos):
        if p.shape != (n, 3):
            raise InputError(f"marker {m!r} must have shape ({n}, 3), got {p.shape}")
        if not m or any(ch.isspace() for ch in m):
            raise InputError(f"marker name {m!r} is empty or contains white space")
    if rate is None:
        rate = float(1.0 / np.median(np.diff(t))) if n > 1 else 100.0
    fname = Path(str(path)).name
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{fname}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate:.6f}\t{rate:.6f}\t{n}\t{len(names)}\t{units}\t{rate:.6f}\t1\t{n}",
        "\t".join(["Frame#", "Time"] + [f"{m}\t\t" for m in names]).rstrip("\t"),
        "\t".join(["", ""] + [f"{a}{k + 1}" for k in range(len(names)) for a in "XYZ"]),
        "",
    ]
    block = np.hstack(pos) if pos else np.zeros((n, 0))
    for i in range(n):
        cells = [str(i + 1), repr(float(t[i]))]
        for k in range(len(names)):
            xyz = block[i, 3 * k : 3 * k + 3]
            cells += ["", "", ""] if not np.all(np.isfinite(xyz)) else [repr(float(x)) for x in xyz]
        lines.append("\t".join(cells))
    out, close = _open_out(path)
    try:
        out.write("\n".join(lines) + "\n")
    finally:
        if close:
            out.close()


def write_estimate_trc(est, path: str | Path, arm, axes: str = "base", thorax=None, side: str | None = None) -> None:
    """Write the estimate's virtual anatomical markers (:func:`armik_pin.isb.virtual_markers`) as TRC [m].

    Args:
        est: The estimate.
        path: Output file.
        arm: The arm model.
        axes: ``"base"`` (the model's base frame) or ``"opensim"`` (the ISB
            thorax axes — x anterior, y up, z right — OpenSim's ground
            convention, from the base origin).
        thorax: Thorax frame (see :func:`armik_pin.isb_angles`).
        side: ``"right"``/``"left"`` (``None``: inferred).
    """
    from ..isb import virtual_markers

    write_trc(path, est.t, virtual_markers(arm, est.q, thorax=thorax, side=side, axes=axes), units="m")


def write_isb_csv(est, isb, path: str | Path) -> None:
    """Write ISB angles of an estimate as CSV: ``t``, the seven ISB angles [rad], ``gimbal_lock`` (0/1), ``status``.

    Args:
        est: The estimate (times and status).
        isb: Its :class:`~armik_pin.isb.IsbAngles`.
        path: Output file, or ``"-"`` for standard output.
    """
    out, close = _open_out(path)
    try:
        out.write(",".join([TIME_COLUMN, *isb.names, "gimbal_lock", "status"]) + "\n")
        status = [str(s) for s in np.asarray(est.status).tolist()]
        for i, (ti, row) in enumerate(zip(np.asarray(est.t, dtype=float).tolist(), np.asarray(isb.angles).tolist())):
            cells = [_format_float(ti)] + [_format_float(v) for v in row] + [str(int(bool(isb.gimbal_lock[i]))), status[i]]
            out.write(",".join(cells) + "\n")
    finally:
        if close:
            out.close()


#: Estimate output formats of ``armik-pin estimate -o`` by extension.
ESTIMATE_FORMATS = (".csv", ".mot", ".npz", ".sto", ".trc")


# ----------------------------------------------------------------- outputs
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
    import os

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
    import os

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
