"""Training-loader throughput from a shard (frames/s), beside the raw read rates it builds on.

A realistic shard (2,000 frames × ~1,000 points, the writer's default chunking) is written with
``tests.helpers.shards`` before timing. Measured side by side in one run:
- raw block reads: ``Shard.frames`` over consecutive 256-frame blocks (the loader's read pattern);
- raw per-frame reads in random order: ``Shard.frame(i)`` (what a naive shuffled loader would do);
- the training DataLoader (mixture sampler, block cache, all train transforms, collation, batch 64)
  with 0 and 2 worker processes, one full epoch each (rates after the first batch; the time to the
  first batch, worker start-up included, is reported apart); and the evaluation loader.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from hoil_model.data import DataConfig, make_loader
from hoilgen.shards import open_shard
from tests.helpers.shards import write_shard


def _loader_rate(config: DataConfig, train: bool) -> tuple[float, float, int]:
    """(frames/s after the first batch, seconds to the first batch, points per frame) over one epoch."""
    loader = make_loader(config, train=train)
    start = time.perf_counter()
    iterator = iter(loader)
    first = next(iterator)
    ready = time.perf_counter()
    frames, points = 0, len(first["coord"])
    for batch in iterator:
        frames += len(batch["offset"])
        points += len(batch["coord"])
    rate = frames / (time.perf_counter() - ready)
    return rate, ready - start, points // (frames + len(first["offset"]))


def run(quick: bool) -> dict:
    n_frames = 400 if quick else 2000
    root = Path(tempfile.mkdtemp(prefix="hoil-bench-loader-"))
    try:
        start = time.perf_counter()
        path = write_shard(root / "bench.zarr", n_frames=n_frames, points_per_frame=1000, n_sequences=n_frames // 200,
                           frame_chunk=256, chunk_points=65536, seed=0)
        build_s = time.perf_counter() - start
        shard = open_shard(path)

        start = time.perf_counter()
        for first in range(0, shard.n_frames, 256):
            shard.frames(first, min(first + 256, shard.n_frames))
        block_rate = shard.n_frames / (time.perf_counter() - start)

        order = np.random.default_rng(0).permutation(shard.n_frames)[: min(200, shard.n_frames)]
        start = time.perf_counter()
        for i in order:
            shard.frame(int(i))
        random_rate = len(order) / (time.perf_counter() - start)

        base = dict(train=(str(path),), val=(str(path),), batch_size=64, block_frames=256, buffer_blocks=4,
                    cache_blocks=8)
        train0, first0, points = _loader_rate(DataConfig(workers=0, **base), train=True)
        train2, first2, _ = _loader_rate(DataConfig(workers=2, **base), train=True)
        eval0, _, _ = _loader_rate(DataConfig(workers=0, **base), train=False)
        return {
            "frames": shard.n_frames,
            "stored_points_per_frame": round(shard.n_points / shard.n_frames),
            "points_per_frame_after_grid_sampling": points,
            "shard_build_s": round(build_s, 2),
            "raw_block_read_frames_per_s": round(block_rate, 1),
            "raw_random_frame_read_frames_per_s": round(random_rate, 1),
            "block_vs_random_read": round(block_rate / random_rate, 1),
            "train_loader_frames_per_s_workers0": round(train0, 1),
            "train_loader_frames_per_s_workers2": round(train2, 1),
            "eval_loader_frames_per_s_workers0": round(eval0, 1),
            "first_batch_s_workers0": round(first0, 3),
            "first_batch_s_workers2": round(first2, 3),
            "train_workers2_vs_workers0": round(train2 / train0, 2),
            "train_loader_vs_raw_block_read": round(train0 / block_rate, 3),
        }
    finally:
        shutil.rmtree(root, ignore_errors=True)
