import pickle

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from hoil_model.data import DataConfig, ShardDataset, collate, make_loader, resolve_shards
from hoil_model.sampling import MixtureSampler, SampleKey
from hoilgen.errors import UserError
from hoilgen.shards import open_shard, validate_shard
from tests.helpers.shards import write_shard

QUIET = dict(object_removal=0.0, flip=0.0, rotate=False, scale_min=1.0, scale_max=1.0, jitter_sigma=0.0)


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("shards")
    a = write_shard(root / "behave" / "a.zarr", n_frames=40, dataset="behave", seed=1, intensity=True)
    b = write_shard(root / "chairs" / "b.zarr", n_frames=24, dataset="chairs", seed=2, n_sequences=3, intensity=True)
    return root, a, b


def _config(**kw) -> DataConfig:
    base = dict(block_frames=8, buffer_blocks=3, cache_blocks=3, batch_size=4, workers=0)
    base.update(kw)
    return DataConfig(**base)


def test_helper_shards_are_valid_and_reproducible(shards, tmp_path):
    _, a, b = shards
    assert validate_shard(a) == [] and validate_shard(b) == []
    again = write_shard(tmp_path / "again.zarr", n_frames=40, dataset="behave", seed=1, intensity=True)
    first, second = open_shard(a).frames(0, 40), open_shard(again).frames(0, 40)
    assert all(np.array_equal(first[k], second[k]) for k in first)
    parts = np.bincount(first["part"], minlength=26)
    assert (parts > 0).all() and ((first["contact"] == 1) & (first["part"] < 24)).any()


def test_eval_samples_are_the_stored_frame_centred_and_grid_sampled(shards):
    _, a, _ = shards
    ds = ShardDataset([[a]], _config(), train=False)
    raw = open_shard(a).frame(5)
    sample = ds[5]
    centre = raw["box"][:3]
    assert np.array_equal(sample["center"], centre)
    assert np.allclose(sample["keypoints"], np.where(raw["keypoint_visible"][:, None], raw["keypoints"] - centre, 0))
    # every kept point is a stored point, with its own labels
    match = np.abs((sample["coord"] + centre)[:, None] - raw["xyz"][None]).max(-1) < 1e-5
    assert match.any(1).all()
    idx = match.argmax(1)
    assert np.array_equal(sample["part"], raw["part"][idx]) and np.array_equal(sample["contact"], raw["contact"][idx])
    assert len(np.unique(sample["grid_coord"], axis=0)) == len(sample["grid_coord"])
    assert np.array_equal(sample["feat"][:, :3], sample["coord"])
    assert ds[5]["coord"].tobytes() == sample["coord"].tobytes()  # eval is deterministic


def test_collated_batches_follow_the_contract(shards):
    _, a, b = shards
    ds = ShardDataset([[a], [b]], _config(features=("coord", "intensity")), train=True)
    keys = [SampleKey(i, 0, i) for i in (0, 3, 45, 50)]
    batch = collate([ds[k] for k in keys])
    n = len(batch["coord"])
    assert batch["coord"].dtype == torch.float32 and batch["coord"].shape == (n, 3)
    assert batch["grid_coord"].dtype == torch.int64 and batch["feat"].shape == (n, 4)
    assert batch["offset"].tolist()[-1] == n and batch["offset"].dtype == torch.int64
    assert torch.equal(torch.bincount(batch["batch"]), torch.diff(batch["offset"], prepend=torch.zeros(1, dtype=torch.long)))
    assert batch["part"].max() <= 25 and set(batch["contact"].unique().tolist()) <= {0, 1, 255}
    assert ((batch["contact"] == 255) == (batch["part"] == 25)).all()
    assert batch["keypoints"].shape == (4, 16, 3) and batch["keypoint_visible"].dtype == torch.bool
    assert batch["keypoint_contact"].dtype == torch.float32 and batch["object_present"].shape == (4,)
    assert batch["dataset"].tolist() == [0, 0, 1, 1]
    for i in range(4):
        sel = batch["batch"] == i
        gc, c = batch["grid_coord"][sel], batch["coord"][sel]
        assert (gc.min(0).values == 0).all()
        assert ((gc.float() * 0.01 - (c - c.min(0).values)).abs() < 0.0101).all()
    assert batch["frame_index"].dtype == torch.int64 and batch["sequence"].dtype == torch.int64


def test_object_removal_in_training_drops_object_points_and_keypoint(shards):
    _, a, _ = shards
    ds = ShardDataset([[a]], _config(**dict(QUIET, object_removal=1.0)), train=True)
    keep = ShardDataset([[a]], _config(**QUIET), train=True)
    had_object = [i for i in range(40) if (keep[SampleKey(i, 0, i)]["part"] == 24).any()]
    assert had_object
    batch = collate([ds[SampleKey(i, 0, i)] for i in had_object])
    assert not (batch["part"] == 24).any()
    assert not batch["keypoint_visible"][:, 15].any() and not batch["object_present"].any()
    assert (batch["keypoints"][:, 15] == 0).all()


