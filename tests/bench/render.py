"""End-to-end render throughput beside its floor and a plain trimesh pipeline, measured side by side.

- ``end_to_end``: ``hoilgen render`` in a fresh process with the default 64-beam sensor (1 and 2
  workers): source frames, LBS, placement, rays, casting, background, noise, contact, labels, Zarr
  writing. Reported as wall-clock rate for N frames (start-up included) and as the marginal rate
  N / (t(2N) - t(N)), in which process start-up and imports cancel.
- ``floor``: for the same frames, only what no renderer can skip: the per-frame scene build (BVH of
  human + object), casting the same window rays (plus the analytic background) and the contact
  distance queries, in one process.
- ``contact``: the two exact contact methods on the same frames: numpy point-triangle distances over
  KD-tree candidates (what the renderer uses) and Open3D ``compute_distance`` on per-mesh scenes
  (a separate scene per mesh, so casting and distances share each BVH).
- ``trimesh``: a straightforward pipeline on a few of the frames: one trimesh mesh of human, object,
  ground and background boxes, ``mesh.ray.intersects_location`` and ``trimesh.proximity.closest_point``
  over all vertices both ways.
- ``memory``: RSS sampled after every shard of a longer in-process render.
"""

from __future__ import annotations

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
from hoilgen.sources.registry import open_source


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        pages = int(fh.read().split()[1])
    import os

    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _geometries(config: render.RenderConfig) -> list[render.FrameGeometry]:
    """Every frame of the render placed and rayed exactly as the renderer does (not timed)."""
    source = open_source(config.dataset, body_model=config.body_model, seed=config.seed, **dict(config.source_options))
    sensor = render.resolve_sensor(config)
    models = render.BodyModels(config.body_model)
    out = []
    for plan in render.plan_shards(source.sequences(), config.frames, config.shard_size):
        for piece in plan.slices:
            context, frames = render.sequence_context(source, piece.ref, piece.start, piece.stop, config, sensor)
            for posed in render.pose_frames(frames, models):
                state = posed.frame.object
                template = source.template(state.template) if state is not None and context.object_kept else None
                closed = template is not None and render.scene.is_closed(template.faces)
                geometry = render.frame_geometry(posed, template, context, sensor, config, closed)
                if not isinstance(geometry, str):
                    out.append(geometry)
    return out


def _floor(geometries: list[render.FrameGeometry], config: render.RenderConfig) -> float:
    start = time.perf_counter()
    for g in geometries:
        render.cast_rays(g, config.backend)
        render.vertex_contact(g, config.contact_threshold)
    return time.perf_counter() - start


def _contact_open3d(g: render.FrameGeometry, threshold: float) -> tuple[np.ndarray, np.ndarray]:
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


