"""PTv3 in plain PyTorch: patch attention semantics, sample isolation, pooling maps, equivariance."""

import numpy as np
import pytest
import torch

from hoil_model.ptv3 import (
    BackboneConfig,
    Block,
    GridPool,
    PointLevel,
    PTv3,
    SerializedAttention,
    Unpool,
    build_patch_layout,
)
from hoil_model.serialization import ORDERS
from hoilgen.errors import UserError
from tests.helpers.point_batches import make_batch

TINY = BackboneConfig(
    enc_depths=(1, 1, 2), enc_channels=(8, 16, 16), enc_heads=(1, 2, 2), enc_patch_size=(16, 16, 16),
    dec_depths=(1, 1), dec_channels=(8, 16), dec_heads=(1, 2), dec_patch_size=(16, 16), drop_path=0.0,
)


def _batch(sizes, seed=0):
    return make_batch(np.random.default_rng(seed), sizes)


def _level(batch, shuffle=False, min_depth=2):
    return PointLevel.from_points(batch["coord"], batch["grid_coord"], batch["offset"], ORDERS, min_depth, shuffle)


def _sample_slices(offset):
    starts = [0] + offset[:-1].tolist()
    return [slice(s, e) for s, e in zip(starts, offset.tolist())]


def test_patch_layout_follows_ptv3_padding():
    k = 8
    counts = torch.tensor([5, 10, 23, 8, 3])
    layout = build_patch_layout(counts, k)
    starts = [0, 5, 15, 38, 46]
    # 10 points → 2 patches; 23 → 3; 8 → 1; the last patch of a sample is its last K points
    assert layout.full.shape == (6, k)
    assert sorted(layout.full[1].tolist()) == list(range(starts[1] + 2, starts[1] + 10))
    assert sorted(layout.full[4].tolist()) == list(range(starts[2] + 15, starts[2] + 23))
    assert layout.full[5].tolist() == list(range(38, 46))
    # samples below K form one short patch each, padded with -1 to the longest short patch
    assert layout.short.tolist() == [[0, 1, 2, 3, 4], [46, 47, 48, -1, -1]]
    flat = torch.cat([layout.full.reshape(-1), layout.short.reshape(-1)])
    assert torch.equal(flat[layout.slot], torch.arange(49))  # every position reads its own slot
    sample = torch.repeat_interleave(torch.arange(5), counts)
    for row in layout.full:
        assert len(set(sample[row].tolist())) == 1  # no patch spans two samples


