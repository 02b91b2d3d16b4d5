"""An estimate for OpenSim: joint or ISB angles [deg] as ``.mot``/``.sto``, virtual markers as ``.trc``.

These writers need the arm model and :mod:`armik_pin.isb` (downstream of
the model), so :mod:`armik_pin.io` does not re-export them: import them
from here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..coordinates import ANGLE_SETS
from ..exceptions import InputError
from ..isb import ISB_NAMES, isb_angles, virtual_markers
from .opensim import write_storage, write_trc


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
    which = coordinate_map.angles if coordinate_map is not None else angles
    if which not in ANGLE_SETS:
        raise InputError(f"angles {which!r} is not one of {list(ANGLE_SETS)}")
    if which == "isb":
        if arm is None:
            raise InputError("ISB angles need the arm model (arm=...)")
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
    write_trc(path, est.t, virtual_markers(arm, est.q, thorax=thorax, side=side, axes=axes), units="m")
