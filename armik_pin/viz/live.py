"""Live view of a running estimator: :class:`LiveView`.

``update(q_est, q_ref)`` only stores the newest configuration and returns;
a background thread draws at most ``max_rate`` frames per second, always the
newest one (intermediate samples are skipped, never queued), so a slow
browser or network never slows the estimator down. The body (trunk, head) is
drawn once; the page's overlay (:mod:`armik_pin.viz.overlay`) shows the
drawn frame's number and, with a reference, its joint error [deg] and elbow
error [cm], with the camera preset buttons.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import numpy.typing as npt

from ..exceptions import InputError
from ..model.arm import ArmModel
from .body import body_model, body_visualizer, split_visual_model
from .overlay import payload, set_overlay
from .server import ViewerServer
from .scene import (
    CAMERA_PRESETS,
    COINCIDE,
    ESTIMATE_COLOR,
    ESTIMATE_PATH,
    REFERENCE_PATH,
    arm_visualizer,
    display_arm,
    framing,
    reach_points,
    readout_errors,
    set_camera,
)
from .world import three_position


class LiveView:
    """Estimated (and optionally reference) arm, drawn as the estimator runs.

    Args:
        arm: The arm model.
        vis: A ``meshcat.Visualizer`` to draw into; ``None`` starts a
            loopback server (:class:`armik_pin.viz.server.ViewerServer`)
            whose page is :attr:`url`.
        max_rate: Largest drawing rate [frames/s].
        port: Web port of the started server (``None``: the first free one
            from 7000); ignored when ``vis`` is given.

    Attributes:
        url: Page to open in a browser (``None`` when ``vis`` was given).
        frames_drawn: How many frames the drawing thread has drawn.
        updates: How many times :meth:`update` was called.
    """

    def __init__(self, arm: ArmModel, vis=None, max_rate: float = 30.0, port: int | None = None) -> None:
        if not (np.isfinite(max_rate) and max_rate > 0):
            raise InputError(f"max_rate must be a positive rate [frames/s], got {max_rate!r}")
        self.arm = arm
        self.max_rate = float(max_rate)
        self._server = None
        self.url = None
        if vis is None:
            self._server = ViewerServer(port=port)
            self.url = self._server.web_url
            vis = self._server.visualizer()
        self.vis = vis
        limb, body = split_visual_model(arm.build_visual_model())
        self._limb = limb
        body, _ = body_model(arm, body)
        if len(body.geometryObjects):
            body_visualizer(arm, vis, body)
        self._estimate = arm_visualizer(arm, vis, ESTIMATE_PATH, ESTIMATE_COLOR, limb=limb)
        self._reference = None
        set_camera(vis, arm)
        self._cameras = {name: three_position(framing(arm, reach_points(arm), name).camera) for name in CAMERA_PRESETS}
        self._legend = [
            "estimated arm: translucent blue; reference arm (when given): opaque, in the URDF's colours; body: grey",
            "view: buttons or keys f, s, t, o: front, side, top, oblique",
        ]
        self.frames_drawn = 0
        self.updates = 0
        self._pending: tuple[np.ndarray, np.ndarray | None] | None = None
        self._cond = threading.Condition()
        self._closed = False
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="armik-live-view", daemon=True)
        self._thread.start()

    def update(self, q_est: npt.ArrayLike, q_ref: npt.ArrayLike | None = None) -> None:
        """Offer a new configuration; returns at once.

        Args:
            q_est: Estimated joint angles [rad], shape (7,).
            q_ref: Reference joint angles [rad], shape (7,), or ``None``.

        Raises:
            InputError: Wrong shape, or the view is closed.
            ArmikError: The drawing thread failed earlier (re-raised here).
        """
        q_est = np.array(q_est, dtype=float).reshape(-1)
        if q_est.shape != (7,):
            raise InputError(f"q_est must have shape (7,) [rad], got {q_est.shape}")
        if q_ref is not None:
            q_ref = np.array(q_ref, dtype=float).reshape(-1)
            if q_ref.shape != (7,):
                raise InputError(f"q_ref must have shape (7,) [rad], got {q_ref.shape}")
        if self._error is not None:
            raise self._error
        with self._cond:
            if self._closed:
                raise InputError("the live view is closed")
            self.updates += 1
            self._pending = (q_est, q_ref)
            self._cond.notify()

    def _run(self) -> None:
        period = 1.0 / self.max_rate
        last = -np.inf
        try:
            while True:
                with self._cond:
                    while self._pending is None and not self._closed:
                        self._cond.wait()
                    if self._pending is None and self._closed:
                        return
                wait = last + period - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                with self._cond:
                    item, self._pending = self._pending, None
                if item is None:
                    continue
                last = time.monotonic()
                self._draw(*item)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller by update()
            self._error = exc

    def _draw(self, q_est: np.ndarray, q_ref: np.ndarray | None) -> None:
        if q_ref is not None and self._reference is None:
            self._reference = arm_visualizer(self.arm, self.vis, REFERENCE_PATH, limb=self._limb)
        if np.all(np.isfinite(q_est)):
            display_arm(self._estimate, self.vis, q_est)
        if q_ref is not None and np.all(np.isfinite(q_ref)):
            display_arm(self._reference, self.vis, q_ref)
        self.frames_drawn += 1
        errors = None if q_ref is None else readout_errors(self.arm, q_est[None], q_ref[None])
        data = payload(np.zeros(1), errors, self._cameras, "oblique", self._legend, COINCIDE, live=self.frames_drawn)
        set_overlay(self.vis, data)

    def close(self, timeout: float = 5.0) -> None:
        """Draw the last pending frame, stop the thread and any server it started."""
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout)
        if self._server is not None:
            self._server.close()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
