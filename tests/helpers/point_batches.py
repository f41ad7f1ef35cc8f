"""Collated model batches (the data pipeline ↔ model contract) made from synthetic person clouds.

A person is a stick figure of 24 SMPL-like joints with a capsule around each bone; points are drawn
on the capsules' surfaces (one part label per bone's child joint), plus an optional box-shaped
object held near the right hand and a patch of ground. Clouds are grid-sampled at 1 cm like the
real pipeline, so ``grid_coord`` is unique per sample and neighbours are as sparse as in LiDAR.
"""

from __future__ import annotations

import numpy as np
import torch

# Standing SMPL-like joint template (metres, z up, pelvis at the origin) and its kinematic parents.
_JOINTS = np.array([
    [0.00, 0.00, 0.00], [0.09, 0.00, -0.08], [-0.09, 0.00, -0.08], [0.00, 0.00, 0.12],
    [0.10, 0.01, -0.48], [-0.10, 0.01, -0.48], [0.00, 0.00, 0.26], [0.10, -0.02, -0.88],
    [-0.10, -0.02, -0.88], [0.00, 0.00, 0.32], [0.10, 0.10, -0.94], [-0.10, 0.10, -0.94],
    [0.00, 0.00, 0.52], [0.07, 0.00, 0.44], [-0.07, 0.00, 0.44], [0.00, 0.02, 0.64],
    [0.18, 0.00, 0.44], [-0.18, 0.00, 0.44], [0.45, 0.00, 0.44], [-0.45, 0.00, 0.44],
    [0.70, 0.00, 0.44], [-0.70, 0.00, 0.44], [0.78, 0.00, 0.44], [-0.78, 0.00, 0.44],
])
_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
_RADII = np.array([0.12, 0.08, 0.08, 0.12, 0.06, 0.06, 0.12, 0.05, 0.05, 0.12, 0.04, 0.04,
                   0.05, 0.06, 0.06, 0.10, 0.05, 0.05, 0.04, 0.04, 0.03, 0.03, 0.04, 0.04])
KEYPOINT_JOINTS = [0, 1, 2, 4, 5, 7, 8, 12, 15, 16, 17, 18, 19, 20, 21]
FIR_PARTS = (7, 8, 10, 11, 20, 21, 22, 23)  # ankles, feet, wrists, hands
GRID = 0.01


def person_cloud(rng: np.random.Generator, n_points: int, with_object: bool = True):
    """(coord (n, 3) f32, part (n,) i64, contact (n,) i64, keypoints (16, 3) f32, keypoint_contact (16,))."""
    yaw = rng.uniform(-np.pi, np.pi)
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    joints = _JOINTS @ rot.T + rng.normal(0.0, 0.01, _JOINTS.shape)
    n_obj = n_points // 5 if with_object else 0
    n_ground = n_points // 10
    n_body = n_points - n_obj - n_ground

    bone = rng.integers(1, 24, n_body)  # a bone is named by its child joint, which gives the part label
    a, b = joints[np.array(_PARENTS)[bone]], joints[bone]
    t = rng.uniform(0.0, 1.0, (n_body, 1))
    axis = b - a
    direction = rng.normal(size=(n_body, 3))
    direction -= (direction * axis).sum(1, keepdims=True) / np.maximum((axis**2).sum(1, keepdims=True), 1e-9) * axis
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-9)
    body = a + t * axis + _RADII[bone, None] * direction
    part = np.where(t[:, 0] < 0.15, np.array(_PARENTS)[bone], bone)  # the bone's base belongs to the parent
    part = np.maximum(part, 0)

    hand = joints[23]
    obj = hand + rng.uniform(-0.15, 0.15, (n_obj, 3)) * np.array([1.0, 1.0, 0.6]) + np.array([0.1, 0.0, -0.1]) @ rot.T
    ground = np.column_stack([rng.uniform(-0.6, 0.6, (n_ground, 2)), np.full(n_ground, -1.0)])
    coord = np.concatenate([body, obj, ground]).astype(np.float32)
    labels = np.concatenate([part, np.full(n_obj, 24), np.full(n_ground, 25)]).astype(np.int64)
    near_obj = np.linalg.norm(coord - (hand + np.array([0.1, 0.0, -0.1]) @ rot.T), axis=1) < 0.2
    contact = np.where(labels == 25, 255, (near_obj & with_object).astype(np.int64))

    keypoints = np.concatenate([joints[KEYPOINT_JOINTS], obj.mean(0, keepdims=True) if n_obj else np.zeros((1, 3))])
    kp_contact = np.zeros(16, dtype=np.float32)
    kp_contact[KEYPOINT_JOINTS.index(21)] = float(with_object)
    kp_contact[15] = float(with_object)
    return coord, labels, contact, keypoints.astype(np.float32), kp_contact


