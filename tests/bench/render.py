"""End-to-end render throughput beside its floor and a plain trimesh pipeline, measured side by side.

- ``end_to_end``: ``hoilgen render`` in a fresh process (1 and 2 workers) in the two configurations of
  issue 13 (:func:`tests.bench.render_stages.configurations`): the default command (64 beams over
  -25..+3 deg, objects, walls, contact; the top-level figures) and ``like_for_like`` (DAPT's sensor,
  64 beams over -10..+10 deg, 5-20 m, human only). Everything per frame is in: source frames, LBS,
  clothing, placement, rays, casting, background, noise, contact, labels, Zarr writing. Reported as
  wall-clock rate for N = 500 and 2N frames (start-up included) and as the marginal rate
  N / (t(2N) - t(N)), in which process start-up and imports cancel. Shards hold N / 2 frames, so both
  workers always have work. Each render runs twice; the faster run counts; the two configurations'
  renders alternate.
- ``floor`` (default configuration): for the same frames, only what no renderer can skip: a BVH of
  each frame's posed meshes (the whole clothed human and the object) and the cast of the frame's
  window rays, nothing else. ``first_hits_contact`` is what the floor was before issue 13, timed
  beside it: first hits (facing faces, analytic background) plus the contact distance queries.
  Both are measured in one spawned process (all N frames) and in two spawned processes
  side by side (the frames split by shard, as two render workers split them; both start together
  and the rate is N over the time until the last one finishes), so the 2-worker render is compared
  with what this machine's two cores deliver for the floor, not with twice one core. Each floor is
  timed in three rounds over the same prepared frames; the fastest round counts (a floor measured
  while another process used a core would flatter the renders).
- ``contact``: the two exact contact methods on the same frames: numpy point-triangle distances over
  KD-tree candidates (what the renderer uses) and Open3D ``compute_distance`` on per-mesh scenes
  (a separate scene per mesh, so casting and distances share each BVH); both means include building
  and casting the frame's BVH. ``without_bvh_median`` is the renderer's contact alone (and each of its
  two directions), per frame: the median over the frames of each frame's best of three rounds.
- ``trimesh``: a straightforward pipeline on a few of the frames: one trimesh mesh of human, object,
  ground and background boxes, ``mesh.ray.intersects_location`` and ``trimesh.proximity.closest_point``
  over all vertices both ways.
- ``memory``: RSS of the 1-worker 2N-frame render process, sampled while it runs: the peak of the
  last quarter of the run beside that of the second quarter (imports and the first shard done).

Renders, floors and the machine's load average are recorded in the order they ran, so a disturbed
run can be recognised; ``targets`` states each target, the figure it is judged on and whether it is met.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from hoilgen import labels, raycast, render, workers
from hoilgen.errors import Skip
from hoilgen.labels import vertex_contact
from hoilgen.plan import RenderConfig, RunOptions, open_sensor, plan_shards
from hoilgen.scene import Scene, first_hits, frame_scene, is_closed
from hoilgen.sources.registry import open_source
from tests.bench.render_stages import configurations

REPO = Path(__file__).parents[2]
RSS_POLL_S = 0.2


def _geometries(config: RenderConfig, shards: list[int] | None = None) -> list[Scene]:
    """Every frame of the render's ``shards`` (all by default) dressed, placed and rayed as the renderer
    does (not timed); frames the renderer skips at placement are left out."""
    source = open_source(config.dataset, body_model=config.body_model, seed=config.seed, **dict(config.source_options))
    sensor = open_sensor(config)
    models = render.BodyModels(config.body_model)
    out = []
    for plan in plan_shards(source.sequences(), config.frames, config.shard_size):
        if shards is not None and plan.index not in shards:
            continue
        for piece in plan.slices:
            context, frames = render.sequence_context(source, piece.ref, piece.start, piece.stop, config, sensor)
            if not frames:
                continue
            outfit = render.sequence_outfit(config, context.ref, frames[0].body.gender)
            for posed in render.pose_frames(frames, models, outfit):
                state = posed.frame.object
                template = source.template(state.template) if state is not None and context.object_kept else None
                closed = template is not None and is_closed(template.faces)
                try:
                    out.append(frame_scene(posed, template, context, sensor, config, closed))
                except Skip:
                    continue
    return out


def _floor_pass(geometries: list[Scene], config: RenderConfig) -> None:
    """The floor: a BVH of each frame's posed meshes (the whole clothed human and object) and the cast of
    the frame's rays, nothing else."""
    for g in geometries:
        meshes = [(g.human_surface, g.human_faces), *g.meshes[1:]]
        raycast.build_scene(meshes, backend=config.backend, threads=1).cast(g.rays.origins, g.rays.directions)


