"""Simple anatomical shapes of the shipped arm's visuals: trunk, head, tapered limb segments, hands.

The shipped URDF (:func:`armik_pin.model.anthropometry.generate_urdf`) draws each
segment with one of these meshes, written as Wavefront OBJ files in
``armik_pin/data/meshes`` (``package://armik_pin/data/meshes/<name>.obj``)
by :func:`write_meshes`; a test regenerates them and checks they are
identical to the shipped files. They are only visual: the estimator never
reads them.

Every shape is a loft: superellipse cross-sections (half-axes along x and
y, exponent 2 = ellipse, larger = boxier) stacked along a local axis,
closed by flat caps, faces wound counter-clockwise seen from outside
(outward normals), with smooth vertex normals; each has fewer triangles than
:data:`armik_pin.model.meshes.MAX_FACES`, so the viewer draws it as it is. Sizes are those of the default arm
(:data:`armik_pin.model.anthropometry.DEFAULT_HEIGHT`, 1.75 m) in metres; the URDF
scales each mesh uniformly by the ratio of its segment to the default one.

Frames (as the URDF links, at q = 0, right arm): x forward, y to the
subject's left, z up; a limb segment starts at its link origin (the
proximal joint centre) and runs along -z; the arm hangs with the palm facing
the body (+y for the right hand) and the thumb forward (+x). The trunk and
the head are in the base frame, whose origin the shipped model puts level
with the shoulder centres, midway between them: the shoulder centres lie at
mid-depth of the trunk, 3 cm below the top of the shoulders, and the head
has a nose (+x) so that front and back can be told apart.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..exceptions import InputError

#: Cross-section rings of a loft: (position along the local axis [m], centre x, centre y,
#: half-axis x, half-axis y, superellipse exponent).
Ring = tuple[float, float, float, float, float, float]

#: Segments around each cross-section.
AROUND = 32

#: Upper arm (shoulder centre at 0, elbow at -0.3255 m): deltoid bulge, biceps, elbow.
UPPER_ARM_RINGS: tuple[Ring, ...] = (
    (0.035, 0.0, 0.0, 0.018, 0.018, 2.0),
    (0.022, 0.0, 0.0, 0.038, 0.036, 2.0),
    (0.0, 0.0, 0.0, 0.049, 0.046, 2.0),
    (-0.04, 0.0, 0.0, 0.050, 0.046, 2.0),
    (-0.12, 0.0, 0.0, 0.045, 0.041, 2.0),
    (-0.20, 0.0, 0.0, 0.043, 0.039, 2.0),
    (-0.28, 0.0, 0.0, 0.038, 0.036, 2.0),
    (-0.3255, 0.0, 0.0, 0.036, 0.034, 2.0),
    (-0.345, 0.0, 0.0, 0.028, 0.026, 2.0),
    (-0.357, 0.0, 0.0, 0.012, 0.012, 2.0),
)
#: Forearm (elbow at 0, wrist at -0.2555 m): muscle belly near the elbow, flat wrist
#: (wider from thumb to little finger, x at q = 0).
FOREARM_RINGS: tuple[Ring, ...] = (
    (0.018, 0.0, 0.0, 0.020, 0.020, 2.0),
    (0.0, 0.0, 0.0, 0.037, 0.035, 2.0),
    (-0.05, 0.0, 0.0, 0.041, 0.036, 2.0),
    (-0.12, 0.0, 0.0, 0.035, 0.029, 2.0),
    (-0.20, 0.0, 0.0, 0.029, 0.021, 2.2),
    (-0.2555, 0.0, 0.0, 0.028, 0.018, 2.4),
    (-0.268, 0.0, 0.0, 0.022, 0.013, 2.2),
)
#: Palm (wrist centre at 0, knuckles at -0.095 m); thickness along y.
PALM_RINGS: tuple[Ring, ...] = (
    (0.008, 0.0, 0.0, 0.022, 0.012, 2.4),
    (-0.01, 0.0, 0.0, 0.030, 0.016, 2.6),
    (-0.06, 0.0, 0.0, 0.043, 0.016, 3.0),
    (-0.095, 0.0, 0.0, 0.045, 0.014, 3.0),
    (-0.104, 0.0, 0.0, 0.040, 0.011, 2.6),
)
#: Fingers: (x of the knuckle [m], length [m], radius [m]), index (next to the thumb, +x) to little.
FINGERS = ((0.031, 0.083, 0.0090), (0.0105, 0.094, 0.0092), (-0.0105, 0.088, 0.0087), (-0.031, 0.068, 0.0078))
#: Thumb: base (x, y, z) [m], direction (forward, toward the palm, down), length [m], radius [m].
THUMB = ((0.032, 0.006, -0.028), (0.62, 0.30, -0.72), 0.068, 0.0115)
#: Knuckle height below the wrist centre [m].
KNUCKLES_Z = -0.095
#: Trunk, hips to neck base, around the shoulder centres (the base frame's origin is level
#: with them): their plane at mid-depth, the top of the shoulders 3 cm above them.
THORAX_RINGS: tuple[Ring, ...] = (
    (-0.535, -0.02, 0.0, 0.075, 0.120, 2.4),
    (-0.50, -0.02, 0.0, 0.102, 0.158, 2.6),
    (-0.40, -0.02, 0.0, 0.097, 0.138, 2.6),
    (-0.27, -0.02, 0.0, 0.104, 0.146, 2.8),
    (-0.12, -0.02, 0.0, 0.115, 0.165, 3.0),
    (-0.02, -0.018, 0.0, 0.103, 0.180, 3.0),
    (0.03, -0.015, 0.0, 0.085, 0.172, 2.6),
    (0.052, -0.012, 0.0, 0.068, 0.125, 2.2),
    (0.068, -0.010, 0.0, 0.050, 0.060, 2.0),
)
#: Neck (from inside the trunk up into the head).
NECK_RINGS: tuple[Ring, ...] = (
    (0.03, -0.010, 0.0, 0.048, 0.052, 2.0),
    (0.10, -0.008, 0.0, 0.045, 0.048, 2.0),
    (0.14, -0.008, 0.0, 0.045, 0.048, 2.0),
)
#: Head: ellipsoid centre (x, z) [m] and semi-axes (x, y, z) [m]: chin 0.085 m and top
#: 0.325 m above the shoulder centres (Winter: 0.052 H and 0.182 H, H = 1.75 m).
HEAD = ((0.005, 0.205), (0.098, 0.078, 0.120))
#: Nose: base (x, z) on the face [m], length [m] forward (+x), half-width [m].
NOSE = ((0.095, 0.185), 0.026, 0.014)
#: Names of the shipped meshes (files ``<name>.obj``).
MESH_NAMES = ("thorax", "head", "upper_arm", "forearm", "hand_right", "hand_left")
#: Folder of the shipped meshes.
MESH_DIR = Path(__file__).resolve().parent.parent / "data" / "meshes"
#: ``package://`` URI prefix of the shipped meshes.
MESH_URI = "package://armik_pin/data/meshes"


def loft(rings, around: int = AROUND) -> tuple[np.ndarray, np.ndarray]:
    """A closed surface through superellipse cross-sections stacked along z.

    Args:
        rings: (z, cx, cy, ax, ay, exponent) per section [m]; sorted by z here.
        around: Vertices per section.

    Returns:
        ``(vertices, faces)``: (V, 3) positions [m] and (F, 3) vertex indices,
        counter-clockwise seen from outside.
    """
    rings = sorted(rings, key=lambda r: r[0])
    th = 2.0 * np.pi * np.arange(around) / around
    c, s = np.cos(th), np.sin(th)
    verts, faces = [], []
    for z, cx, cy, ax, ay, p in rings:
        e = 2.0 / p
        x = cx + ax * np.sign(c) * np.abs(c) ** e
        y = cy + ay * np.sign(s) * np.abs(s) ** e
        verts.append(np.column_stack([x, y, np.full(around, z)]))
    v = np.vstack(verts)
    i = np.arange(around)
    j = (i + 1) % around
    for r in range(len(rings) - 1):
        a, b = r * around, (r + 1) * around
        faces += [np.column_stack([a + i, a + j, b + j]), np.column_stack([a + i, b + j, b + i])]
    n = len(v)
    bottom, top = rings[0], rings[-1]
    v = np.vstack([v, [bottom[1], bottom[2], bottom[0]], [top[1], top[2], top[0]]])
    last = (len(rings) - 1) * around
    faces += [np.column_stack([np.full(around, n), j, i]), np.column_stack([np.full(around, n + 1), last + i, last + j])]
    return v, np.vstack(faces).astype(np.int64)


def _along(direction, base, vertices: np.ndarray) -> np.ndarray:
    """Vertices of a shape built along +z, turned so that +z points along ``direction`` and moved to ``base``."""
    d = np.asarray(direction, dtype=float)
    d /= np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    sin, cos = np.linalg.norm(axis), float(z @ d)
    if sin < 1e-12:
        rot = np.eye(3) if cos > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = axis / sin
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        rot = np.eye(3) + sin * kx + (1.0 - cos) * kx @ kx
    return vertices @ rot.T + np.asarray(base, dtype=float)


def _capsule(length: float, radius: float, around: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """A rounded rod from z = 0 to z = ``length`` [m]."""
    rings = []
    for a in (80.0, 55.0, 25.0):  # proximal dome, then the shaft, then the distal dome
        r = radius * np.cos(np.radians(a))
        rings.append((-radius * np.sin(np.radians(a)), 0.0, 0.0, r, r, 2.0))
    rings.append((0.0, 0.0, 0.0, radius, radius, 2.0))
    rings.append((length, 0.0, 0.0, radius, radius, 2.0))
    for a in (25.0, 55.0, 80.0):
        r = radius * np.cos(np.radians(a))
        rings.append((length + radius * np.sin(np.radians(a)), 0.0, 0.0, r, r, 2.0))
    return loft(rings, around)


def _ellipsoid(centre, semi_axes, rings: int = 14, around: int = AROUND) -> tuple[np.ndarray, np.ndarray]:
    cx, cy, cz = centre
    a, b, c = semi_axes
    phi = np.linspace(-np.pi / 2, np.pi / 2, rings + 2)[1:-1]
    return loft([(cz + c * np.sin(f), cx, cy, a * np.cos(f), b * np.cos(f), 2.0) for f in phi], around)


def _merge(parts) -> tuple[np.ndarray, np.ndarray]:
    verts, faces, n = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + n)
        n += len(v)
    return np.vstack(verts), np.vstack(faces)


def _mirror_y(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mirror image across the x-z plane (winding reversed, so normals stay outward)."""
    return vertices * np.array([1.0, -1.0, 1.0]), faces[:, ::-1].copy()


