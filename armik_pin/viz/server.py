"""A meshcat server that listens on the loopback interface only.

meshcat 0.3.2's ``ZMQWebSocketBridge`` binds its ZeroMQ socket to the host
it is given but its web server (tornado ``Application.listen``) to every
interface. :class:`LoopbackBridge` passes the host to the web server too,
and :func:`check_loopback` refuses any host that is not a loopback address,
so the viewer is never reachable from another machine. Its page is
meshcat's own with armik-pin's overlay script added
(:mod:`armik_pin.viz.overlay`: the shown sample's error readout, camera
preset buttons, the scene's legend).

The bridge runs in its own process (``python -m armik_pin.viz.server``),
started by :class:`ViewerServer`; clients connect with
``meshcat.Visualizer(zmq_url=server.zmq_url)``.
"""

from __future__ import annotations

import ipaddress
import os
import select
import subprocess
import sys
import time

from ..exceptions import InputError
from .overlay import SCRIPT

#: Host the viewer binds to by default.
DEFAULT_HOST = "127.0.0.1"
#: Seconds to wait for the server process to report its URLs.
START_TIMEOUT = 20.0


def check_loopback(host: str) -> str:
    """The IPv4 loopback address to bind for ``host``, or raise.

    Accepted: literal addresses in ``127.0.0.0/8`` and ``localhost`` (bound
    as ``127.0.0.1``). Refused: every other address, host names other than
    ``localhost`` (without a DNS lookup) and IPv6 ``::1`` (meshcat 0.3.2
    formats its ZeroMQ and web URLs for IPv4 only).

    Raises:
        InputError: The host is not an IPv4 loopback address (the viewer
            must not be reachable from other machines).
    """
    if not isinstance(host, str) or not host:
        raise InputError(f"viewer host must be a loopback address such as {DEFAULT_HOST!r}, got {host!r}")
    if host == "localhost":
        return DEFAULT_HOST
    try:
        address = ipaddress.ip_address(host.strip("[]"))
    except ValueError:
        raise InputError(
            f"viewer host {host!r} is not a loopback address; the viewer binds only to 127.0.0.0/8 or localhost"
        ) from None
    if address.version == 6 and address.is_loopback:
        raise InputError(
            f"viewer host {host!r}: IPv6 loopback is not supported by meshcat's server; use {DEFAULT_HOST!r}"
        )
    if not address.is_loopback:
        raise InputError(
            f"viewer host {host!r} is not a loopback address; the viewer binds only to 127.0.0.0/8 or localhost"
        )
    return str(address)


def _bridge_class():
    """:class:`LoopbackBridge`, defined on demand (imports tornado and zmq)."""
    import functools
    from pathlib import Path

    import tornado.web
    from meshcat.servers.zmqserver import (
        VIEWER_HTML,
        VIEWER_ROOT,
        StaticFileHandlerNoCache,
        WebSocketHandler,
        ZMQWebSocketBridge,
    )

    page = (Path(VIEWER_ROOT) / VIEWER_HTML).read_text(encoding="utf-8")
    tag = "<script>\n" + SCRIPT.replace("</script", "<\\/script") + "\n</script>\n"
    page = page.replace("</body>", tag + "</body>") if "</body>" in page else page + tag

    class IndexHandler(tornado.web.RequestHandler):
        """meshcat's page with the overlay script."""

        def get(self) -> None:
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.set_header("Cache-Control", "no-store, no-cache, must-revalidate, max-age=0")
            self.write(page)

    class LoopbackBridge(ZMQWebSocketBridge):
        """``ZMQWebSocketBridge`` whose web server listens on ``host`` only and whose page has the overlay."""

        def __init__(self, host: str = DEFAULT_HOST, port: int | None = None) -> None:
            super().__init__(zmq_url=None, host=check_loopback(host), port=port)

        def make_app(self):
            app = tornado.web.Application(
                [
                    (r"/static/(?:index\.html)?", IndexHandler),
                    (r"/static/(.*)", StaticFileHandlerNoCache, {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML}),
                    (r"/", WebSocketHandler, {"bridge": self}),
                ]
            )
            # meshcat calls app.listen(port) without an address (= every
            # interface); bind the web server to the checked host instead.
            app.listen = functools.partial(app.listen, address=self.host)
            return app

    return LoopbackBridge


