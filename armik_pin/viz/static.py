"""A meshcat visualizer without a server, for single-file HTML export.

:func:`static_visualizer` returns an ordinary ``meshcat.Visualizer`` whose
window keeps the scene tree in memory (exactly as the meshcat server keeps
it) instead of sending it anywhere; :meth:`StaticWindow.get_scene` (hence
``vis.static_html()``) packs it, with the viewer's JavaScript, into one HTML
page that opens from disk in any browser with WebGL, without a server. The
page carries armik-pin's overlay script (:mod:`armik_pin.viz.overlay`: the
shown sample's error readout, camera preset buttons, the scene's legend).
"""

from __future__ import annotations

from pathlib import Path

import umsgpack

from ..io import write_text_file
from .overlay import SCRIPT

#: Page template; ``{script}`` is the meshcat viewer bundle, ``{commands}`` the scene.
_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title></head>
<body>
<div id="meshcat-pane"></div>
{legend}
<script>
{script}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var armik_commands = [];
{commands}
// Apply the commands in order once all are decoded; armik_ready tells
// scripts (and tests) that the scene is complete.
var armik_ready = false;
Promise.all(armik_commands).then(function (buffers) {{
  for (var b of buffers) viewer.handle_command_bytearray(new Uint8Array(b));
  armik_ready = true;
}});
</script>
<script>
{overlay}
</script>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#armik-legend {{ position: absolute; left: 8px; bottom: 8px; padding: 6px 10px; background: rgba(255,255,255,0.85);
  font: 12px sans-serif; color: #222; border-radius: 4px; pointer-events: none; }}
</style>
</body>
</html>
"""


class StaticWindow:
    """In-memory stand-in for ``meshcat.visualizer.ViewerWindow``.

    Keeps the last object, transform, properties and animation of every path
    (the same bookkeeping as ``meshcat.servers.zmqserver.ZMQWebSocketBridge``)
    so :meth:`get_scene` can replay them.
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.web_url = None
        self.zmq_url = None

    def send(self, command) -> None:
        """Record one meshcat command (``SetObject``, ``SetTransform``, ...)."""
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        kind = data["type"]
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()

    def commands(self) -> list[bytes]:
        """The packed commands that rebuild the scene, in replay order
        (animations last: they refer to objects by path)."""
        from meshcat.servers.tree import walk

        out, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations

    def get_scene(self, title: str = "armik-pin", legend: list[str] | None = None) -> str:
        """The whole scene as one self-contained HTML page.

        Args:
            title: Page title.
            legend: Extra lines of plain text shown over the scene's bottom-left
                corner (the scene's own legend is in the overlay, top left).
        """
        import base64
        import html

        import meshcat

        script = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
        lines = [
            'armik_commands.push(fetch("data:application/octet-binary;base64,'
            + base64.b64encode(c).decode("ascii")
            + '").then(r => r.arrayBuffer()));'
            for c in self.commands()
        ]
        box = ""
        if legend:
            box = '<div id="armik-legend">' + "<br>".join(html.escape(x) for x in legend) + "</div>"
        return _PAGE.format(
            title=html.escape(title),
            legend=box,
            script=script.replace("</script", "<\\/script"),
            overlay=SCRIPT.replace("</script", "<\\/script"),
            commands="\n".join(lines),
        )


def static_visualizer():
    """A ``meshcat.Visualizer`` recording into a :class:`StaticWindow`."""
    import meshcat

    return meshcat.Visualizer(window=StaticWindow())


def write_static_html(vis, path: str | Path, title: str = "armik-pin", legend: list[str] | None = None) -> Path:
    """Write the scene of a static visualizer as one HTML file.

    Args:
        vis: A visualizer from :func:`static_visualizer`.
        path: Output file.
        title: Page title.
        legend: Extra lines of plain text shown over the scene's bottom-left corner
            (:func:`armik_pin.viz.scene.build_scene` puts the scene's legend in the overlay).

    Returns:
        The path written.
    """
    path = Path(path)
    write_text_file(path, vis.window.get_scene(title=title, legend=legend), "viewer file")
    return path
