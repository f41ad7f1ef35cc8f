"""``--workers 2`` against ``--workers 1``, whole commands timed side by side in one run.

Each render is a fresh ``python -m hoilgen render`` process, so interpreter start, imports, worker
start-up and the last shard's writing all count: the wall-clock rate a user sees. A short render
(500 frames in two shards of 250: two shards are needed for two processes to share the work, since a
shard is never split) and a long one (2,000 frames in eight shards) run in interleaved rounds, the
order flipped each round; the best round of each is kept (others load the same cores). The marginal
rate (long minus short frames over long minus short seconds) is what a process adds once started.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _render_s(out: Path, frames: int, shard_size: int, workers: int) -> float:
    """Seconds for one whole render command (the process from start to exit)."""
    shutil.rmtree(out, ignore_errors=True)
    command = [sys.executable, "-m", "hoilgen", "render", "--dataset", "behave", "--frames", str(frames),
               "--shard-size", str(shard_size), "--workers", str(workers), "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    start = time.perf_counter()
    done = subprocess.run(command, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"render failed: {done.stderr[-2000:]}")
    return seconds


def _rounds(root: Path, frames: int, shard_size: int, rounds: int) -> dict[int, float]:
    """Best seconds per worker count over interleaved rounds (order flipped each round)."""
    best = {1: float("inf"), 2: float("inf")}
    for r in range(rounds):
        for workers in (1, 2) if r % 2 == 0 else (2, 1):
            best[workers] = min(best[workers], _render_s(root / f"w{workers}", frames, shard_size, workers))
    return best


def run(quick: bool) -> dict:
    root = Path(tempfile.mkdtemp(prefix="hoil-bench-workers-"))
    short, long_, rounds = (100, 400, 1) if quick else (500, 2000, 3)
    try:
        s = _rounds(root, short, short // 2, rounds)
        ell = _rounds(root, long_, short // 2, rounds)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    marginal = {w: (long_ - short) / (ell[w] - s[w]) for w in (1, 2)}
    return {
        "short_frames": short,
        "long_frames": long_,
        "shard_size": short // 2,
        "rounds": rounds,
        "short_workers1_s": round(s[1], 2),
        "short_workers2_s": round(s[2], 2),
        "short_workers2_over_1": round(s[1] / s[2], 3),
        "long_workers1_s": round(ell[1], 2),
        "long_workers2_s": round(ell[2], 2),
        "long_workers2_over_1": round(ell[1] / ell[2], 3),
        "marginal_workers1_frames_per_s": round(marginal[1], 1),
        "marginal_workers2_frames_per_s": round(marginal[2], 1),
        "marginal_workers2_over_1": round(marginal[2] / marginal[1], 3),
    }
