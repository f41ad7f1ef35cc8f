"""Dataset names and ``open_source``: the one place that maps ``--dataset NAME`` to a ``Source``.

With ``root`` the dataset's reader opens the real release; without it the embedded procedural
source with that dataset's character is used (DESIGN.md: every command works on a fresh machine).

Readers: BEHAVE, CHAIRS, HODome, OMOMO and InterCap (each reader's module documents its layout).
Wiring status: until the procedural generator is wired here, every dataset name without ``root``
is served by the small deterministic stand-in source of the test suite (``tests/helpers/sources.py``,
importable from a checkout of the repository).
"""

from __future__ import annotations

from typing import Any

from hoilgen.errors import UserError
from hoilgen.sources.base import Source

DATASETS = ("behave", "chairs", "hodome", "omomo", "intercap")


def dataset_names() -> tuple[str, ...]:
    """The names ``--dataset`` accepts, in the documented order."""
    return DATASETS


def open_source(name: str, *, root: str | None = None, body_model: str = "open", seed: int = 0, **options: Any) -> Source:
    """The source ``--dataset name`` renders: the reader of the release under ``root``, else procedural."""
    if name not in DATASETS:
        raise UserError(f"unknown dataset {name!r}; choose one of {', '.join(DATASETS)}")
    if root is not None:
        return _reader(name, root, body_model=body_model, seed=seed, **options)
    return _stand_in(name, body_model=body_model, seed=seed, **options)


def _reader(name: str, root: str, *, body_model: str, seed: int, **options: Any) -> Source:
    """The reader of ``name``'s release under ``root`` (plain imports: each reader loads only when asked)."""
    if name == "behave":
        from hoilgen.sources.behave import BehaveSource as reader
    elif name == "chairs":
        from hoilgen.sources.chairs import ChairsSource as reader
    elif name == "hodome":
        from hoilgen.sources.hodome import HodomeSource as reader
    elif name == "omomo":
        from hoilgen.sources.omomo import OmomoSource as reader
    elif name == "intercap":
        from hoilgen.sources.intercap import InterCapSource as reader
    else:
        raise UserError(f"no reader for the {name} release; omit --root")
    try:
        return reader(root, body_model=body_model, seed=seed, **options)
    except TypeError as exc:
        raise UserError(f"bad option for the {name} reader: {exc}") from None


def _stand_in(name: str, *, body_model: str, seed: int, **options: Any) -> Source:
    try:
        from tests.helpers.sources import StandWalkSource
    except ImportError:
        raise UserError(
            f"no source for {name!r} is available yet (the procedural generator is not wired in); "
            "run from a checkout of the repository to use the test stand-in"
        ) from None
    options = {"n_sequences": 1000, "frames_per_sequence": 40, **options}  # enough frames for any test render
    try:
        return StandWalkSource(name=name, seed=seed, body_model=body_model, **options)
    except TypeError as exc:
        raise UserError(f"bad source option for {name}: {exc}") from None
