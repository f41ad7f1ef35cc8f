"""Space-filling-curve codes of integer grid cells: Z-order (Morton) and Hilbert, encode and decode.

PTv3 orders the points of each sample along such curves so that a run of consecutive points is a
spatially compact patch. Four orders are used: ``z``, ``z-trans``, ``hilbert``, ``hilbert-trans``
(``trans`` swaps x and y before encoding). A point's serialized code is
``batch << (3 * depth) | curve_code(grid_coord)``, so sorting by it groups points by sample first.

Everything is vectorised over points in int64 tensors; loops run over bits and axes only.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

ORDERS: tuple[str, ...] = ("z", "z-trans", "hilbert", "hilbert-trans")
MAX_DEPTH = 16  # bits per axis; 3 * 16 = 48 bits of curve code leave 15 bits for the sample index

_SPREAD = (  # (shift, mask) steps that spread the low 21 bits of an int so two zero bits follow each one
    (32, 0x1F00000000FFFF),
    (16, 0x1F0000FF0000FF),
    (8, 0x100F00F00F00F00F),
    (4, 0x10C30C30C30C30C3),
    (2, 0x1249249249249249),
)
_COMPACT = (  # the same steps backwards: gather every third bit into the low 21 bits
    (2, 0x10C30C30C30C30C3),
    (4, 0x100F00F00F00F00F),
    (8, 0x1F0000FF0000FF),
    (16, 0x1F00000000FFFF),
    (32, 0x1FFFFF),
)


def _spread_bits(x: torch.Tensor) -> torch.Tensor:
    x = x & 0x1FFFFF
    for shift, mask in _SPREAD:
        x = (x | (x << shift)) & mask
    return x


def _compact_bits(x: torch.Tensor) -> torch.Tensor:
    x = x & 0x1249249249249249
    for shift, mask in _COMPACT:
        x = (x ^ (x >> shift)) & mask
    return x


def interleave(x: torch.Tensor, y: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """Morton interleave: bit ``i`` of x, y, z lands at bits ``3i+2``, ``3i+1``, ``3i``."""
    return (_spread_bits(x) << 2) | (_spread_bits(y) << 1) | _spread_bits(z)


def deinterleave(code: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`interleave`: (N,) codes → (N, 3) integer coordinates."""
    return torch.stack([_compact_bits(code >> 2), _compact_bits(code >> 1), _compact_bits(code)], dim=-1)


def z_order_encode(grid: torch.Tensor, depth: int) -> torch.Tensor:
    """Z-order code of (N, 3) non-negative cells, each coordinate below ``2**depth``."""
    _check_depth(depth)
    return interleave(grid[:, 0], grid[:, 1], grid[:, 2])


def z_order_decode(code: torch.Tensor, depth: int) -> torch.Tensor:
    """(N,) Z-order codes → (N, 3) cells."""
    _check_depth(depth)
    return deinterleave(code)


def _reflect_or_exchange(x: list[torch.Tensor], i: int, q: int) -> None:
    """One step of Skilling's Hilbert transform at bit ``q``, in place: where axis ``i`` has the
    bit, reflect axis 0's lower bits; elsewhere exchange them between axes 0 and ``i``."""
    p = q - 1
    flip = (x[i] & q) != 0
    x0_flipped = x[0] ^ p
    if i == 0:
        x[0] = torch.where(flip, x0_flipped, x[0])
        return
    t = (x[0] ^ x[i]) & p
    x[0], x[i] = torch.where(flip, x0_flipped, x[0] ^ t), torch.where(flip, x[i], x[i] ^ t)


def hilbert_encode(grid: torch.Tensor, depth: int) -> torch.Tensor:
    """Hilbert index of (N, 3) cells on the ``2**depth`` cube (Skilling's transpose algorithm).

    Consecutive indices are face-adjacent cells, and ``index >> 3`` is the index of the parent cell
    on the curve one level coarser, which is what grid pooling relies on.
    """
    _check_depth(depth)
    x = [grid[:, i].clone() for i in range(3)]
    q = 1 << (depth - 1)
    while q > 1:  # inverse undo of the curve's reflections and exchanges, top bit first
        for i in range(3):
            _reflect_or_exchange(x, i, q)
        q >>= 1
    for i in (1, 2):  # Gray encode
        x[i] = x[i] ^ x[i - 1]
    t = torch.zeros_like(x[0])
    q = 1 << (depth - 1)
    while q > 1:
        t = torch.where((x[2] & q) != 0, t ^ (q - 1), t)
        q >>= 1
    return interleave(x[0] ^ t, x[1] ^ t, x[2] ^ t)


