"""Small synthetic-but-valid shards written through ``hoilgen.shards.ShardWriter``, for tests and benchmarks.

Each frame is a capsule stick figure of the 24 SMPL joints (one part label per bone), seen from a
sensor at the origin 1.8 m above the ground: only surface points facing the sensor are kept, each
gets the ring of its nearest beam. An optional box held at the right hand is the object; points
within 5 cm of the other body (box surface or hand capsules) are labelled contact, background
ground points carry 255. Motion is smooth within a sequence (walk and arm swing), so consecutive
frames look like a real render. Everything follows the current shard format, and ``validate_shard`` finds nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hoilgen.seeding import seed as frame_seed
from hoilgen.shards import KEYPOINT_JOINTS, N_KEYPOINTS, OBJECT_KEYPOINT, FrameRecord, ShardWriter

SENSOR_HEIGHT = 1.8
ELEVATIONS = np.linspace(-15.0, 15.0, 16)
SENSOR = {
    "name": "synthetic-16", "description": "16 beams over ±15° for tests", "elevations_deg": ELEVATIONS.tolist(),
    "azimuth_step_deg": 0.2, "rotation_hz": 10.0, "min_range": 0.5, "max_range": 100.0,
    "origin_offsets_m": [0.0] * 16, "azimuth_offsets_deg": [0.0] * 16,
    "noise": {"range_sigma_m": 0.0, "beam_bias_sigma_m": 0.0, "drop_prob": 0.0},
}
OBJECTS = {0: {"name": "test_box", "category": "box"}}

# Standing pose (metres, z up, feet at z = 0, facing +x) and the SMPL kinematic tree.
_JOINTS = np.array([
    [0.00, 0.00, 0.94], [0.00, 0.09, 0.86], [0.00, -0.09, 0.86], [0.00, 0.00, 1.06],
    [0.01, 0.10, 0.47], [0.01, -0.10, 0.47], [0.00, 0.00, 1.20], [-0.02, 0.10, 0.07],
    [-0.02, -0.10, 0.07], [0.00, 0.00, 1.26], [0.10, 0.10, 0.02], [0.10, -0.10, 0.02],
    [0.00, 0.00, 1.46], [0.00, 0.07, 1.38], [0.00, -0.07, 1.38], [0.02, 0.00, 1.60],
    [0.00, 0.18, 1.38], [0.00, -0.18, 1.38], [0.00, 0.20, 1.10], [0.00, -0.20, 1.10],
    [0.02, 0.21, 0.86], [0.02, -0.21, 0.86], [0.03, 0.21, 0.78], [0.03, -0.21, 0.78],
])
_PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21])
_RADII = np.array([0.13, 0.08, 0.08, 0.13, 0.06, 0.06, 0.13, 0.05, 0.05, 0.14, 0.04, 0.04,
                   0.05, 0.06, 0.06, 0.10, 0.05, 0.05, 0.04, 0.04, 0.035, 0.035, 0.04, 0.04])
_BOX_HALF = np.array([0.15, 0.12, 0.12])
_CONTACT = 0.05


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _posed_joints(t: float, phase: float) -> np.ndarray:
    """Joints in the body frame with a smooth arm swing and knee bend at time ``t`` seconds."""
    j = _JOINTS.copy()
    swing = 0.5 * np.sin(2.0 * np.pi * 0.5 * t + phase)
    for chain, sign in (((18, 20, 22), 1.0), ((19, 21, 23), -1.0)):
        shoulder = j[16 if sign > 0 else 17]
        for k in chain:
            rel = j[k] - shoulder
            c, s = np.cos(sign * swing), np.sin(sign * swing)
            j[k] = shoulder + np.array([c * rel[0] - s * rel[2], rel[1], s * rel[0] + c * rel[2]])
    j[[4, 7, 10], 0] += 0.08 * np.sin(2.0 * np.pi * 0.5 * t + phase)
    return j


def _body_points(rng: np.random.Generator, joints: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` points on the bone capsules: (xyz, outward normal, part)."""
    bones = np.arange(1, 24)
    lengths = np.linalg.norm(joints[bones] - joints[_PARENTS[bones]], axis=1)
    weight = (lengths + _RADII[bones]) * _RADII[bones]
    bone = rng.choice(bones, n, p=weight / weight.sum())
    a, b = joints[_PARENTS[bone]], joints[bone]
    t = rng.uniform(0.0, 1.0, (n, 1))
    axis = b - a
    normal = rng.normal(size=(n, 3))
    normal -= (normal * axis).sum(1, keepdims=True) / np.maximum((axis**2).sum(1, keepdims=True), 1e-12) * axis
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    part = np.where(t[:, 0] < 0.2, _PARENTS[bone], bone)
    return a + t * axis + _RADII[bone, None] * normal, normal, part