def hand_mesh(side: str = "right") -> tuple[np.ndarray, np.ndarray]:
    """Palm, four fingers and the thumb of a hand in the ``hand_link`` frame [m].

    The palm faces +y (right hand; -y for the left: toward the body at q = 0),
    the thumb is forward (+x) and the fingers point down (-z).
    """
    parts = [loft(PALM_RINGS)]
    for x, length, radius in FINGERS:
        v, f = _capsule(length, radius, 10)
        parts.append((_along((0.0, 0.0, -1.0), (x, 0.0, KNUCKLES_Z + 0.004), v), f))
    base, direction, length, radius = THUMB
    v, f = _capsule(length, radius, 10)
    parts.append((_along(direction, base, v), f))
    v, f = _merge(parts)
    return _mirror_y(v, f) if side == "left" else (v, f)


def head_mesh() -> tuple[np.ndarray, np.ndarray]:
    """Neck, head and nose above the sternal notch, in the base frame [m]."""
    (hx, hz), semi = HEAD
    (nx, nz), length, half = NOSE
    nose = loft([(0.0, 0.0, 0.0, half, 0.8 * half, 2.0), (0.6 * length, 0.0, 0.0, 0.55 * half, 0.45 * half, 2.0),
                 (length, 0.0, 0.0, 0.15 * half, 0.15 * half, 2.0)], 12)  # fmt: skip
    nose = (_along((1.0, 0.0, 0.0), (nx, 0.0, nz), nose[0]), nose[1])
    return _merge([loft(NECK_RINGS), _ellipsoid((hx, 0.0, hz), semi), nose])


