"""The procedural generator per profile: contact, interpenetration, joint speed, speed of making it.

For each profile (and the mixture) the first sequences are generated as ``hoilgen render`` would
ask for them; every frame counts for joint speed, and sampled frames are posed on the open body
for the mesh measures:

- ``contact_share``: frames whose body touches the object (a vertex within 5 cm of its surface,
  the labelling rule), of the frames that have an object; ``region_share``: of those frames, how
  many have each body region in contact (hands, feet, pelvis, ...).
- ``penetration_m``: how deep body vertices sink into the object (generalised winding number, per
  frame the deepest vertex): max, 95th percentile and mean over frames, and the share of frames
  deeper than 1 and 3 cm.
- ``joint_speed_m_s``: the fastest joint between consecutive frames, in the world and relative to
  the pelvis (vehicles carry the whole body fast; the body-relative figure is the physiological one).
- ``feet_on_ground``: for frames on foot, the lowest foot vertex (median and worst, metres).
- ``motion_fps``: frames of motion made per second (planning, IK, SMPL parameters; the subject's
  calibration and the object meshes are built once per source, not timed); ``motion_ms_per_frame``: the
  same as milliseconds a frame; ``calibration_s_per_subject``: measuring one subject (its rest and
  seated body, the posture table) on a fresh source, best of the first two; ``render_fps``: the
  whole ``hoilgen render`` loop (motion, LBS, placement, rays, labels, shards) in one process.
"""

from __future__ import annotations

import itertools
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from hoilgen import workers
from hoilgen.body import load_body_model
from hoilgen.labels import mesh_contact
from hoilgen.plan import RenderConfig, RunOptions
from hoilgen.sources.procedural.profiles import PROFILES
from tests.helpers.quality import REGIONS, joint_speed, penetration_depth
from hoilgen.sources.procedural.source import MixSource, ProceduralSource

SEATED_OR_RIDING = ("sit", "sit_recline", "sit_swivel", "ride_bicycle", "ride_scooter", "ride_skateboard", "kick")


def _profile_figures(source, model, n_sequences: int, per_sequence: int) -> dict:
    parts = np.asarray(model.vertex_parts)
    feet = np.isin(parts, REGIONS["feet"])
    refs = list(itertools.islice(source.sequences(), n_sequences))
    for ref in refs[:1]:  # build the subjects and objects of the first sequence before timing
        list(source.frames(ref))
    made, seconds = 0, 0.0
    speeds, local_speeds, depths, lowest = [], [], [], []
    contact_frames, object_frames = 0, 0
    regions = dict.fromkeys(REGIONS, 0)
    for ref in refs:
        start = time.perf_counter()
        frames = list(source.frames(ref))
        seconds += time.perf_counter() - start
        made += len(frames)
        joints = model.forward(np.stack([f.body.pose for f in frames]), frames[0].body.betas[None],
                               np.stack([f.body.transl for f in frames])).joints24
        speeds.append(joint_speed(joints, ref.fps).max())
        local_speeds.append(joint_speed(joints - joints[:, :1], ref.fps).max())
        picks = np.linspace(0, len(frames) - 1, per_sequence).astype(int)
        posed = model.forward(np.stack([frames[i].body.pose for i in picks]), frames[0].body.betas[None],
                              np.stack([frames[i].body.transl for i in picks])).vertices
        activity = _activity(source, ref)
        for k, i in enumerate(picks):
            vertices, frame = posed[k], frames[i]
            if activity not in SEATED_OR_RIDING:
                lowest.append(float(vertices[feet, 2].min()))
            if frame.object is None:
                continue
            template = source.template(frame.object.template)
            obj = template.posed_vertices(frame.object)
            human, _ = mesh_contact(vertices, model.faces, obj, template.faces)
            object_frames += 1
            if human.any():
                contact_frames += 1
                for name, joints_of in REGIONS.items():
                    regions[name] += bool(human[np.isin(parts, joints_of)].any())
            depths.append(float(penetration_depth(vertices, obj, template.faces).max()))
    d = np.array(depths) if depths else np.zeros(1)
    low = np.array(lowest) if lowest else np.zeros(1)
    return {
        "sequences": len(refs),
        "frames": made,
        "sampled_frames_with_object": object_frames,
        "motion_fps": round(made / max(seconds, 1e-9), 1),
        "motion_ms_per_frame": round(1e3 * seconds / max(made, 1), 3),
        "contact_share": round(contact_frames / max(object_frames, 1), 3),
        "region_share": {k: round(v / max(contact_frames, 1), 3) for k, v in regions.items()},
        "penetration_m": {"max": round(float(d.max()), 4), "p95": round(float(np.percentile(d, 95)), 4),
                          "mean": round(float(d.mean()), 4), "share_over_1cm": round(float((d > 0.01).mean()), 3),
                          "share_over_3cm": round(float((d > 0.03).mean()), 3)},
        "joint_speed_m_s": {"world_max": round(float(max(speeds)), 2), "body_relative_max": round(float(max(local_speeds)), 2),
                            "body_relative_median_of_sequence_max": round(float(np.median(local_speeds)), 2)},
        "feet_on_ground": {"lowest_foot_median_m": round(float(np.median(low)), 4), "lowest_foot_min_m": round(float(low.min()), 4)},
    }


def _activity(source, ref) -> str:
    own = source.sources[ref.dataset] if isinstance(source, MixSource) else source
    return own.plan(own.index_of(ref)).activity


def _calibration_seconds(name: str, model) -> float:
    source = ProceduralSource(name, seed=1, body_model=model)
    times = []
    for index in range(min(2, len(source.profile.subjects))):
        start = time.perf_counter()
        source.subject(index)
        times.append(time.perf_counter() - start)
    return round(min(times), 3)


def _render_fps(dataset: str, frames: int) -> float:
    tmp = Path(tempfile.mkdtemp(prefix="bench-procedural-"))
    try:
        config = RenderConfig(dataset=dataset, frames=frames, shard_size=frames, seed=1)
        start = time.perf_counter()
        summary = workers.run_render(config, RunOptions(out=tmp / "run"))
        elapsed = time.perf_counter() - start
        return round((summary.written + sum(summary.skipped.values())) / elapsed, 1)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run(quick: bool) -> dict:
    model = load_body_model("open")
    n_sequences, per_sequence, render_frames = (3, 4, 30) if quick else (16, 10, 150)
    out: dict = {"sequences_per_profile": n_sequences, "sampled_frames_per_sequence": per_sequence, "profiles": {}}
    for name in list(PROFILES) + ["mix"]:
        source = MixSource(seed=1, body_model=model) if name == "mix" else ProceduralSource(name, seed=1, body_model=model)
        figures = _profile_figures(source, model, n_sequences, per_sequence)
        if name != "mix":
            figures["calibration_s_per_subject"] = _calibration_seconds(name, model)
        figures["render_fps"] = _render_fps(name, render_frames)
        out["profiles"][name] = figures
    every = out["profiles"].values()
    out["overall"] = {
        "penetration_max_m": max(p["penetration_m"]["max"] for p in every),
        "joint_speed_body_relative_max_m_s": max(p["joint_speed_m_s"]["body_relative_max"] for p in every),
        "joint_speed_world_max_m_s": max(p["joint_speed_m_s"]["world_max"] for p in every),
    }
    return out