def hilbert_decode(code: torch.Tensor, depth: int) -> torch.Tensor:
    """(N,) Hilbert indices at ``depth`` → (N, 3) cells; inverse of :func:`hilbert_encode`."""
    _check_depth(depth)
    axes = deinterleave(code)
    x = [axes[:, i] for i in range(3)]
    t = x[2] >> 1  # Gray decode
    for i in (2, 1):
        x[i] = x[i] ^ x[i - 1]
    x[0] = x[0] ^ t
    q = 2
    while q != (2 << (depth - 1)):  # redo the reflections and exchanges, bottom bit first
        for i in (2, 1, 0):
            _reflect_or_exchange(x, i, q)
        q <<= 1
    return torch.stack(x, dim=-1)


def curve_encode(grid: torch.Tensor, depth: int, order: str) -> torch.Tensor:
    """Curve code of (N, 3) cells for one of :data:`ORDERS` (without the sample index)."""
    if order not in ORDERS:
        raise ValueError(f"unknown serialization order {order!r}; expected one of {ORDERS}")
    if order.endswith("-trans"):
        grid = grid[:, [1, 0, 2]]
    if order.startswith("z"):
        return z_order_encode(grid, depth)
    return hilbert_encode(grid, depth)


def depth_for(grid: torch.Tensor, min_depth: int = 1) -> int:
    """Bits per axis needed for the largest coordinate of ``grid`` (at least ``min_depth``)."""
    if grid.numel() and int(grid.min()) < 0:
        raise ValueError("grid coordinates must be non-negative")
    depth = max(int(grid.max()).bit_length() if grid.numel() else 0, min_depth)
    if depth > MAX_DEPTH:
        raise ValueError(
            f"grid coordinates need {depth} bits per axis, more than {MAX_DEPTH}: the cloud spans more than "
            f"{2 ** MAX_DEPTH} grid cells; crop it or use a coarser grid"
        )
    return depth


@dataclass(frozen=True)
class Serialization:
    """Codes, sorting permutations and their inverses for several orders of one point set.

    ``codes[k]`` is ``batch << 3*depth | curve code`` for ``orders[k]``; ``order[k]`` sorts the points
    by it (``points[order[k]]`` is the serialized sequence) and ``inverse[k]`` undoes the sort.
    """

    orders: tuple[str, ...]
    depth: int
    codes: torch.Tensor  # (n_orders, N) int64
    order: torch.Tensor  # (n_orders, N) int64
    inverse: torch.Tensor  # (n_orders, N) int64

    @staticmethod
    def from_codes(orders: tuple[str, ...], depth: int, codes: torch.Tensor) -> "Serialization":
        """Sort each row of ``codes`` (stable, so equal codes keep their input order)."""
        order = torch.argsort(codes, dim=1, stable=True)
        inverse = torch.empty_like(order)
        inverse.scatter_(1, order, torch.arange(order.shape[1], device=order.device).expand_as(order))
        return Serialization(orders, depth, codes, order, inverse)


def serialize(grid: torch.Tensor, batch: torch.Tensor, orders: tuple[str, ...], depth: int) -> Serialization:
    """Serialize (N, 3) cells of a flat batch (``batch`` = sample index per point) along ``orders``."""
    n_samples = int(batch.max()) + 1 if batch.numel() else 1
    if 3 * depth + n_samples.bit_length() > 63:
        raise ValueError(f"{n_samples} samples at depth {depth} overflow 63-bit serialized codes")
    codes = torch.stack([(batch << (3 * depth)) | curve_encode(grid, depth, o) for o in orders])
    return Serialization.from_codes(tuple(orders), depth, codes)


def coarsen(serialization: Serialization, head: torch.Tensor) -> Serialization:
    """Serialization of the stride-2 parent cells, one per entry of ``head`` (a point in each cell).

    Dropping a code's lowest three bits gives the parent cell's code on both curves, with the
    sample index moved down to stay just above the curve bits.
    """
    depth = serialization.depth
    if depth < 1:
        raise ValueError("cannot coarsen a serialization of depth 0")
    codes = serialization.codes[:, head]
    curve_mask = (1 << (3 * depth)) - 1
    batch = codes >> (3 * depth)
    codes = (batch << (3 * (depth - 1))) | ((codes & curve_mask) >> 3)
    return Serialization.from_codes(serialization.orders, depth - 1, codes)


def _check_depth(depth: int) -> None:
    if not 1 <= depth <= MAX_DEPTH:
        raise ValueError(f"depth must be in 1..{MAX_DEPTH}, got {depth}")
