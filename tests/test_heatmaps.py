import pytest
import torch

from hoil_model.heatmaps import (
    HeatmapGrid, bin_positions, bins_to_coords, decode_heatmaps, heatmap_kl_loss, heatmap_targets, heatmap_weight,
    soft_decode,
)

GRID = HeatmapGrid((72, 72, 120), (-0.9, -0.9, -1.5), (0.9, 0.9, 1.5))


def test_bin_positions_follow_the_formula_and_invert():
    coords = torch.tensor([[[-0.9, 0.0, 1.5], [0.45, -0.45, -0.75]]])
    g = bin_positions(coords, GRID)
    assert g[0, 0].tolist() == pytest.approx([0.0, 36.0, 120.0])
    assert g[0, 1].tolist() == pytest.approx([54.0, 18.0, 30.0])
    assert torch.allclose(bins_to_coords(g, GRID), coords, atol=1e-6)


def test_targets_are_gaussians_of_two_bins_peaking_at_the_keypoint():
    coords = torch.tensor([[[0.0, 0.3, -0.2]]])
    tx, ty, tz = heatmap_targets(coords, GRID, sigma=2.0)
    assert tx.shape == (1, 1, 72) and tz.shape == (1, 1, 120)
    assert tx[0, 0, 36].item() == pytest.approx(1.0)
    assert tx[0, 0, 38].item() == pytest.approx(torch.exp(torch.tensor(-0.5)).item())
    g = bin_positions(coords, GRID)[0, 0]
    assert ty.argmax().item() == round(g[1].item()) and tz.argmax().item() == round(g[2].item())


def test_weight_hides_invisible_and_out_of_grid_keypoints():
    coords = torch.tensor([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]])
    weight = heatmap_weight(coords, torch.tensor([[True, False, True]]), GRID)
    assert weight.tolist() == [[1.0, 0.0, 0.0]]


def test_kl_loss_is_smallest_at_the_target_and_ignores_hidden_joints():
    coords = torch.tensor([[[0.1, -0.2, 0.4], [0.5, 0.5, 0.5]]])
    visible = torch.tensor([[True, False]])
    targets = heatmap_targets(coords, GRID)
    matched = tuple(torch.log(t.clamp_min(1e-12)) for t in targets)
    shifted = tuple(torch.roll(l, 5, dims=-1) for l in matched)
    assert heatmap_kl_loss(matched, coords, visible, GRID) < heatmap_kl_loss(shifted, coords, visible, GRID)
    hidden_changed = tuple(l.clone() for l in matched)
    for l in hidden_changed:
        l[0, 1] = torch.randn(l.shape[-1])
    assert heatmap_kl_loss(hidden_changed, coords, visible, GRID).item() == pytest.approx(
        heatmap_kl_loss(matched, coords, visible, GRID).item())
    nothing = heatmap_kl_loss(matched, coords, torch.zeros(1, 2, dtype=torch.bool), GRID)
    assert nothing.item() == 0.0


def test_dark_decoding_recovers_sub_bin_positions_better_than_argmax():
    coords = torch.tensor([[[0.0123, -0.3371, 0.7777], [-0.5019, 0.2248, -1.0361]]])
    logits = tuple(torch.log(t.clamp_min(1e-12)) for t in heatmap_targets(coords, GRID, sigma=2.0))
    decoded = decode_heatmaps(logits, GRID)
    bin_size = torch.tensor([1.8 / 72, 1.8 / 72, 3.0 / 120])
    dark_err = ((decoded - coords).abs() / bin_size).max().item()
    argmax = bins_to_coords(torch.stack([l.argmax(-1).float() for l in logits], dim=-1), GRID)
    argmax_err = ((argmax - coords).abs() / bin_size).max().item()
    assert dark_err < 0.1 < argmax_err


def test_soft_decode_is_differentiable_and_accurate_for_peaked_logits():
    coords = torch.tensor([[[0.2, -0.1, 0.3]]])
    logits = tuple((10 * torch.log(t.clamp_min(1e-12))).requires_grad_(True) for t in heatmap_targets(coords, GRID))
    out = soft_decode(logits, GRID)
    assert torch.allclose(out, coords, atol=2e-3)
    out.sum().backward()
    assert all(l.grad is not None and torch.isfinite(l.grad).all() for l in logits)


def test_grid_validation():
    with pytest.raises(ValueError):
        HeatmapGrid((72, 72), (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    with pytest.raises(ValueError):
        HeatmapGrid((10, 10, 10), (1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
