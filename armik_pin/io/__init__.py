"""Data in and out: recordings (CSV, NPZ) and estimates (CSV, NPZ, OpenSim, TRC).

Modules (io → recording, never back):

- :mod:`.recording`: the :class:`Recording` data class and the quaternion ↔ rotation conversions.
- :mod:`.columns`: the column names of a recording file and the checks the CSV and NPZ readers share.
- :mod:`.csv`: recording CSV files (:func:`read_csv`, :func:`write_csv`) and the CSV parsing.
- :mod:`.npz`: recording NPZ files (:func:`read_npz`, :func:`write_npz`).
- :mod:`.formats`: a recording file by its extension (:func:`read_recording`, :func:`write_recording`).
- :mod:`.estimates`: estimates as CSV and NPZ, both ways; ISB angles as CSV.
- :mod:`.opensim`: OpenSim Storage (``.sto``/``.mot``) and TRC marker files, written.
- :mod:`.anatomical`: an estimate's joint/ISB angles and virtual markers for OpenSim (needs the
  arm model, so not re-exported here: import from :mod:`armik_pin.io.anatomical`).
- :mod:`.outputs`: output files checked before any work, opened (``"-"``: stdout), float format.
- :mod:`.textfile`: reading text inputs (URDF, TOML) with clear errors.

The formats are described in the README and the module docstrings; every
reader raises :class:`~armik_pin.exceptions.RecordingError` naming the file,
row and column at fault.
"""

from __future__ import annotations

from .columns import (
    ACC_A_COLUMNS,
    ACC_B_COLUMNS,
    DEVICE_PREFIX,
    HAND_COLUMNS,
    HAND_POSITION_COLUMNS,
    HAND_QUATERNION_COLUMNS,
    MEASUREMENT_COLUMNS,
    REFERENCE_PREFIX,
    REQUIRED_COLUMNS,
    TIME_COLUMN,
)
from .csv import MAX_CELL_CHARS, read_csv, write_csv
from .estimates import (
    ESTIMATE_FORMATS,
    ESTIMATE_NPZ_KEYS,
    read_estimate,
    read_estimate_npz,
    write_estimate,
    write_estimate_npz,
    write_isb_csv,
)
from .formats import read_recording, validate_recording, write_recording
from .npz import read_npz, write_npz
from .opensim import write_storage, write_trc
from .outputs import check_output_file, make_output_folder, write_text_file
from .recording import QUATERNION_TOLERANCE, Recording

__all__ = [
    "ACC_A_COLUMNS",
    "ACC_B_COLUMNS",
    "DEVICE_PREFIX",
    "ESTIMATE_FORMATS",
    "ESTIMATE_NPZ_KEYS",
    "HAND_COLUMNS",
    "HAND_POSITION_COLUMNS",
    "HAND_QUATERNION_COLUMNS",
    "MAX_CELL_CHARS",
    "MEASUREMENT_COLUMNS",
    "QUATERNION_TOLERANCE",
    "REFERENCE_PREFIX",
    "REQUIRED_COLUMNS",
    "TIME_COLUMN",
    "Recording",
    "check_output_file",
    "make_output_folder",
    "read_csv",
    "read_estimate",
    "read_estimate_npz",
    "read_npz",
    "read_recording",
    "validate_recording",
    "write_csv",
    "write_estimate",
    "write_estimate_npz",
    "write_isb_csv",
    "write_npz",
    "write_recording",
    "write_storage",
    "write_text_file",
    "write_trc",
]
