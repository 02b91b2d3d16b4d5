"""Recording files by extension: :func:`read_recording`, :func:`write_recording`, :func:`validate_recording`.

The CSV and NPZ readers and writers are registered here in
:data:`armik_pin.io.recording.FORMATS`, the table that
:meth:`Recording.from_csv <armik_pin.io.recording.Recording.from_csv>` and
its siblings use (so that the data class does not import its readers:
io → recording, never back).
"""

from __future__ import annotations

from pathlib import Path

from ..exceptions import InputError, JointNotFound, RecordingError
from .columns import REFERENCE_PREFIX
from .csv import read_csv, write_csv
from .npz import read_npz, write_npz
from .recording import FORMATS, Recording, RecordingFormat

FORMATS[".csv"] = RecordingFormat(read=read_csv, write=write_csv)
FORMATS[".npz"] = RecordingFormat(read=read_npz, write=write_npz)


def _suffix(path: str | Path) -> str:
    """The lower-case extension of a recording file, checked against :data:`FORMATS`."""
    if not isinstance(path, (str, Path)):
        raise InputError(f"path must be a file name (str or Path), got {type(path).__name__} {path!r}")
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise RecordingError(
            f"unknown recording format {suffix or '(no extension)'!r}; valid extensions are {sorted(FORMATS)}",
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
    return FORMATS[_suffix(path)].read(path, device=device)


def write_recording(rec: Recording, path: str | Path) -> None:
    """Write a recording, CSV or NPZ by the file extension (``"-"``: CSV to stdout).

    Args:
        rec: The recording.
        path: A ``.csv`` or ``.npz`` file, or ``"-"``.
    """
    if str(path) == "-":
        write_csv(rec, path)
        return
    FORMATS[_suffix(path)].write(rec, path)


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
