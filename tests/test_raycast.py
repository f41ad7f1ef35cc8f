"""Ray-casting backends: the same first hits (face ids, distances) on both, exact closest points, errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import trimesh

from hoilgen.errors import UserError
from hoilgen.raycast import (
    BACKENDS,
    InvalidMeshError,
    available_backends,
    build_scene,
    closest_point_on_triangles,
)

BOTH = pytest.mark.skipif(set(available_backends()) != set(BACKENDS), reason="needs both backends")


def _occluded_scene():
    """A box in front of a sphere (seen from the origin along +x), and a ground plane under both."""
    box = trimesh.creation.box(extents=(0.4, 0.8, 0.8))
    box.apply_translation((5.0, 0.0, 0.6))
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.8)
    sphere.apply_translation((8.0, 0.3, 0.8))
    ground = (np.array([[-30, -30, -0.5], [30, -30, -0.5], [30, 30, -0.5], [-30, 30, -0.5]], float),
              np.array([[0, 1, 2], [0, 2, 3]]))
    return [(box.vertices, box.faces), (sphere.vertices, sphere.faces), ground]


def _rays(n_az: int = 240, n_el: int = 90):
    az = np.radians(np.linspace(-25, 25, n_az))
    el = np.radians(np.linspace(-20, 25, n_el))
    a, e = np.meshgrid(az, el)
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)
    o = np.zeros_like(d)
    o[:, 2] = 0.6
    return o.astype(np.float32), d.astype(np.float32)


@BOTH
def test_both_backends_agree_on_faces_and_distances_with_occlusion_and_misses():
    meshes = _occluded_scene()
    origins, directions = _rays()
    a = build_scene(meshes, backend="open3d").cast(origins, directions)
    b = build_scene(meshes, backend="embree").cast(origins, directions)
    for g in (-1, 0, 1, 2):
        assert (a.geometry == g).sum() > 50, f"the scene exercises geometry {g} (misses are -1)"
    np.testing.assert_array_equal(a.geometry, b.geometry)
    np.testing.assert_array_equal(a.face, b.face)
    hit = a.hit
    np.testing.assert_allclose(a.t[hit], b.t[hit], atol=1e-4)
    assert np.all(np.isinf(a.t[~hit])) and np.all(np.isinf(b.t[~hit])) and np.all(a.face[~hit] == -1)


@pytest.mark.parametrize("backend", available_backends())
def test_first_hit_is_the_nearest_surface(backend):
    scene = build_scene(_occluded_scene(), backend=backend)
    origins = np.array([[0, 0, 0.6], [0, 0.3, 1.5], [0, 0, 0.6], [0, 0, 0.6]], np.float32)
    targets = np.array([[8, 0.3, 0.6], [8, 0.3, 1.5], [3, 0, -0.5], [1, 0, 5]], np.float32)
    d = targets - origins
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hits = scene.cast(origins, d)
    np.testing.assert_array_equal(hits.geometry, [0, 1, 2, -1])  # box occludes sphere; above the box: sphere
    assert hits.t[0] == pytest.approx(np.hypot(4.8, 0.3 * 4.8 / 8), abs=1e-4)  # enters the box face x = 4.8
    assert hits.t[2] == pytest.approx(np.hypot(3, 1.1), abs=1e-4)  # ground, straight line
    assert hits.t.dtype == np.float32 and hits.geometry.dtype == hits.face.dtype == np.int32


@pytest.mark.parametrize("backend", available_backends())
def test_closest_points_are_exact_and_respect_max_distance(backend):
    meshes = _occluded_scene()
    scene = build_scene(meshes, backend=backend)
    vertices, faces = meshes[1]
    q = np.random.default_rng(0).normal((8.0, 0.3, 0.8), 0.7, (400, 3))
    tri = vertices[faces]
    p = np.repeat(q, len(faces), axis=0)
    cp = closest_point_on_triangles(p, *(np.tile(tri[:, i], (len(q), 1)) for i in range(3)))
    brute = np.sqrt(((cp - p) ** 2).sum(1)).reshape(len(q), len(faces)).min(axis=1)
    closest = scene.closest(q, 1)
    np.testing.assert_allclose(closest.distance, brute, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(closest.point - q, axis=1), closest.distance, atol=1e-5)
    on_face = closest_point_on_triangles(q.astype(np.float64), *(tri[closest.face, i] for i in range(3)))
    np.testing.assert_allclose(on_face, closest.point, atol=1e-5)
    near = scene.closest_distance(q, 1, max_distance=0.1)
    np.testing.assert_allclose(near[brute <= 0.099], brute[brute <= 0.099], atol=1e-5)
    assert np.all(np.isinf(near[brute > 0.101]))
    ground = scene.closest_distance(np.array([[0.0, 0.0, 2.0], [25.0, 25.0, -3.0]]), 2)
    np.testing.assert_allclose(ground, [2.5, 2.5], atol=1e-5)


def test_closest_point_on_triangles_covers_every_voronoi_region():
    rng = np.random.default_rng(1)
    a, b, c = (rng.normal(size=(300, 3)) for _ in range(3))
    p = rng.normal(size=(300, 3)) * 2
    exact = np.linalg.norm(closest_point_on_triangles(p, a, b, c) - p, axis=1)
    u = rng.random((4000, 2))
    u[u.sum(1) > 1] = 1 - u[u.sum(1) > 1]
    samples = a[:, None] + (b - a)[:, None] * u[None, :, :1] + (c - a)[:, None] * u[None, :, 1:]
    sampled = np.linalg.norm(samples - p[:, None], axis=2).min(axis=1)
    assert np.all(sampled >= exact - 1e-9) and np.all(sampled - exact < 0.1)
    corner = closest_point_on_triangles(np.array([[-1.0, -1, 0]]), np.zeros((1, 3)), np.array([[1.0, 0, 0]]),
                                        np.array([[0.0, 1, 0]]))
    np.testing.assert_allclose(corner, [[0, 0, 0]])


def test_backend_choice_and_errors(monkeypatch):
    assert "embree" in available_backends()
    with pytest.raises(UserError, match="unknown ray-casting backend 'optix'"):
        build_scene([], backend="optix")
    monkeypatch.setitem(sys.modules, "open3d", None)  # import open3d now fails, as without libusb
    assert available_backends() == ("embree",)
    assert build_scene(_occluded_scene()).backend == "embree"
    with pytest.raises(UserError, match="'open3d' is not available here .*available: embree"):
        build_scene([], backend="open3d")


@pytest.mark.parametrize("backend", available_backends())
def test_bad_meshes_and_empty_inputs(backend):
    good_v = np.eye(3)
    with pytest.raises(InvalidMeshError, match="mesh 1: vertices must be finite"):
        build_scene([(good_v, [[0, 1, 2]]), (np.full((3, 3), np.nan), [[0, 1, 2]])], backend=backend)
    with pytest.raises(InvalidMeshError, match="face indices"):
        build_scene([(good_v, [[0, 1, 3]])], backend=backend)
    scene = build_scene([(np.zeros((0, 3)), np.zeros((0, 3), int)), (good_v, [[0, 1, 2]])], backend=backend)
    hits = scene.cast(np.array([[0.2, 0.2, -1.0]]), np.array([[0.0, 0.0, 1.0]]))
    assert hits.geometry.tolist() == [1] and hits.t[0] == pytest.approx(1.0 + 0.6 / 1.0, abs=1e-5)
    assert len(scene.cast(np.zeros((0, 3)), np.zeros((0, 3))).t) == 0
    assert np.isinf(scene.closest_distance(np.zeros((2, 3)), 0)).all()
    assert len(build_scene([], backend=backend).cast(np.zeros((3, 3)), np.ones((3, 3))).t) == 3
    with pytest.raises(IndexError):
        scene.closest(np.zeros((1, 3)), 2)


def test_importing_raycast_does_not_import_open3d():
    code = "import sys, hoilgen, hoilgen.raycast, hoilgen.sensors, hoilgen.shards; print('open3d' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
