import numpy as np
import pytest

from hoil_model.sampling import BlockTable, MixtureSampler, epoch_order, iter_buffers, plan_epoch
from hoilgen.errors import UserError


class Blocks:
    """A stand-in dataset: shards of the given frame counts, one mixture dataset per entry of ``groups``."""

    def __init__(self, groups: list[list[int]], block_frames: int = 8) -> None:
        firsts, lengths, owners, frame_ds = [], [], [], []
        start = 0
        for d, shards in enumerate(groups):
            for n in shards:
                first = np.arange(0, n, block_frames)
                firsts.append(start + first)
                lengths.append(np.minimum(block_frames, n - first))
                owners.append(np.full(len(first), d))
                frame_ds.append(np.full(n, d))
                start += n
        self.n_datasets = len(groups)
        self._table = BlockTable(np.concatenate(firsts), np.concatenate(lengths), np.concatenate(owners))
        self._frame_ds = np.concatenate(frame_ds)

    def block_table(self) -> BlockTable:
        return self._table

    def frame_datasets(self) -> np.ndarray:
        return self._frame_ds


def _frames(sampler: MixtureSampler) -> list[int]:
    return [key.frame for key in sampler]


def test_mixture_ratios_are_realised_in_expectation():
    source = Blocks([[40], [24]])
    sampler = MixtureSampler(source, (1.5, 0.25), seed=0, buffer_blocks=3)
    assert len(sampler) == 40 + 20 + 6
    visits = np.zeros(64)
    epochs = 300
    for epoch in range(epochs):
        sampler.set_epoch(epoch)
        counts = np.bincount(_frames(sampler), minlength=64)
        assert set(counts[:40]) <= {1, 2} and counts[:40].sum() == 60
        assert set(counts[40:]) <= {0, 1} and counts[40:].sum() == 6
        visits += counts
    mean = visits / epochs
    assert mean[:40].mean() == pytest.approx(1.5) and mean[40:].mean() == pytest.approx(0.25)
    assert np.abs(mean[:40] - 1.5).max() < 0.15 and np.abs(mean[40:] - 0.25).max() < 0.12  # per frame too
    whole = MixtureSampler(source, (3.0, 0.0), seed=0)
    assert np.array_equal(np.bincount(_frames(whole), minlength=64), [3] * 40 + [0] * 24)


def test_paper_ratios_give_the_expected_epoch_length():
    source = Blocks([[100], [30], [20], [100, 50], [80]])
    sampler = MixtureSampler(source, (1, 40, 30, 1, 1), seed=1)
    assert len(sampler) == 100 + 40 * 30 + 30 * 20 + 150 + 80
    counts = np.bincount(_frames(sampler), minlength=380)
    assert (counts[100:130] == 40).all() and (counts[130:150] == 30).all() and (counts[150:] == 1).all()


def test_epoch_order_is_seeded_and_shuffles_blocks_then_frames_in_a_buffer():
    source = Blocks([[40], [24]])
    blocks, fd = source.block_table(), source.frame_datasets()
    one = epoch_order(blocks, fd, (1.0, 1.0), seed=1, epoch=0, buffer_blocks=2)
    assert np.array_equal(one, epoch_order(blocks, fd, (1.0, 1.0), seed=1, epoch=0, buffer_blocks=2))
    assert not np.array_equal(one, epoch_order(blocks, fd, (1.0, 1.0), seed=1, epoch=1, buffer_blocks=2))
    assert not np.array_equal(one, epoch_order(blocks, fd, (1.0, 1.0), seed=2, epoch=0, buffer_blocks=2))
    assert sorted(one.tolist()) == list(range(64))
    block_of = np.searchsorted(blocks.first, one, side="right") - 1
    # 8 blocks of 8 frames: every buffer of 2 block visits is 16 frames drawn from exactly 2 blocks
    assert all(len(set(block_of[k:k + 16].tolist())) == 2 for k in range(0, 64, 16))
    assert any((np.diff(one[k:k + 16]) < 0).any() for k in range(0, 64, 16))  # frames shuffled inside


def test_partial_visits_hold_only_the_extra_frames_of_their_block():
    source = Blocks([[37]], block_frames=8)  # last block has 5 frames
    plan = plan_epoch(source.block_table(), source.frame_datasets(), (1.5,), seed=0, epoch=0)
    assert plan.length.sum() == 37 + round(0.5 * 37)
    for v in range(len(plan.block)):
        frames = plan.frames(slice(v, v + 1))
        first = source.block_table().first[plan.block[v]]
        assert ((frames >= first) & (frames < first + 8)).all()
        assert len(np.unique(frames)) == len(frames)


def test_buffers_stream_only_the_requested_positions():
    source = Blocks([[40], [24]])
    plan = plan_epoch(source.block_table(), source.frame_datasets(), (1.0, 1.0), seed=0, epoch=0)
    every = list(iter_buffers(plan, 3, seed=0, epoch=0))
    assert [first for first, _ in every] == [0, 24, 48]
    middle = list(iter_buffers(plan, 3, seed=0, epoch=0, start=30, stop=40))
    assert len(middle) == 1 and middle[0][0] == 24 and np.array_equal(middle[0][1], every[1][1])


def test_ranks_split_one_epoch_without_overlap():
    source = Blocks([[40], [24]])
    solo = list(MixtureSampler(source, seed=3))
    ranks = [list(MixtureSampler(source, seed=3, rank=r, world_size=3)) for r in range(3)]
    assert all(len(r) == 64 // 3 for r in ranks)
    assert sum(ranks, []) == solo[: 3 * (64 // 3)]  # same frames and same positions (augmentation seeds)
    evals = [list(MixtureSampler(source, shuffle=False, rank=r, world_size=3)) for r in range(3)]
    assert [k.frame for k in sum(evals, [])] == list(range(64))


def test_sampler_argument_checks():
    with pytest.raises(UserError):
        MixtureSampler(Blocks([[8], [8]]), (1.0,))
    with pytest.raises(ValueError):
        MixtureSampler(Blocks([[8]]), rank=2, world_size=2)
