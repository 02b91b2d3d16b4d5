"""Coordinate maps: our angles → an OpenSim model's coordinates (TOML), :func:`load_coordinate_map`.

A map file (format in the README; shipped: :data:`SHIPPED_COORDINATE_MAPS`)::

    model = "MoBL-ARMS (MOBL_ARMS_41.osim)"   # free text, written to the file header
    angles = "isb"                            # "isb" (armik_pin.ISB_NAMES) or "joints" (the arm's joint names)

    [[coordinate]]
    opensim = "pro_sup"        # the OpenSim coordinate's name (one column of the .mot/.sto)
    source = "pronation"       # one of our angles (of the set named by `angles`)
    sign = 1.0                 # optional, +1 or -1 (default +1)
    offset_deg = -90.0         # optional, [deg] (default 0)

Each coordinate's value [deg] is ``sign * degrees(source) + offset_deg``;
the columns keep the order of the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .exceptions import SetupError
from .isb import ISB_NAMES

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: Angle sets a map can take its sources from.
ANGLE_SETS = ("isb", "joints")

#: Coordinate maps shipped in ``armik_pin/data`` (pass the name instead of a path).
SHIPPED_COORDINATE_MAPS = ("mobl_arms",)

_TOP_KEYS = ("angles", "coordinate", "model")
_COORDINATE_KEYS = ("offset_deg", "opensim", "sign", "source")


@dataclass(frozen=True)
class Coordinate:
    """One OpenSim coordinate of a map.

    Attributes:
        opensim: Coordinate name in the OpenSim model.
        source: Our angle it comes from.
        sign: +1 or -1.
        offset_deg: Offset added after the sign [deg].
    """

    opensim: str
    source: str
    sign: float = 1.0
    offset_deg: float = 0.0


@dataclass(frozen=True)
class CoordinateMap:
    """Our angles → OpenSim coordinates.

    Attributes:
        angles: ``"isb"`` or ``"joints"``: the set the sources name.
        coordinates: The coordinates, in column order.
        model: Description of the OpenSim model (free text).
        path: The file it was read from, if any.
    """

    angles: str
    coordinates: tuple[Coordinate, ...]
    model: str = ""
    path: str | None = None

    @property
    def names(self) -> list[str]:
        """OpenSim coordinate names, in column order."""
        return [c.opensim for c in self.coordinates]

    def check_sources(self, valid: list[str] | tuple[str, ...]) -> None:
        """Raise :class:`SetupError` if a source is not among ``valid`` (the message lists them)."""
        for k, c in enumerate(self.coordinates):
            if c.source not in valid:
                raise SetupError(
                    f"source {c.source!r} of coordinate {c.opensim!r} is not one of the {self.angles!r} angles "
                    f"{list(valid)}",
                    path=self.path,
                    key=f"coordinate[{k}].source",
                )

    def apply(self, names: list[str] | tuple[str, ...], angles: npt.ArrayLike) -> np.ndarray:
        """OpenSim coordinate values [deg] from our angles.

        Args:
            names: Names of the columns of ``angles``.
            angles: Our angles [rad], shape (N, len(names)).

        Returns:
            Values [deg], shape (N, number of coordinates), in column order.
        """
        self.check_sources(names)
        a = np.asarray(angles, dtype=float)
        index = {n: i for i, n in enumerate(names)}
        return np.column_stack([c.sign * np.degrees(a[:, index[c.source]]) + c.offset_deg for c in self.coordinates])


def shipped_coordinate_map(name: str) -> Path:
    """Path of a shipped coordinate map (:data:`SHIPPED_COORDINATE_MAPS`)."""
    if name not in SHIPPED_COORDINATE_MAPS:
        raise SetupError(f"no shipped coordinate map {name!r}; shipped: {list(SHIPPED_COORDINATE_MAPS)}")
    return Path(__file__).resolve().parent / "data" / f"{name}.toml"


def load_coordinate_map(path: str | Path) -> CoordinateMap:
    """Read a coordinate map TOML (format in the module doc and the README).

    Args:
        path: The file, or the name of a shipped map (e.g. ``"mobl_arms"``).

    Returns:
        The map.

    Raises:
        SetupError: Missing file, invalid TOML, an unknown or missing key, a
            wrong value or a coordinate named twice (the message names the key).
    """
    if str(path) in SHIPPED_COORDINATE_MAPS:
        path = shipped_coordinate_map(str(path))
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise SetupError(f"coordinate map file does not exist (shipped maps: {list(SHIPPED_COORDINATE_MAPS)})", path=src)
    try:
        doc = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SetupError(f"not valid TOML: {exc}", path=src) from None
    for k in doc:
        if k not in _TOP_KEYS:
            raise SetupError(f"unknown key; valid keys are {list(_TOP_KEYS)}", path=src, key=k)
    angles = doc.get("angles")
    if angles not in ANGLE_SETS:
        raise SetupError(f"angles must be one of {list(ANGLE_SETS)}, got {angles!r}", path=src, key="angles")
    model = doc.get("model", "")
    if not isinstance(model, str):
        raise SetupError(f"model must be a string, got {model!r}", path=src, key="model")
    entries = doc.get("coordinate")
    if not isinstance(entries, list) or not entries:
        raise SetupError("needs at least one [[coordinate]] table", path=src, key="coordinate")
    coords, seen = [], set()
    for k, e in enumerate(entries):
        where = f"coordinate[{k}]"
        if not isinstance(e, dict):
            raise SetupError("must be a table", path=src, key=where)
        for key in e:
            if key not in _COORDINATE_KEYS:
                raise SetupError(f"unknown key; valid keys are {list(_COORDINATE_KEYS)}", path=src, key=f"{where}.{key}")
        for key in ("opensim", "source"):
            if not isinstance(e.get(key), str) or not e[key].strip():
                raise SetupError("missing or not a non-empty string", path=src, key=f"{where}.{key}")
        name = e["opensim"]
        if any(ch.isspace() for ch in name):
            raise SetupError(f"OpenSim coordinate name {name!r} contains white space", path=src, key=f"{where}.opensim")
        if name in seen:
            raise SetupError(f"coordinate {name!r} is named twice", path=src, key=f"{where}.opensim")
        seen.add(name)
        sign = e.get("sign", 1.0)
        if isinstance(sign, bool) or sign not in (1, -1):
            raise SetupError(f"sign must be 1 or -1, got {sign!r}", path=src, key=f"{where}.sign")
        offset = e.get("offset_deg", 0.0)
        if isinstance(offset, bool) or not isinstance(offset, (int, float)) or not math.isfinite(offset):
            raise SetupError(f"offset_deg must be a finite number [deg], got {offset!r}", path=src, key=f"{where}.offset_deg")
        coords.append(Coordinate(name, e["source"], float(sign), float(offset)))
    cmap = CoordinateMap(angles, tuple(coords), model, src)
    if angles == "isb":
        cmap.check_sources(ISB_NAMES)
    return cmap
