"""Submanifold sparse 3D convolution by hashed neighbour lookup, in plain PyTorch.

A submanifold convolution computes outputs only at occupied cells and reads only occupied cells:
``out[i] = bias + sum_d feat[nbr(i, d)] @ W[d]`` over the k³ offsets ``d`` whose neighbour cell
``grid[i] + d`` (same sample) is occupied. It matches a dense ``conv3d`` (cross-correlation, zero
padding) evaluated at the occupied sites. This replaces spconv's ``SubMConv3d``.

Neighbour lookup: every (sample, x, y, z) is linearised into one int64 key on a box with a margin of
``k // 2`` cells, so a neighbour's key is the point's key plus a constant per offset; the sorted keys
are searched once for all N·k³ candidates. The resulting :class:`NeighbourMap` is computed once per
point level and shared by every convolution of that level with the same kernel size.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class NeighbourMap:
    """Input/output index pairs of a submanifold convolution, grouped by kernel offset.

    Pairs ``splits[d]:splits[d+1]`` belong to offset ``d`` (offsets in ``itertools.product`` order over
    ``range(-r, r + 1)`` per axis): output point ``out_idx[j]`` reads input point ``in_idx[j]``.
    """

    kernel_size: int
    n_points: int
    in_idx: torch.Tensor  # (P,) int64
    out_idx: torch.Tensor  # (P,) int64
    splits: tuple[int, ...]  # k³ + 1 boundaries into the pair arrays


def kernel_offsets(kernel_size: int, device: torch.device | None = None) -> torch.Tensor:
    """(k³, 3) integer offsets, x slowest, z fastest (the order of a ``conv3d`` weight's last axes)."""
    r = kernel_size // 2
    return torch.tensor(list(itertools.product(range(-r, r + 1), repeat=3)), dtype=torch.long, device=device)


def build_neighbour_map(grid: torch.Tensor, batch: torch.Tensor, kernel_size: int) -> NeighbourMap:
    """Find, for every point and offset, the point in the neighbouring cell of the same sample.

    ``grid`` (N, 3) int64 cells, ``batch`` (N,) sample index. Cells must be unique per sample (grid
    sampling guarantees it); of duplicates, one is found as everybody's neighbour.
    """
    if kernel_size < 1 or kernel_size % 2 == 0:
        raise ValueError(f"kernel_size must be odd and positive, got {kernel_size}")
    n = grid.shape[0]
    r = kernel_size // 2
    offsets = kernel_offsets(kernel_size, grid.device)
    if n == 0:
        empty = torch.zeros(0, dtype=torch.long, device=grid.device)
        return NeighbourMap(kernel_size, 0, empty, empty, (0,) * (len(offsets) + 1))
    cells = grid - grid.min(dim=0).values + r  # margin of r cells on every side: neighbours never wrap
    extent = cells.max(dim=0).values + r + 1
    sx, sy, sz = (int(e) for e in extent)
    if math.log2(int(batch.max()) + 1) + math.log2(sx) + math.log2(sy) + math.log2(sz) >= 62:
        raise ValueError("grid too large for 63-bit neighbour keys")
    keys = ((batch * sx + cells[:, 0]) * sy + cells[:, 1]) * sz + cells[:, 2]
    sorted_keys, sort_idx = torch.sort(keys)
    shift = (offsets[:, 0] * sy + offsets[:, 1]) * sz + offsets[:, 2]  # (k³,)
    # (k³, N) candidates, offset-major so pairs come out grouped by offset; each row is sorted, which
    # keeps the binary searches cache-friendly.
    query = shift[:, None] + sorted_keys[None, :]
    pos = torch.searchsorted(sorted_keys, query).clamp_(max=n - 1)
    found = sorted_keys[pos] == query
    offset_id, rank = found.nonzero(as_tuple=True)
    out_idx = sort_idx[rank]
    in_idx = sort_idx[pos[offset_id, rank]]
    counts = torch.bincount(offset_id, minlength=len(offsets))
    splits = (0, *itertools.accumulate(counts.tolist()))
    return NeighbourMap(kernel_size, n, in_idx, out_idx, splits)


class SubMConv3d(nn.Module):
    """Submanifold sparse convolution over a :class:`NeighbourMap` (weight ``(k³, C_in, C_out)``).

    Gather → one matmul per kernel offset → one scatter-add. Only occupied neighbour pairs are
    touched, so LiDAR clouds (mostly isolated cells at 1 cm) cost little more than a Linear layer.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, bias: bool = True):
        super().__init__()
        self.in_channels, self.out_channels, self.kernel_size = in_channels, out_channels, kernel_size
        self.weight = nn.Parameter(torch.empty(kernel_size**3, in_channels, out_channels))
        self.bias = nn.Parameter(torch.empty(out_channels)) if bias else None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Same distribution as ``nn.Conv3d``: uniform with bound 1/sqrt(fan_in), fan_in = C_in·k³."""
        bound = 1.0 / math.sqrt(self.in_channels * self.kernel_size**3)
        nn.init.uniform_(self.weight, -bound, bound)
        if self.bias is not None:
            nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, feat: torch.Tensor, neighbours: NeighbourMap) -> torch.Tensor:
        if neighbours.kernel_size != self.kernel_size or neighbours.n_points != feat.shape[0]:
            raise ValueError(
                f"neighbour map for k={neighbours.kernel_size}, N={neighbours.n_points} does not fit "
                f"a k={self.kernel_size} convolution of {feat.shape[0]} points"
            )
        # split/unbind rather than slicing: their backward concatenates the pieces' gradients instead
        # of writing each into a full-size zero tensor (27 or 125 times per convolution).
        sizes = [b - a for a, b in zip(neighbours.splits[:-1], neighbours.splits[1:])]
        pieces = torch.split(feat[neighbours.in_idx], sizes)
        weights = self.weight.to(feat.dtype).unbind(0)
        contrib = torch.cat([x @ w for x, w, size in zip(pieces, weights, sizes) if size])
        out = contrib.new_zeros(feat.shape[0], self.out_channels).index_add_(0, neighbours.out_idx, contrib)
        if self.bias is not None:
            out = out + self.bias.to(out.dtype)
        return out

    def extra_repr(self) -> str:
        return f"{self.in_channels}, {self.out_channels}, kernel_size={self.kernel_size}, bias={self.bias is not None}"
