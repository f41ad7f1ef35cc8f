"""Occluders stand between sensor and person, off the person's path and the sensor's, and hide part of them."""

import numpy as np
import pytest

from hoilgen import placement as pl
from hoilgen.occluders import KINDS, OccluderConfig, place_occluders
from hoilgen.scene import intersect_box


def _path(rng):
    start = rng.uniform(-2, 2, size=2)
    return start + np.linspace(0, 1, 30)[:, None] * rng.uniform(-3, 3, size=2)


@pytest.mark.parametrize("seed", range(40))
def test_occluders_stand_on_the_line_of_sight_off_both_paths(seed):
    rng = np.random.default_rng(seed)
    path = _path(rng)
    placement = pl.place_sequence(rng, pl.PlacementConfig(range_min=8.0, range_max=25.0), path, 3.0)
    found = place_occluders(np.random.default_rng(seed + 100), OccluderConfig(prob=1.0, max_count=3),
                            placement, path, 3.0)
    sight = placement.centre - placement.sensor_mid
    for occluder in found:
        assert occluder.kind in KINDS and occluder.material == KINDS[occluder.kind][0]
        xy = occluder.box.centre[:2]
        radius = float(np.hypot(*occluder.box.half[:2]))
        assert np.linalg.norm(path - xy, axis=1).min() > radius + pl.BODY_REACH
        along = float((xy - placement.sensor_mid) @ sight) / float(sight @ sight)
        assert 0.25 <= along <= 0.85
        bottom = occluder.box.centre[2] - occluder.box.half[2]
        assert bottom < float(placement.ground.height(xy))  # sunk into the ground, no gap


def test_no_occluders_at_probability_zero_and_the_same_stream_gives_the_same_ones():
    rng = np.random.default_rng(1)
    path = _path(rng)
    placement = pl.place_sequence(rng, pl.PlacementConfig(), path, 2.0)
    assert place_occluders(np.random.default_rng(5), OccluderConfig(prob=0.0), placement, path, 2.0) == ()
    a = place_occluders(np.random.default_rng(5), OccluderConfig(prob=1.0), placement, path, 2.0)
    b = place_occluders(np.random.default_rng(5), OccluderConfig(prob=1.0), placement, path, 2.0)
    assert [o.kind for o in a] == [o.kind for o in b]
    assert all(np.array_equal(x.box.centre, y.box.centre) for x, y in zip(a, b))


def test_occluders_hide_part_of_the_person_in_some_sequences():
    hidden = []
    for seed in range(60):
        rng = np.random.default_rng(seed)
        path = np.zeros((2, 2)) + rng.uniform(-1, 1, size=2)
        placement = pl.place_sequence(rng, pl.PlacementConfig(range_min=10.0, range_max=20.0, moving_prob=0.0),
                                      path, 1.0)
        found = place_occluders(np.random.default_rng(seed), OccluderConfig(prob=1.0), placement, path, 1.0)
        origin = np.array([*placement.sensor_mid, placement.mount_height])
        targets = np.array([[*path[0], z] for z in np.linspace(0.2, 1.7, 16)])
        d = targets - origin
        t_person = np.linalg.norm(d, axis=1)
        d /= t_person[:, None]
        blocked = np.zeros(len(d), bool)
        for o in found:
            blocked |= intersect_box(np.repeat(origin[None], len(d), 0), d, o.box) < t_person
        hidden.append(blocked.mean())
    hidden = np.array(hidden)
    assert (hidden == 0).any() and ((hidden > 0) & (hidden < 1)).any()


def test_the_config_is_checked():
    with pytest.raises(ValueError):
        OccluderConfig(prob=1.5)
    with pytest.raises(ValueError):
        OccluderConfig(max_count=0)


def _pedestrians(count):
    """Pedestrian occluders drawn from many sequences' streams (every kind is drawn; keep the pedestrians)."""
    out = []
    for seed in range(400):
        rng = np.random.default_rng(seed)
        path = _path(rng)
        placement = pl.place_sequence(rng, pl.PlacementConfig(range_min=8.0, range_max=25.0), path, 3.0)
        for o in place_occluders(np.random.default_rng(seed), OccluderConfig(prob=1.0, max_count=2), placement,
                                 path, 3.0):
            if o.kind == "pedestrian":
                out.append((o, placement))
        if len(out) >= count:
            return out
    raise AssertionError("no pedestrians drawn")


