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
PROCEDURAL_ONLY = ("road", "mix")  # the street profile and the paper's five-dataset mixture: no release to read


def dataset_names() -> tuple[str, ...]:
    """The names ``--dataset`` accepts, in the documented order."""
    return DATASETS + PROCEDURAL_ONLY


def open_source(name: str, *, root: str | None = None, body_model: str = "open", seed: int = 0, **options: Any) -> Source:
    """The source ``--dataset name`` renders: the reader of the release under ``root``, else procedural."""
    if name not in dataset_names():
        raise UserError(f"unknown dataset {name!r}; choose one of {', '.join(dataset_names())}")
    if root is not None and name in PROCEDURAL_ONLY:
        raise UserError(f"{name} is procedural only and has no release to read; omit --root")
    if root is not None:
        return _reader(name, root, body_model=body_model, seed=seed, **options)
    return _procedural(name, seed=seed, **options)


def _procedural(name: str, *, seed: int, **options: Any) -> Source:
    """The embedded generator with the dataset's character (frames always use the open body)."""
    if options:
        raise UserError(f"the procedural {name} source takes no options (got {', '.join(sorted(options))})")
    from hoilgen.sources.procedural.source import MixSource, ProceduralSource

    return MixSource(seed=seed) if name == "mix" else ProceduralSource(name, seed=seed)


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
    options = {"n_sequences": 1000, "frames_per_sequence": 40, **options}  # enough frames for any test render
    try:
        return StandWalkSource(name=name, seed=seed, body_model=body_model, **options)
    except TypeError as exc:
        raise UserError(f"bad source option for {name}: {exc}") from None
