"""Reachable faces (hoilgen.ray_reach): casting against them alone gives the same first hits as the
whole mesh, under grid sensors of every kind, and the test keeps every face when it cannot decide."""

import numpy as np
import pytest
import trimesh

from hoilgen import raycast, scene, sensors
from hoilgen.placement import Box
from hoilgen.ray_reach import reachable_faces


def _body_like(centre, scale=1.0) -> trimesh.Trimesh:
    """A closed, non-convex, finely tessellated surface about a person's size: torso, head, an arm."""
    torso = trimesh.creation.capsule(height=0.9 * scale, radius=0.18 * scale, count=[48, 48])
    head = trimesh.creation.icosphere(subdivisions=4, radius=0.11 * scale)
    head.apply_translation([0.0, 0.0, 0.75 * scale])
    arm = trimesh.creation.capsule(height=0.6 * scale, radius=0.05 * scale, count=[24, 24])
    arm.apply_translation([0.0, 0.25 * scale, 0.1 * scale])
    mesh = trimesh.util.concatenate([torso, head, arm])
    mesh.apply_translation(centre)
    return mesh


def _rays(sensor, vertices, phase):
    lo, hi = vertices.min(axis=0) - 0.1, vertices.max(axis=0) + 0.1
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return sensors.sensor_rays(sensor, sensors.angular_window(corners, sensor, margin_deg=0.0), phase)


def _assert_same_hits(vertices, faces, candidates, rays):
    full = raycast.build_scene([(vertices, faces[candidates])]).cast(rays.origins, rays.directions)
    kept = reachable_faces(vertices, faces, candidates, rays.origins, rays.directions, rays.ring, min_faces=0)
    assert np.all(np.diff(kept) > 0) and np.isin(kept, candidates).all()  # a subset, in order
    part = raycast.build_scene([(vertices, faces[kept])]).cast(rays.origins, rays.directions)
    hit = full.hit
    assert hit.sum() >= 10
    np.testing.assert_array_equal(full.geometry, part.geometry)
    np.testing.assert_array_equal(candidates[full.face[hit]], kept[part.face[hit]])
    np.testing.assert_array_equal(full.t, part.t)
    return kept


SENSORS = {
    "uniform-64": sensors.uniform_sensor(64, (-25.0, 3.0)),
    "hdl64e": sensors.load_sensor("hdl64e"),  # two origin heights, per-laser azimuth offsets
    "vlp16": sensors.load_sensor("vlp16"),
    "os1-128": sensors.load_sensor("os1-128"),
}


@pytest.mark.parametrize("name", sorted(SENSORS))
@pytest.mark.parametrize("where", [(5.0, 0.5, -1.4), (12.0, -3.0, -1.6), (-19.0, 0.3, -1.2), (-1.5, -7.0, -1.0)])
def test_casting_only_the_reachable_faces_gives_the_same_first_hits(name, where):
    """Near and far, ahead, to the side and straight behind (azimuth ±180°, where angles wrap)."""
    sensor = SENSORS[name]
    mesh = _body_like(where)
    faces = np.asarray(mesh.faces)
    rng = np.random.default_rng(abs(hash((name, where))) % 2**32)
    for _ in range(3):
        rays = _rays(sensor, mesh.vertices, sensors.random_phase(sensor, rng))
        everything = np.arange(len(faces))
        kept = _assert_same_hits(mesh.vertices, faces, everything, rays)
        if np.hypot(*where[:2]) > 10:  # the test does prune: beams and columns lie wider apart than faces
            assert len(kept) < 0.6 * len(faces)
        facing = scene.visible_faces(mesh.vertices, faces, sensor.origin_offsets_m)
        _assert_same_hits(mesh.vertices, faces, facing, rays)


def test_large_faces_near_the_sensor_are_kept_where_rays_cross_them_between_their_corners():
    """A box of 1 m faces 2 m away: rays meet the faces far from any corner (the elevation bound must
    allow for the surface's curvature in slope space) and every such face stays."""
    sensor = sensors.uniform_sensor(32, (-30.0, 10.0))
    box = trimesh.creation.box(extents=[1.0, 1.2, 1.0])
    box.apply_translation([2.0, 0.2, -0.6])
    faces = np.asarray(box.faces)
    rays = _rays(sensor, box.vertices, 0.05)
    kept = _assert_same_hits(box.vertices, faces, np.arange(len(faces)), rays)
    assert len(kept) >= 2


