"""Submanifold sparse convolution: equal to a dense conv3d at the occupied sites."""

import pytest
import torch
import torch.nn.functional as F

from hoil_model.sparse_conv import SubMConv3d, build_neighbour_map, kernel_offsets


def _occupied_grid(seed: int, batch: int = 2, side: int = 7, density: float = 0.35):
    g = torch.Generator().manual_seed(seed)
    occupied = torch.rand(batch, side, side, side, generator=g) < density
    idx = occupied.nonzero()
    return idx[:, 0], idx[:, 1:], g


def _dense_reference(conv: SubMConv3d, feat, batch, grid, side):
    k, c_in, c_out = conv.kernel_size, conv.in_channels, conv.out_channels
    dense = torch.zeros(int(batch.max()) + 1, c_in, side, side, side)
    dense[batch, :, grid[:, 0], grid[:, 1], grid[:, 2]] = feat
    weight = conv.weight.detach().reshape(k, k, k, c_in, c_out).permute(4, 3, 0, 1, 2)
    bias = conv.bias.detach() if conv.bias is not None else None
    out = F.conv3d(dense, weight, bias, padding=k // 2)
    return out[batch, :, grid[:, 0], grid[:, 1], grid[:, 2]]


@pytest.mark.parametrize("kernel_size", [3, 5])
@pytest.mark.parametrize("bias", [True, False])
def test_equals_dense_conv3d_at_occupied_sites(kernel_size, bias):
    batch, grid, g = _occupied_grid(kernel_size)
    feat = torch.randn(len(grid), 4, generator=g)
    conv = SubMConv3d(4, 6, kernel_size, bias=bias)
    perm = torch.randperm(len(grid), generator=g)  # the point order must not matter
    out = conv(feat[perm], build_neighbour_map(grid[perm], batch[perm], kernel_size))
    torch.testing.assert_close(out, _dense_reference(conv, feat, batch, grid, 7)[perm], atol=1e-5, rtol=1e-5)


def test_samples_do_not_see_each_other():
    grid = torch.tensor([[3, 3, 3], [3, 3, 4], [3, 3, 3]])
    batch = torch.tensor([0, 0, 1])  # sample 1's point sits in the same cell as sample 0's first point
    nmap = build_neighbour_map(grid, batch, 3)
    pairs = set(zip(nmap.out_idx.tolist(), nmap.in_idx.tolist()))
    assert pairs == {(0, 0), (0, 1), (1, 0), (1, 1), (2, 2)}


def test_gradients_match_dense_conv3d():
    batch, grid, g = _occupied_grid(11, batch=1, side=5)
    feat = torch.randn(len(grid), 3, generator=g, requires_grad=True)
    conv = SubMConv3d(3, 2, 3)
    conv(feat, build_neighbour_map(grid, batch, 3)).square().sum().backward()
    sparse_grad, weight_grad = feat.grad.clone(), conv.weight.grad.clone()
    feat.grad = None
    conv.weight.grad = None

    scattered = torch.zeros(1, 5, 5, 5, 3).index_put((batch, grid[:, 0], grid[:, 1], grid[:, 2]), feat)
    weight = conv.weight.reshape(3, 3, 3, 3, 2).permute(4, 3, 0, 1, 2)
    out = F.conv3d(scattered.permute(0, 4, 1, 2, 3), weight, conv.bias, padding=1)
    out[batch, :, grid[:, 0], grid[:, 1], grid[:, 2]].square().sum().backward()
    torch.testing.assert_close(sparse_grad, feat.grad, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(weight_grad, conv.weight.grad, atol=1e-5, rtol=1e-5)


def test_neighbour_map_pairs_are_grouped_by_offset():
    batch, grid, _ = _occupied_grid(3, batch=1, side=6)
    nmap = build_neighbour_map(grid, batch, 3)
    offsets = kernel_offsets(3)
    for d in range(27):
        s, e = nmap.splits[d], nmap.splits[d + 1]
        assert torch.equal(grid[nmap.in_idx[s:e]] - grid[nmap.out_idx[s:e]], offsets[d].expand(e - s, 3))
    centre = 13
    assert nmap.splits[centre + 1] - nmap.splits[centre] == len(grid)  # every point is its own centre


def test_mismatched_map_is_rejected():
    batch, grid, _ = _occupied_grid(4)
    with pytest.raises(ValueError, match="does not fit"):
        SubMConv3d(2, 2, 5)(torch.zeros(len(grid), 2), build_neighbour_map(grid, batch, 3))
