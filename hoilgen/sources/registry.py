"""Dataset names and ``open_source``: the one place that maps ``--dataset NAME`` to a ``Source``.

With ``root`` the dataset's reader opens the real release; without it the embedded procedural
source with that dataset's character is used (DESIGN.md: every command works on a fresh machine).

Wiring status: BEHAVE's reader is wired; the other readers and the procedural generator are
being written. Until they are wired here, every dataset name without ``root`` is served by the
small deterministic stand-in source of the test suite (``tests/helpers/sources.py``, importable
from a checkout of the repository), and ``root`` for the other datasets is refused clearly.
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
    if name == "behave":
        from hoilgen.sources.behave import BehaveSource

        return BehaveSource(root, body_model=body_model, seed=seed, **options)
    raise UserError(f"reading the {name} release (--root) is not wired into hoilgen yet; omit --root")


def _stand_in(name: str, *, body_model: str, seed: int, **options: Any) -> Source:
    try:
        from tests.helpers.sources import StandWalkSource
    except ImportError:
        raise UserError(
            f"no source for {name!r} is available yet (the procedural generator is not wired in); "
            "run from a checkout of the repository to use the test stand-in"
        ) from None
    try:
        return StandWalkSource(name=name, seed=seed, body_model=body_model, **options)
    except TypeError as exc:
        raise UserError(f"bad source option for {name}: {exc}") from None