def _reference_attention(attn: SerializedAttention, feat, level, order_index):
    """Patch attention spelled out sample by sample, patch by patch (PTv3 semantics)."""
    k, h = attn.patch_size, attn.num_heads
    order = level.serialization.order[order_index]
    qkv = attn.qkv(feat)[order]
    out_sorted = torch.empty(feat.shape[0], feat.shape[1])
    start = 0
    for n in level.counts.tolist():
        patches = [list(range(n))] if n <= k else [
            list(range(j * k, min(j * k + k, n))) if j * k + k <= n else list(range(n - k, n))
            for j in range((n + k - 1) // k)
        ]
        done = set()
        for p in patches:
            x = qkv[start + torch.tensor(p)].view(len(p), 3, h, -1)
            q, key, v = x[:, 0].transpose(0, 1), x[:, 1].transpose(0, 1), x[:, 2].transpose(0, 1)
            w = torch.softmax(q @ key.transpose(1, 2) / q.shape[-1] ** 0.5, dim=-1)
            o = (w @ v).transpose(0, 1).reshape(len(p), -1)
            for i, pos in enumerate(p):
                if pos not in done:
                    out_sorted[start + pos] = o[i]
                    done.add(pos)
        start += n
    out = out_sorted[level.serialization.inverse[order_index]]
    return attn.proj(out)


@pytest.mark.parametrize("order_index", [0, 2])
def test_serialized_attention_equals_patchwise_reference(order_index):
    torch.manual_seed(0)
    batch = _batch([30, 120, 2, 70, 8])  # 32, 107, 8, 79, 12 points: ragged full patches, two short
    level = _level(batch)
    attn = SerializedAttention(8, 2, patch_size=16).eval()
    feat = torch.randn(level.n, 8)
    with torch.no_grad():
        torch.testing.assert_close(attn(feat, level, order_index), _reference_attention(attn, feat, level, order_index),
                                   atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("perturbed_sample", [0, 1, 2, 3])
def test_attention_never_mixes_samples(perturbed_sample):
    torch.manual_seed(0)
    batch = _batch([6, 40, 2, 33])  # 12, 51, 8, 35 points: two short samples padded together, two ragged
    level = _level(batch)
    attn = SerializedAttention(8, 2, patch_size=16).eval()
    feat = torch.randn(level.n, 8)
    s = _sample_slices(batch["offset"])
    perturbed = feat.clone()
    perturbed[s[perturbed_sample]] += 5.0 * torch.randn_like(perturbed[s[perturbed_sample]])
    with torch.no_grad():
        a, b = attn(feat, level, 1), attn(perturbed, level, 1)
    for i in set(range(4)) - {perturbed_sample}:
        torch.testing.assert_close(a[s[i]], b[s[i]], atol=0, rtol=0)
    assert not torch.allclose(a[s[perturbed_sample]], b[s[perturbed_sample]])


def test_backbone_never_mixes_samples_in_eval():
    torch.manual_seed(0)
    batch = _batch([60, 300, 45, 200])
    model = PTv3(TINY, 3).eval()
    s = _sample_slices(batch["offset"])
    feat = batch["feat"].clone()
    feat[s[1]] += torch.randn_like(feat[s[1]])
    with torch.no_grad():
        a = model(batch["feat"], model.make_level(batch["coord"], batch["grid_coord"], batch["offset"])).decoder[-1]
        b = model(feat, model.make_level(batch["coord"], batch["grid_coord"], batch["offset"])).decoder[-1]
    for i in (0, 2, 3):
        torch.testing.assert_close(a[s[i]], b[s[i]], atol=1e-6, rtol=1e-5)
    assert not torch.allclose(a[s[1]], b[s[1]])


def test_pooling_maps_round_trip():
    batch = _batch([150, 400])
    fine = _level(batch, min_depth=3)
    coarse = fine.coarsen()
    assert torch.equal(coarse.grid[coarse.cluster], fine.grid >> 1)
    assert torch.equal(coarse.batch[coarse.cluster], fine.batch)
    cells = torch.column_stack([coarse.batch, coarse.grid])
    assert len(torch.unique(cells, dim=0)) == coarse.n  # one point per occupied cell
    assert coarse.counts.sum() == coarse.n and bool((coarse.batch.diff() >= 0).all())
    mean = torch.zeros(coarse.n, 3).index_add_(0, coarse.cluster, fine.coord)
    mean /= torch.bincount(coarse.cluster)[:, None]
    torch.testing.assert_close(coarse.coord, mean)
    # unpooling hands every fine point its own cell's feature (projections made identities)
    unpool = Unpool(4, 4, 4)
    for seq in (unpool.proj, unpool.proj_skip):
        seq[0].weight.data = torch.eye(4)
        seq[0].bias.data.zero_()
        seq[1], seq[2] = torch.nn.Identity(), torch.nn.Identity()
    cell_feat, skip = torch.randn(coarse.n, 4), torch.randn(fine.n, 4)
    with torch.no_grad():
        torch.testing.assert_close(unpool(cell_feat, skip, coarse), skip + cell_feat[coarse.cluster])


def test_grid_pool_is_a_per_cell_max():
    batch = _batch([200])
    fine = _level(batch, min_depth=3)
    coarse = fine.coarsen()
    pool = GridPool(3, 5)
    feat = torch.randn(fine.n, 3)
    pooled, aux = pool.reduce(feat, fine, coarse, None)
    projected = pool.proj(feat)
    for cell in range(0, coarse.n, 7):
        torch.testing.assert_close(pooled[cell], projected[coarse.cluster == cell].max(dim=0).values)
    assert aux == {}


def test_permuting_points_permutes_outputs():
    torch.manual_seed(0)
    batch = _batch([80, 250, 140])
    model = PTv3(TINY, 3).eval()
    perm = torch.cat([torch.randperm(e - s.start) + s.start for s, e in
                      zip(_sample_slices(batch["offset"]), batch["offset"].tolist())])
    with torch.no_grad():
        a = model(batch["feat"], model.make_level(batch["coord"], batch["grid_coord"], batch["offset"])).decoder[-1]
        b = model(batch["feat"][perm], model.make_level(batch["coord"][perm], batch["grid_coord"][perm],
                                                         batch["offset"])).decoder[-1]
    torch.testing.assert_close(a[perm], b, atol=1e-5, rtol=1e-4)


def test_cpe_reads_the_previous_blocks_output():
    torch.manual_seed(0)
    batch = _batch([120, 90])
    level = _level(batch)
    first, second = Block(8, 2, 16), Block(8, 2, 16)
    seen = []
    second.cpe.conv.register_forward_hook(lambda module, args, output: seen.append(args[0]))
    feat = torch.randn(level.n, 8)
    out1 = first(feat, level, 0)
    second(out1, level, 1)
    assert seen[0] is out1


def test_orders_are_shuffled_in_training_and_fixed_in_eval():
    batch = _batch([100, 100])
    model = PTv3(TINY, 3)
    model.train()
    seen = {model.make_level(batch["coord"], batch["grid_coord"], batch["offset"]).block_orders for _ in range(20)}
    assert len(seen) > 1 and all(sorted(p) == [0, 1, 2, 3] for p in seen)
    model.eval()
    assert model.make_level(batch["coord"], batch["grid_coord"], batch["offset"]).block_orders == (0, 1, 2, 3)


def test_drop_path_drops_single_points_as_ptv3():
    from hoil_model.ptv3 import DropPath

    torch.manual_seed(0)
    batch = _batch([500, 600, 700])
    level = _level(batch)
    drop = DropPath(0.5).train()
    out = drop(torch.ones(level.n, 4), level)
    assert set(torch.unique(out).tolist()) == {0.0, 2.0}
    assert bool((out == out[:, :1]).all())  # a point's channels go together
    for s in _sample_slices(batch["offset"]):
        assert 0.35 < float((out[s, 0] == 0).float().mean()) < 0.65  # points within one sample differ
    assert torch.equal(drop.eval()(torch.ones(level.n, 4), level), torch.ones(level.n, 4))


def test_default_config_has_ptv3_base_size():
    model = PTv3(BackboneConfig(), 6)
    n = sum(p.numel() for p in model.parameters())
    assert 45.5e6 < n < 46.5e6  # PTv3 reports 46.2 M


def test_config_rejects_inconsistent_sizes():
    with pytest.raises(UserError, match="model.backbone.enc_heads"):
        BackboneConfig(enc_heads=(3, 4, 8, 16, 32))
    with pytest.raises(UserError, match="model.backbone.dec_channels"):
        BackboneConfig(dec_channels=(64, 64, 128))
    with pytest.raises(UserError, match="model.backbone.orders"):
        BackboneConfig(orders=("peano",))
    with pytest.raises(UserError, match="at least two stages"):
        BackboneConfig(enc_depths=(2,), enc_channels=(32,), enc_heads=(2,), enc_patch_size=(64,), dec_depths=(),
                       dec_channels=(), dec_heads=(), dec_patch_size=())


def test_bad_offsets_are_rejected():
    batch = _batch([50, 60])
    n = batch["coord"].shape[0]
    with pytest.raises(ValueError, match="at least one point"):
        PointLevel.from_points(batch["coord"], batch["grid_coord"], torch.tensor([20, 20, n]), ORDERS)
    with pytest.raises(ValueError, match="offset"):
        PointLevel.from_points(batch["coord"], batch["grid_coord"], torch.tensor([20, n - 1]), ORDERS)


def test_batch_norm_momentum_comes_from_the_config_and_one_point_keeps_running_stats():
    from hoil_model.ptv3 import PointBatchNorm

    model = PTv3(BackboneConfig(**{**TINY.__dict__, "bn_momentum": 0.1}), 3)
    norms = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm1d)]
    assert norms and all(isinstance(m, PointBatchNorm) and m.momentum == 0.1 for m in norms)
    bn = norms[0].train()
    before = bn.running_mean.clone(), bn.running_var.clone()
    one = torch.randn(1, bn.num_features)
    expected = (one - before[0]) / torch.sqrt(before[1] + bn.eps) * bn.weight + bn.bias
    assert torch.allclose(bn(one), expected, atol=1e-6)
    assert torch.equal(bn.running_mean, before[0]) and torch.equal(bn.running_var, before[1])
    bn(torch.randn(4, bn.num_features) + 5.0)
    assert bn.running_mean.mean() > 0.4  # a real batch updates them with momentum 0.1
    with pytest.raises(UserError, match="bn_momentum"):
        BackboneConfig(bn_momentum=0.0)
