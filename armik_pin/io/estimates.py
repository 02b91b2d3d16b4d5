"""Estimates in files: CSV both ways, NPZ both ways, ISB angles as CSV.

Estimate CSV: ``t`` [s], one column per joint [rad], ``status``, and
optionally ``std_<joint>`` [rad]; floats written with ``repr`` (bit-exact).
Estimate NPZ: every array of the :class:`~armik_pin.result.Estimate`
(:data:`ESTIMATE_NPZ_KEYS`, ``timing_<name>``, ``extra_<name>``). The
OpenSim and marker outputs are in :mod:`armik_pin.io.opensim` and
:mod:`armik_pin.io.anatomical`.
"""

from __future__ import annotations

import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..exceptions import InputError, RecordingError
from ..result import Estimate
from .columns import TIME_COLUMN
from .csv import csv_header, parse_cell, read_csv_text
from .outputs import format_float, open_output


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
    with open_output(path) as out:
        header = names + ["status"] + (std_names if with_std else [])
        out.write(",".join(header) + "\n")
        q_rows = np.column_stack(cols).tolist()
        std_rows = std.tolist() if with_std else None
        status = [str(s) for s in np.asarray(est.status).tolist()]
        for i, row in enumerate(q_rows):
            cells = [format_float(v) for v in row] + [status[i]]
            if std_rows is not None:
                cells += [format_float(v) for v in std_rows[i]]
            out.write(",".join(cells) + "\n")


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
    text = read_csv_text(path)
    names, header_line, records = csv_header(text, p, str([TIME_COLUMN, *joint_names, "status"]))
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
        values.append([parse_cell(row[index[n]], p, line, n) for n in numeric])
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


def write_isb_csv(est, isb, path: str | Path) -> None:
    """Write ISB angles of an estimate as CSV: ``t``, the seven ISB angles [rad], ``gimbal_lock`` (0/1), ``status``.

    Args:
        est: The estimate (times and status).
        isb: Its :class:`~armik_pin.isb.IsbAngles`.
        path: Output file, or ``"-"`` for standard output.
    """
    with open_output(path) as out:
        out.write(",".join([TIME_COLUMN, *isb.names, "gimbal_lock", "status"]) + "\n")
        status = [str(s) for s in np.asarray(est.status).tolist()]
        for i, (ti, row) in enumerate(zip(np.asarray(est.t, dtype=float).tolist(), np.asarray(isb.angles).tolist())):
            cells = [format_float(ti)] + [format_float(v) for v in row] + [str(int(bool(isb.gimbal_lock[i]))), status[i]]
            out.write(",".join(cells) + "\n")


#: Estimate output formats of ``armik-pin estimate -o`` by extension.
ESTIMATE_FORMATS = (".csv", ".mot", ".npz", ".sto", ".trc")
