"""Viewers and figures (meshcat, matplotlib).

- :mod:`armik_pin.viz.scene`: the meshcat scene of a session (reference and
  estimated arms, measurements, swivel circle) and its animation;
- :mod:`armik_pin.viz.world`: where the model's base sits in meshcat's world
  (upright, shoulder at the origin), placements and camera positions;
- :mod:`armik_pin.viz.body`: the body the arm belongs to (trunk, head), drawn static;
- :mod:`armik_pin.viz.overlay`: the page's overlay (readout, legend, camera buttons);
- :mod:`armik_pin.viz.observability`: the Cramér–Rao figures of ``armik-pin observability``;
- :mod:`armik_pin.viz.static`: a server-less meshcat visualizer and the
  single-file HTML export;
- :mod:`armik_pin.viz.server`: a meshcat server bound to loopback only;
- :mod:`armik_pin.viz.live`: :class:`LiveView`, a rate-limited live view;
- :mod:`armik_pin.viz.plots`: the paper's Fig. 3, errors and RMS bars.
"""

from __future__ import annotations

from .live import LiveView
from .scene import build_scene
from .server import ViewerServer, check_loopback
from .static import static_visualizer, write_static_html

__all__ = ["LiveView", "ViewerServer", "build_scene", "check_loopback", "static_visualizer", "write_static_html"]
