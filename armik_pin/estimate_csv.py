"""Reading an estimate CSV back (the file :func:`armik_pin.io.write_estimate` writes).

Format: header ``t, <joint 1>, ..., <joint 7>, status[, std_<joint>...]``,
one row per sample; ``t`` [s], angles and standard deviations [rad]; an
empty or ``nan`` angle cell is a sample without an estimate.
"""

from __future__ import annotations

import csv
import io as _io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .estimate import Estimate
from .exceptions import RecordingError
from .io import TIME_COLUMN, _parse_cell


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
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise RecordingError("file does not exist", path=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingError(f"cannot read the file: {exc}", path=p) from None
    reader = csv.reader(_io.StringIO(text))
    try:
        names = [h.strip() for h in next(reader)]
    except StopIteration:
        raise RecordingError("the file is empty; expected a header row", path=p) from None
    header_line = reader.line_num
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
    for row in reader:
        line = reader.line_num
        if not row:
            continue
        if len(row) != len(names):
            raise RecordingError(f"row has {len(row)} cells, the header has {len(names)}", path=p, row=line)
        values.append([_parse_cell(row[index[n]], p, line, n) for n in numeric])
        status.append(row[index["status"]].strip())
    if not values:
        raise RecordingError("the file has a header but no samples", path=p, row=header_line + 1)
    data = np.array(values, dtype=float)
    return Estimate(
        t=data[:, 0],
        q=data[:, 1:8],
        status=np.array(status),
        joint_names=tuple(joint_names),
        method=method if method is not None else f"file:{Path(path).name}",
        std=data[:, 8:15] if with_std else None,
    )