def shipped_meshes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every shipped mesh by name (:data:`MESH_NAMES`): (vertices [m], faces)."""
    return {
        "thorax": loft(THORAX_RINGS),
        "head": head_mesh(),
        "upper_arm": loft(UPPER_ARM_RINGS),
        "forearm": loft(FOREARM_RINGS),
        "hand_right": hand_mesh("right"),
        "hand_left": hand_mesh("left"),
    }


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normal of each vertex: the area-weighted mean of its faces' outward normals (smooth shading)."""
    v, f = np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # twice the area, outward
    out = np.zeros_like(v)
    for i in range(3):
        np.add.at(out, f[:, i], n)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, norm, out=np.zeros_like(out), where=norm > 0)


def obj_text(vertices: np.ndarray, faces: np.ndarray, name: str) -> str:
    """Wavefront OBJ text of a mesh: vertices [m] to 0.01 mm, smooth vertex normals, 1-based faces."""
    lines = [f"# {name}: generated by armik_pin.model.body_shapes.write_meshes, do not edit by hand", f"o {name}"]
    lines += [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in np.asarray(vertices, dtype=float) + 0.0]
    lines += [f"vn {x:.4f} {y:.4f} {z:.4f}" for x, y, z in vertex_normals(vertices, faces) + 0.0]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in np.asarray(faces, dtype=np.int64)]
    return "\n".join(lines) + "\n"


def write_meshes(folder: str | Path = MESH_DIR) -> list[Path]:
    """Write every shipped mesh as ``<folder>/<name>.obj``; returns the files."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, (v, f) in shipped_meshes().items():
        path = folder / f"{name}.obj"
        path.write_text(obj_text(v, f, name), encoding="utf-8")
        out.append(path)
    return out


def mesh_uri(name: str) -> str:
    """``package://`` URI of a shipped mesh (resolved by :func:`armik_pin.model.packages.package_dirs`)."""
    if name not in MESH_NAMES:
            raise InputError(f"no shipped mesh {name!r}; valid: {list(MESH_NAMES)}")
    return f"{MESH_URI}/{name}.obj"
