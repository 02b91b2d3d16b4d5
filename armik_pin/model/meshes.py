"""URDF meshes for the viewer: found, shrunk, or replaced by a simple shape.

:func:`prepare_visual_urdf` rewrites the ``<mesh>`` elements of a URDF's
visuals before Pinocchio builds the visual geometry:

* ``package://`` (and relative) file names are resolved with
  :func:`armik_pin.model.packages.package_dirs` (the URDF's folder, example-robot-
  data's share folder, ``ROS_PACKAGE_PATH``);
* every mesh found is loaded (trimesh), decimated by vertex clustering to at
  most ``max_faces`` triangles and written as a binary STL in a cache folder
  (an OBJ file already that small is used as it is, with its normals),
  so a static HTML page of a robot stays small (the Panda's 11 MB of COLLADA
  become a few hundred kB);
* a mesh that cannot be found or read is reported with a
  :class:`~armik_pin.exceptions.MeshNotFoundWarning` naming the file and the
  link, and drawn as a small box.
"""

from __future__ import annotations

import hashlib
import tempfile
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..exceptions import MeshNotFoundWarning
from .packages import package_dirs, resolve_package_uri

#: Largest number of triangles kept per mesh.
MAX_FACES = 1200
#: Edge of the box drawn in place of a missing mesh [m].
MISSING_BOX = 0.04


def decimate(vertices: np.ndarray, faces: np.ndarray, max_faces: int = MAX_FACES) -> tuple[np.ndarray, np.ndarray]:
    """Vertex-clustering decimation: vertices merged on a grid coarsened until ``faces <= max_faces``.

    Args:
        vertices: (V, 3) positions [m].
        faces: (F, 3) vertex indices.
        max_faces: Target triangle count.

    Returns:
        ``(vertices, faces)`` of the decimated mesh (cluster centroids;
        degenerate and duplicate triangles dropped).
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) <= max_faces:
        return v, f
    extent = float(np.max(v.max(axis=0) - v.min(axis=0))) or 1.0
    cell = extent / 200.0
    while True:
        keys = np.floor((v - v.min(axis=0)) / cell).astype(np.int64)
        _, inv = np.unique(keys, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        ff = inv[f]
        good = (ff[:, 0] != ff[:, 1]) & (ff[:, 1] != ff[:, 2]) & (ff[:, 0] != ff[:, 2])
        ff = ff[good]
        _, first = np.unique(np.sort(ff, axis=1), axis=0, return_index=True)
        ff = ff[np.sort(first)]
        if len(ff) <= max_faces or cell > extent:
            break
        cell *= 1.3
    n = inv.max() + 1
    sums = np.zeros((n, 3))
    np.add.at(sums, inv, v)
    counts = np.bincount(inv, minlength=n)[:, None]
    return sums / np.maximum(counts, 1), ff


def _obj_faces(path: Path) -> int:
    """Triangles of a Wavefront OBJ file (an n-gon counts n - 2)."""
    n = 0
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("f "):
                n += max(len(line.split()) - 3, 0)
    return n


def _cache_dir() -> Path:
    d = Path(tempfile.gettempdir()) / "armik_pin_meshes"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _shrunk(path: Path, max_faces: int) -> Path:
    import trimesh

    if path.suffix.lower() == ".obj" and _obj_faces(path) <= max_faces:
        return path  # small enough, and its own normals (smooth shading) are kept
    key = hashlib.sha1(f"{path.resolve()}:{path.stat().st_mtime_ns}:{max_faces}".encode()).hexdigest()[:16]
    out = _cache_dir() / f"{path.stem}_{key}.stl"
    if out.is_file():
        return out
    mesh = trimesh.load(str(path), force="mesh", process=False)
    v, f = decimate(np.asarray(mesh.vertices), np.asarray(mesh.faces), max_faces)
    trimesh.Trimesh(vertices=v, faces=f, process=False).export(str(out))
    return out


def prepare_visual_urdf(xml: str, urdf_path: str | Path | None, max_faces: int = MAX_FACES) -> str:
    """The URDF text with its visual meshes resolved and shrunk (see the module docstring).

    Args:
        xml: The URDF text.
        urdf_path: Its file (for relative and ``package://`` names), or ``None``.
        max_faces: Largest triangle count per mesh.

    Returns:
        The rewritten URDF text (unchanged without visual meshes).
    """
    root = ET.fromstring(xml.encode("utf-8"))
    dirs = package_dirs(urdf_path)
    where = str(urdf_path) if urdf_path is not None else "the URDF"
    changed = False
    for link in root.iter("link"):
        for visual in link.findall("visual"):
            geom = visual.find("geometry")
            mesh = geom.find("mesh") if geom is not None else None
            if mesh is None:
                continue
            name = mesh.get("filename", "")
            found = resolve_package_uri(name, dirs)
            if found is None and urdf_path is not None and not name.startswith(("package://", "file://", "/")):
                cand = Path(urdf_path).resolve().parent / name
                found = cand if cand.is_file() else None
            changed = True
            if found is not None:
                try:
                    mesh.set("filename", str(_shrunk(found, max_faces)))
                    continue
                except Exception as exc:  # noqa: BLE001 - any reader failure is a missing mesh
                    reason = f"cannot be read ({type(exc).__name__}: {exc})"
            else:
                reason = f"not found in {dirs} (set ROS_PACKAGE_PATH)"
            warnings.warn(
                MeshNotFoundWarning(f"{where}: mesh {name!r} of link {link.get('name')!r} {reason}; drawn as a box"),
                stacklevel=2,
            )
            geom.remove(mesh)
            ET.SubElement(geom, "box", {"size": " ".join([repr(MISSING_BOX)] * 3)})
    return ET.tostring(root, encoding="unicode") if changed else xml
