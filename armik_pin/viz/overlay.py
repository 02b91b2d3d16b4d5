"""The viewer page's overlay: the shown sample's error beside its time, camera presets, legend.

The data travel in the scene itself, as the ``userData`` of an empty
three.js object at :data:`OVERLAY_PATH`, so that the static export and the
live server (whose page is meshcat's, plus :data:`SCRIPT`) show the same
overlay without a channel of their own. The page script
(``armik_pin/viz/overlay.js``) reads them and draws, over the scene's
top-left corner:

- the readout of the keyframe nearest to the animation's time: its time [s]
  since the first sample, the largest and the RMS joint error over the seven
  joints [deg] and the elbow position error [cm] of the estimate against the
  reference, and "coincide" when both are under the given thresholds
  (:data:`armik_pin.viz.scene.COINCIDE`);
- one button per camera preset (keys f, s, t, o), each placing the camera
  where :func:`armik_pin.viz.scene.framing` puts it for that preset;
- the legend lines.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Path of the overlay's data object (under ``/meshcat``).
OVERLAY_PATH = "armik/overlay"
#: The page script.
SCRIPT = (Path(__file__).resolve().parent / "overlay.js").read_text(encoding="utf-8")


def _plain(values) -> list:
    """Floats rounded to the readout's 0.01, ``None`` where undefined (msgpack/JSON friendly)."""
    return [None if not np.isfinite(v) else float(np.round(v, 2)) for v in np.asarray(values, dtype=float)]


def payload(
    times: np.ndarray,
    errors: dict[str, np.ndarray] | None,
    cameras: dict[str, np.ndarray],
    preset: str,
    legend: list[str],
    coincide: tuple[float, float],
    live: int | None = None,
) -> dict:
    """The overlay data.

    Args:
        times: Keyframe times since the first sample [s], (K,).
        errors: Per keyframe ``max_deg``, ``rms_deg`` (joint error over the
            seven joints [deg]) and ``elbow_cm`` [cm], each (K,), NaN where a
            sample has no estimate or no reference; ``None`` without reference.
        cameras: Preset name → camera position in three.js axes (y up) [m].
        preset: The preset the camera starts at.
        legend: Legend lines.
        coincide: Joint error [deg] and elbow error [cm] under which the
            readout says that estimate and reference coincide.
        live: Frame counter of a live view (shown instead of the time).
    """
    out = {
        "times": [float(t) for t in np.asarray(times, dtype=float)],
        "cameras": {k: [float(x) for x in v] for k, v in cameras.items()},
        "preset": preset,
        "legend": list(legend),
        "coincide": [float(c) for c in coincide],
    }
    if errors is not None:
        out.update({k: _plain(errors[k]) for k in ("max_deg", "rms_deg", "elbow_cm")})
    if live is not None:
        out["live"] = int(live)
    return out


def set_overlay(vis, data: dict) -> None:
    """Send the overlay data (:func:`payload`) to the visualizer."""
    import meshcat.geometry as g

    class _Data(g.Object):
        """An empty three.js object carrying ``data`` (SetObject takes an Object as it is)."""

        def __init__(self) -> None:
            g.SceneElement.__init__(self)

        def lower(self):
            return {
                "metadata": {"version": 4.5, "type": "Object"},
                "geometries": [],
                "materials": [],
                "object": {"uuid": self.uuid, "type": "Object3D", "userData": {"armik": data}},
            }

    vis[OVERLAY_PATH].set_object(_Data())
