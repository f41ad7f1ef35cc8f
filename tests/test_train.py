"""The trainer: exact resume, non-finite stops, global batches, schedules, checkpoints, DDP, learning."""

import json
import math
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

import hoil_model.losses as losses_module
from hoil_model.checkpoint import load_checkpoint, save_atomic
from hoil_model.data import ShardDataset
from hoil_model.evaluate import MeanPose, eval_dataset, evaluate, model_from_checkpoint
from hoil_model.optim import TrainConfig, lr_at
from hoil_model.recipe import load_recipe
from hoil_model.sampling import MixtureSampler
from hoil_model.train import GlobalBatches, NonFiniteLoss, World, pretrain
from hoilgen.errors import UserError
from hoilgen.shards import ShardWriter
from tests.helpers.runs import tiny_recipe, tiny_shards, train_rows
from tests.helpers.shards import OBJECTS, SENSOR, synthetic_frame

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    return tiny_shards(tmp_path_factory.mktemp("shards"), n_frames=12)


def test_resume_continues_with_the_same_losses_and_weights(tmp_path, shards):
    recipe = load_recipe(tiny_recipe(tmp_path / "r.toml", [shards], steps=6, checkpoint_every=3))
    straight = tmp_path / "straight"
    pretrain(recipe, straight, progress=False)  # 12 frames / batch 4: 3 batches per epoch, so 6 steps cross an epoch

    interrupted = tmp_path / "interrupted"
    (interrupted / "checkpoints").mkdir(parents=True)
    shutil.copy(straight / "checkpoints" / "step-3.pt", interrupted / "checkpoints" / "last.pt")
    lines = (straight / "metrics.jsonl").read_text().splitlines()
    (interrupted / "metrics.jsonl").write_text("\n".join(lines[:5]) + "\n")  # logged up to step 5, then killed
    pretrain(recipe, interrupted, resume=True, progress=False)

    first, second = train_rows(straight), train_rows(interrupted)
    assert [r["step"] for r in second] == [1, 2, 3, 4, 5, 6]  # rows after the checkpoint are logged once
    for a, b in zip(first[3:], second[3:]):
        assert a["lr"] == b["lr"] and a["epoch"] == b["epoch"]
        for term in ("total", "seg", "coord", "hoicl", "cppool"):
            assert b[term] == pytest.approx(a[term], rel=1e-5, abs=1e-6), (a["step"], term)
    end_a = load_checkpoint(straight / "checkpoints" / "last.pt")
    end_b = load_checkpoint(interrupted / "checkpoints" / "last.pt")
    assert end_a["step"] == end_b["step"] == 6 and end_a["epoch"] == end_b["epoch"] == 1
    for name, tensor in end_a["model"].items():
        # CPU scatter adds are not bitwise repeatable; a bias feeding BatchNorm (grad ≈ 0) amplifies that in Adam
        torch.testing.assert_close(end_b["model"][name], tensor, rtol=1e-3, atol=1e-4, msg=name)
    # A rerun without --resume must not overwrite the finished run.
    with pytest.raises(UserError, match="already holds a run"):
        pretrain(recipe, straight, progress=False)


def test_resume_refuses_a_changed_recipe(tmp_path, shards):
    pretrain(load_recipe(tiny_recipe(tmp_path / "r.toml", [shards], steps=1)), tmp_path / "run", progress=False)
    changed = load_recipe(tiny_recipe(tmp_path / "r2.toml", [shards], steps=2, lr=5e-4))
    with pytest.raises(UserError, match="train.lr"):
        pretrain(changed, tmp_path / "run", resume=True, progress=False)


