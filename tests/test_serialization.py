"""Space-filling-curve codes: bijective, invertible, locality-preserving, coarsenable."""

import itertools

import pytest
import torch

from hoil_model.serialization import (
    ORDERS,
    coarsen,
    curve_encode,
    depth_for,
    hilbert_decode,
    hilbert_encode,
    serialize,
    z_order_decode,
    z_order_encode,
)


def _cube(depth: int) -> torch.Tensor:
    side = 1 << depth
    return torch.tensor(list(itertools.product(range(side), repeat=3)), dtype=torch.long)


@pytest.mark.parametrize("depth", [1, 2, 3, 4])
@pytest.mark.parametrize("encode, decode", [(z_order_encode, z_order_decode), (hilbert_encode, hilbert_decode)])
def test_codes_are_a_bijection_of_the_cube(depth, encode, decode):
    cells = _cube(depth)
    codes = encode(cells, depth)
    assert sorted(codes.tolist()) == list(range(8**depth))  # distinct cells → distinct codes, none wasted
    assert torch.equal(decode(codes, depth), cells)


def test_round_trip_at_full_depth_on_random_cells():
    cells = torch.randint(0, 1 << 16, (5000, 3), generator=torch.Generator().manual_seed(0))
    assert torch.equal(z_order_decode(z_order_encode(cells, 16), 16), cells)
    assert torch.equal(hilbert_decode(hilbert_encode(cells, 16), 16), cells)


@pytest.mark.parametrize("depth", [1, 2, 3, 4, 5])
def test_consecutive_hilbert_codes_are_one_grid_step_apart(depth):
    path = hilbert_decode(torch.arange(8**depth), depth)
    steps = (path[1:] - path[:-1]).abs().sum(dim=1)
    assert bool((steps == 1).all())


def test_z_order_interleaves_bits_with_x_most_significant():
    assert z_order_encode(torch.tensor([[1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 0, 0]]), 2).tolist() == [4, 2, 1, 32]


@pytest.mark.parametrize("order", ORDERS)
def test_dropping_three_bits_gives_the_parent_cell_code(order):
    cells = _cube(3)
    assert torch.equal(curve_encode(cells, 3, order) >> 3, curve_encode(cells >> 1, 2, order))


def test_trans_orders_swap_x_and_y():
    cells = torch.randint(0, 64, (200, 3), generator=torch.Generator().manual_seed(1))
    assert torch.equal(curve_encode(cells, 6, "z-trans"), curve_encode(cells[:, [1, 0, 2]], 6, "z"))
    assert torch.equal(curve_encode(cells, 6, "hilbert-trans"), curve_encode(cells[:, [1, 0, 2]], 6, "hilbert"))


def test_serialize_groups_samples_and_inverts_the_sort():
    g = torch.Generator().manual_seed(2)
    cells = torch.randint(0, 32, (300, 3), generator=g)
    batch = torch.sort(torch.randint(0, 3, (300,), generator=g)).values
    ser = serialize(cells, batch, ORDERS, depth=5)
    for k in range(len(ORDERS)):
        assert bool((batch[ser.order[k]].diff() >= 0).all())  # samples stay contiguous, in order
        assert torch.equal(ser.order[k][ser.inverse[k]], torch.arange(300))
        assert bool((ser.codes[k][ser.order[k]].diff() >= 0).all())


def test_coarsen_matches_serializing_the_parent_cells():
    cells = _cube(3)
    batch = (torch.arange(len(cells)) >= len(cells) // 2).long()
    ser = serialize(cells, batch, ORDERS, depth=3)
    parent = torch.unique(torch.column_stack([batch, cells >> 1]), dim=0, return_inverse=True)[1]
    head = torch.full((int(parent.max()) + 1,), len(cells)).scatter_reduce(0, parent, torch.arange(len(cells)), "amin")
    coarse = coarsen(ser, head)
    expected = serialize(cells[head] >> 1, batch[head], ORDERS, depth=2)
    assert coarse.depth == 2
    assert torch.equal(coarse.codes, expected.codes)
    assert torch.equal(coarse.order, expected.order)


def test_depth_for_reports_bits_and_rejects_huge_or_negative_grids():
    assert depth_for(torch.tensor([[0, 0, 5]])) == 3
    assert depth_for(torch.tensor([[0, 0, 1]]), min_depth=4) == 4
    with pytest.raises(ValueError, match="more than"):
        depth_for(torch.tensor([[1 << 16, 0, 0]]))
    with pytest.raises(ValueError, match="non-negative"):
        depth_for(torch.tensor([[-1, 0, 0]]))