def _box_points(rng: np.random.Generator, centre: np.ndarray, rot: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points on a box surface: (xyz, outward normal)."""
    face_axis = rng.integers(0, 3, n)
    sign = rng.choice([-1.0, 1.0], n)
    local = rng.uniform(-1.0, 1.0, (n, 3)) * _BOX_HALF
    local[np.arange(n), face_axis] = sign * _BOX_HALF[face_axis]
    normal = np.zeros((n, 3))
    normal[np.arange(n), face_axis] = sign
    return local @ rot.T + centre, normal @ rot.T


def _box_distance(points: np.ndarray, centre: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Distance from points to the box surface (0 inside is not needed: points lie outside or on it)."""
    local = np.abs((points - centre) @ rot) - _BOX_HALF
    return np.linalg.norm(np.maximum(local, 0.0), axis=1)


def _capsule_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """Distance from points to the surface of the capsule around segment a-b (0 inside)."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.maximum(np.linalg.norm(points - (a + t[:, None] * ab), axis=1) - radius, 0.0)


def _ring(points: np.ndarray) -> np.ndarray:
    elevation = np.degrees(np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1])))
    return np.abs(elevation[:, None] - ELEVATIONS[None]).argmin(1).astype(np.uint16)


def synthetic_frame(rng: np.random.Generator, *, t: float, place: np.ndarray, yaw: float, phase: float,
                    n_points: int, with_object: bool, intensity: bool, sequence: str, frame_index: int,
                    dataset: str, seed: int) -> FrameRecord:
    """One frame of a person (optionally holding a box) at ``place`` (x, y on the ground, sensor frame)."""
    rot = _rot_z(yaw)
    ground_z = -SENSOR_HEIGHT
    walk = rot @ np.array([0.4 * t, 0.0, 0.0])
    origin = np.array([place[0], place[1], ground_z]) + walk
    joints = _posed_joints(t, phase) @ rot.T + origin
    n_body = int(n_points * 1.6)  # about half the surface faces the sensor
    n_obj = int(n_points * 0.5) if with_object else 0
    n_ground = max(8, n_points // 8)
    body, body_normal, part = _body_points(rng, joints, n_body)
    box_centre = joints[23] + rot @ np.array([0.05, -_BOX_HALF[1] - 0.02, -0.05])
    if with_object:
        obj, obj_normal = _box_points(rng, box_centre, rot, n_obj)
    else:
        obj, obj_normal = np.zeros((0, 3)), np.zeros((0, 3))
    ground = np.column_stack([origin[:2] + rng.uniform(-1.2, 1.2, (n_ground, 2)), np.full(n_ground, ground_z)])

    xyz = np.concatenate([body, obj, ground])
    normal = np.concatenate([body_normal, obj_normal, np.tile([0.0, 0.0, 1.0], (n_ground, 1))])
    labels = np.concatenate([part, np.full(len(obj), 24), np.full(n_ground, 25)])
    facing = (normal * -xyz).sum(1) > 0
    if with_object:  # hide the body behind the box and the box inside the body, crudely
        facing &= ~((labels < 24) & (_box_distance(xyz, box_centre, rot) < 1e-3))
    xyz, labels = xyz[facing], labels[facing]

    contact = np.zeros(len(xyz), np.uint8)
    if with_object:
        human, is_obj = labels < 24, labels == 24
        contact[human] = _box_distance(xyz[human], box_centre, rot) < _CONTACT
        gaps = [_capsule_distance(xyz[is_obj], joints[_PARENTS[k]], joints[k], _RADII[k]) for k in (21, 23)]
        contact[is_obj] = np.minimum(*gaps) < _CONTACT
    contact[labels == 25] = 255

    keypoints = np.zeros((N_KEYPOINTS, 3))
    keypoints[:OBJECT_KEYPOINT] = joints[list(KEYPOINT_JOINTS)]
    visible = np.ones(N_KEYPOINTS, bool)
    obj_hit = bool((labels == 24).any())
    if with_object:
        keypoints[OBJECT_KEYPOINT] = box_centre
    visible[OBJECT_KEYPOINT] = with_object and obj_hit
    part_contact = np.zeros(26, bool)
    part_contact[labels[contact == 1]] = True
    kp_contact = np.zeros(N_KEYPOINTS, np.uint8)
    kp_contact[:OBJECT_KEYPOINT] = part_contact[list(KEYPOINT_JOINTS)]
    kp_contact[OBJECT_KEYPOINT] = part_contact[24]

    human = xyz[labels < 24] if (labels < 24).any() else joints
    local = (human - origin) @ rot
    lo, hi = local.min(0), local.max(0)
    centre = rot @ (0.5 * (lo + hi)) + origin
    box = np.concatenate([centre, np.maximum(hi - lo, 0.05), [yaw]])
    sensor_pose = np.eye(4)
    sensor_pose[2, 3] = SENSOR_HEIGHT
    object_pose = np.eye(4)
    object_pose[:3, :3] = rot
    object_pose[:3, 3] = box_centre + [0.0, 0.0, SENSOR_HEIGHT]
    body_pose = np.zeros(72)
    body_pose[2] = yaw
    return FrameRecord(
        xyz=xyz, part=labels, contact=contact, ring=_ring(xyz), keypoints=keypoints, keypoint_visible=visible,
        keypoint_contact=kp_contact, joints=joints, body_pose=body_pose, betas=np.zeros(10),
        transl=joints[0] + [0.0, 0.0, SENSOR_HEIGHT], sensor_pose=sensor_pose, box=box, sequence=sequence,
        frame_index=frame_index, seed=frame_seed(seed, dataset, sequence, frame_index),
        object_id=0 if with_object else -1, object_pose=object_pose if with_object else None,
        intensity=rng.uniform(0.0, 1.0, len(xyz)) if intensity else None,
    )


def write_shard(path: str | Path, *, n_frames: int = 48, points_per_frame: int = 300, dataset: str = "behave",
                n_sequences: int = 2, seed: int = 0, object_probability: float = 0.8, intensity: bool = False,
                frame_chunk: int = 16, chunk_points: int = 4096, fps: float = 30.0) -> Path:
    """Write a shard of ``n_frames`` frames split evenly into ``n_sequences`` sequences; returns its path.

    The same arguments give the same bytes. Points per frame vary by ±30 % around ``points_per_frame``;
    objects appear per sequence with ``object_probability``.
    """
    rng = np.random.default_rng([seed, len(dataset)])
    per_seq = np.diff(np.linspace(0, n_frames, n_sequences + 1).round().astype(int))
    with ShardWriter(path, dataset=dataset, source="procedural", sensor=SENSOR, fps=fps,
                     generator={"package": "tests.helpers.shards", "seed": seed}, objects=OBJECTS,
                     intensity=intensity, frame_chunk=frame_chunk, chunk_points=chunk_points) as writer:
        for s, count in enumerate(per_seq):
            distance, azimuth = rng.uniform(5.0, 20.0), rng.uniform(-0.5, 0.5)
            place = distance * np.array([np.cos(azimuth), np.sin(azimuth)])
            yaw, phase = rng.uniform(-np.pi, np.pi), rng.uniform(0, 2 * np.pi)
            with_object = bool(rng.random() < object_probability)
            for i in range(count):
                n_points = int(points_per_frame * rng.uniform(0.7, 1.3))
                writer.add(synthetic_frame(
                    rng, t=i / fps, place=place, yaw=yaw, phase=phase, n_points=n_points, with_object=with_object,
                    intensity=intensity, sequence=f"{dataset}_seq{s:03d}", frame_index=i, dataset=dataset, seed=seed))
    return Path(path)
