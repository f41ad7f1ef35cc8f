"""Dataset names and ``open_source``: the one place that maps ``--dataset NAME`` to a ``Source``.

With ``root`` the dataset's reader opens the real release; without it the embedded procedural
source with that dataset's character is used (DESIGN.md: every command works on a fresh machine).

Readers: BEHAVE, CHAIRS, HODome, OMOMO and InterCap (each reader's module documents its layout), and
AMASS (human motion without objects; release only); the procedural generator
(:mod:`hoilgen.sources.procedural.source`) serves the five HOI dataset names, and ``road`` and ``mix``
(procedural only), without ``root``.
"""

from __future__ import annotations

from typing import Any

from hoilgen.errors import UserError
from hoilgen.sources.base import Source

DATASETS = ("behave", "chairs", "hodome", "omomo", "intercap")
PROCEDURAL_ONLY = ("road", "mix")  # the street profile and the paper's five-dataset mixture: no release to read
RELEASE_ONLY = ("amass",)  # motion capture without objects: only the user's release, no procedural profile


def dataset_names() -> tuple[str, ...]:
    """The names ``--dataset`` accepts, in the documented order."""
    return DATASETS + RELEASE_ONLY + PROCEDURAL_ONLY


def reader_options(*, subjects: str | None = None, sequences: str | None = None,
                   every: int | None = None) -> tuple[tuple[str, Any], ...]:
    """The selection options given on the command line, as ``RenderConfig.source_options`` pairs
    (only the ones set: a procedural source takes none)."""
    if every is not None and every < 1:
        raise UserError(f"--every must be at least 1, got {every}")
    given = {"subjects": subjects, "sequences": sequences, "every": every}
    return tuple((k, v) for k, v in given.items() if v is not None)


def open_source(name: str, *, root: str | None = None, body_model: str = "open", seed: int = 0, **options: Any) -> Source:
    """The source ``--dataset name`` renders: the reader of the release under ``root``, else procedural."""
    if name not in dataset_names():
        raise UserError(f"unknown dataset {name!r}; choose one of {', '.join(dataset_names())}")
    if root is not None and name in PROCEDURAL_ONLY:
        raise UserError(f"{name} is procedural only and has no release to read; omit --root")
    if root is not None:
        return _reader(name, root, body_model=body_model, seed=seed, **options)
    if name in RELEASE_ONLY:
        raise UserError(f"{name} is read from its release: give --root DIR (see hoilgen datasets)")
    if str(body_model) != "open":
        raise UserError("--body-model applies to a release read with --root; the procedural sources render the open body")
    return _procedural(name, seed=seed, **options)


def _procedural(name: str, *, seed: int, **options: Any) -> Source:
    """The embedded generator with the dataset's character (frames always use the open body)."""
    if options:
        flags = ", ".join(f"--{k.replace('_', '-')}" for k in sorted(options))
        raise UserError(f"{flags} select(s) from a release read with --root; the procedural {name} source has none")
    from hoilgen.sources.procedural.source import MixSource, ProceduralSource

    return MixSource(seed=seed) if name == "mix" else ProceduralSource(name, seed=seed)


def reader_class(name: str) -> type | None:
    """The reader class of ``name``'s release, or None when the name has no reader (plain imports:
    each reader module loads only when asked)."""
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
    elif name == "amass":
        from hoilgen.sources.amass import AmassSource as reader
    else:
        return None
    return reader


def _reader(name: str, root: str, *, body_model: str, seed: int, **options: Any) -> Source:
    """The reader of ``name``'s release under ``root``."""
    reader = reader_class(name)
    if reader is None:
        raise UserError(f"no reader for the {name} release; omit --root")
    try:
        return reader(root, body_model=body_model, seed=seed, **options)
    except TypeError as exc:
        raise UserError(f"bad option for the {name} reader: {exc}") from None