def _first_hits_contact_pass(geometries: list[Scene], config: RenderConfig) -> None:
    """What the floor used to be: first hits (facing faces, background) and the contact labels."""
    for g in geometries:
        first_hits(g, config.backend)
        vertex_contact(g, config.contact_threshold)


FLOOR_PASSES = {"floor": _floor_pass, "first_hits_contact": _first_hits_contact_pass}


def _floor_worker(config: RenderConfig, shards: list[int], rounds: int, barrier, results) -> None:
    """A spawned floor process: make its frames' geometry, warm up, then time each of
    :data:`FLOOR_PASSES` ``rounds`` times, each timing starting together with the other processes."""
    geometries = _geometries(config, shards)
    for timed in FLOOR_PASSES.values():
        timed(geometries[:4], config)  # imports, first BVH
    for r in range(rounds):
        for name, timed in FLOOR_PASSES.items():
            barrier.wait()
            start = time.perf_counter()  # CLOCK_MONOTONIC: comparable between processes
            timed(geometries, config)
            results.put((name, r, start, time.perf_counter(), len(geometries)))


def _floor(config: RenderConfig, groups: list[list[int]], rounds: int) -> tuple[dict[str, list[float]], int]:
    """Rates (frames/s) of each of :data:`FLOOR_PASSES`, one per round, with one spawned process per group
    of shards, all timed together: the frames of every group over the time from the common start to the
    last process's end."""
    context = multiprocessing.get_context("spawn")
    barrier, results = context.Barrier(len(groups)), context.Queue()
    with workers._child_environment():  # the environment render workers get
        processes = [context.Process(target=_floor_worker, args=(config, g, rounds, barrier, results)) for g in groups]
        for p in processes:
            p.start()
    spans = [results.get() for _ in range(rounds * len(FLOOR_PASSES) * len(processes))]
    for p in processes:
        p.join()
        if p.exitcode != 0:
            raise RuntimeError(f"a floor process failed (exit status {p.exitcode})")
    frames = sum(n for name, r, _, _, n in spans if r == 0 and name == "floor")
    rates: dict[str, list[float]] = {}
    for name in FLOOR_PASSES:
        for r in range(rounds):
            spans_r = [(s, e) for k, q, s, e, _ in spans if q == r and k == name]
            rates.setdefault(name, []).append(frames / (max(e for _, e in spans_r) - min(s for s, _ in spans_r)))
    return rates, frames


