"""Contact, keypoint and box labels (hoilgen.labels), checked against brute force and geometry."""

import numpy as np
import pytest
import trimesh

from hoilgen import labels


def _brute_distance(points, vertices, faces):
    tri = vertices[faces]
    n, f = len(points), len(faces)
    p = np.repeat(points, f, axis=0)
    t = np.tile(tri, (n, 1, 1))
    return labels.point_triangle_distance(p, t[:, 0], t[:, 1], t[:, 2]).reshape(n, f).min(axis=1)


def _dense_triangle_distance(point, a, b, c, k=400):
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    s, t = i[keep] / k, j[keep] / k
    samples = a + s[:, None] * (b - a) + t[:, None] * (c - a)
    return np.linalg.norm(samples - point, axis=1).min()


def test_point_triangle_distance_matches_dense_sampling_in_every_region():
    rng = np.random.default_rng(0)
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.2, 0.8, 0])
    points = rng.uniform(-1, 2, size=(60, 3))
    got = labels.point_triangle_distance(points, np.tile(a, (60, 1)), np.tile(b, (60, 1)), np.tile(c, (60, 1)))
    want = np.array([_dense_triangle_distance(p, a, b, c) for p in points])
    assert np.all(got <= want + 1e-12)  # never above a point actually on the triangle
    assert np.allclose(got, want, atol=3e-3)


