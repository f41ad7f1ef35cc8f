"""Files hoil writes appear whole or not at all: written under a hidden partial name beside the target and
renamed onto it only when complete. A path that cannot be written is one :class:`UserError`, checked before
the work that produces the file where the caller can (``check_writable``)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from hoilgen.errors import UserError


def check_writable(path: str | os.PathLike[str]) -> None:
    """``UserError`` when ``path`` is a folder or lies below something that is not a folder."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path} is a folder; expected a file to write")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UserError(f"cannot write {path}: {parent} is not a folder")


@contextlib.contextmanager
def written_whole(out: str | os.PathLike[str], overwrite: bool = False, parents: bool = False) -> Iterator[Path]:
    """Yield the partial path to write; it becomes ``out`` when the block ends, and is removed if it fails.

    An existing ``out`` is replaced only with ``overwrite``; missing folders above it are made only with
    ``parents``."""
    out = Path(out)
    if out.exists() and not overwrite:
        raise UserError(f"{out} exists; pass --overwrite to replace it")
    if parents:
        check_writable(out)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot write {out}: {exc.strerror or exc}") from None
    elif not out.parent.is_dir():
        raise UserError(f"cannot write {out}: no folder {out.parent}")
    partial = out.with_name(f".{out.name}.partial")
    try:
        yield partial
        os.replace(partial, out)
    except OSError as exc:
        partial.unlink(missing_ok=True)
        raise UserError(f"cannot write {out}: {exc.strerror or exc}") from None
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` whole, replacing what is there and making missing folders."""
    with written_whole(path, overwrite=True, parents=True) as partial:
        partial.write_text(text)
    return Path(path)
