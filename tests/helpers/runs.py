"""Tiny training runs for the trainer / evaluation / CLI tests: a few-frame shard set and a small recipe.

``tiny_recipe`` writes a recipe TOML with a three-stage PTv3 of a few thousand parameters, the
paper's loss terms with small contrastive subsets, and a ``[train]`` section; keyword arguments
override ``[train]`` keys (other keys: ``load_recipe(path, ["section.key=value"])``).
"""

from __future__ import annotations

import json
from pathlib import Path

from tests.helpers.shards import write_shard

TINY_MODEL = """
[model.backbone]
enc_depths = [1, 1, 1]
enc_channels = [8, 16, 32]
enc_heads = [1, 2, 2]
enc_patch_size = [32, 32, 32]
dec_depths = [1, 1]
dec_channels = [16, 16]
dec_heads = [2, 2]
dec_patch_size = [32, 32]
drop_path = 0.1

[model.heads]
feature_dim = 32
embed_dim = 16
decoder_dropout = 0.1
"""


def tiny_shards(root: Path, n_frames: int = 12, seed: int = 0, points: int = 200, sequences: int = 2) -> Path:
    """A folder with one small synthetic shard of ``n_frames`` frames in ``sequences`` sequences."""
    write_shard(root / "shard-00000.zarr", n_frames=n_frames, points_per_frame=points, seed=seed,
                object_probability=1.0, n_sequences=sequences)
    return root


def tiny_recipe(path: Path, train: list[Path], val: list[Path] | None = None, *, batch_size: int = 4,
                data: dict | None = None, **train_keys) -> Path:
    """Write a tiny recipe to ``path`` and return it."""
    train_table = {"steps": 3, "lr": 1e-3, "log_every": 1, "seed": 0, "device": "cpu", "threads": 1, **train_keys}
    data_table = {"train": [str(p) for p in train], "val": [str(p) for p in (val or [])], "batch_size": batch_size,
                  "workers": 0, **(data or {})}
    lines = [TINY_MODEL, "[data]"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in data_table.items()]
    lines += ["", "[loss]", "tsc_target_steps = 20", "contrast_max_per_class = 32", "contrast_max_points = 256", ""]
    lines += ["[train]"] + [f"{k} = {json.dumps(v)}" for k, v in train_table.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def train_rows(run: Path) -> list[dict]:
    """The train rows of a run's metrics.jsonl."""
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
    return [r for r in rows if r["split"] == "train"]
