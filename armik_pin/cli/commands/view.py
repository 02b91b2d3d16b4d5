"""``armik-pin view``: the 3-D viewer of a recording and its estimate (meshcat served on loopback only,
or one static HTML file); positions in the model's base frame [m]."""

from __future__ import annotations

import time
import webbrowser
from pathlib import Path

import numpy as np

from ...estimate import DEFAULT_METHOD, available_methods, estimate
from ...exceptions import ArmikError, InputError, MethodNotFound
from ...io import check_output_file, read_estimate
from ...viz.scene import CAMERA_PRESETS, build_scene, legend
from ...viz.server import ViewerServer, check_loopback
from ...viz.static import static_visualizer, write_static_html
from ..common import load_device, load_inputs, subparser

NAME = "view"


def add(sub) -> None:
    """Register the ``view`` subcommand and its options."""
    p = subparser(sub, NAME, "3-D viewer of a recording and its estimate (meshcat, 127.0.0.1 only)")
    p.add_argument("recording", help="recording file (.csv or .npz)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--estimate", default=None, help="estimate CSV (from 'armik-pin estimate') to show (default: estimate with --method)")
    src.add_argument("--method", default=None, help=f"estimate with this method (default: {DEFAULT_METHOD})")
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("--host", default="127.0.0.1", help="loopback address to bind (only loopback is accepted)")
    p.add_argument("--port", type=int, default=None, help="web port (default: the first free one from 7000)")
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.add_argument("--html", default=None, help="write the scene as one static HTML file instead of serving it (default: serve it)")
    p.add_argument("--fps", type=float, default=30.0, help="largest animation frame rate [1/s] (default 30)")
    p.add_argument("--camera", choices=list(CAMERA_PRESETS), default="oblique",
                   help="first camera preset: oblique (front, side, above), front, side or top (the page has a button and a key for each); the view frames the whole motion")  # fmt: skip


def _inputs(args):
    """Arm, recording and estimate to show."""
    arm, rec = load_inputs(args.setup, args.recording)
    if args.estimate is not None:
        est = read_estimate(args.estimate, arm.joint_names)
        if len(est) != len(rec) or not np.allclose(est.t, rec.t, rtol=0.0, atol=1e-9):
            raise InputError(f"{args.estimate}: its times do not match the {len(rec)} samples of {args.recording}")
        return arm, rec, est
    method = args.method or DEFAULT_METHOD
    if method not in available_methods():
        raise MethodNotFound(method, available_methods())
    return arm, rec, estimate(arm, rec, method=method)


def _what(info) -> str:
    return "reference and estimate" if info.has_reference else "estimate only (no ref_ columns)"


def run(args) -> int:
    """Write the static page (``--html``) or serve the scene until Ctrl-C."""
    check_loopback(args.host)
    if args.html is not None:
        check_output_file(args.html, "--html")
    arm, rec, est = _inputs(args)
    scene = dict(max_fps=args.fps, camera=args.camera, device=load_device(args.setup))
    if args.html is not None:
        vis = static_visualizer()
        info = build_scene(vis, arm, rec, est, **scene)
        # the legend, the readout and the camera buttons are in the page's overlay (build_scene)
        write_static_html(vis, args.html, title=f"armik-pin: {Path(args.recording).name}, {est.method}")
        f = info.frames
        print(f"wrote {args.html}: {_what(info)}, {len(f.indices)} frames at {f.fps:.1f} fps over {f.duration:.2f} s")
        return 0
    try:
        with ViewerServer(host=args.host, port=args.port) as server:
            info = build_scene(server.visualizer(), arm, rec, est, **scene)
            print(f"armik-pin view: {_what(info)} ({est.method}), {info.frames.duration:.2f} s; open {server.web_url}")
            print("\n".join("  " + line for line in legend(info, est.method)))
            print("press Ctrl-C to stop", flush=True)
            if args.open:
                webbrowser.open(server.web_url, new=2)
            while server.running:
                time.sleep(0.2)
    except KeyboardInterrupt:
        # Ctrl-C at any moment once the server runs: it is stopped on the way out.
        print("stopped", flush=True)
        return 0
    raise ArmikError("the viewer server stopped unexpectedly")
