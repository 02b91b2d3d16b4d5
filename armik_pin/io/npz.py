"""Recording NPZ files: :func:`read_npz` and :func:`write_npz`.

An NPZ archive holds the CSV column names (:mod:`armik_pin.io.columns`)
as keys, each a 1-D float array of length N; it is read without pickle.
Errors name the file and the key (and the 1-based sample number).
"""

from __future__ import annotations

import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..exceptions import RecordingError
from .columns import (
    REFERENCE_PREFIX,
    TIME_COLUMN,
    check_columns,
    device_hand_columns,
    make_recording,
    recording_columns,
    validate_values,
    warn_missing,
)
from .recording import Recording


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
            _, devs = check_columns(keys, p, what="key", device=device)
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
        device_hand_columns(columns, device)
    missing = validate_values(columns, rows, p, "sample")
    refs = [k[len(REFERENCE_PREFIX) :] for k in keys if k.startswith(REFERENCE_PREFIX)]
    rec = make_recording(columns, refs, p, devs)
    warn_missing(missing, rows, p, "sample")
    return rec


def write_npz(rec: Recording, path: str | Path) -> None:
    """Write a recording as NPZ (uncompressed; keys are the CSV column names).

    Args:
        rec: The recording.
        path: Output file (``.npz``).
    """
    names, cols = recording_columns(rec)
    try:
        with open(path, "wb") as f:
            np.savez(f, **{n: np.asarray(c, dtype=float) for n, c in zip(names, cols)})
    except OSError as exc:
        raise RecordingError(f"cannot write the file: {exc}", path=str(path)) from None
