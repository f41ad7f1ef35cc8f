"""Dataset names and ``open_source``: the one place that maps ``--dataset NAME`` to a ``Source``.

With ``root`` the dataset's reader opens the real release; without it the embedded procedural
source with that dataset's character is used (DESIGN.md: every command works on a fresh machine).

Readers: BEHAVE, CHAIRS, HODome, OMOMO and InterCap (each reader's module documents its layout); the
procedural generator (:mod:`hoilgen.sources.procedural.source`) serves every dataset name, and
``road`` and ``mix`` (procedural only), without ``root``.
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
    if str(body_model) != "open":
        raise UserError("--body-model applies to a release read with --root; the procedural sources render the open body")
    return _procedural(name, seed=seed, **options)


def _procedural(name: str, *, seed: int, **options: Any) -> Source:
    """The embedded generator with the dataset's character (frames always use the open body)."""
    if options:
        raise UserError(f"the procedural {name} source takes no options (got {', '.join(sorted(options))})")
    from hoilgen.sources.procedural.source import MixSource, ProceduralSource

    return MixSource(seed=seed) if name == "mix" else ProceduralSource(name, seed=seed)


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