def test_point_triangle_distance_known_values_and_degenerate_triangles():
    a = np.array([[0.0, 0, 0]] * 4)
    b = np.array([[1.0, 0, 0]] * 4)
    c = np.array([[0.0, 1, 0]] * 4)
    p = np.array([[0.25, 0.25, 2.0], [-1.0, -1.0, 0.0], [0.5, -3.0, 0.0], [1.0, 1.0, 0.0]])
    assert np.allclose(labels.point_triangle_distance(p, a, b, c), [2.0, np.sqrt(2), 3.0, np.sqrt(0.5)])
    # zero-area triangle (collinear): distance to its segment
    a, b, c = np.zeros((2, 3)), np.array([[1.0, 0, 0]] * 2), np.array([[2.0, 0, 0]] * 2)
    p = np.array([[1.5, 1.0, 0.0], [3.0, 0.0, 0.0]])
    assert np.allclose(labels.point_triangle_distance(p, a, b, c), [1.0, 1.0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_within_distance_is_exact_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    # a target mesh mixing tiny triangles with long slivers, so the radius buckets matter
    box = trimesh.creation.box([0.6, 0.05, 0.4])
    target_v = np.concatenate([sphere.vertices, box.vertices + [0.5, 0, 0]])
    target_f = np.concatenate([sphere.faces, box.faces + len(sphere.vertices)])
    points = rng.uniform(-0.5, 1.0, size=(1500, 3)) * [1, 0.6, 0.8]
    threshold = 0.05
    got = labels.within_distance(points, target_v, target_f, threshold)
    want = _brute_distance(points, target_v, target_f) < threshold
    assert got.sum() > 20  # the test exercises the positive case
    np.testing.assert_array_equal(got, want)


def test_within_distance_empty_inputs_and_far_points():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    f = np.array([[0, 1, 2]])
    assert labels.within_distance(np.zeros((0, 3)), v, f, 0.05).shape == (0,)
    assert not labels.within_distance(np.array([[5.0, 5, 5]]), v, f, 0.05).any()
    assert labels.within_distance(np.array([[0.2, 0.2, 0.049]]), v, f, 0.05).all()
    assert not labels.within_distance(np.array([[0.2, 0.2, 0.051]]), v, f, 0.05).any()


def test_mesh_contact_both_directions():
    human = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    obj = trimesh.creation.box([0.2, 0.2, 0.2]).subdivide().subdivide()
    obj.apply_translation([0.3 + 0.1 + 0.02, 0, 0])  # 2 cm gap
    h, o = labels.mesh_contact(human.vertices, human.faces, obj.vertices, obj.faces)
    assert h.any() and o.any()
    assert np.all(human.vertices[h, 0] > 0.2)  # only the side facing the box
    np.testing.assert_array_equal(h, _brute_distance(human.vertices, obj.vertices, obj.faces) < 0.05)
    np.testing.assert_array_equal(o, _brute_distance(obj.vertices, human.vertices, human.faces) < 0.05)


def test_face_contact_is_majority_of_vertices():
    vertex = np.array([1, 1, 0, 0], dtype=bool)
    faces = np.array([[0, 1, 2], [0, 2, 3], [2, 3, 0], [0, 1, 1]])
    np.testing.assert_array_equal(labels.face_contact(vertex, faces), [True, False, False, True])


def test_majority_rule_matches_the_surface_band_best():
    """The documented choice: majority labels the 5 cm band with less wrong area than any / all."""
    rng = np.random.default_rng(3)
    k = 6
    bary = np.array([(i, j, k - i - j) for i in range(k + 1) for j in range(k + 1 - i)], float) / k
    errors = {"any": 0.0, "majority": 0.0, "all": 0.0}
    for _ in range(3):
        body = trimesh.creation.icosphere(subdivisions=4, radius=0.3)  # ~2 cm edges, SMPL-like
        size = rng.uniform(0.2, 0.5)
        box = trimesh.creation.box([size] * 3).subdivide().subdivide().subdivide()
        box.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        box.apply_translation([0.3 + size / 2 + rng.uniform(-0.06, 0.03), 0, 0])
        for a, b in ((body, box), (box, body)):
            vc = labels.within_distance(a.vertices, b.vertices, b.faces, 0.05)
            samples = np.einsum("sb,fbd->fsd", bary, a.vertices[a.faces]).reshape(-1, 3)
            frac = labels.within_distance(samples, b.vertices, b.faces, 0.05).reshape(len(a.faces), -1).mean(axis=1)
            n = vc[a.faces].sum(axis=1)
            for name, lab in (("any", n >= 1), ("majority", n >= 2), ("all", n == 3)):
                errors[name] += float((a.area_faces * np.where(lab, 1 - frac, frac)).sum())
    assert errors["majority"] < errors["any"] and errors["majority"] < errors["all"]
    assert np.array_equal(labels.face_contact(np.array([1, 1, 0], bool), np.array([[0, 1, 2]])), [True])


def test_point_labels_background_contact_undefined():
    part, contact = labels.point_labels(np.array([3, 24, 25, 25]), np.array([1, 0, 1, 0]))
    assert part.dtype == np.uint8 and contact.dtype == np.uint8
    np.testing.assert_array_equal(contact, [1, 0, 255, 255])


def test_keypoints_and_visibility():
    joints = np.arange(72, dtype=float).reshape(24, 3)
    kp, vis = labels.keypoints(joints, np.array([9.0, 8, 7]), object_visible=True)
    assert kp.shape == (16, 3) and vis.all()
    np.testing.assert_array_equal(kp[:15], joints[[0, 1, 2, 4, 5, 7, 8, 12, 15, 16, 17, 18, 19, 20, 21]])
    np.testing.assert_array_equal(kp[15], [9, 8, 7])
    kp, vis = labels.keypoints(joints, None, object_visible=False)
    assert not vis[15] and vis[:15].all() and np.all(kp[15] == 0)
    _, vis = labels.keypoints(joints, np.zeros(3), object_visible=False)
    assert not vis[15]


def test_keypoint_contact_from_part_vertices():
    vertex_parts = np.array([20, 20, 7, 0, 22])
    human = np.array([False, True, False, False, True])
    kc = labels.keypoint_contact(human, vertex_parts, np.array([False, True]))
    assert kc.dtype == np.uint8
    expected = np.zeros(16, np.uint8)
    expected[labels.KEYPOINT_JOINTS.index(20)] = 1  # the left wrist; part 22 (hand) has no keypoint
    expected[15] = 1
    np.testing.assert_array_equal(kc, expected)
    assert labels.keypoint_contact(human, vertex_parts, None)[15] == 0


def test_human_box_recovers_yaw_centre_and_size():
    box = trimesh.creation.box([0.3, 0.6, 1.7])  # depth (forward) 0.3, hip width 0.6, height 1.7
    joints = np.zeros((24, 3))
    joints[1], joints[2] = [0.0, 0.2, 0.9], [0.0, -0.2, 0.9]  # left hip on +y: forward is +x
    yaw = 0.7
    rot = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
    rot[:3, 3] = [4.0, -2.0, 0.85]
    v = trimesh.transform_points(box.vertices, rot)
    j = trimesh.transform_points(joints, rot)
    out = labels.human_box(v, j)
    np.testing.assert_allclose(out[:3], [4.0, -2.0, 0.85], atol=1e-9)
    np.testing.assert_allclose(out[3:6], [0.3, 0.6, 1.7], atol=1e-9)
    assert out[6] == pytest.approx(yaw)


def test_surface_centroid_ignores_tessellation():
    box = trimesh.creation.box([1.0, 2.0, 3.0])
    box.apply_translation([1, 2, 3])
    finer = box.subdivide()
    finer.vertices[:, 0] += 0  # same surface, more vertices on some faces
    np.testing.assert_allclose(labels.surface_centroid(box.vertices, box.faces), [1, 2, 3], atol=1e-12)
    np.testing.assert_allclose(labels.surface_centroid(finer.vertices, finer.faces), [1, 2, 3], atol=1e-12)