def grid_sample(coord: np.ndarray) -> np.ndarray:
    """Indices of one point per occupied 1 cm cell (the first), in input order."""
    cells = np.floor((coord - coord.min(0)) / GRID).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    return np.sort(first)


def make_batch(
    rng: np.random.Generator, sizes: list[int], in_channels: int = 3, object_prob: float = 0.5
) -> dict[str, torch.Tensor]:
    """A collated batch with one synthetic person per entry of ``sizes`` (points before grid sampling)."""
    parts: dict[str, list] = {k: [] for k in ("coord", "grid_coord", "feat", "part", "contact", "batch")}
    per_sample: dict[str, list] = {k: [] for k in ("keypoints", "keypoint_visible", "keypoint_contact",
                                                   "object_present", "center")}
    counts = []
    for i, n in enumerate(sizes):
        with_object = bool(rng.random() < object_prob)
        coord, part, contact, keypoints, kp_contact = person_cloud(rng, n, with_object)
        keep = grid_sample(coord)
        coord, part, contact = coord[keep], part[keep], contact[keep]
        center = (coord.max(0) + coord.min(0)) / 2
        coord = coord - center
        grid = np.floor((coord - coord.min(0)) / GRID).astype(np.int64)
        feat = coord if in_channels == 3 else np.column_stack([coord, rng.uniform(0, 1, (len(coord), in_channels - 3))])
        for key, value in (("coord", coord), ("grid_coord", grid), ("feat", feat), ("part", part),
                           ("contact", contact), ("batch", np.full(len(coord), i))):
            parts[key].append(value)
        visible = np.ones(16, dtype=bool)
        visible[15] = with_object
        per_sample["keypoints"].append(keypoints - center)
        per_sample["keypoint_visible"].append(visible)
        per_sample["keypoint_contact"].append(kp_contact)
        per_sample["object_present"].append(with_object)
        per_sample["center"].append(center)
        counts.append(len(coord))
    batch = {
        "coord": torch.from_numpy(np.concatenate(parts["coord"]).astype(np.float32)),
        "grid_coord": torch.from_numpy(np.concatenate(parts["grid_coord"])),
        "feat": torch.from_numpy(np.concatenate(parts["feat"]).astype(np.float32)),
        "part": torch.from_numpy(np.concatenate(parts["part"])),
        "contact": torch.from_numpy(np.concatenate(parts["contact"])),
        "batch": torch.from_numpy(np.concatenate(parts["batch"]).astype(np.int64)),
        "offset": torch.from_numpy(np.cumsum(counts).astype(np.int64)),
        "keypoints": torch.from_numpy(np.stack(per_sample["keypoints"]).astype(np.float32)),
        "keypoint_visible": torch.from_numpy(np.stack(per_sample["keypoint_visible"])),
        "keypoint_contact": torch.from_numpy(np.stack(per_sample["keypoint_contact"]).astype(np.float32)),
        "object_present": torch.tensor(per_sample["object_present"]),
        "center": torch.from_numpy(np.stack(per_sample["center"]).astype(np.float32)),
        "sequence": torch.arange(len(sizes), dtype=torch.long),
        "frame_index": torch.zeros(len(sizes), dtype=torch.long),
        "dataset": torch.zeros(len(sizes), dtype=torch.long),
    }
    return batch