def test_a_pedestrian_occluder_is_a_standing_body_on_the_ground():
    from hoilgen.body import load_body_model
    from hoilgen.occluders import FOOT_SINK, pedestrian_mesh

    for o, placement in _pedestrians(6):
        assert o.body is not None and o.body.sex in ("male", "female")
        model = load_body_model("open", gender=o.body.sex)
        v = pedestrian_mesh(o.body, model)
        assert v.shape == (int(model.faces.max()) + 1, 3)
        ground = float(placement.ground.height(o.body.foot[:2]))
        assert v[:, 2].min() == pytest.approx(ground - FOOT_SINK, abs=1e-9)  # soles on (just in) the ground
        stature = v[:, 2].max() - v[:, 2].min()
        assert 1.4 < stature < 2.05
        assert np.linalg.norm(v[:, :2].mean(axis=0) - o.body.foot[:2]) < 0.15  # standing over its foot point
        spread = np.ptp(v[:, :2] @ np.array([[np.cos(o.body.yaw)], [np.sin(o.body.yaw)]]), axis=0)[0]
        assert spread < 0.7  # arms at the sides (an A-pose spans over 1 m): shoulders and hands only


def test_rays_meet_a_pedestrian_occluder_as_background_in_front_of_the_person():
    """A pedestrian standing halfway along the line of sight: rays stop on its body (background, no face label),
    the person behind it loses those rays, and first_hits says the same as casting everything at once."""
    from dataclasses import replace

    from hoilgen import raycast, render, scene
    from hoilgen.occluders import OccluderBody, pedestrian_mesh
    from hoilgen.plan import RenderConfig, open_sensor
    from hoilgen.reflectivity import draw_reflectivity
    from hoilgen.sources.registry import open_source

    config = RenderConfig(dataset="road", frames=4, shard_size=4, seed=3, occluder_prob=0.0, range_min=8.0,
                          range_max=10.0)
    source, sensor = open_source(config.dataset, seed=config.seed), open_sensor(config)
    models = render.BodyModels("open")
    context, frames = render.sequence_context(source, next(iter(source.sequences())), 0, 4, config, sensor, models)
    placement = context.placement
    first = scene.frame_scene(next(iter(render.pose_frames(frames[:1], models))), None, context, sensor, config)
    person = first.sensor_pose[:3, :3] @ first.human_vertices.mean(axis=0) + first.sensor_pose[:3, 3]
    xy = 0.5 * (first.sensor_pose[:2, 3] + person[:2])  # halfway from the sensor to where the person stands
    body = OccluderBody(sex="male", betas=np.zeros(10), yaw=0.3,
                        foot=np.array([xy[0], xy[1], float(placement.ground.height(xy))]))
    model = models.open_body("male")
    mesh = scene.BackgroundMesh.of(pedestrian_mesh(body, model), model.faces, models.closed(model), "pedestrian")
    crowded = replace(context, background_meshes=(mesh,))
    met = hidden = 0
    for posed in render.pose_frames(frames, models):
        placed = scene.frame_scene(posed, None, crowded, sensor, config)
        assert placed.background_materials == ("pedestrian",)
        meshes, casts = scene.reached_meshes(placed)
        rays = placed.rays
        cast = raycast.build_scene(meshes, backend=config.backend).cast(rays.origins, rays.directions)
        hits = scene.merged_hits(placed, cast, casts)
        on_body = (cast.geometry >= 2) & (hits.t == cast.t.astype(np.float64))
        assert (hits.kind[on_body] == scene.HIT_BACKGROUND).all() and (hits.face[on_body] == -1).all()
        first = scene.first_hits(placed, config.backend)
        np.testing.assert_array_equal(first.kind, hits.kind)
        np.testing.assert_array_equal(first.t, hits.t)
        v, f, _ = placed.background_meshes[0]
        whole = raycast.build_scene([(placed.human_surface, placed.human_faces), (v, f)]).cast(
            rays.origins, rays.directions)
        np.testing.assert_array_equal(whole.geometry == 1, on_body)  # reach culling lost none of the body's hits
        reflectivity = draw_reflectivity(np.random.default_rng(0))  # what the sensor effects see there
        surface = scene.surface_hits(placed, rays.origins, rays.directions, config.backend, reflectivity)
        np.testing.assert_array_equal(surface.hits.kind, hits.kind)
        assert np.all(surface.reflectivity[on_body] == reflectivity.values["pedestrian"])
        assert np.all(surface.cos_incidence[on_body] > 0)
        alone = scene.first_hits(scene.frame_scene(posed, None, context, sensor, config), config.backend)
        hidden += int(((alone.kind == scene.HIT_HUMAN) & (hits.kind == scene.HIT_BACKGROUND)).sum())
        met += int(on_body.sum())
    assert met > 50 and hidden > 10