def test_training_view_is_seeded_by_the_key(shards):
    _, a, _ = shards
    ds = ShardDataset([[a]], _config(), train=True)
    one, same, other = ds[SampleKey(3, 1, 7)], ds[SampleKey(3, 1, 7)], ds[SampleKey(3, 2, 7)]
    assert one["coord"].tobytes() == same["coord"].tobytes()
    assert one["coord"].tobytes() != other["coord"].tobytes()


def test_dataloader_batches_do_not_depend_on_the_worker_count(shards):
    _, a, b = shards
    batches = {}
    for workers in (0, 2):
        ds = ShardDataset([[a], [b]], _config(workers=workers), train=True)
        sampler = MixtureSampler(ds, (1.0, 2.0), seed=5, buffer_blocks=3)
        sampler.set_epoch(3)
        loader = DataLoader(ds, batch_size=4, sampler=sampler, num_workers=workers, collate_fn=collate)
        batches[workers] = list(loader)
    assert len(batches[0]) == len(batches[2]) == (40 + 48) // 4
    for x, y in zip(batches[0], batches[2]):
        assert x.keys() == y.keys()
        assert all(torch.equal(x[k], y[k]) for k in x)


def test_sampler_and_cache_read_each_block_once_per_visit(shards):
    _, a, b = shards
    ds = ShardDataset([[a], [b]], _config(buffer_blocks=3, cache_blocks=3), train=True)
    n_blocks = len(ds.block_table().first)
    sampler = MixtureSampler(ds, (1.0, 1.0), seed=2, buffer_blocks=3)
    for key in sampler:
        ds.raw_sample(key.frame)
    assert ds.block_reads == n_blocks
    twice = ShardDataset([[a], [b]], _config(buffer_blocks=3, cache_blocks=3), train=True)
    sampler = MixtureSampler(twice, (2.0, 2.0), seed=2, buffer_blocks=3)
    for key in sampler:
        twice.raw_sample(key.frame)
    assert n_blocks < twice.block_reads <= 2 * n_blocks


def test_dataset_pickles_without_open_shards(shards):
    _, a, _ = shards
    ds = ShardDataset([[a]], _config(), train=False)
    ds[0]
    assert ds._shards and ds._cache
    clone = pickle.loads(pickle.dumps(ds))
    assert not clone._shards and not clone._cache
    assert np.array_equal(clone[0]["coord"], ds[0]["coord"])


def test_sequences_get_global_ids_across_shards(shards, tmp_path):
    _, a, b = shards
    again = write_shard(tmp_path / "a_copy.zarr", n_frames=40, dataset="behave", seed=1, intensity=True)
    ds = ShardDataset([[a, again], [b]], _config(), train=False)
    assert ds.sequence_names == ["behave/behave_seq000", "behave/behave_seq001", "chairs/chairs_seq000",
                                 "chairs/chairs_seq001", "chairs/chairs_seq002"]
    assert ds[0]["sequence"] == ds[40]["sequence"] == 0
    assert ds[80]["sequence"] == 2 and ds[80]["dataset"] == 1


def test_resolving_entries(shards, tmp_path):
    root, a, b = shards
    assert resolve_shards(root) == [a, b]
    assert resolve_shards(str(root / "*" / "*.zarr")) == [a, b]
    assert resolve_shards(a) == [a]
    with pytest.raises(UserError, match="no hoil shards"):
        resolve_shards(tmp_path / "nothing")
    plain = write_shard(tmp_path / "plain.zarr", n_frames=4)
    with pytest.raises(UserError, match="intensity"):
        ShardDataset([[plain]], _config(features=("coord", "intensity")), train=False)


def test_make_loader_builds_the_training_mixture(shards):
    root, _, _ = shards
    config = _config(train=(str(root / "behave"), str(root / "chairs")), ratios=(1.0, 0.5), val=(str(root),))
    loader = make_loader(config, train=True)
    assert len(loader.sampler) == 52 and len(loader) == 13
    first = next(iter(loader))
    assert first["keypoints"].shape == (4, 16, 3)
    assert len(make_loader(config, train=False).sampler) == 64


@pytest.mark.parametrize("bad", [
    dict(train=("x",), ratios=(1.0, 2.0)), dict(features=("xyz",)), dict(features=("intensity",)),
    dict(grid_size=0.0), dict(block_frames=0), dict(ratios=(-1.0,), train=("x",)), dict(workers=-1),
])
def test_data_config_rejects_bad_values(bad):
    with pytest.raises(UserError, match="data\\."):
        DataConfig(**bad)
