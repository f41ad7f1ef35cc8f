"""Shard-aware shuffling: block visits of a mixture epoch, streamed buffer by buffer.

An epoch is a list of *block visits* (a block = consecutive frames of one shard, read in one go).
Mixture ratios: a ratio r for a dataset of F frames means each of its frames is visited r times
per epoch in expectation: every frame ⌊r⌋ times (whole-block visits), plus a seeded random subset
(without replacement) of round((r - ⌊r⌋)·F) frames once more (one partial visit per block that
holds some). The epoch length is therefore fixed: Σ_d ⌊r_d⌋·F_d + round((r_d - ⌊r_d⌋)·F_d).
Visits are shuffled, grouped ``buffer_blocks`` at a time, and frames shuffled within a group, so
a reader with a cache of ``buffer_blocks`` blocks reads each block once per visit.

Determinism: everything is drawn from ``(seed, epoch)`` and ``(seed, epoch, buffer)`` streams;
the sampler yields :class:`SampleKey` (frame, epoch, position) and the dataset seeds a sample's
augmentation from the key alone, so batches do not depend on DataLoader workers or ranks.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from torch.utils.data import Sampler

from hoilgen.errors import UserError


class SampleKey(NamedTuple):
    """What the sampler hands the dataset: a frame and where it sits in an epoch (seeds augmentation)."""

    frame: int
    epoch: int
    position: int


@dataclass(frozen=True)
class BlockTable:
    """Blocks of consecutive frames: first global frame (B,), length (B,), mixture dataset (B,)."""

    first: np.ndarray
    length: np.ndarray
    dataset: np.ndarray


class BlockSource(Protocol):
    """What the sampler needs from a dataset (``hoil_model.data.ShardDataset`` provides it)."""

    n_datasets: int

    def block_table(self) -> BlockTable: ...

    def frame_datasets(self) -> np.ndarray: ...


@dataclass(frozen=True)
class EpochPlan:
    """One epoch's block visits in shuffled order; a visit is a whole block or the extra frames of one.

    ``block`` (V,) the visited block, ``length`` (V,) its frame count, ``extra_start`` (V,) where a
    partial visit's frames start in ``extra`` (-1 for a whole-block visit).
    """

    block: np.ndarray
    length: np.ndarray
    extra_start: np.ndarray
    extra: np.ndarray
    blocks: BlockTable

    def frames(self, visits: slice) -> np.ndarray:
        """Global frames of a run of visits, in visit order."""
        parts = []
        for b, n, e in zip(self.block[visits], self.length[visits], self.extra_start[visits]):
            parts.append(self.extra[e:e + n] if e >= 0 else self.blocks.first[b] + np.arange(n))
        return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def plan_epoch(blocks: BlockTable, frame_dataset: np.ndarray, ratios: Sequence[float], seed: int,
               epoch: int) -> EpochPlan:
    """Shuffled block visits of one epoch: each block ⌊r⌋ times whole, plus one partial visit per
    block holding its share of the seeded extra round((r - ⌊r⌋)·F) frames of its dataset."""
    rng = np.random.default_rng([seed & 0xFFFFFFFFFFFFFFFF, epoch])
    ratios = np.asarray(ratios, dtype=np.float64)
    whole = np.floor(ratios).astype(np.int64)
    full_blocks = np.repeat(np.arange(len(blocks.first)), whole[blocks.dataset])
    extra = []
    for d, r in enumerate(ratios):
        frames = np.flatnonzero(frame_dataset == d)
        k = int(round((r - whole[d]) * len(frames)))
        if k:
            extra.append(rng.choice(frames, k, replace=False))
    chosen = np.sort(np.concatenate(extra)) if extra else np.zeros(0, np.int64)
    chosen_block = np.searchsorted(blocks.first, chosen, side="right") - 1
    partial_blocks, partial_start, partial_len = np.unique(chosen_block, return_index=True, return_counts=True)
    block = np.concatenate([full_blocks, partial_blocks]).astype(np.int64)
    length = np.concatenate([blocks.length[full_blocks], partial_len]).astype(np.int64)
    extra_start = np.concatenate([np.full(len(full_blocks), -1), partial_start]).astype(np.int64)
    order = rng.permutation(len(block))
    return EpochPlan(block[order], length[order], extra_start[order], chosen, blocks)


def iter_buffers(plan: EpochPlan, buffer_blocks: int, seed: int, epoch: int,
                 start: int = 0, stop: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """(first position, frames) of each buffer of ``buffer_blocks`` visits overlapping positions
    ``[start, stop)``; frames are shuffled within a buffer by ``default_rng((seed, epoch, buffer))``."""
    ends = np.cumsum(plan.length)
    total = int(ends[-1]) if len(ends) else 0
    stop = total if stop is None else stop
    buffer_ends = ends[buffer_blocks - 1::buffer_blocks].tolist()
    if len(ends) % buffer_blocks:
        buffer_ends.append(total)
    first = 0
    for k, end in enumerate(buffer_ends):
        if end > start and first < stop:
            frames = plan.frames(slice(k * buffer_blocks, (k + 1) * buffer_blocks))
            rng = np.random.default_rng([seed & 0xFFFFFFFFFFFFFFFF, epoch, k])
            yield first, frames[rng.permutation(len(frames))]
        first = end
        if first >= stop:
            break


def epoch_order(blocks: BlockTable, frame_dataset: np.ndarray, ratios: Sequence[float], seed: int, epoch: int,
                buffer_blocks: int) -> np.ndarray:
    """All global frames of one shuffled epoch, in order (the sampler streams the same buffers)."""
    plan = plan_epoch(blocks, frame_dataset, ratios, seed, epoch)
    parts = [frames for _, frames in iter_buffers(plan, buffer_blocks, seed, epoch)]
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


class MixtureSampler(Sampler):
    """Yields :class:`SampleKey`s of one epoch for one rank; call ``set_epoch`` before each epoch.

    Training (``shuffle``): the seeded epoch plan streamed buffer by buffer, cut into
    ``world_size`` equal contiguous slices of positions (a remainder of fewer than ``world_size``
    frames is dropped). Evaluation: every frame once, in order, contiguous slices per rank.
    """

    def __init__(self, dataset: BlockSource, ratios: Sequence[float] | None = None, *, seed: int = 0,
                 shuffle: bool = True, buffer_blocks: int = 8, rank: int = 0, world_size: int = 1) -> None:
        ratios = tuple(ratios) if ratios is not None else (1.0,) * dataset.n_datasets
        if len(ratios) != dataset.n_datasets:
            raise UserError(f"{len(ratios)} mixture ratios for {dataset.n_datasets} datasets")
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} is not in a world of {world_size}")
        self.ratios, self.seed, self.shuffle, self.buffer_blocks = ratios, seed, shuffle, buffer_blocks
        self.rank, self.world_size = rank, world_size
        self.epoch = 0
        self._blocks = dataset.block_table()
        self._frame_dataset = dataset.frame_datasets()
        frames_per = np.bincount(self._frame_dataset, minlength=dataset.n_datasets)
        whole = np.floor(ratios)
        self.epoch_frames = int(sum(w * f + round((r - w) * f) for r, w, f in zip(ratios, whole, frames_per)))
        if not shuffle:
            self.epoch_frames = len(self._frame_dataset)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def _bounds(self) -> tuple[int, int]:
        if self.shuffle:
            per = self.epoch_frames // self.world_size
            return self.rank * per, (self.rank + 1) * per
        edges = np.linspace(0, self.epoch_frames, self.world_size + 1).round().astype(int)
        return int(edges[self.rank]), int(edges[self.rank + 1])

    def __len__(self) -> int:
        start, stop = self._bounds()
        return stop - start

    def __iter__(self) -> Iterator[SampleKey]:
        start, stop = self._bounds()
        if not self.shuffle:
            for frame in range(start, stop):
                yield SampleKey(frame, self.epoch, frame)
            return
        plan = plan_epoch(self._blocks, self._frame_dataset, self.ratios, self.seed, self.epoch)
        for first, frames in iter_buffers(plan, self.buffer_blocks, self.seed, self.epoch, start, stop):
            lo, hi = max(start - first, 0), min(stop - first, len(frames))
            for offset in range(lo, hi):
                yield SampleKey(int(frames[offset]), self.epoch, first + offset)
