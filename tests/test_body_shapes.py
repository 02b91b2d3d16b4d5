"""The shipped arm's anatomical meshes (armik_pin.model.body_shapes) and the URDF that uses them."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from armik_pin import ArmModel
from armik_pin.model.anthropometry import ArmParameters, generate_urdf
from armik_pin.model.body_shapes import MESH_DIR, MESH_NAMES, loft, obj_text, shipped_meshes, write_meshes
from armik_pin.exceptions import InputError


def _volume(v: np.ndarray, f: np.ndarray) -> float:
    """Signed volume [m³] (divergence theorem): positive when every face is wound outward."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_shipped_meshes_are_regenerated_identically(tmp_path):
    files = write_meshes(tmp_path)
    assert sorted(p.name for p in files) == sorted(f"{n}.obj" for n in MESH_NAMES)
    for p in files:
        assert p.read_text() == (MESH_DIR / p.name).read_text(), p.name


def test_a_loft_is_closed_and_wound_outward():
    # an elliptic cylinder of half-axes 2 and 1, height 3, many sections: volume -> pi * 2 * 1 * 3
    v, f = loft([(0.0, 0.0, 0.0, 2.0, 1.0, 2.0), (3.0, 0.0, 0.0, 2.0, 1.0, 2.0)], around=512)
    assert _volume(v, f) == pytest.approx(np.pi * 2.0 * 3.0, rel=1e-4)
    # every edge is shared by exactly two faces, in opposite directions (closed, oriented)
    edges = np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    assert len({tuple(e) for e in edges}) == len(edges)
    assert {tuple(e) for e in edges} == {tuple(e[::-1]) for e in edges}


def test_vertex_normals_point_outward_and_fit_the_viewer_as_they_are():
    from armik_pin.model.body_shapes import vertex_normals
    from armik_pin.model.meshes import MAX_FACES

    for name, (v, f) in shipped_meshes().items():
        assert len(f) <= MAX_FACES, name
        n = vertex_normals(v, f)
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
        face = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        # each face's vertex normals lean its way (smooth shading of an outward-wound surface)
        assert (np.einsum("ij,ij->i", n[f[:, 0]], face) > 0).mean() > 0.97, name
    # a sphere's vertex normals are its radial directions
    from armik_pin.model.body_shapes import _ellipsoid

    v, f = _ellipsoid((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), rings=40, around=64)
    side = np.abs(v[:, 2]) < 0.9
    n = vertex_normals(v, f)[side]
    np.testing.assert_allclose(n, v[side] / np.linalg.norm(v[side], axis=1, keepdims=True), atol=0.01)


def test_shapes_are_anatomical_in_the_link_frames():
    meshes = shipped_meshes()
    for name, (v, f) in meshes.items():
        assert _volume(v, f) > 0, name
    params = ArmParameters.from_height()
    # limb segments run from the joint centre down -z to the next one, thicker near the shoulder
    # than at the elbow, and the forearm thicker at the elbow than at the wrist
    for name, length in (("upper_arm", params.upper_arm), ("forearm", params.forearm)):
        v = meshes[name][0]
        assert v[:, 2].max() < 0.04 and -length - 0.04 < v[:, 2].min() < -length
        radial = np.linalg.norm(v[:, :2], axis=1)
        top = radial[(v[:, 2] < -0.02 * length) & (v[:, 2] > -0.3 * length)].max()
        bottom = radial[(v[:, 2] <= -0.75 * length) & (v[:, 2] >= -length - 1e-9)].max()
        assert top > 1.1 * bottom, name
    # the hand: fingers down to the hand length, thumb forward (+x), the right palm toward +y
    v = meshes["hand_right"][0]
    assert v[:, 2].min() == pytest.approx(-params.hand, abs=0.01)
    assert v[:, 0].max() > -v[:, 0].min() + 0.02 and v[:, 1].max() > -v[:, 1].min()
    left = meshes["hand_left"][0]
    np.testing.assert_allclose(left, v * [1.0, -1.0, 1.0], atol=0.0)
    # the shoulder centres (level with the base origin) at mid-depth of the trunk, a few cm below its
    # top; the head above, with the nose in front
    trunk, head = meshes["thorax"][0], meshes["head"][0]
    assert trunk[:, 0].max() > 0.07 and trunk[:, 0].min() < -0.1 and abs(trunk[:, 0].max() + trunk[:, 0].min()) < 0.06
    assert 0.02 < trunk[:, 2].max() < 0.08 and trunk[:, 2].min() < -0.5
    width = trunk[:, 1].max() - trunk[:, 1].min()
    assert width < params.shoulder_width - 2 * 0.04  # the hanging arms clear the chest
    assert head[:, 2].max() == pytest.approx(1.75 - 0.818 * 1.75, abs=0.01)  # top of the head (Winter: shoulder at 0.818 H)
    nose = head[:, 0].argmax()
    assert head[nose, 0] > 0.11 and abs(head[nose, 1]) < 0.01 and 0.15 < head[nose, 2] < 0.22


def test_the_urdf_draws_the_meshes_scaled_to_its_segments(tmp_path):
    with pytest.raises(InputError, match="no shipped mesh"):
        from armik_pin.model.body_shapes import mesh_uri

        mesh_uri("tail")
    small = ArmParameters.from_height(1.5, side="left")
    root = ET.fromstring(generate_urdf(small))
    meshes = {link.get("name"): [(m.get("filename"), m.get("scale")) for m in link.iter("mesh")] for link in root.iter("link")}
    assert [Path(n).name for n, _ in meshes["thorax"]] == ["thorax.obj", "head.obj"]
    assert [Path(n).name for n, _ in meshes["hand_link"]] == ["hand_left.obj"]
    k = [float(x) for x in meshes["upper_arm"][0][1].split()]
    assert k == pytest.approx([small.upper_arm / ArmParameters.from_height().upper_arm] * 3, abs=1e-6)
    # the package:// names resolve from any folder (the URDF written elsewhere), no mesh is a box
    path = tmp_path / "left.urdf"
    path.write_text(generate_urdf(small))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        geom = ArmModel.from_urdf(path).build_visual_model()
    meshes = [o for o in geom.geometryObjects if "acc" not in o.name]
    # small enough: drawn as shipped (with their smooth normals), not re-exported and decimated
    assert [Path(o.meshPath).parent for o in meshes] == [MESH_DIR] * len(meshes) == [MESH_DIR] * 5
    assert obj_text(np.zeros((1, 3)), np.zeros((0, 3), dtype=int), "x").startswith("# x: generated")
