"""The render stage profile (tests/bench/render_stages.py) on a few frames: it renders what render_shard
renders, and its figures have the promised structure and add up."""

import math

import zarr

from hoilgen import render
from hoilgen.plan import open_sensor, open_source, plan_shards
from hoilgen.workers import generator_attr
from tests.bench import render_stages
from tests.test_determinism import array_digest


def test_the_profiled_shard_is_the_rendered_shard(tmp_path):
    config = render_stages.configurations(6)["default"]
    source, sensor = open_source(config), open_sensor(config)
    (plan,) = plan_shards(source.sequences(), config.frames, config.shard_size)
    models = render.BodyModels(config.body_model)
    generator = generator_attr(config, plan, 1)
    profile = render_stages.Profile()
    render_stages.profile_shard(source, plan, config, sensor, tmp_path / "profiled.zarr", generator, models, profile)
    stats = render.render_shard(source, plan, config, sensor, tmp_path / "rendered.zarr", generator, models=models)
    assert array_digest(tmp_path / "profiled.zarr") == array_digest(tmp_path / "rendered.zarr")
    profiled, rendered = (dict(zarr.open_group(tmp_path / f"{n}.zarr", mode="r").attrs) for n in ("profiled", "rendered"))
    assert profiled == rendered
    assert len(profile.outcome) == 6 and profile.outcome.count("written") == stats.written
    assert all(len(v) == 6 for v in profile.seconds.values())


def test_the_profile_has_every_stage_and_adds_up():
    config = render_stages.configurations(6)["like_for_like"]
    figures = render_stages.profile_config(config, rounds=1)
    assert figures["frames"] == 6 == figures["written"] + sum(figures["skipped"].values())
    assert list(figures["stages_ms"]) == list(render_stages.STAGES)
    written = figures["written"] > 0
    for stage, ms in figures["stages_ms"].items():
        assert ms["mean"] > 0, stage
        if written:
            assert 0 < ms["median"] <= ms["p90"], stage
    assert math.isclose(figures["sum_of_stage_means_ms"], sum(ms["mean"] for ms in figures["stages_ms"].values()),
                        abs_tol=0.01)
    parts = figures["parts_ms"]
    assert set(parts) == {p for names in render_stages.PARTS.values() for p in names}
    assert math.isclose(parts["lbs"]["mean"] + parts["clothing"]["mean"], figures["stages_ms"]["posing"]["mean"],
                        abs_tol=0.01)
    assert all(parts[p]["mean"] > 0 for p in render_stages.PARTS["scan"])
    # the stages are what render_shard does, so they take about its time (loose: the machine is shared)
    assert 0.2 < figures["profile_over_render_shard"] < 5
    assert figures["render_shard_frames_per_s"] > 0 and figures["rays_per_frame_median"] > 0
