"""The columns of a recording file and the checks the CSV and NPZ readers share.

A recording file (CSV or NPZ) holds one column per name, SI units::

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
An empty cell or ``nan`` in a measurement column is a missing sample: kept
as NaN, flagged in :attr:`Recording.missing` and reported with a
:class:`MissingSamplesWarning`.

This module names the columns (:data:`REQUIRED_COLUMNS` and the prefixes),
checks a header or the keys of an archive (:func:`check_columns`), checks
the values (:func:`validate_values`), warns of missing samples
(:func:`warn_missing`) and turns columns into a :class:`Recording`
(:func:`make_recording`) and back (:func:`recording_columns`).
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np

from ..exceptions import MissingSamplesWarning, RecordingError
from .recording import QUATERNION_TOLERANCE, Recording, quaternion_from_rotation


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


def valid_columns_text() -> str:
    """The valid recording columns, for messages: ``"[t, hand_x, ..., ref_<joint name>...]"``."""
    return "[" + ", ".join(REQUIRED_COLUMNS) + ", ref_<joint name>...]"


def check_columns(names: list[str], path: str, what: str = "column", device=None) -> tuple[list[str], list[str]]:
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
            f"unknown {what} {name!r}; valid {what}s are {valid_columns_text()} (or dev_<device joint> "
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
            f"missing {what}s {missing}; a recording needs {valid_columns_text()}",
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


def device_hand_columns(columns: dict[str, np.ndarray], device) -> None:
    """Add the ``hand_*`` columns computed from the ``dev_*`` ones (in place)."""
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


def validate_values(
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


def warn_missing(missing: np.ndarray, rows: np.ndarray, path: str, sample_word: str) -> None:
    """Warn (:class:`MissingSamplesWarning`, pointed at the caller outside armik_pin) of the missing samples, listing the first rows.

    Args:
        missing: Missing-sample mask, shape (N,).
        rows: Row label of each sample (CSV line numbers or sample numbers).
        path: File name for the message.
        sample_word: ``"row"`` or ``"sample"``.
    """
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


def make_recording(columns: dict[str, np.ndarray], refs: list[str], path: str, devs: list[str] = ()) -> Recording:
    """The :class:`Recording` of checked columns (name -> values, shape (N,)), its ``ref_``/``dev_`` joints and file name."""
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


def recording_columns(rec: Recording) -> tuple[list[str], list[np.ndarray]]:
    """The file columns of a recording, in file order: ``(names, values)``, each value shape (N,) (the inverse of :func:`make_recording`)."""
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
