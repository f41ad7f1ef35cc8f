"""Per-frame time of each render stage, beside ``render_shard``'s own rate on the same frames.

Two configurations (issue 13): ``like_for_like`` (DAPT's sensor: 64 beams over -10..+10 deg, 2650
columns, 5-20 m; human only, clothing as by default) and ``default`` (objects, walls, contact). Each
stage is timed by calling the public function :mod:`hoilgen.render` calls for it, in the order it calls
them, so the profile follows the renderer as its insides change:

- ``source``: :func:`hoilgen.render.sequence_context` (it reads the source's frames) and the shard's
  object templates, spread over the frames they serve;
- ``posing``: :func:`hoilgen.render.pose_frames` with the sequence's outfit, spread over its frames;
- ``scene``: :func:`hoilgen.scene.frame_scene` (placement, window, rays);
- ``scan``: :func:`hoilgen.render.scan` (BVH build, cast, background, noise, which rays give points);
- ``contact``: :func:`hoilgen.labels.vertex_contact`;
- ``record``: :func:`hoilgen.labels.frame_record` (labels, keypoints, the record);
- ``write``: :meth:`hoilgen.shards.ShardWriter.add`, with opening, describing and closing the shard
  spread over its frames.

``parts`` split two stages, each part timed by a separate call beside the stage (not counted in the
sum): ``lbs`` is posing without the outfit and ``clothing`` the rest of posing; ``reach``
(:func:`hoilgen.scene.reached_meshes`: which faces the rays can hit), ``bvh_build_and_cast``
(:mod:`hoilgen.raycast`'s ``build_scene`` and ``cast`` on those faces: Open3D builds the BVH inside the
first cast, so the two are one figure), ``background`` (:func:`hoilgen.scene.merged_hits`: the analytic
background and the merge) and ``noise`` (:func:`hoilgen.sensors.apply_sensor_noise`) are what ``scan`` does.

Each round profiles every frame, then renders the same frames with ``render_shard`` (the order
alternates between rounds); per frame and stage the fastest round counts, and ``render_shard`` its
fastest round. Median and p90 are over written frames; ``mean_ms`` is a stage's time over all frames
handled (skipped ones included), so the means add up to the profile's time per frame, shown beside
``render_shard``'s (``profile_over_render_shard`` near 1: the stages account for the render's time).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hoilgen import labels, raycast, render, scene, seeding, sensors
from hoilgen.errors import Skip
from hoilgen.frame import ObjectTemplate
from hoilgen.plan import RenderConfig, ShardPlan, open_sensor, open_source, plan_shards
from hoilgen.sequence_meta import sequence_entry
from hoilgen.shards import ShardWriter
from hoilgen.sources.base import Source
from hoilgen.workers import generator_attr

STAGES = ("source", "posing", "scene", "scan", "contact", "record", "write")
PARTS = {"posing": ("lbs", "clothing"), "scan": ("reach", "bvh_build_and_cast", "background", "noise")}


def configurations(frames: int) -> dict[str, RenderConfig]:
    """The two configurations of issue 13, ``frames`` frames in one shard."""
    backend = raycast.available_backends()[0]
    default = RenderConfig(dataset="behave", seed=1, frames=frames, shard_size=frames, backend=backend)
    like_for_like = replace(default, beams=64, vfov=(-10.0, 10.0), azimuth_step=360.0 / 2650, range_min=5.0,
                            range_max=20.0, object_prob=0.0, wall_prob=0.0, occluder_prob=0.0)
    return {"like_for_like": like_for_like, "default": default}


@dataclass
class Profile:
    """Seconds per frame and stage or part (NaN where a skipped frame never reached it), frame outcomes."""

    seconds: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k in STAGES + _part_names()})
    outcome: list[str] = field(default_factory=list)  # "written" or the skip reason
    rays: list[int] = field(default_factory=list)
    points: list[int] = field(default_factory=list)

    def frame(self, outcome: str, times: dict[str, float]) -> None:
        """Add one frame: its outcome and the seconds of the stages and parts it reached."""
        self.outcome.append(outcome)
        for key, values in self.seconds.items():
            values.append(times.get(key, np.nan))

    def arrays(self) -> dict[str, np.ndarray]:
        """Seconds per stage or part as arrays over the frames."""
        return {k: np.asarray(v, dtype=np.float64) for k, v in self.seconds.items()}


def _part_names() -> tuple[str, ...]:
    return tuple(p for parts in PARTS.values() for p in parts)


def _clock(fn: Callable[..., Any], *args: Any) -> tuple[Any, float]:
    start = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - start


def _timed_iter(items: Iterator[Any]) -> Iterator[tuple[Any, float]]:
    """Each item of ``items`` with the seconds its production took."""
    while True:
        start = time.perf_counter()
        try:
            item = next(items)
        except StopIteration:
            return
        yield item, time.perf_counter() - start


def _drain(items: Iterator[Any]) -> float:
    """Seconds to produce every item of ``items`` (none kept)."""
    start = time.perf_counter()
    for _ in items:
        pass
    return time.perf_counter() - start


def _scan_parts(placed: scene.Scene, context: scene.SequenceContext, sensor: sensors.Sensor, config: RenderConfig
                ) -> dict[str, float]:
    """The parts of :func:`hoilgen.render.scan`, each timed through the public function that does it."""
    rays, frame = placed.rays, placed.frame
    (meshes, casts), reach_s = _clock(scene.reached_meshes, placed)
    hits, cast_s = _clock(lambda: raycast.build_scene(meshes, config.backend, 1).cast(rays.origins, rays.directions))
    merged, background_s = _clock(scene.merged_hits, placed, hits, casts)
    noise = seeding.rng(config.seed, frame.dataset, frame.sequence, frame.frame_index, "noise")
    _, noise_s = _clock(sensors.apply_sensor_noise, sensor, rays, merged.t, noise, context.beam_bias)
    return {"reach": reach_s, "bvh_build_and_cast": cast_s, "background": background_s, "noise": noise_s}


def _profile_frame(posed: scene.PosedFrame, template: ObjectTemplate | None, object_id: int, closed: dict[str, bool],
                   context: scene.SequenceContext, sensor: sensors.Sensor, config: RenderConfig, n_betas: int,
                   writer: ShardWriter, times: dict[str, float], profile: Profile) -> str:
    """:func:`hoilgen.render.render_frame` and the writer's ``add`` for one posed frame, each stage's seconds
    into ``times``: "written" or the reason the frame was skipped."""
    try:
        placed, times["scene"] = _clock(scene.frame_scene, posed, template, context, sensor, config,
                                        template is not None and closed[template.name])
        times.update(_scan_parts(placed, context, sensor, config))
        (hits, ranges, keep), times["scan"] = _clock(render.scan, placed, context, sensor, config)
        contact, times["contact"] = _clock(labels.vertex_contact, placed, config.contact_threshold)
        record, times["record"] = _clock(labels.frame_record, posed, placed, hits, ranges, keep, contact,
                                         object_id, config.seed, n_betas)
    except Skip as skip:
        writer.skip(skip.reason)
        return skip.reason
    times["write"] = _clock(writer.add, record)[1]
    profile.rays.append(len(placed.rays))
    profile.points.append(record.n_points)
    return "written"


def profile_shard(source: Source, plan: ShardPlan, config: RenderConfig, sensor: sensors.Sensor, path: Path,
                  generator: dict[str, Any], models: render.BodyModels, profile: Profile) -> None:
    """Render one shard as :func:`hoilgen.render.render_shard` does (no sensor effects), timing each stage
    of each frame into ``profile``."""
    if sensor.effects.active:
        raise ValueError("the stage profile covers sensors without effects")
    first = len(profile.outcome)
    shard_s = 0.0  # spread over the shard's frames: templates (source), writer open/describe/close (write)
    sequences = []
    for piece in plan.slices:
        (context, frames), seconds = _clock(render.sequence_context, source, piece.ref, piece.start, piece.stop,
                                            config, sensor)
        sequences.append((context, frames, seconds / max(len(frames), 1)))
    start = time.perf_counter()
    names = sorted({f.object.template for context, frames, _ in sequences if context.object_kept
                    for f in frames if f.object is not None})
    templates = {name: source.template(name) for name in names}
    closed = {name: scene.is_closed(t.faces) for name, t in templates.items()}
    template_s = time.perf_counter() - start
    object_ids = {name: i for i, name in enumerate(names)}
    objects = {i: {"name": name, "category": templates[name].category} for name, i in object_ids.items()}
    n_betas = max((f.body.betas.size for _, frames, _ in sequences for f in frames), default=10)
    writer, open_s = _clock(lambda: ShardWriter(
        path, dataset=source.name, source=source.kind, sensor=sensor.to_dict(), fps=float(source.fps),
        generator=generator, objects=objects, n_betas=n_betas, intensity=False))
    shard_s += open_s
    for context, frames, source_s in sequences:
        valid = [f for f in frames if scene.finite(f.body.pose, f.body.betas, f.body.transl)]
        for _ in range(len(frames) - len(valid)):
            writer.skip("invalid_input")
            profile.frame("invalid_input", {"source": source_s})
        if not valid:
            continue
        outfit = render.sequence_outfit(config, context.ref, valid[0].body.gender)
        shown = next((f.object.template for f in valid if f.object is not None and context.object_kept), None)
        profile_name = context.ref.dataset if source.kind == "procedural" else None
        shard_s += _clock(lambda: writer.describe_sequence(context.ref.sequence, sequence_entry(
            context.ref, profile_name, valid[0], models(valid[0]), outfit,
            None if shown is None else templates[shown])))[1]
        lbs_s = _drain(render.pose_frames(valid, models, None)) / len(valid)
        done: list[tuple[str, dict[str, float]]] = []
        posing_s = 0.0
        for posed, seconds in _timed_iter(render.pose_frames(valid, models, outfit)):
            posing_s += seconds
            state = posed.frame.object
            template = templates[state.template] if state is not None and context.object_kept else None
            object_id = -1 if template is None else object_ids[template.name]
            times = {"source": source_s, "lbs": lbs_s}
            done.append((_profile_frame(posed, template, object_id, closed, context, sensor, config, n_betas,
                                        writer, times, profile), times))
        for outcome, times in done:
            times["posing"] = posing_s / len(valid)
            times["clothing"] = times["posing"] - times["lbs"]
            profile.frame(outcome, times)
    shard_s += _clock(writer.close)[1]
    seconds = profile.seconds
    n = len(profile.outcome) - first
    for i in range(first, len(profile.outcome)):
        seconds["source"][i] += template_s / n
        seconds["write"][i] = np.nansum([seconds["write"][i], shard_s / n])


def _render_shards(source: Source, plans: list[ShardPlan], config: RenderConfig, sensor: sensors.Sensor,
                   out: Path, models: render.BodyModels) -> tuple[float, int]:
    """Seconds for :func:`hoilgen.render.render_shard` on every plan, and the frames it handled."""
    frames = 0
    start = time.perf_counter()
    for plan in plans:
        stats = render.render_shard(source, plan, config, sensor, out / f"render-{plan.index}.zarr",
                                    generator_attr(config, plan, len(plans)), models=models)
        frames += stats.written + sum(stats.skipped.values())
    return time.perf_counter() - start, frames


def _profile_pass(source: Source, plans: list[ShardPlan], config: RenderConfig, sensor: sensors.Sensor,
                  out: Path, models: render.BodyModels) -> Profile:
    profile = Profile()
    for plan in plans:
        profile_shard(source, plan, config, sensor, out / f"profile-{plan.index}.zarr",
                      generator_attr(config, plan, len(plans)), models, profile)
    return profile


def _ms(values: np.ndarray, written: np.ndarray, n_frames: int) -> dict[str, float]:
    shown = values[written]
    shown = shown[np.isfinite(shown)]
    return {"median": round(1e3 * float(np.median(shown)), 3) if shown.size else None,
            "p90": round(1e3 * float(np.percentile(shown, 90)), 3) if shown.size else None,
            "mean": round(1e3 * float(np.nansum(values)) / max(n_frames, 1), 3)}


def profile_config(config: RenderConfig, rounds: int) -> dict[str, Any]:
    """The stage profile of ``config``'s frames beside ``render_shard`` on them, ``rounds`` interleaved rounds."""
    source, sensor = open_source(config), open_sensor(config)
    plans = plan_shards(source.sequences(), config.frames, config.shard_size)
    models = render.BodyModels(config.body_model)
    tmp = Path(tempfile.mkdtemp(prefix="bench-stages-"))
    try:
        warm = replace(config, frames=min(config.frames, 4), shard_size=min(config.frames, 4))
        warm_plans = plan_shards(source.sequences(), warm.frames, warm.shard_size)
        _profile_pass(source, warm_plans, warm, sensor, tmp / "warm", models)  # imports, body model, first BVH
        profiles, render_s = [], []
        for r in range(rounds):
            for step in (("profile", "render") if r % 2 == 0 else ("render", "profile")):
                out = tmp / f"{step}-{r}"
                if step == "profile":
                    profiles.append(_profile_pass(source, plans, config, sensor, out, models))
                else:
                    seconds, frames = _render_shards(source, plans, config, sensor, out, models)
                    render_s.append(seconds)
                shutil.rmtree(out, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    first = profiles[0]
    if any(p.outcome != first.outcome for p in profiles) or len(first.outcome) != frames:
        raise RuntimeError("profile rounds and render_shard handled different frames")
    best = {k: np.fmin.reduce([p.arrays()[k] for p in profiles]) for k in first.seconds}
    written = np.array([o == "written" for o in first.outcome])
    stages = {k: _ms(best[k], written, frames) for k in STAGES}
    parts = {k: _ms(best[k], written, frames) for k in _part_names()}
    profile_ms = sum(s["mean"] for s in stages.values())
    render_ms = 1e3 * min(render_s) / frames
    return {
        "frames": frames,
        "written": int(written.sum()),
        "skipped": dict(Counter(o for o in first.outcome if o != "written")),
        "rays_per_frame_median": float(np.median(first.rays)) if first.rays else 0.0,
        "points_per_frame_median": float(np.median(first.points)) if first.points else 0.0,
        "stages_ms": stages,
        "parts_ms": parts,
        "parts_of": {stage: list(names) for stage, names in PARTS.items()},
        "sum_of_stage_means_ms": round(profile_ms, 3),
        "render_shard_ms_per_frame": round(render_ms, 3),
        "render_shard_frames_per_s": round(1e3 / render_ms, 1),
        "profile_over_render_shard": round(profile_ms / render_ms, 3),
        "rounds": rounds,
    }


def run(quick: bool) -> dict:
    frames, rounds = (40, 1) if quick else (500, 3)
    out: dict[str, Any] = {name: profile_config(config, rounds) for name, config in configurations(frames).items()}
    out["measure"] = ("per-frame ms per stage: median and p90 over written frames, mean over all frames "
                      "(the means add up to sum_of_stage_means_ms); the fastest of the rounds per frame and stage")
    return out
