"""Per-sequence placement (hoilgen.placement): ranges, smooth sensor paths, walls and clutter kept clear."""

import numpy as np
import pytest

from hoilgen import placement as pl


def _path(n=50, length=2.0):
    t = np.linspace(0, 1, n)
    return np.stack([3.0 + length * t, -1.0 + 0.3 * t], axis=1)


@pytest.mark.parametrize("seed", range(20))
def test_range_height_and_smooth_sensor_path(seed):
    config = pl.PlacementConfig(range_min=5.0, range_max=25.0, moving_prob=0.5)
    path = _path()
    duration = 4.0
    p = pl.place_sequence(np.random.default_rng(seed), config, path, duration)
    times = np.linspace(0, duration, 41)
    poses = np.stack([p.sensor_pose(t) for t in times])
    # sensor -> world is rigid
    for pose in poses[::10]:
        np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-12)
    ranges = np.linalg.norm(poses[:, :2, 3] - p.centre, axis=1)
    assert np.all(ranges >= config.range_min - 1e-9) and np.all(ranges <= config.range_max + 1e-9)
    assert abs(np.linalg.norm(p.sensor_pose(p.mid_time)[:2, 3] - p.centre) - ranges[20]) < 1e-9
    # the mounting height holds above the (tilted) ground under the sensor
    heights = poses[:, 2, 3] - p.ground.height(poses[:, :2, 3])
    assert np.allclose(heights, p.mount_height)
    assert config.sensor_height[0] <= p.mount_height <= config.sensor_height[1]
    # a straight, constant-speed path: second differences vanish
    assert np.allclose(np.diff(poses[:, :3, 3], 2, axis=0), 0.0, atol=1e-9)
    # the ground stays near level and passes through the path centre
    assert np.degrees(np.arccos(p.ground.normal[2])) <= 3.0 * config.ground_tilt_deg + 1e-9
    assert p.ground.height(p.centre) == pytest.approx(0.0)


def test_same_generator_state_same_placement():
    config = pl.PlacementConfig(wall_prob=1.0, clutter_prob=1.0)
    a = pl.place_sequence(np.random.default_rng(7), config, _path(), 3.0)
    b = pl.place_sequence(np.random.default_rng(7), config, _path(), 3.0)
    np.testing.assert_array_equal(a.sensor_pose(1.3), b.sensor_pose(1.3))
    assert len(a.boxes) == len(b.boxes)
    for x, y in zip(a.boxes, b.boxes):
        np.testing.assert_array_equal(x.centre, y.centre)


def test_parked_sensor_does_not_move():
    config = pl.PlacementConfig(moving_prob=0.0)
    p = pl.place_sequence(np.random.default_rng(3), config, _path(), 10.0)
    np.testing.assert_array_equal(p.sensor_pose(0.0), p.sensor_pose(10.0))


@pytest.mark.parametrize("seed", range(30))
def test_walls_stay_behind_the_path_and_clutter_off_it(seed):
    config = pl.PlacementConfig(wall_prob=1.0, clutter_prob=1.0, clutter_max=3, range_min=5.0, range_max=8.0)
    path = _path()
    p = pl.place_sequence(np.random.default_rng(seed), config, path, 5.0)
    sensor_xy = np.stack([p.sensor_pose(t)[:2, 3] for t in np.linspace(0, 5.0, 11)])
    for box in p.boxes:
        # corners of the box footprint
        corners = np.array([[sx, sy] for sx in (-1, 1) for sy in (-1, 1)]) * box.half[:2]
        foot = corners @ box.rotation[:2, :2].T + box.centre[:2]
        gap = np.min(np.linalg.norm(foot[:, None] - path[None], axis=2))
        assert gap > 0.2  # never on the path (walls are 0.2 m or more beyond its edge)
        assert np.min(np.linalg.norm(sensor_xy - box.centre[:2], axis=1)) > np.hypot(*box.half[:2])
        # it reaches below the ground, so a slope shows no gap under it
        assert box.centre[2] - box.half[2] < p.ground.height(box.centre[:2])
    walls = [b for b in p.boxes if b.half[1] >= 2.0]
    for wall in walls:
        normal = wall.rotation[:2, 0]
        face = wall.centre[:2] - wall.half[0] * normal
        assert np.all((path - face) @ normal < 0) and np.all((sensor_xy - face) @ normal < 0)


def test_config_rejects_bad_ranges():
    with pytest.raises(ValueError):
        pl.PlacementConfig(range_min=10.0, range_max=5.0)
    with pytest.raises(ValueError):
        pl.PlacementConfig(sensor_height=(2.0, 1.0))
    with pytest.raises(ValueError):
        pl.PlacementConfig(wall_prob=1.5)