def _contact_numpy(g: render.FrameGeometry, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    render.raycast.build_scene(g.meshes, backend="open3d", threads=1).cast(g.rays.origins, g.rays.directions)
    return render.vertex_contact(g, threshold)


def _trimesh_frame(g: render.FrameGeometry, threshold: float) -> None:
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


def _cli_render(config: render.RenderConfig, out: Path, n_workers: int) -> float:
    """Seconds for ``hoilgen render`` as a user runs it (a fresh process: imports, source, writing)."""
    argv = ["render", "--dataset", config.dataset, "--frames", str(config.frames), "--shard-size",
            str(config.shard_size), "--seed", str(config.seed), "--backend", config.backend,
            "--workers", str(n_workers), "--out", str(out)]
    code = "import sys; from hoilgen.cli import main; main(sys.argv[1:])"
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", code, *argv], check=True, capture_output=True, cwd=Path(__file__).parents[2])
    return time.perf_counter() - start


def run(quick: bool) -> dict:
    n_frames = 100 if quick else 500
    config = render.RenderConfig(dataset="behave", frames=n_frames, shard_size=n_frames // 2, seed=1)
    config = replace(config, backend=raycast.available_backends()[0])
    double = replace(config, frames=2 * n_frames)
    tmp = Path(tempfile.mkdtemp(prefix="bench-render-"))
    try:
        # wall time of `hoilgen render` as a user runs it (fresh process: imports, source, writing), and the
        # marginal rate (2N frames minus N frames: start-up cancels), with 1 and 2 workers
        wall = {(n, c.frames): _cli_render(c, tmp / f"w{n}-{c.frames}", n) for n in (1, 2) for c in (config, double)}
        summary = workers.run_render(config, workers.RunOptions(out=tmp / f"w1-{n_frames}", resume=True))  # stats only
        frames_done = summary.written + sum(summary.skipped.values())

        geometries = _geometries(config)
        _floor(geometries[:4], config)  # warm-up (imports, first BVH)
        floor_s = _floor(geometries, config)

        with_object = [g for g in geometries if g.object_vertices is not None]
        sample = with_object[: max(8, len(with_object) // 4)]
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

        k = 2 if quick else 4
        t = time.perf_counter()
        for g in with_object[:k]:
            _trimesh_frame(g, config.contact_threshold)
        trimesh_fps = k / (time.perf_counter() - t)

        rss = []
        long_config = replace(config, frames=2 * n_frames, shard_size=n_frames // 8)  # 16 shards
        shard_frames = long_config.shard_size
        seen = [0]

        def sample_rss(n: int) -> None:
            seen[0] += n
            if seen[0] % shard_frames == 0:
                rss.append(round(_rss_mb(), 1))

        workers.run_render(long_config, workers.RunOptions(out=tmp / "long", workers=1), on_progress=sample_rss)

        fps1, fps2 = (frames_done / wall[(n, n_frames)] for n in (1, 2))
        marginal1, marginal2 = (n_frames / (wall[(n, 2 * n_frames)] - wall[(n, n_frames)]) for n in (1, 2))
        floor_fps = len(geometries) / floor_s
        rays = [len(g.rays) for g in geometries]
        return {
            "frames": frames_done,
            "sensor": "uniform64 (-25..+3 deg, 2650 columns)",
            "rays_per_frame": {"min": min(rays), "median": statistics.median(rays), "max": max(rays)},
            "points_per_frame": dict(zip(("min", "median", "max"), summary.points_per_frame or (0, 0, 0))),
            "skipped": summary.skipped,
            "end_to_end_fps_wall": {"workers_1": round(fps1, 1), "workers_2": round(fps2, 1),
                                    "frames": n_frames, "includes": "process start, imports, source, writing"},
            "end_to_end_fps_marginal": {"workers_1": round(marginal1, 1), "workers_2": round(marginal2, 1)},
            "floor_fps_1_process": round(floor_fps, 1),
            "ratio_marginal_1_worker_to_floor": round(marginal1 / floor_fps, 3),
            "ratio_marginal_2_workers_to_floor_on_2_cores": round(marginal2 / (2 * floor_fps), 3),
            "ratio_marginal_2_workers_to_floor_1_process": round(marginal2 / floor_fps, 3),
            "contact_ms_per_frame": {"numpy_kdtree_plus_combined_bvh": round(1e3 * numpy_s, 2),
                                     "open3d_per_mesh_scenes": round(1e3 * open3d_s, 2),
                                     "identical_labels_on_8_frames": bool(agree)},
            "trimesh_pipeline_fps": round(trimesh_fps, 3),
            "speedup_vs_trimesh": {"wall_workers_1": round(fps1 / trimesh_fps, 1),
                                   "marginal_workers_2": round(marginal2 / trimesh_fps, 1)},
            "rss_mb_after_each_shard": rss,
            "rss_growth_mb_after_first_two_shards": round(rss[-1] - rss[1], 1) if len(rss) > 2 else None,
            "targets": {"fps_at_least": 60, "ratio_to_floor_at_least": 0.5, "speedup_vs_trimesh_at_least": 30},
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