def test_nan_loss_stops_naming_the_term_and_saves_the_last_good_state(tmp_path, shards, monkeypatch):
    recipe = load_recipe(tiny_recipe(tmp_path / "r.toml", [shards], steps=5))
    calls = {"n": 0}
    real = losses_module.keypoint_coord_loss

    def coord_goes_nan(pred, target, visible):
        calls["n"] += 1
        value = real(pred, target, visible)
        return value * float("nan") if calls["n"] == 3 else value

    monkeypatch.setattr(losses_module, "keypoint_coord_loss", coord_goes_nan)
    with pytest.raises(NonFiniteLoss, match=r"loss term 'coord' is nan at step 3.*last good state \(step 2\)"):
        pretrain(recipe, tmp_path / "run", progress=False)
    saved = load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt")
    assert saved["step"] == 2 and saved["batch_in_epoch"] == 2
    assert all(torch.isfinite(t).all() for t in saved["model"].values() if t.is_floating_point())
    assert [r["step"] for r in train_rows(tmp_path / "run")] == [1, 2]


def test_global_batches_are_the_same_whatever_the_process_count(shards):
    recipe = load_recipe(tiny_recipe(Path(shards) / "r.toml", [shards]))
    dataset = ShardDataset.from_entries(recipe.data.train, recipe.data, train=True)

    def batches(rank, size, skip=0):
        sampler = MixtureSampler(dataset, recipe.data.train_ratios, seed=3)
        gb = GlobalBatches(sampler, 4, World(rank, size))
        gb.set_epoch(1, skip)
        return list(gb)

    one = batches(0, 1)
    halves = [batches(r, 2) for r in range(2)]
    assert len(one) == 3 and all(len(b) == 2 for b in halves[0])
    for k, full in enumerate(one):
        assert halves[0][k] + halves[1][k] == full
    assert batches(0, 1, skip=2) == one[2:]
    assert len({key.frame for b in one for key in b}) == 12


def test_schedules_warm_up_and_anneal():
    cos = TrainConfig(steps=100, lr=1e-3, warmup=10, final_lr=1e-5)
    assert lr_at(0, 100, cos) == pytest.approx(1e-4) and lr_at(9, 100, cos) == pytest.approx(1e-3)
    assert lr_at(99, 100, cos) == pytest.approx(1e-5)
    assert lr_at(10, 100, cos) > lr_at(50, 100, cos) > lr_at(90, 100, cos)
    one = TrainConfig(steps=100, lr=1e-3, schedule="onecycle")
    assert lr_at(0, 100, one) == pytest.approx(1e-4) and lr_at(5, 100, one) == pytest.approx(1e-3)
    assert lr_at(99, 100, one) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(UserError, match="train.steps and train.epochs are both set"):
        TrainConfig(steps=3, epochs=2)


def test_checkpoints_load_weights_only_and_bad_files_are_one_line(tmp_path):
    good = tmp_path / "good.pt"
    save_atomic({"format": "hoil-checkpoint", "version": 1, "step": 1, "recipe": {}, "model": {},
                 "mean_pose": {}}, good)
    assert torch.load(good, weights_only=True)["step"] == 1
    assert not list(tmp_path.glob(".*tmp*"))
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(2)}, foreign)

    class Evil:
        def __reduce__(self):
            return (os.system, ("echo pwned",))

    unsafe = tmp_path / "unsafe.pt"
    torch.save({"format": "hoil-checkpoint", "x": Evil()}, unsafe)
    for path, message in ((truncated, "not a readable hoil checkpoint"), (foreign, "not a hoil checkpoint"),
                          (unsafe, "not a readable hoil checkpoint"), (tmp_path / "none.pt", "checkpoint not found")):
        with pytest.raises(UserError, match=message) as info:
            load_checkpoint(path)
        assert "\n" not in str(info.value)


