"""Contact labelling (hoilgen.labels.within_distance / mesh_contact / vertex_contact) against a brute-force
float64 reference: on procedural frames of every profile the renderer draws contact for, and on hostile
geometry (touching at exactly the threshold, objects inside the body, degenerate and huge triangles,
far vertices, empty inputs, very large coordinates)."""

import numpy as np
import pytest
import trimesh

from hoilgen import labels
from hoilgen.plan import CONTACT_THRESHOLD, RenderConfig
from tests.bench.render import _geometries

PROFILES = ("behave", "chairs", "hodome", "omomo", "intercap")
_BLOCK = 1 << 20  # point-triangle pairs per block of the reference


def reference_within(points, vertices, faces, threshold):
    """Brute force: every point against every triangle by :func:`labels.point_triangle_distance`,
    skipping only pairs whose triangle's box grown by the threshold does not hold the point (their
    distance is at least the threshold, so they cannot decide anything)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64).reshape(-1, 3)]
    out = np.zeros(len(points), dtype=bool)
    if len(points) == 0 or len(tri) == 0:
        return out
    lo, hi = tri.min(axis=1) - threshold, tri.max(axis=1) + threshold
    keep = np.flatnonzero(np.all((points >= lo.min(axis=0)) & (points <= hi.max(axis=0)), axis=1))
    if len(keep) == 0:
        return out
    reach = np.all((hi >= points[keep].min(axis=0)) & (lo <= points[keep].max(axis=0)), axis=1)
    out[keep] = _pairs_within(points[keep], tri[reach], lo[reach], hi[reach], threshold)
    return out


def _pairs_within(points, tri, lo, hi, threshold):
    out = np.zeros(len(points), dtype=bool)
    if len(tri) == 0:
        return out
    step = max(1, _BLOCK // len(tri))
    for first in range(0, len(points), step):
        block = points[first:first + step]
        hold = np.all((block[:, None, :] >= lo[None]) & (block[:, None, :] <= hi[None]), axis=2)
        qi, fi = np.nonzero(hold)
        d = labels.point_triangle_distance(block[qi], tri[fi, 0], tri[fi, 1], tri[fi, 2])
        np.logical_or.at(out, first + qi, d < threshold)
    return out


def _check_both_ways(hv, hf, ov, of, threshold=CONTACT_THRESHOLD):
    human, obj = labels.mesh_contact(hv, hf, ov, of, threshold)
    np.testing.assert_array_equal(human, reference_within(hv, ov, of, threshold))
    np.testing.assert_array_equal(obj, reference_within(ov, hv, hf, threshold))
    return human, obj


def _frames(profile: str, n: int, every: int):
    """Every ``every``-th of the first ``n`` frames of a default render of ``profile`` that have an object."""
    config = RenderConfig(dataset=profile, frames=n, shard_size=n, seed=1)
    return [g for g in _geometries(config)[::every] if g.object_vertices is not None]


def _check_profile_frames(profile: str, n: int, every: int) -> int:
    frames = _frames(profile, n, every)
    assert frames, f"{profile}: no frame with an object"
    touching = 0
    for g in frames:
        human, obj = labels.vertex_contact(g, CONTACT_THRESHOLD)
        np.testing.assert_array_equal(human, reference_within(g.human_vertices, g.object_vertices, g.object_faces,
                                                              CONTACT_THRESHOLD))
        np.testing.assert_array_equal(obj, reference_within(g.object_vertices, g.human_vertices, g.human_faces,
                                                            CONTACT_THRESHOLD))
        touching += bool(human.any())
    return touching


@pytest.mark.parametrize("profile", PROFILES)
def test_procedural_frames_match_brute_force(profile):
    assert _check_profile_frames(profile, 240, 20) > 0  # the frames exercise contact, not only misses


@pytest.mark.slow
@pytest.mark.parametrize("profile", PROFILES)
def test_many_procedural_frames_match_brute_force(profile):
    assert _check_profile_frames(profile, 600, 6) > 0


def _plane(size: float, z: float = 0.0, n: int = 4):
    """A square of side ``size`` at height ``z``, cut into 2 n^2 triangles."""
    grid = trimesh.creation.box([size, size, 1e-3])
    square = trimesh.Trimesh(grid.vertices * [1, 1, 0] + [0, 0, z], grid.faces, process=True)
    for _ in range(max(0, int(np.log2(n)))):
        square = square.subdivide()
    return np.asarray(square.vertices), np.asarray(square.faces)


def test_touching_at_exactly_the_threshold_is_not_contact():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    f = np.array([[0, 1, 2]])
    t = CONTACT_THRESHOLD
    below = np.nextafter(t, 0.0)
    points = np.array([[0.2, 0.2, t], [0.2, 0.2, -t], [0.2, 0.2, below], [-t, 0.0, 0.0], [-below, 0.0, 0.0],
                       [0.5, -t, 0.0], [0.5, -below, 0.0]])
    got = labels.within_distance(points, v, f, t)
    np.testing.assert_array_equal(got, [False, False, True, False, True, False, True])
    np.testing.assert_array_equal(got, reference_within(points, v, f, t))


def test_object_inside_the_body():
    body = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    deep = trimesh.creation.box([0.1, 0.1, 0.1])  # 25 cm and more from the body surface
    h, o = _check_both_ways(body.vertices, body.faces, deep.vertices, deep.faces)
    assert not h.any() and not o.any()
    shallow = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    shallow.apply_translation([0.27, 0, 0])  # inside, its far side 2 cm under the body surface
    h, o = _check_both_ways(body.vertices, body.faces, shallow.vertices, shallow.faces)
    assert h.any() and o.any() and not o.all()


def test_degenerate_and_zero_area_triangles():
    rng = np.random.default_rng(5)
    v = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0],  # collinear
                  [0.0, 0.3, 0], [0.0, 0.3, 0], [0.0, 0.3, 0],  # one point three times
                  [0.5, 0.0, 0], [0.5, 0.0, 0], [0.6, 0.1, 0.0],  # two corners coincide
                  [0.0, 0.0, 0.4], [1.0, 0.0, 0.4], [0.5, 1e-9, 0.4]])  # a sliver
    f = np.arange(12).reshape(4, 3)
    points = rng.uniform([-0.1, -0.1, -0.1], [0.7, 0.4, 0.5], size=(3000, 3))
    got = labels.within_distance(points, v, f, CONTACT_THRESHOLD)
    assert got.sum() > 50
    np.testing.assert_array_equal(got, reference_within(points, v, f, CONTACT_THRESHOLD))


def test_huge_faces_beside_small_ones():
    rng = np.random.default_rng(6)
    big_v = np.array([[-500.0, -500, 0], [500, -500, 0], [0, 500, 0]])
    small = trimesh.creation.icosphere(subdivisions=3, radius=0.2)
    v = np.concatenate([big_v, small.vertices + [0, 0, 0.5]])
    f = np.concatenate([[[0, 1, 2]], small.faces + 3])
    points = np.concatenate([rng.uniform([-1, -1, -0.1], [1, 1, 0.8], size=(3000, 3)),
                             [[499.9, -499.99, 0.01], [0.0, 500.04, 0.0], [0.0, 500.06, 0.0]]])
    got = labels.within_distance(points, v, f, CONTACT_THRESHOLD)
    assert got[-3:].tolist() == [True, True, False]
    np.testing.assert_array_equal(got, reference_within(points, v, f, CONTACT_THRESHOLD))


def test_a_single_far_vertex_and_far_unused_vertices():
    v, f = _plane(0.4)
    far = np.concatenate([v, [[1e4, 1e4, 1e4]]])  # an unused vertex widens the mesh's box only
    points = np.array([[0.0, 0.0, 0.03], [0.0, 0.0, 0.07], [1e4, 1e4, 1e4 + 0.01]])
    got = labels.within_distance(points, far, f, CONTACT_THRESHOLD)
    np.testing.assert_array_equal(got, [True, False, False])
    lone = labels.within_distance(np.array([[1e4, 1e4, 1e4]]), v, f, CONTACT_THRESHOLD)
    np.testing.assert_array_equal(lone, [False])
    spike_v = np.concatenate([v, [[0.0, 0.0, 50.0]]])
    spike_f = np.concatenate([f, [[0, 1, len(v)]]])  # one triangle reaching 50 m up
    points = np.random.default_rng(7).uniform([-0.3, -0.3, -0.1], [0.3, 0.3, 50.1], size=(2000, 3))
    np.testing.assert_array_equal(labels.within_distance(points, spike_v, spike_f, CONTACT_THRESHOLD),
                                  reference_within(points, spike_v, spike_f, CONTACT_THRESHOLD))


def test_empty_inputs():
    v, f = _plane(0.4)
    none = np.zeros((0, 3))
    assert labels.within_distance(none, v, f, CONTACT_THRESHOLD).shape == (0,)
    assert not labels.within_distance(v, v, np.zeros((0, 3), dtype=np.int64), CONTACT_THRESHOLD).any()
    h, o = labels.mesh_contact(v, f, none, np.zeros((0, 3), dtype=np.int64))
    assert h.shape == (len(v),) and not h.any() and o.shape == (0,)


@pytest.mark.parametrize("offset", [1e3, 1e6])
def test_very_large_coordinates(offset):
    body = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    obj = trimesh.creation.box([0.2, 0.2, 0.2]).subdivide().subdivide()
    obj.apply_translation([0.3 + 0.1 + 0.02, 0, 0])
    shift = np.array([offset, -offset, 0.5 * offset])
    h, o = _check_both_ways(body.vertices + shift, body.faces, obj.vertices + shift, obj.faces)
    assert h.any() and o.any()


def test_random_scenes_match_brute_force():
    rng = np.random.default_rng(8)
    for _ in range(6):
        body = trimesh.creation.icosphere(subdivisions=3, radius=rng.uniform(0.2, 0.4))
        size = rng.uniform(0.1, 0.6, size=3)
        obj = trimesh.creation.box(size).subdivide()
        obj.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        obj.apply_translation(rng.normal(size=3) * 0.1 + [0.3 + size.max() / 2, 0, 0])
        _check_both_ways(body.vertices, body.faces, obj.vertices, obj.faces)
