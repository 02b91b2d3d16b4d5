"""Where ``package://`` URIs of URDF files point.

A URDF names its meshes (and a setup may name a URDF) as
``package://<package>/<path>``. :func:`package_dirs` lists the folders
searched, in order: the URDF's own folder and its parents (a package laid
out as ``<package>/urdf/robot.urdf``), example-robot-data's share folder
(installed with the ``example-robot-data`` wheel), the folder holding
``armik_pin`` itself (for the shipped arm's meshes,
``package://armik_pin/data/meshes/...``) and every folder of the
``ROS_PACKAGE_PATH`` environment variable. :func:`resolve_package_uri`
turns one URI into a file.
"""

from __future__ import annotations

import os
from pathlib import Path

#: URI scheme of ROS package paths.
PACKAGE_SCHEME = "package://"


def example_robot_data_share() -> Path | None:
    """The ``share`` folder holding ``example-robot-data/robots`` (``None`` if not installed)."""
    try:
        from importlib.metadata import PackageNotFoundError, distribution

        dist = distribution("example-robot-data")
    except (ImportError, PackageNotFoundError):
        return None
    for rel in ("cmeel.prefix/share", "share"):
        folder = Path(str(dist.locate_file(rel)))
        if (folder / "example-robot-data").is_dir():
            return folder
    return None


def package_dirs(urdf_path: str | Path | None = None) -> list[str]:
    """Folders searched for ``package://`` URIs, in order (see the module docstring).

    Args:
        urdf_path: The URDF file (its folder and up to three parents come first).

    Returns:
        Existing folders, without duplicates.
    """
    out: list[Path] = []
    if urdf_path is not None:
        folder = Path(urdf_path).resolve().parent
        out += [folder, *list(folder.parents)[:3]]
    share = example_robot_data_share()
    if share is not None:
        out.append(share)
    out.append(Path(__file__).resolve().parent.parent.parent)
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry:
            out.append(Path(entry).expanduser())
    seen, dirs = set(), []
    for d in out:
        key = str(d)
        if key not in seen and d.is_dir():
            seen.add(key)
            dirs.append(key)
    return dirs


def resolve_package_uri(uri: str, dirs: list[str]) -> Path | None:
    """The file a ``package://`` (or ``file://``, or plain) path names, or ``None`` when absent.

    ``package://pkg/rest`` is ``<dir>/pkg/rest`` for the first search folder
    that has it, or ``<dir>/rest`` when the folder itself is ``pkg``.
    """
    if uri.startswith("file://"):
        p = Path(uri[len("file://") :])
        return p if p.is_file() else None
    if not uri.startswith(PACKAGE_SCHEME):
        p = Path(uri)
        return p if p.is_file() else None
    rest = uri[len(PACKAGE_SCHEME) :]
    pkg, _, sub = rest.partition("/")
    for d in dirs:
        for cand in (Path(d) / rest, Path(d) / sub if Path(d).name == pkg else None):
            if cand is not None and cand.is_file():
                return cand
    return None