def _contact_open3d(g: Scene, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Contact through Open3D: one scene per mesh (cast on both, take the nearer), bbox-restricted
    ``compute_distance`` queries on the same scenes."""
    import open3d as o3d

    scenes = []
    for v, f in g.meshes:
        s = o3d.t.geometry.RaycastingScene(nthreads=1)
        s.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
        scenes.append(s)
    rays = o3d.core.Tensor(np.concatenate([g.rays.origins, g.rays.directions], axis=1))
    for s in scenes:
        s.cast_rays(rays, nthreads=1)
    (hv, _), (ov, _) = g.meshes
    result = []
    for points, target, s in ((hv, ov, scenes[1]), (ov, hv, scenes[0])):
        lo, hi = target.min(axis=0) - threshold, target.max(axis=0) + threshold
        near = np.flatnonzero(np.all((points >= lo) & (points <= hi), axis=1))
        flags = np.zeros(len(points), dtype=bool)
        if len(near):
            d = s.compute_distance(o3d.core.Tensor(points[near].astype(np.float32)), nthreads=1).numpy()
            flags[near[d < threshold]] = True
        result.append(flags)
    return result[0], result[1]


def _contact_numpy(g: Scene, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    raycast.build_scene(g.meshes, backend="open3d", threads=1).cast(g.rays.origins, g.rays.directions)
    return vertex_contact(g, threshold)


def _contact_alone_ms(frames: list[Scene], threshold: float, rounds: int) -> dict:
    """Per-frame milliseconds (median over ``frames``, each frame's best of ``rounds``) of
    :func:`vertex_contact` alone and of its two directions, interleaved frame by frame so that a
    load change hits all three alike."""
    calls = {
        "vertex_contact": lambda g: vertex_contact(g, threshold),
        "human_to_object": lambda g: labels.within_distance(g.human_vertices, g.object_vertices, g.object_faces, threshold),
        "object_to_human": lambda g: labels.within_distance(g.object_vertices, g.human_vertices, g.human_faces, threshold),
    }
    best = {name: [math.inf] * len(frames) for name in calls}
    for _ in range(rounds):
        for i, g in enumerate(frames):
            for name, call in calls.items():
                start = time.perf_counter()
                call(g)
                best[name][i] = min(best[name][i], time.perf_counter() - start)
    return {name: round(1e3 * statistics.median(times), 2) for name, times in best.items()}


def _trimesh_frame(g: Scene, threshold: float) -> None:
    import trimesh

    parts = [trimesh.Trimesh(v, f, process=False) for v, f in g.meshes]
    n = g.ground.normal
    u = np.cross(n, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    c = g.ground.point
    quad = np.array([c + 200 * (a * u + b * w) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    parts.append(trimesh.Trimesh(quad, [[0, 1, 2], [0, 2, 3]], process=False))
    for box in g.boxes:
        mesh = trimesh.creation.box(extents=2 * box.half)
        transform = np.eye(4)
        transform[:3, :3], transform[:3, 3] = box.rotation, box.centre
        parts.append(mesh.apply_transform(transform))
    everything = trimesh.util.concatenate(parts)
    everything.ray.intersects_location(g.rays.origins, g.rays.directions, multiple_hits=False)
    if len(g.meshes) == 2:
        human, obj = parts[0], parts[1]
        _, d_h, _ = trimesh.proximity.closest_point(obj, human.vertices)
        _, d_o, _ = trimesh.proximity.closest_point(human, obj.vertices)
        labels.face_contact(d_h < threshold, human.faces)


def _rss_mb(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/statm") as fh:
            pages = int(fh.read().split()[1])
    except OSError:
        return None
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _sensor_flags(config: RenderConfig) -> list[str]:
    """The command-line flags of ``config``'s sensor and scene options (``--flag=value``: a pair such as
    ``--vfov=-10.0,10.0`` must not read as a flag)."""
    flags = [] if config.beams is None else [f"--beams={config.beams}"]
    for name in ("vfov", "azimuth_step", "range_min", "range_max", "object_prob", "wall_prob", "occluder_prob"):
        value = getattr(config, name)
        text = ",".join(map(repr, value)) if isinstance(value, tuple) else repr(value)
        flags.append(f"--{name.replace('_', '-')}={text}")
    return flags


def _cli_render(config: RenderConfig, out: Path, n_workers: int) -> tuple[float, list[float]]:
    """Seconds for ``hoilgen render`` as a user runs it (a fresh process: imports, source, writing),
    and the render process's RSS (MB) sampled every :data:`RSS_POLL_S` seconds."""
    argv = ["render", "--dataset", config.dataset, "--frames", str(config.frames), "--shard-size",
            str(config.shard_size), "--seed", str(config.seed), "--backend", config.backend,
            "--workers", str(n_workers), "--out", str(out), *_sensor_flags(config)]
    code = "import sys; from hoilgen.cli import main; main(sys.argv[1:])"
    rss: list[float] = []
    start = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-c", code, *argv], stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, cwd=REPO)
    while process.poll() is None:
        sample = _rss_mb(process.pid)
        if sample is not None:
            rss.append(sample)
        time.sleep(RSS_POLL_S)
    elapsed = time.perf_counter() - start
    if process.returncode != 0:
        raise RuntimeError(f"hoilgen render failed: {process.stderr.read().decode()[-2000:]}")
    return elapsed, rss


def _target(target: float, measured: float, judged_on: str) -> dict:
    return {"target": target, "measured": round(measured, 3), "judged_on": judged_on, "met": bool(measured >= target)}


def _rates(wall: dict[tuple[str, int, int], float], name: str, n_frames: int) -> tuple[dict, dict]:
    """Wall-clock rates (workers -> frames -> frames/s) and marginal rates (workers -> frames/s) of one
    configuration's renders of ``n_frames`` and twice as many frames."""
    wall_fps = {n: {f: f / wall[name, n, f] for f in (n_frames, 2 * n_frames)} for n in (1, 2)}
    marginal = {n: n_frames / (wall[name, n, 2 * n_frames] - wall[name, n, n_frames]) for n in (1, 2)}
    return wall_fps, marginal


def _end_to_end(wall_fps: dict, marginal: dict) -> dict:
    return {
        "end_to_end_fps_wall": {
            f"workers_{n}": {f"{f}_frames": round(fps, 1) for f, fps in wall_fps[n].items()} for n in (1, 2)
        } | {"includes": "process start, imports, source, writing"},
        "end_to_end_fps_marginal": {f"workers_{n}": round(marginal[n], 1) for n in (1, 2)},
    }


def _per_frame(values: list[int] | tuple[int, int, int]) -> dict:
    return dict(zip(("min", "median", "max"), values or (0, 0, 0)))


def run(quick: bool) -> dict:
    n_frames = 100 if quick else 500
    floor_rounds, render_rounds = (1, 1) if quick else (3, 2)
    configs = {name: replace(c, shard_size=n_frames // 2) for name, c in configurations(n_frames).items()}
    config, like = configs["default"], configs["like_for_like"]
    n_shards = len(plan_shards(open_source(config.dataset, seed=config.seed).sequences(), n_frames,
                                      config.shard_size))
    tmp = Path(tempfile.mkdtemp(prefix="bench-render-"))
    timeline: list[dict] = []

    def note(step: str, **figures) -> None:
        timeline.append({"step": step, "load_average_1min": round(os.getloadavg()[0], 2), **figures})

    def floor_note(step: str, rates: dict[str, list[float]]) -> None:
        note(step, fps=[round(f, 1) for f in rates["floor"]],
             first_hits_contact_fps=[round(f, 1) for f in rates["first_hits_contact"]])

    try:
        # Each floor runs just before the renders it is compared with, so both see the same machine state;
        # floors are the best of their rounds and renders the fastest of theirs. The two configurations'
        # renders alternate within each round.
        note("start")
        floor1_rounds, floor_frames = _floor(config, [list(range(n_shards))], floor_rounds)
        floor_note("floor_1_process", floor1_rounds)
        stats_out = {name: tmp / f"{name}-w1-{n_frames}-0" for name in configs}  # kept: points per frame
        wall: dict[tuple[str, int, int], float] = {}
        rss: dict[tuple[str, int, int], list[float]] = {}
        for n_workers, floor_groups in ((1, None), (2, [list(range(i, n_shards, 2)) for i in range(2)])):
            if floor_groups is not None:
                floor2_rounds, _ = _floor(config, floor_groups, floor_rounds)
                floor_note("floor_2_processes", floor2_rounds)
            for round_ in range(render_rounds):
                for name, base in configs.items():
                    for c in (base, replace(base, frames=2 * n_frames)):
                        out = tmp / f"{name}-w{n_workers}-{c.frames}-{round_}"
                        seconds, samples = _cli_render(c, out, n_workers)
                        if out not in stats_out.values():
                            shutil.rmtree(out)
                        key = (name, n_workers, c.frames)
                        wall[key] = min(wall.get(key, math.inf), seconds)
                        rss.setdefault(key, samples)
                        note(f"render_{name}_{n_workers}_worker{'s' if n_workers > 1 else ''}_{c.frames}_frames",
                             seconds=round(seconds, 2))
        floor1, floor2 = max(floor1_rounds["floor"]), max(floor2_rounds["floor"])
        old1, old2 = max(floor1_rounds["first_hits_contact"]), max(floor2_rounds["first_hits_contact"])
        summaries = {name: workers.run_render(c, RunOptions(out=stats_out[name], resume=True))  # stats only
                     for name, c in configs.items()}
        summary = summaries["default"]
        frames_done = summary.written + sum(summary.skipped.values())

        geometries = _geometries(config)
        with_object = [g for g in geometries if g.object_vertices is not None]
        sample = with_object[: max(8, len(with_object) // 8)]
        agree = all(np.array_equal(a, b) for g in sample[:8]
                    for a, b in zip(_contact_open3d(g, config.contact_threshold), _contact_numpy(g, config.contact_threshold)))
        t = time.perf_counter()
        for g in sample:
            _contact_numpy(g, config.contact_threshold)
        numpy_s = (time.perf_counter() - t) / max(len(sample), 1)
        t = time.perf_counter()
        for g in sample:
            _contact_open3d(g, config.contact_threshold)
        open3d_s = (time.perf_counter() - t) / max(len(sample), 1)
        contact_alone = _contact_alone_ms(sample, config.contact_threshold, rounds=1 if quick else 3)

        k = 2 if quick else 4
        t = time.perf_counter()
        for g in with_object[:k]:
            _trimesh_frame(g, config.contact_threshold)
        trimesh_fps = k / (time.perf_counter() - t)
        like_rays = [len(g.rays) for g in _geometries(like)]
        note("end")

        wall_fps, marginal = _rates(wall, "default", n_frames)
        like_wall, like_marginal = _rates(wall, "like_for_like", n_frames)
        short = {name: w[2][n_frames] / w[1][n_frames] for name, w in (("default", wall_fps), ("like_for_like", like_wall))}
        samples = rss["default", 1, 2 * n_frames]
        quarter = len(samples) // 4  # the second quarter has imports and the first shard behind it
        early_peak, late_peak = max(samples[quarter:2 * quarter], default=0.0), max(samples[3 * quarter:], default=0.0)
        rays = [len(g.rays) for g in geometries]
        targets = {
            "like_for_like_fps_1_worker": _target(250, like_marginal[1], "like_for_like.end_to_end_fps_marginal.workers_1"),
            "like_for_like_fps_2_workers": _target(450, like_marginal[2], "like_for_like.end_to_end_fps_marginal.workers_2"),
            "fps_1_worker": _target(150, marginal[1], "end_to_end_fps_marginal.workers_1"),
            "fps_2_workers": _target(280, marginal[2], "end_to_end_fps_marginal.workers_2"),
            "ratio_1_worker_to_floor_1_process": _target(0.8, marginal[1] / floor1, "marginal 1 worker / floor 1 process"),
            "ratio_2_workers_to_floor_2_processes": _target(0.8, marginal[2] / floor2, "marginal 2 workers / floor 2 processes"),
            "short_render_2_workers_over_1": _target(1.7, short["default"], f"wall 2 workers / 1 worker, {n_frames} frames"),
            "speedup_vs_trimesh": _target(30, wall_fps[1][n_frames] / trimesh_fps, f"wall 1 worker ({n_frames} frames) / trimesh"),
            "memory_flat": {"target": "peak RSS of the last quarter <= 1.05 x that of the second quarter",
                            "measured": round(late_peak / early_peak, 3) if early_peak else None,
                            "judged_on": f"1-worker render of {2 * n_frames} frames",
                            "met": bool(early_peak and late_peak <= 1.05 * early_peak)},
        }
        like_summary = summaries["like_for_like"]
        return {
            "frames_per_s": {f"workers_{n}": round(marginal[n], 1) for n in (1, 2)} | {"measure": "marginal"},
            "floor_frames_per_s": {"workers_1": round(floor1, 1), "workers_2": round(floor2, 1)},
            "naive_frames_per_s": round(trimesh_fps, 3),
            "frames": frames_done,
            "floor_frames": floor_frames,
            "sensor": "uniform64 (-25..+3 deg, 2650 columns)",
            "shard_size": config.shard_size,
            "rays_per_frame": {"min": min(rays), "median": statistics.median(rays), "max": max(rays)},
            "points_per_frame": _per_frame(summary.points_per_frame),
            "skipped": summary.skipped,
            **_end_to_end(wall_fps, marginal),
            "short_render_wall_2_workers_over_1": {name: round(v, 3) for name, v in short.items()},
            "like_for_like": {
                "frames_per_s": {f"workers_{n}": round(like_marginal[n], 1) for n in (1, 2)} | {"measure": "marginal"},
                "sensor": "uniform64 (-10..+10 deg, 2650 columns), 5-20 m, human only (no object, wall or occluder)",
                "frames": like_summary.written + sum(like_summary.skipped.values()),
                "rays_per_frame": {"min": min(like_rays), "median": statistics.median(like_rays), "max": max(like_rays)},
                "points_per_frame": _per_frame(like_summary.points_per_frame),
                "skipped": like_summary.skipped,
                **_end_to_end(like_wall, like_marginal),
            },
            "floor_fps": {"1_process": round(floor1, 1), "2_processes": round(floor2, 1),
                          "2_process_scaling": round(floor2 / floor1, 3), "rounds": floor_rounds,
                          "measures": "BVH build of the posed meshes + cast of the frame's rays"},
            "first_hits_contact_fps": {"1_process": round(old1, 1), "2_processes": round(old2, 1),
                                       "measures": "first hits (facing faces, background) + contact: the floor before issue 13"},
            "render_rounds": render_rounds,
            "ratio_marginal_1_worker_to_floor_1_process": round(marginal[1] / floor1, 3),
            "ratio_marginal_2_workers_to_floor_2_processes": round(marginal[2] / floor2, 3),
            "ratio_wall_2_workers_to_floor_2_processes": round(wall_fps[2][2 * n_frames] / floor2, 3),
            "contact_ms_per_frame": {"numpy_kdtree_plus_combined_bvh": round(1e3 * numpy_s, 2),
                                     "open3d_per_mesh_scenes": round(1e3 * open3d_s, 2),
                                     "identical_labels_on_8_frames": bool(agree),
                                     "without_bvh_median": contact_alone, "frames": len(sample)},
            "trimesh_pipeline_fps": round(trimesh_fps, 3),
            "speedup_vs_trimesh": {"wall_workers_1": round(wall_fps[1][n_frames] / trimesh_fps, 1),
                                   "marginal_workers_2": round(marginal[2] / trimesh_fps, 1)},
            "rss_mb_1_worker_render": {"at_deciles": [round(samples[min(len(samples) - 1, i * len(samples) // 10)], 1)
                                                      for i in range(11)] if samples else [],
                                       "peak_second_quarter": round(early_peak, 1), "peak_last_quarter": round(late_peak, 1)},
            "timeline": timeline,
            "targets": targets,
            "all_targets_met": all(t["met"] for t in targets.values()),
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
