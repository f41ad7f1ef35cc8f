"""GPU speed and memory of the paper-size HOIL network (recipes/pretrain_paper.toml).

Inference rate at batch 1 of one ~2k-point person cloud (the paper reports 155.52 Hz, 8,435 MB on
an A6000), in float32 (no TF32) and under bfloat16 autocast, with ``torch.cuda.max_memory_allocated``
peaks; and one training step (forward + losses + backward) at batch 16 under bfloat16 autocast.
Rates are ``iterations / elapsed`` between ``torch.cuda.synchronize()`` calls after warm-up.
Without CUDA it returns ``{"skipped": reason}``.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import numpy as np
import torch

RECIPES = Path(__file__).resolve().parents[2] / "recipes"


def _bf16() -> torch.autocast:
    return torch.autocast("cuda", dtype=torch.bfloat16)


def _to(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def _rate(step, warmup: int, iterations: int) -> tuple[float, int]:
    """(calls per second, peak bytes allocated) of ``step`` after ``warmup`` calls."""
    for _ in range(warmup):
        step()
    torch.cuda.synchronize()
    torch.cuda.reset_peak_memory_stats()
    start = time.perf_counter()
    for _ in range(iterations):
        step()
    torch.cuda.synchronize()
    elapsed = time.perf_counter() - start
    return iterations / elapsed, torch.cuda.max_memory_allocated()


def run(quick: bool) -> dict:
    if not torch.cuda.is_available():
        return {"skipped": "no CUDA device on this machine (torch.cuda.is_available() is False); run on a GPU host"}
    from hoil_model import build_model, load_recipe
    from tests.helpers.point_batches import make_batch

    device = torch.device("cuda")
    recipe = load_recipe(RECIPES / "pretrain_paper.toml")
    torch.manual_seed(0)
    model = build_model(recipe).to(device)
    single = _to(make_batch(np.random.default_rng(0), [1900], object_prob=1.0), device)  # ≈2k points
    warmup, iterations = (3, 10) if quick else (10, 50)
    results: dict = {
        "device": torch.cuda.get_device_name(device),
        "torch": torch.__version__,
        "recipe": "recipes/pretrain_paper.toml",
        "params": model.parameter_counts()["total"],
        "inference_points": int(single["coord"].shape[0]),
    }

    model.eval()
    for name, precision in (("fp32", contextlib.nullcontext), ("bf16", _bf16)):
        def infer() -> None:
            with torch.no_grad(), precision():
                model(single)

        hz, peak = _rate(infer, warmup, iterations)
        results[f"inference_{name}_hz"] = round(hz, 2)
        results[f"inference_{name}_ms"] = round(1000 / hz, 2)
        results[f"inference_{name}_peak_mib"] = round(peak / 2**20, 1)

    train_batch_size = 4 if quick else 16
    sizes = [int(n) for n in np.random.default_rng(1).integers(200, 2001, train_batch_size)]
    batch = _to(make_batch(np.random.default_rng(2), sizes), device)
    model.train()

    def train_step() -> None:
        model.zero_grad(set_to_none=True)
        with _bf16():
            total = model.losses(model(batch), batch)["total"]
        total.backward()

    steps_per_s, peak = _rate(train_step, 2 if quick else 5, 3 if quick else 10)
    results.update({
        "train_batch_size": train_batch_size,
        "train_points": int(batch["coord"].shape[0]),
        "train_step_bf16_ms": round(1000 / steps_per_s, 1),
        "train_step_bf16_peak_mib": round(peak / 2**20, 1),
        "paper_reported": {"inference_hz": 155.52, "test_memory_mb": 8435, "params": 53_020_000, "gpu": "A6000"},
    })
    return results
