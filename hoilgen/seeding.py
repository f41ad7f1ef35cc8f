"""Per-frame and per-sequence random streams: ``seed(global_seed, dataset, sequence, frame)``.

Every random draw of a render comes from one of these streams, never from a shared generator, so
the same command gives byte-identical arrays whatever the worker count, part or resume point.
"""

from __future__ import annotations

import hashlib

import numpy as np

SEQUENCE_LEVEL = -1  # ``frame`` value for randomness shared by a whole sequence (placement, motion)


def seed(global_seed: int, dataset: str, sequence: str, frame: int = SEQUENCE_LEVEL, stream: str = "") -> int:
    """A 64-bit seed that depends only on its arguments (stable across runs, platforms, versions)."""
    key = f"{int(global_seed)}\x1f{dataset}\x1f{sequence}\x1f{int(frame)}\x1f{stream}".encode()
    return int.from_bytes(hashlib.blake2b(key, digest_size=8).digest(), "little")


def rng(global_seed: int, dataset: str, sequence: str, frame: int = SEQUENCE_LEVEL, stream: str = "") -> np.random.Generator:
    """A fresh ``numpy`` generator on the stream ``seed(...)`` names."""
    return np.random.default_rng(seed(global_seed, dataset, sequence, frame, stream))