def _equal_count_shard(path, n_frames=8, n_points=120, seed=0):
    """Frames of exactly ``n_points`` points, one per 1 cm voxel, all keypoints visible (DDP test)."""
    rng = np.random.default_rng(seed)
    with ShardWriter(path, dataset="behave", source="procedural", sensor=SENSOR, fps=30.0,
                     generator={"seed": seed}, objects=OBJECTS) as writer:
        for i in range(n_frames):
            frame = synthetic_frame(rng, t=i / 30, place=np.array([6.0 + i, 0.5]), yaw=0.3 * i, phase=0.0,
                                    n_points=400, with_object=True, intensity=False, sequence="s0", frame_index=i,
                                    dataset="behave", seed=seed)
            cell = np.floor((frame.xyz - frame.xyz.min(0)) / 0.01).astype(np.int64)
            _, first = np.unique(cell, axis=0, return_index=True)
            keep = np.sort(first)
            keep = np.concatenate([keep[frame.part[keep] == 24][:20], keep[frame.part[keep] != 24]])[:n_points]
            assert len(keep) == n_points and (frame.part[keep] == 24).any()
            writer.add(replace(frame, xyz=frame.xyz[keep], part=frame.part[keep], contact=frame.contact[keep],
                               ring=frame.ring[keep]))
    return path


DETERMINISTIC = ["model.backbone.drop_path=0", "model.heads.decoder_dropout=0", "model.backbone.shuffle_orders=false",
                 "data.object_removal=0", "data.flip=0", "data.rotate=false", "data.scale_min=1.0",
                 "data.scale_max=1.0", "data.jitter_sigma=0", "loss.hoicl=0"]


@pytest.mark.slow
def test_two_process_ddp_matches_one_process_on_the_same_global_batch(tmp_path):
    shard = _equal_count_shard(tmp_path / "eq.zarr")
    recipe_path = tiny_recipe(tmp_path / "r.toml", [shard], steps=3, batch_size=4)
    sets = [a for s in DETERMINISTIC for a in ("--set", s)]
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    for name, launcher in (("one", [sys.executable, "-m", "hoil_model"]),
                           ("two", [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2",
                                    "--master-port", "29533", "-m", "hoil_model"])):
        subprocess.run([*launcher, "pretrain", "--recipe", str(recipe_path), "--out", str(tmp_path / name),
                        "--no-progress", *sets], check=True, env=env, cwd=REPO, capture_output=True, timeout=300)
    one, two = train_rows(tmp_path / "one"), train_rows(tmp_path / "two")
    assert [r["step"] for r in two] == [1, 2, 3]
    for a, b in zip(one, two):
        for term in ("total", "seg", "contact", "coord", "keypoint_contact", "cppool"):
            assert b[term] == pytest.approx(a[term], rel=1e-4, abs=1e-6), (a["step"], term)
    assert not (tmp_path / "two" / "tb").exists() or len(list((tmp_path / "two" / "tb").iterdir())) == 1


@pytest.mark.slow
def test_overfitting_eight_frames_beats_the_mean_pose_floor(tmp_path):
    """Learning test: training-set MPJPE must drop well below the mean-pose floor (model quality)."""
    shards = tiny_shards(tmp_path / "s", n_frames=8, points=300, sequences=8)  # eight arm-swing phases
    recipe = load_recipe(tiny_recipe(tmp_path / "r.toml", [shards], steps=300, batch_size=8, lr=2e-3, warmup=20,
                                     log_every=50),
                         DETERMINISTIC[:3] + ["data.object_removal=0", "data.flip=0", "data.rotate=false",
                                              "model.backbone.bn_momentum=0.1", "data.align=true"])
    summary = pretrain(recipe, tmp_path / "run", progress=False)
    state = load_checkpoint(summary["checkpoint"])
    model, _ = model_from_checkpoint(state)
    result = evaluate(model, eval_dataset([str(shards)], recipe.data), MeanPose.from_state(state["mean_pose"]), 8)
    (tmp_path.parent / "learning.json").write_text(json.dumps(result))
    print(f"train-set MPJPE {result['mpjpe_mm']:.1f} mm, floor {result['baseline_mpjpe_mm']:.1f} mm")
    # Measured: 31 mm against a 47 mm floor (PTv3's BatchNorm momentum 0.01: 177 mm; without the votes' loss: 47 mm).
    assert result["mpjpe_mm"] < 0.75 * result["baseline_mpjpe_mm"]
    assert math.isfinite(result["seg_miou"])
