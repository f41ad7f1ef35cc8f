"""Collated model batches (the data pipeline ↔ model contract) without writing shards.

Each sample is a :func:`tests.helpers.shards.synthetic_frame` person (capsule stick figure, points
facing the sensor, optional held box, ground) run through the pipeline's own evaluation view —
centring on the human box, 1 cm grid sampling, ``feat`` — and :func:`hoil_model.data.collate`.
"""

from __future__ import annotations

import numpy as np
import torch

from hoil_model.data import collate
from hoil_model.transforms import center_on, grid_sample
from tests.helpers.shards import synthetic_frame

GRID = 0.01


def make_sample(rng: np.random.Generator, n_points: int, index: int = 0, intensity: bool = False,
                object_prob: float = 0.5) -> dict:
    """One evaluation-view sample of about ``n_points`` points (fewer after grid sampling)."""
    distance, azimuth = rng.uniform(5.0, 20.0), rng.uniform(-0.5, 0.5)
    frame = synthetic_frame(
        rng, t=float(rng.uniform(0.0, 4.0)), place=distance * np.array([np.cos(azimuth), np.sin(azimuth)]),
        yaw=float(rng.uniform(-np.pi, np.pi)), phase=float(rng.uniform(0.0, 2 * np.pi)), n_points=n_points,
        with_object=bool(rng.random() < object_prob), intensity=intensity, sequence=f"seq{index}",
        frame_index=index, dataset="synthetic", seed=0,
    )
    sample = {
        "coord": frame.xyz.astype(np.float32), "part": frame.part.astype(np.int64),
        "contact": frame.contact.astype(np.int64), "keypoints": frame.keypoints.astype(np.float32),
        "keypoint_visible": frame.keypoint_visible, "keypoint_contact": frame.keypoint_contact.astype(np.float32),
        "object_present": frame.object_id >= 0, "center": np.zeros(3, np.float32),
        "sequence": index, "frame_index": index, "dataset": 0,
    }
    if intensity:
        sample["intensity"] = frame.intensity.astype(np.float32)
    sample = grid_sample(center_on(sample, frame.box[:3]), GRID)
    sample["keypoints"] = np.where(sample["keypoint_visible"][:, None], sample["keypoints"], 0.0).astype(np.float32)
    features = [sample["coord"]] + ([sample["intensity"][:, None]] if intensity else [])
    sample["feat"] = np.concatenate(features, axis=1).astype(np.float32)
    return sample


def make_batch(rng: np.random.Generator, sizes: list[int], in_channels: int = 3,
               object_prob: float = 0.5) -> dict[str, torch.Tensor]:
    """A collated batch with one synthetic person per entry of ``sizes`` (points before grid sampling)."""
    intensity = in_channels == 4
    return collate([make_sample(rng, n, i, intensity, object_prob) for i, n in enumerate(sizes)])
