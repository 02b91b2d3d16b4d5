"""Reading optical motion-capture markers from C3D files (with ``ezc3d``).

:func:`read_c3d` returns a :class:`MarkerData`: every 3D point of the file
in metres (the file's ``POINT:UNITS`` — ``mm``, ``cm`` or ``m`` — is
applied), in the file's own (laboratory) axes, one row per video frame.
Occluded samples are NaN: a point whose residual is negative (the C3D
convention for "invalid") or whose coordinates are all exactly zero (what
some exporters write for a gap) is a gap. Gaps are never interpolated here;
:func:`fill_gaps` fills short ones on request and says which samples it
filled.

A corrupted C3D file must never crash or hang the caller: before ``ezc3d``
sees a file, :func:`check_c3d_structure` walks its header and parameter
section in Python (every group and parameter inside the section, offsets
moving forward, sizes that fit, the ``POINT`` parameters present, the data
section as long as the header declares), and ``ezc3d`` then parses it in a
child process with a time limit (:data:`PARSE_TIMEOUT`): a segmentation
fault, an abort or a hang of the parser becomes a :class:`RecordingError`
naming the file.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import struct
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ..exceptions import InputError, RecordingError

#: Metres per unit for the ``POINT:UNITS`` values understood.
UNIT_SCALE = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}

#: Byte 2 of every C3D file (the parameter-section key, ``0x50``).
_C3D_KEY = 0x50

#: Longest time [s] ``ezc3d`` may take to parse one file before it is stopped
#: (the three real trials of the test data take under 0.1 s).
PARSE_TIMEOUT = 60.0

#: Processor types of byte 4 of the parameter section: 84 Intel, 85 DEC, 86 MIPS.
_PROCESSORS = {84: "<", 85: "<", 86: ">"}

#: Parameter data types: 1-byte characters, bytes, 16-bit integers, 32-bit floats.
_PARAM_TYPES = {-1: 1, 1: 1, 2: 2, 4: 4}


@dataclass
class MarkerData:
    """3D marker trajectories of one C3D file.

    Attributes:
        labels: Point labels as stored in the file (prefix included).
        positions: Marker positions in the laboratory frame of the file [m],
            shape (N, M, 3), NaN where the marker was not seen.
        rate: Point sampling rate [Hz].
        t: Sample times [s] from the first frame of the file, shape (N,).
        units: The file's ``POINT:UNITS`` value.
        first_frame: Number of the first video frame in the file.
        source: The file the data came from.
    """

    labels: tuple[str, ...]
    positions: np.ndarray
    rate: float
    t: np.ndarray
    units: str
    first_frame: int = 0
    source: str | None = None

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    def index(self, label: str) -> int:
        """Column of a marker label.

        Raises:
            RecordingError: The label does not exist (the message lists the labels of the file).
        """
        try:
            return self.labels.index(label)
        except ValueError:
            raise RecordingError(
                f"marker {label!r} not in the file; its labels are {list(self.labels)}", path=self.source
            ) from None

    def marker(self, label: str) -> np.ndarray:
        """Trajectory of one marker in the laboratory frame [m], shape (N, 3), NaN in gaps."""
        return self.positions[:, self.index(label), :].copy()

    def missing(self, label: str) -> np.ndarray:
        """Samples where a marker is not seen, shape (N,) bool."""
        return ~np.all(np.isfinite(self.positions[:, self.index(label), :]), axis=1)


def _text(param: dict, default: str = "") -> str:
    value = param.get("value", [default]) if isinstance(param, dict) else [default]
    if isinstance(value, (list, tuple)):
        value = value[0] if len(value) else default
    return str(value).strip()


def _dec_float(raw: bytes) -> float:
    """A 32-bit DEC (VAX F) float stored as C3D processor type 85 writes it."""
    swapped = raw[2:4] + raw[0:2]
    value = struct.unpack("<f", swapped)[0] / 4.0
    return value


@dataclass(frozen=True)
class C3DLayout:
    """What the header and the parameter section of a C3D file declare.

    Attributes:
        parameter_block: First 512-byte block of the parameter section (1-based).
        parameter_blocks: Blocks in the parameter section.
        processor: Processor type (84 Intel, 85 DEC, 86 MIPS).
        points: 3D points per frame (header word 2).
        analogs: Analog values per frame (header word 3).
        frames: Frames the header declares, or ``None`` when its 16-bit
            frame count overflowed.
        data_block: First block of the data section (1-based).
        float_data: ``True`` when the data are 32-bit floats (negative scale).
        parameters: Every parameter as ``"GROUP:NAME"`` → (type, dimensions).
    """

    parameter_block: int
    parameter_blocks: int
    processor: int
    points: int
    analogs: int
    frames: int | None
    data_block: int
    float_data: bool
    parameters: dict[str, tuple[int, tuple[int, ...]]]


def _corrupted(src: str, message: str, offset: int | None = None) -> RecordingError:
    """The error of a corrupted C3D file, naming the byte offset at fault."""
    where = f" (byte {offset})" if offset is not None else ""
    return RecordingError(f"corrupted C3D file: {message}{where}", path=src)


def check_c3d_structure(path: str | Path, data: bytes | None = None) -> C3DLayout:
    """Validate the header and the parameter section of a C3D file (no ``ezc3d``).

    Args:
        path: The C3D file (named in messages).
        data: Its content, if already read.

    Returns:
        The layout the file declares.

    Raises:
        RecordingError: The header or a parameter is inconsistent (the
            message names the file, the byte offset and what is wrong).
    """
    src = str(path)
    if data is None:
        data = Path(path).read_bytes()
    size = len(data)
    pblock, start, end, nblocks, processor = _parameter_section(data, src)
    order = _PROCESSORS[processor]
    u16 = struct.Struct(order + "H")
    header = data[:512]
    points = u16.unpack_from(header, 2)[0]
    analogs = u16.unpack_from(header, 4)[0]
    first, last = u16.unpack_from(header, 6)[0], u16.unpack_from(header, 8)[0]
    raw_scale = header[12:16]
    scale = _dec_float(raw_scale) if processor == 85 else struct.unpack(order + "f", raw_scale)[0]
    data_block = u16.unpack_from(header, 16)[0]
    if data_block < pblock + nblocks:
        raise _corrupted(
            src,
            f"the data section starts in block {data_block}, inside the header or the parameter section "
            f"(blocks 1 to {pblock + nblocks - 1})",
            16,
        )
    groups, params = _parameter_entries(data, start, end, struct.Struct(order + "h"), src)
    named, values_at = _named_parameters(groups, params, src)
    _check_point_parameters(data, named, values_at, u16, points, src)
    frames = None if last >= 65535 or last < first else last - first + 1
    word = 4 if scale < 0 else 2
    frame_bytes = (4 * points + analogs) * word
    if frames is not None:
        need = 512 * (data_block - 1) + frames * frame_bytes
        if need > size:
            have = max(0, (size - 512 * (data_block - 1)) // frame_bytes) if frame_bytes else 0
            raise RecordingError(
                f"the file is truncated: its header declares {frames} frames ({need} bytes), it holds {have} "
                f"({size} bytes)",
                path=src,
            )
    return C3DLayout(
        parameter_block=pblock,
        parameter_blocks=nblocks,
        processor=processor,
        points=points,
        analogs=analogs,
        frames=frames,
        data_block=data_block,
        float_data=scale < 0,
        parameters=named,
    )


def _parameter_section(data: bytes, src: str) -> tuple[int, int, int, int, int]:
    """Where the parameter section lies: (first block, start and end byte, blocks, processor type)."""
    size = len(data)
    if size < 512 or data[1] != _C3D_KEY:
        raise RecordingError(
            "not a C3D file (a C3D file starts with a 512-byte header whose second byte is 0x50)", path=src
        )
    pblock = data[0]
    if pblock < 2:
        raise _corrupted(src, f"the header says the parameter section starts in block {pblock}; it must be 2 or later", 0)
    start = 512 * (pblock - 1)
    if start + 4 > size:
        raise _corrupted(src, f"the parameter section (block {pblock}) lies beyond the end of the file ({size} bytes)", 0)
    nblocks, processor = data[start + 2], data[start + 3]
    if processor not in _PROCESSORS:
        raise _corrupted(src, f"processor type {processor} is not 84 (Intel), 85 (DEC) or 86 (MIPS)", start + 3)
    if nblocks < 1:
        raise _corrupted(src, "the parameter section has 0 blocks", start + 2)
    end = start + 512 * nblocks
    if end > size:
        raise _corrupted(
            src, f"the parameter section declares {nblocks} blocks and ends past the end of the file ({size} bytes)",
            start + 2)  # fmt: skip
    return pblock, start, end, nblocks, processor


def _parameter_entries(data: bytes, start: int, end: int, i16: struct.Struct, src: str):
    """Walk the group and parameter entries of the section ``start:end``.

    Returns:
        (group id → name, (group id, name) → (type, dimensions, byte offset of the values)).
    """
    groups: dict[int, str] = {}
    params: dict[tuple[int, str], tuple[int, tuple[int, ...], int]] = {}
    pos = start + 4
    while True:
        if pos + 2 > end:
            raise _corrupted(src, "the parameter section ends inside a group or parameter entry", pos)
        nchar = struct.unpack_from("b", data, pos)[0]
        gid = struct.unpack_from("b", data, pos + 1)[0]
        if nchar == 0:
            break
        name_end = pos + 2 + abs(nchar)
        if name_end + 2 > end:
            raise _corrupted(src, "a group or parameter name runs past the end of the parameter section", pos)
        name_raw = data[pos + 2 : name_end]
        if gid == 0 or not all(32 < c < 127 for c in name_raw):
            raise _corrupted(src, f"entry {name_raw!r} is not a valid group or parameter (name or id {gid})", pos)
        name = name_raw.decode("ascii").upper()
        offset = i16.unpack_from(data, name_end)[0]
        body = name_end + 2
        if gid < 0:
            if -gid in groups:
                raise _corrupted(src, f"group id {-gid} is used by {groups[-gid]!r} and {name!r}", pos)
            groups[-gid] = name
            if body + 1 > end:
                raise _corrupted(src, f"group {name!r} runs past the end of the parameter section", pos)
            entry_end = body + 1 + data[body]
        else:
            entry_end, params[(gid, name)] = _parameter_entry(data, pos, body, end, name, src)
        if entry_end > end:
            raise _corrupted(src, f"{name!r} runs past the end of the parameter section", pos)
        if offset == 0:
            break
        nxt = name_end + offset
        if offset < 0 or nxt < entry_end:
            raise _corrupted(
                src, f"{name!r} points to the next entry at byte {nxt}, inside or before itself (offset {offset})",
                name_end)  # fmt: skip
        if nxt > end:
            raise _corrupted(
                src, f"{name!r} points to the next entry at byte {nxt}, past the parameter section (ends at {end})",
                name_end)  # fmt: skip
        pos = nxt
    return groups, params


def _parameter_entry(data: bytes, pos: int, body: int, end: int, name: str, src: str):
    """One parameter entry (its body at byte ``body``): (end of the entry, (type, dimensions, values offset))."""
    if body + 2 > end:
        raise _corrupted(src, f"parameter {name!r} runs past the end of the parameter section", pos)
    kind = struct.unpack_from("b", data, body)[0]
    ndims = data[body + 1]
    if kind not in _PARAM_TYPES:
        raise _corrupted(src, f"parameter {name!r} has data type {kind}; valid types are -1, 1, 2 and 4", body)
    if ndims > 7:
        raise _corrupted(src, f"parameter {name!r} has {ndims} dimensions; at most 7 are allowed", body + 1)
    dims = tuple(data[body + 2 : body + 2 + ndims])
    count = 1
    for d in dims:
        count *= d
    values = body + 2 + ndims
    desc = values + _PARAM_TYPES[kind] * count
    if desc + 1 > end:
        raise _corrupted(
            src, f"parameter {name!r} (dimensions {list(dims)}) runs past the end of the parameter section", pos)
    return desc + 1 + data[desc], (kind, dims, values)


def _named_parameters(groups: dict, params: dict, src: str):
    """``"GROUP:NAME"`` → (type, dimensions), and → byte offset of the values; a parameter without its group raises."""
    named: dict[str, tuple[int, tuple[int, ...]]] = {}
    values_at: dict[str, int] = {}
    for (gid, name), (kind, dims, at) in params.items():
        if gid not in groups:
            raise _corrupted(src, f"parameter {name!r} belongs to group id {gid}, which does not exist")
        named[f"{groups[gid]}:{name}"] = (kind, dims)
        values_at[f"{groups[gid]}:{name}"] = at
    if "POINT" not in groups.values():
        raise _corrupted(src, "there is no POINT group")
    return named, values_at


def _check_point_parameters(data: bytes, named: dict, values_at: dict, u16: struct.Struct, points: int, src: str) -> None:
    """POINT:USED, POINT:RATE and (with points) POINT:LABELS exist; POINT:USED matches the header."""
    for key in ("POINT:USED", "POINT:RATE"):
        if key not in named:
            raise _corrupted(src, f"parameter {key} is missing")
    kind, dims = named["POINT:USED"]
    if kind != 2 or (dims and dims != (1,)):
        raise _corrupted(src, "POINT:USED must be one 16-bit integer")
    used = u16.unpack_from(data, values_at["POINT:USED"])[0]
    if used != points:
        raise _corrupted(src, f"POINT:USED is {used} but the header says {points} points per frame", 2)
    if points > 0 and "POINT:LABELS" not in named:
        raise _corrupted(src, "parameter POINT:LABELS is missing")


def _ezc3d_extract(src: str) -> dict:
    """Parse with ezc3d and keep what :func:`read_c3d` uses (plain values and arrays)."""
    import ezc3d

    c3d = ezc3d.c3d(src)
    params = c3d["parameters"]
    point = params.get("POINT", {})
    labels = [str(x) for x in point.get("LABELS", {}).get("value", [])]
    k = 2
    while f"LABELS{k}" in point:
        labels.extend(str(x) for x in point[f"LABELS{k}"]["value"])
        k += 1
    out = {
        "labels": np.array(labels, dtype=str),
        "label_count": np.array(len(point.get("LABELS", {}).get("value", []))),
        "units": np.array(_text(point.get("UNITS", {}), "")),
        "rate": np.array(float(c3d["header"]["points"]["frame_rate"])),
        "first_frame": np.array(int(c3d["header"]["points"].get("first_frame", 0))),
        "points": np.asarray(c3d["data"]["points"], dtype=float),
    }
    residuals = c3d["data"].get("meta_points", {}).get("residuals")
    if residuals is not None:
        out["residuals"] = np.asarray(residuals, dtype=float)
    return out


def run_guarded(fn, args: tuple, timeout: float, what: str, path: str) -> dict:
    """Run ``fn(*args)`` (returning a dict of arrays) in a forked child with a time limit.

    A crash (signal), a Python error or running past ``timeout`` in the child
    raises :class:`RecordingError` naming ``path``; the parent never runs
    the parser itself. Without ``os.fork`` (Windows) ``fn`` runs in-process.

    Args:
        fn: The function; its result must be a dict of numpy arrays.
        args: Its arguments.
        timeout: Longest run time [s].
        what: What the child does, for messages (e.g. ``"ezc3d"``).
        path: The file at fault, for messages.

    Returns:
        ``fn``'s result.

    Raises:
        RecordingError: The child crashed, failed or timed out.
    """
    if not hasattr(os, "fork"):  # pragma: no cover - Windows
        try:
            return fn(*args)
        except (RuntimeError, ValueError, OSError, IndexError) as exc:
            raise RecordingError(f"{what} cannot parse the file: {exc}", path=path) from None
    tmp = tempfile.mkdtemp(prefix="armik_c3d_")
    result = os.path.join(tmp, "result.npz")
    error = os.path.join(tmp, "error.txt")
    log = os.path.join(tmp, "stderr.txt")
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - child (coverage does not follow forks)
        _run_child(fn, args, result, error, log)
    try:
        status = _wait_child(pid, timeout, what, path)
        _check_child_status(status, what, path, error, log)
        with np.load(result, allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    finally:
        for name in (result, error, log):
            try:
                os.remove(name)
            except OSError:
                pass
        try:
            os.rmdir(tmp)
        except OSError:
            pass


def _run_child(fn, args: tuple, result: str, error: str, log: str) -> None:  # pragma: no cover - forked child
    """In the forked child: run ``fn(*args)``, save its arrays to ``result`` or the error to ``error``, exit.

    Standard output and error go to ``log``; the exit code is 0 on success.
    """
    code = 1
    try:
        faulthandler.disable()  # a crash is reported by the parent, not dumped on the terminal
        fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.dup2(fd, 2)
        os.dup2(fd, 1)
        try:
            out = fn(*args)
            with open(result, "wb") as fh:
                np.savez(fh, **out)
            code = 0
        except BaseException as exc:  # noqa: BLE001 - reported to the parent
            with open(error, "w", encoding="utf-8") as fh:
                fh.write(f"{type(exc).__name__}: {exc}")
    finally:
        os._exit(code)


def _wait_child(pid: int, timeout: float, what: str, path: str) -> int:
    """Wait for the child ``pid`` (its wait status); past ``timeout`` [s] it is killed and RecordingError raised."""
    deadline = time.monotonic() + timeout
    delay = 0.001
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return status
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            raise RecordingError(
                f"{what} did not finish parsing the file within {timeout:g} s (stopped); the file is "
                "probably corrupted",
                path=path,
            )
        time.sleep(delay)
        delay = min(0.05, delay * 2)


def _check_child_status(status: int, what: str, path: str, error: str, log: str) -> None:
    """A child killed by a signal or exiting non-zero raises RecordingError with its message (or last log line)."""
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        try:
            name = signal.Signals(sig).name
        except ValueError:
            name = str(sig)
        raise RecordingError(f"{what} crashed ({name}) while parsing the file; the file is corrupted", path=path)
    if os.WEXITSTATUS(status) != 0:
        message = ""
        if os.path.exists(error):
            with open(error, encoding="utf-8", errors="replace") as fh:
                message = fh.read().strip()
        if not message and os.path.exists(log):
            with open(log, encoding="utf-8", errors="replace") as fh:
                lines = [ln.strip() for ln in fh.read().splitlines() if ln.strip()]
            message = lines[-1] if lines else ""
        message = " ".join(message.split())
        raise RecordingError(f"{what} cannot parse the file: {message or 'it failed without a message'}", path=path)


def read_c3d(path: str | Path, timeout: float = PARSE_TIMEOUT) -> MarkerData:
    """Read every 3D point of a C3D file.

    Args:
        path: The C3D file.

    Returns:
        The markers in metres, laboratory axes of the file, NaN in gaps.

    Raises:
        RecordingError: The file does not exist, is not a C3D file, cannot be
            parsed, is truncated, has no 3D points, or has units other than
            mm, cm or m.
    """
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise RecordingError("file does not exist", path=src)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise RecordingError(f"cannot read the file: {exc}", path=src) from None
    layout = check_c3d_structure(src, raw)
    del raw
    got = run_guarded(_ezc3d_extract, (src,), timeout, "ezc3d", src)
    labels = tuple(str(x) for x in got["labels"].tolist())
    data = got["points"]
    if data.ndim != 3 or data.shape[0] < 3 or data.shape[1] == 0 or data.shape[2] == 0 or not labels:
        raise RecordingError("the C3D file has no 3D points (POINT:USED is 0 or no frames)", path=src)
    if len(labels) < data.shape[1]:
        raise RecordingError(
            f"the C3D file has {data.shape[1]} points but only {len(labels)} labels", path=src
        )
    labels = labels[: data.shape[1]]
    units = str(got["units"])
    if units not in UNIT_SCALE:
        raise RecordingError(
            f"POINT:UNITS is {units!r}; expected one of {sorted(UNIT_SCALE)}", path=src, column="POINT:UNITS"
        )
    rate = float(got["rate"])
    if not (np.isfinite(rate) and rate > 0):
        raise RecordingError(f"point rate {rate!r} Hz is not positive", path=src, column="POINT:RATE")
    declared = layout.frames
    if declared is not None and data.shape[2] < declared:
        raise RecordingError(
            f"the file is truncated: its header declares {declared} frames, it holds {data.shape[2]}", path=src
        )
    if not np.all(np.isfinite(data[:3]) | np.isnan(data[:3])):
        raise RecordingError("the C3D file holds infinite point coordinates", path=src)
    xyz = data[:3].transpose(2, 1, 0) * UNIT_SCALE[units]  # (N, M, 3)
    gap = ~np.all(np.isfinite(xyz), axis=2) | np.all(xyz == 0.0, axis=2)
    residuals = got.get("residuals")
    if residuals is not None:
        res = np.asarray(residuals, dtype=float)
        if res.ndim == 3 and res.shape[1:] == data.shape[1:]:
            gap |= (res[0] < 0).T
    xyz[gap] = np.nan
    n = xyz.shape[0]
    first = int(got["first_frame"])
    return MarkerData(
        labels=labels,
        positions=xyz,
        rate=rate,
        t=np.arange(n) / rate,
        units=units,
        first_frame=first,
        source=src,
    )


def gap_runs(missing: npt.ArrayLike) -> list[tuple[int, int]]:
    """Runs of consecutive missing samples as (start, stop) index pairs (stop exclusive)."""
    m = np.asarray(missing, dtype=bool).reshape(-1)
    if m.size == 0:
        return []
    edges = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), stops.tolist()))


def fill_gaps(
    t: npt.ArrayLike, x: npt.ArrayLike, max_gap: int, name: str = "marker"
) -> tuple[np.ndarray, np.ndarray]:
    """Fill interior gaps of at most ``max_gap`` samples with a cubic spline.

    The spline (``scipy.interpolate.CubicSpline``, not-a-knot) runs through
    every valid sample of the trajectory. Gaps longer than ``max_gap``, and
    gaps touching the first or last sample (which a spline would
    extrapolate), stay NaN.

    Args:
        t: Sample times [s], shape (N,).
        x: Trajectory, shape (N, 3) (any unit), NaN in gaps.
        max_gap: Longest gap to fill [samples]; 0 fills nothing.
        name: Name for error messages.

    Returns:
        (filled trajectory, mask of the samples that were filled, shape (N,)).
    """
    from scipy.interpolate import CubicSpline

    t = np.asarray(t, dtype=float).reshape(-1)
    x = np.array(x, dtype=float)
    if x.ndim != 2 or x.shape[0] != t.shape[0]:
        raise InputError(f"{name}: trajectory must have shape ({t.shape[0]}, k), got {x.shape}")
    if int(max_gap) != max_gap or max_gap < 0:
        raise InputError(f"max_gap must be a non-negative number of samples, got {max_gap!r}")
    filled = np.zeros(t.shape[0], dtype=bool)
    missing = ~np.all(np.isfinite(x), axis=1)
    if max_gap == 0 or not missing.any():
        return x, filled
    valid = ~missing
    if valid.sum() < 4:
        return x, filled
    spline = CubicSpline(t[valid], x[valid], axis=0)
    n = t.shape[0]
    for start, stop in gap_runs(missing):
        if stop - start > max_gap or start == 0 or stop == n:
            continue
        x[start:stop] = spline(t[start:stop])
        filled[start:stop] = True
    return x, filled