def test_every_face_stays_when_the_test_cannot_decide():
    sensor = sensors.uniform_sensor(16, (-15.0, 15.0))
    around = _body_like((0.05, 0.0, -1.0))  # the mesh surrounds the rotation axis
    faces = np.asarray(around.faces)
    rays = sensors.sensor_rays(sensor, sensors.AngularWindow.full(), 0.0)
    everything = np.arange(len(faces))
    np.testing.assert_array_equal(
        reachable_faces(around.vertices, faces, everything, rays.origins, rays.directions, rays.ring, min_faces=0),
        everything)

    ahead = _body_like((6.0, 0.0, -1.0))
    rays = _rays(sensor, ahead.vertices, 0.0)
    moved = rays.origins + np.array([0.1, 0.0, 0.0], np.float32)  # origins off the axis: not the sensor frame
    everything = np.arange(len(ahead.faces))
    np.testing.assert_array_equal(
        reachable_faces(ahead.vertices, ahead.faces, everything, moved, rays.directions, rays.ring, min_faces=0),
        everything)


def test_a_small_mesh_is_kept_whole_and_a_large_one_tested():
    sensor = sensors.uniform_sensor(64, (-25.0, 3.0))
    mesh = _body_like((14.0, 0.0, -1.0))
    faces = np.asarray(mesh.faces)
    rays = _rays(sensor, mesh.vertices, 0.0)
    few = np.arange(100)
    np.testing.assert_array_equal(reachable_faces(mesh.vertices, faces, few, rays.origins, rays.directions,
                                                  rays.ring), few)
    assert len(reachable_faces(mesh.vertices, faces, np.arange(len(faces)), rays.origins, rays.directions,
                               rays.ring)) < 0.6 * len(faces)


def test_no_rays_reach_nothing_and_no_candidates_stay_none():
    mesh = _body_like((6.0, 0.0, -1.0))
    none = np.zeros((0, 3), np.float32)
    assert len(reachable_faces(mesh.vertices, mesh.faces, np.arange(10), none, none, np.zeros(0, np.uint16))) == 0
    rays = _rays(sensors.uniform_sensor(16, (-15.0, 15.0)), mesh.vertices, 0.0)
    assert len(reachable_faces(mesh.vertices, mesh.faces, np.zeros(0, np.int64), rays.origins, rays.directions,
                               rays.ring)) == 0


def test_a_mesh_between_two_beams_is_reached_by_no_ray():
    """A thin horizontal strip 1.5 m long lying between two beams' cones: dropped whole."""
    sensor = sensors.uniform_sensor(8, (-14.0, 0.0))  # beams 2 degrees apart
    slope = np.tan(np.radians(-5.0))  # halfway between the -4 and -6 degree beams
    x = np.linspace(8.0, 9.5, 40)
    top = np.stack([x, np.zeros_like(x), slope * x], axis=1)
    bottom = top + np.array([0.0, 0.02, 0.0])
    vertices = np.concatenate([top, bottom])
    n = len(x)
    faces = np.array([[a, a + 1, n + a] for a in range(n - 1)] + [[a + 1, n + a + 1, n + a] for a in range(n - 1)])
    rays = _rays(sensor, vertices, 0.0)
    assert len(rays) > 0
    assert len(reachable_faces(vertices, faces, np.arange(len(faces)), rays.origins, rays.directions, rays.ring,
                               min_faces=0)) == 0


def test_boxes_out_of_view_are_left_out_and_boxes_a_ray_meets_are_kept():
    sensor = sensors.uniform_sensor(64, (-25.0, 3.0))
    person = _body_like((8.0, 0.0, -1.0))
    rays = _rays(sensor, person.vertices, 0.0)
    lo, hi = person.vertices.min(axis=0) - 0.1, person.vertices.max(axis=0) + 0.1
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    window = sensors.angular_window(corners, sensor, margin_deg=0.0)
    rng = np.random.default_rng(3)
    kept_any = dropped_any = False
    for _ in range(300):
        yaw = rng.uniform(-np.pi, np.pi)
        rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1.0]])
        centre = np.append(rng.uniform(-30, 30, 2), rng.uniform(-2, 2))
        if np.hypot(*centre[:2]) < 3:
            continue
        box = Box(centre=centre, rotation=rot, half=rng.uniform(0.2, 3.0, 3))
        seen = scene.box_in_view(box, sensor, window)
        met = np.isfinite(scene.intersect_box(rays.origins, rays.directions, box)).any()
        assert seen or not met
        kept_any |= seen
        dropped_any |= not seen
    assert kept_any and dropped_any


def test_a_beam_crossing_a_long_face_between_its_corners_keeps_it():
    """A 2 m strip 1 m below the sensor and 2 m ahead: its corners lie above the -25.5 degree beam (slope
    -0.447 at 2.24 m), its middle below it (-0.5 at 2 m). The beam meets only the strip's middle; the
    bound on the surface's curvature keeps both faces though no corner is near the beam."""
    sensor = sensors.uniform_sensor(2, (-25.5, -20.0))
    vertices = np.array([[2.0, -1.0, -1.0], [2.0, 1.0, -1.0], [2.05, 1.0, -1.0], [2.05, -1.0, -1.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    rays = _rays(sensor, vertices, 0.0)
    kept = _assert_same_hits(vertices, faces, np.arange(2), rays)
    np.testing.assert_array_equal(kept, [0, 1])
