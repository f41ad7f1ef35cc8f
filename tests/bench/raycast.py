"""Ray casting on a body-sized mesh (13.9k faces, like SMPL's 13.8k): rays/s, BVH build, frame rays.

Both backends run side by side in one process on the same rays; ``open3d_vs_embree`` is their ratio.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

import numpy as np
import trimesh

from hoilgen.raycast import available_backends, build_scene
from hoilgen.sensors import angular_window, load_sensor, random_phase, sensor_rays


def _median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _body_mesh() -> tuple[np.ndarray, np.ndarray]:
    mesh = trimesh.creation.uv_sphere(radius=1.0, count=[59, 59])  # 13,920 faces, 6,962 vertices
    vertices = mesh.vertices * [0.25, 0.18, 0.9] + [10.0, 0.0, 0.9]
    return vertices, mesh.faces


def _import_seconds(module: str) -> float:
    code = f"import time; t = time.perf_counter(); import {module}; print(time.perf_counter() - t)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return float(out.strip().splitlines()[-1])


def run(quick: bool) -> dict:
    vertices, faces = _body_mesh()
    rng = np.random.default_rng(0)
    n_rays = 50_000 if quick else 400_000
    target = vertices[rng.integers(0, len(vertices), n_rays)] + rng.normal(0, 0.02, (n_rays, 3))
    origins = np.zeros((n_rays, 3), np.float32)
    origins[:, 2] = 1.7
    directions = (target - origins).astype(np.float32)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)

    sensor = load_sensor("hdl64e")
    pose = np.eye(4)
    pose[2, 3] = 1.7
    corners = np.array([vertices.min(0), vertices.max(0)])
    box = np.array([[x, y, z] for x in corners[:, 0] for y in corners[:, 1] for z in corners[:, 2]])
    frame_rays = sensor_rays(sensor, angular_window(box, sensor, 0.5, pose), random_phase(sensor, rng), pose)

    out: dict = {"mesh_faces": int(len(faces)), "rays": n_rays, "frame_rays_hdl64e": len(frame_rays)}
    out["frame_ray_generation_ms"] = round(1e3 * _median_s(
        lambda: sensor_rays(sensor, angular_window(box, sensor, 0.5, pose), 0.05, pose), 20), 3)
    repeats = 3 if quick else 7
    for backend in available_backends():
        # Open3D builds its BVH inside the first query: time build_scene + a one-ray cast.
        one_o, one_d = origins[:1], directions[:1]
        build = _median_s(lambda: build_scene([(vertices, faces)], backend).cast(one_o, one_d), repeats)
        scene = build_scene([(vertices, faces)], backend)
        scene.cast(one_o, one_d)
        cast = _median_s(lambda: scene.cast(origins, directions), repeats)
        frame = _median_s(lambda: scene.cast(frame_rays.origins, frame_rays.directions), 20)
        out[backend] = {
            "build_and_first_cast_ms": round(1e3 * build, 2),
            "rays_per_s": round(n_rays / cast),
            "frame_cast_ms": round(1e3 * frame, 3),
            "hit_fraction": round(float(scene.cast(origins, directions).hit.mean()), 3),
        }
        if backend == "open3d":
            import open3d as o3d

            raw = o3d.t.geometry.RaycastingScene()
            raw.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
            rays = o3d.core.Tensor(np.concatenate([origins, directions], axis=1))
            raw.cast_rays(rays)
            out[backend]["raw_open3d_rays_per_s"] = round(n_rays / _median_s(lambda: raw.cast_rays(rays), repeats))
            single = build_scene([(vertices, faces)], backend, threads=1)
            single.cast(one_o, one_d)
            out[backend]["rays_per_s_1_thread"] = round(n_rays / _median_s(lambda: single.cast(origins, directions),
                                                                           repeats))
        queries = vertices[:: 4] + rng.normal(0, 0.05, vertices[::4].shape)
        scene.closest(queries[:10], 0)
        out[backend]["closest_ms_1740_points"] = round(1e3 * _median_s(lambda: scene.closest(queries, 0), repeats), 2)
    if "open3d" in out and "embree" in out:
        out["open3d_vs_embree_rays_per_s"] = round(out["open3d"]["rays_per_s"] / out["embree"]["rays_per_s"], 2)
        out["open3d_import_s"] = round(_import_seconds("open3d"), 3)
    out["hoilgen_raycast_import_s"] = round(_import_seconds("hoilgen.raycast"), 3)
    return out