def _exit_with_parent(poll: float = 0.5) -> None:
    """Stop this process when its parent dies (even by SIGKILL: the child is then re-parented).

    The server runs in its own session (so a Ctrl-C in the terminal reaches
    only the parent, which stops it): a parent that is killed must not leave
    it listening on the port.
    """
    import threading

    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(poll)
            if os.getppid() != parent:
                os._exit(0)

    threading.Thread(target=watch, name="armik-parent-watch", daemon=True).start()


def _serve(host: str, port: int | None) -> int:
    """Run a loopback bridge in this process until interrupted (or until the parent dies)."""
    _exit_with_parent()
    bridge = _bridge_class()(host=host, port=port)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


class ViewerServer:
    """A loopback meshcat server in a child process.

    Use as a context manager or call :meth:`close`.

    Attributes:
        host: The IPv4 loopback address it listens on.
        zmq_url: Where ``meshcat.Visualizer(zmq_url=...)`` connects.
        web_url: The page to open in a browser.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int | None = None, timeout: float = START_TIMEOUT) -> None:
        self.host = check_loopback(host)
        if port is not None and not (0 < int(port) < 65536):
            raise InputError(f"viewer port must be in 1..65535, got {port!r}")
        args = [sys.executable, "-u", "-m", "armik_pin.viz.server", "--host", self.host]
        if port is not None:
            args += ["--port", str(int(port))]
        self._proc = subprocess.Popen(
            args,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            env=dict(os.environ),
        )
        urls: dict[str, str] = {}
        buffer = b""
        deadline = time.monotonic() + timeout
        fd = self._proc.stdout.fileno()
        try:
            while len(urls) < 2:
                left = deadline - time.monotonic()
                if left <= 0 or not select.select([fd], [], [], left)[0]:
                    raise InputError(f"the viewer server did not start within {timeout:.0f} s")
                chunk = os.read(fd, 4096)
                if not chunk:
                    self._proc.wait(timeout=5)
                    raise InputError(
                        f"the viewer server exited with status {self._proc.returncode} (port {port} in use?)"
                    )
                buffer += chunk
                *lines, buffer = buffer.split(b"\n")
                for line in lines:
                    key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                    if key in ("zmq_url", "web_url"):
                        urls[key] = value
        except BaseException:
            self.close()
            raise
        self.zmq_url = urls["zmq_url"]
        self.web_url = urls["web_url"]

    def visualizer(self):
        """A ``meshcat.Visualizer`` connected to this server."""
        import contextlib
        import io

        import meshcat

        # meshcat prints the URL itself; the CLI prints it once, its own way.
        with contextlib.redirect_stdout(io.StringIO()):
            return meshcat.Visualizer(zmq_url=self.zmq_url)

    @property
    def running(self) -> bool:
        """Whether the server process is alive."""
        return self._proc.poll() is None

    def close(self) -> None:
        """Stop the server process (idempotent)."""
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        if self._proc.stdout is not None:
            self._proc.stdout.close()

    def __enter__(self) -> ViewerServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the server process: ``python -m armik_pin.viz.server``."""
    import argparse

    parser = argparse.ArgumentParser(description="meshcat server on the loopback interface only")
    parser.add_argument("--host", default=DEFAULT_HOST)
    parser.add_argument("--port", type=int, default=None)
    args = parser.parse_args(argv)
    try:
        host = check_loopback(args.host)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return _serve(host, args.port)


if __name__ == "__main__":
    raise SystemExit(main())
