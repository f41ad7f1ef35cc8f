"""Axis-wise 1D heatmaps (SimCC style) for fine-tuning: targets, KL loss, DARK and soft decoding.

A keypoint coordinate p on one axis maps to the bin position ``g = (p - lo) · G / (hi - lo)``;
its target is ``t(i) = exp(-(i - g)² / 2σ²)`` (σ = 2 bins, peak 1, as DAPT) over bins i = 0..G-1,
and a bin index maps back with ``p = i / G · (hi - lo) + lo``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor


@dataclass(frozen=True)
class HeatmapGrid:
    """Bins per axis and the metric range they cover (model frame, metres)."""

    bins: tuple[int, int, int] = (72, 72, 120)
    lo: tuple[float, float, float] = (-0.9, -0.9, -1.5)
    hi: tuple[float, float, float] = (0.9, 0.9, 1.5)

    def __post_init__(self) -> None:
        if len(self.bins) != 3 or len(self.lo) != 3 or len(self.hi) != 3:
            raise ValueError("a heatmap grid needs three bins, lo and hi values (x, y, z)")
        if min(self.bins) < 3 or any(h <= lo for lo, h in zip(self.lo, self.hi)):
            raise ValueError(f"bad heatmap grid: bins {self.bins} (≥ 3 each), lo {self.lo} < hi {self.hi}")


WAYMO_GRID = HeatmapGrid()
SLOPER4D_GRID = HeatmapGrid((100, 100, 100), (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))


def bin_positions(coords: Tensor, grid: HeatmapGrid) -> Tensor:
    """Continuous bin positions g (..., 3) of metric coordinates (..., 3)."""
    lo = coords.new_tensor(grid.lo)
    span = coords.new_tensor(grid.hi) - lo
    return (coords - lo) * coords.new_tensor(grid.bins, dtype=coords.dtype) / span


def heatmap_targets(coords: Tensor, grid: HeatmapGrid, sigma: float = 2.0) -> tuple[Tensor, Tensor, Tensor]:
    """Gaussian targets per axis, (B, K, G_axis) each, for keypoints ``coords`` (B, K, 3)."""
    g = bin_positions(coords.float(), grid)
    out = []
    for axis, n_bins in enumerate(grid.bins):
        i = torch.arange(n_bins, device=coords.device, dtype=g.dtype)
        out.append(torch.exp(-((i - g[..., axis, None]) ** 2) / (2.0 * sigma**2)))
    return out[0], out[1], out[2]


def heatmap_weight(coords: Tensor, visible: Tensor, grid: HeatmapGrid) -> Tensor:
    """(B, K) float weight: visible keypoints whose bin position lies inside the grid on every axis."""
    g = bin_positions(coords.float(), grid)
    top = g.new_tensor(grid.bins) - 1
    inside = ((g >= 0) & (g <= top)).all(-1)
    return (visible.bool() & inside).float()


def heatmap_kl_loss(logits: tuple[Tensor, Tensor, Tensor], coords: Tensor, visible: Tensor,
                    grid: HeatmapGrid, sigma: float = 2.0) -> Tensor:
    """``Σ_axes`` visibility-weighted mean over joints of ``mean_bins KL(t ‖ softmax(logits))``.

    ``logits`` are (B, K, G_axis) per axis; a batch with no usable keypoint gives a differentiable 0.
    """
    weight = heatmap_weight(coords, visible, grid)
    targets = heatmap_targets(coords, grid, sigma)
    total = sum(l.sum() for l in logits) * 0.0
    denom = weight.sum()
    if float(denom) == 0.0:
        return total
    for axis_logits, target in zip(logits, targets):
        kl = F.kl_div(F.log_softmax(axis_logits.float(), dim=-1), target, reduction="none").mean(-1)
        total = total + (kl * weight).sum() / denom
    return total


def _gaussian_kernel(size: int, device: torch.device) -> Tensor:
    """OpenCV's default 1D Gaussian for ``size`` taps (σ = 0.3·((size-1)/2 - 1) + 0.8)."""
    sigma = 0.3 * ((size - 1) * 0.5 - 1.0) + 0.8
    x = torch.arange(size, device=device, dtype=torch.float32) - (size - 1) / 2
    k = torch.exp(-(x**2) / (2 * sigma**2))
    return k / k.sum()


def _dark_axis(logits: Tensor, blur_kernel: int) -> Tensor:
    """Refined bin positions (...,) of one axis: argmax + Taylor step on the log of the blurred softmax."""
    shape, n_bins = logits.shape[:-1], logits.shape[-1]
    prob = torch.softmax(logits.float().reshape(-1, 1, n_bins), dim=-1)
    pad = blur_kernel // 2
    blurred = F.conv1d(F.pad(prob, (pad, pad), mode="replicate"), _gaussian_kernel(blur_kernel, prob.device)[None, None])
    log_h = torch.log(blurred.clamp_min(1e-10))[:, 0]
    idx = prob[:, 0].argmax(-1)
    inner = (idx > 0) & (idx < n_bins - 1)
    c = idx.clamp(1, n_bins - 2)
    left, mid, right = (log_h.gather(1, (c + d)[:, None])[:, 0] for d in (-1, 0, 1))
    first = 0.5 * (right - left)
    second = right - 2.0 * mid + left
    offset = torch.where(second < 0, -first / torch.where(second < 0, second, -1.0), torch.zeros_like(first))
    offset = torch.where(inner & (offset.abs() <= 0.5), offset, torch.zeros_like(offset))
    return (idx.float() + offset).reshape(shape)


def decode_heatmaps(logits: tuple[Tensor, Tensor, Tensor], grid: HeatmapGrid, blur_kernel: int = 11) -> Tensor:
    """Keypoints (B, K, 3) from per-axis logits: argmax refined by DARK (offset -f'/f'', ≤ 0.5 bin)."""
    with torch.no_grad():
        pos = torch.stack([_dark_axis(l, blur_kernel) for l in logits], dim=-1)
    return bins_to_coords(pos, grid)


def soft_decode(logits: tuple[Tensor, Tensor, Tensor], grid: HeatmapGrid) -> Tensor:
    """Differentiable keypoints (B, K, 3): the softmax expectation of the bin index per axis."""
    pos = []
    for axis_logits in logits:
        i = torch.arange(axis_logits.shape[-1], device=axis_logits.device, dtype=torch.float32)
        pos.append((torch.softmax(axis_logits.float(), dim=-1) * i).sum(-1))
    return bins_to_coords(torch.stack(pos, dim=-1), grid)


def bins_to_coords(pos: Tensor, grid: HeatmapGrid) -> Tensor:
    """Metric coordinates (..., 3) of bin positions (..., 3): ``i / G · (hi - lo) + lo``."""
    lo = pos.new_tensor(grid.lo)
    return pos / pos.new_tensor(grid.bins, dtype=pos.dtype) * (pos.new_tensor(grid.hi) - lo) + lo

