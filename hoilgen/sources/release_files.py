"""Reading a dataset release's files safely: JSON, pickles, ``.npy`` / ``.npz`` arrays, folders.

Every pickle goes through the project's strict unpickler (:mod:`hoilgen.body.unpickle`: numpy
arrays, plain containers, scipy sparse, chumpy; nothing called, nothing written): a release's
``.pkl`` files (plain, joblib-written or compressed) through :mod:`hoilgen.sources.joblib_pickle`,
object arrays inside ``.npy`` / ``.npz`` directly. Array files are parsed from their headers, so
shapes are known without loading the data, and a header claiming more bytes than its file (or
zip member) holds is refused before anything is allocated. Every problem is one
:class:`UserError` naming the file.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from hoilgen.body.unpickle import restricted_load
from hoilgen.errors import UserError
from hoilgen.sources import joblib_pickle


def require_dir(path: Path, what: str) -> Path:
    if not path.is_dir():
        raise UserError(f"{what} not found: expected a directory at {path}")
    return path


def require_file(path: Path, what: str) -> Path:
    if not path.is_file():
        raise UserError(f"{what} not found: expected a file at {path}")
    return path


def read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"cannot read {path}: {exc}") from None


def load_pickle(path: Path) -> Any:
    """A release's pickle (plain, joblib-written or compressed), arrays read, through the strict unpickler."""
    require_file(path, "pickle file")
    return joblib_pickle.materialise(joblib_pickle.load(path))


def _npy_header(stream: Any) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, fortran_order, dtype) of the ``.npy`` at the stream's position."""
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(stream)
    return np.lib.format.read_array_header_2_0(stream)


def npy_from_stream(stream: io.BufferedIOBase, where: str, size: int) -> np.ndarray:
    """One ``.npy`` array from an open stream of ``size`` bytes; object arrays go through the strict
    unpickler. A header claiming more bytes than the stream holds is refused before reading."""
    try:
        shape, fortran, dtype = _npy_header(stream)
        if dtype.hasobject:
            return restricted_load(stream, where, "dataset file")
        count = int(np.prod(shape, dtype=object))
        nbytes, left = count * dtype.itemsize, size - stream.tell()
        if nbytes > left:
            raise ValueError(f"its header claims {nbytes} bytes of data where {left} remain (truncated?)")
        data = stream.read(nbytes)
        if len(data) != nbytes:
            raise ValueError("array data is truncated")
        flat = np.frombuffer(data, dtype=dtype, count=count)
        array = flat.reshape(shape[::-1]).T if fortran else flat.reshape(shape)
        return array.copy()
    except UserError:
        raise
    except Exception as exc:
        raise UserError(f"cannot read array {where}: {exc}") from None


def load_npy(path: Path) -> np.ndarray:
    require_file(path, "array file")
    with open(path, "rb") as f:
        return npy_from_stream(f, str(path), os.fstat(f.fileno()).st_size)


def open_npy(path: Path) -> np.ndarray:
    """A ``.npy`` array memory-mapped read-only (rows are read when indexed); object arrays are
    loaded whole through the restricted unpickler instead."""
    require_file(path, "array file")
    try:
        return np.load(path, mmap_mode="r", allow_pickle=False)
    except ValueError as exc:
        if "allow_pickle" not in str(exc) and "object" not in str(exc):
            raise UserError(f"cannot read array {path}: {exc}") from None
    except OSError as exc:
        raise UserError(f"cannot read array {path}: {exc}") from None
    return load_npy(path)


def load_npz(path: Path, keys: Iterable[str] | None = None) -> dict[str, np.ndarray]:
    """Arrays of an ``.npz`` (all, or ``keys``), object arrays through the strict unpickler; a
    compressed member claiming to inflate past ``joblib_pickle.MAX_INFLATED_BYTES`` is refused."""
    require_file(path, "npz file")
    try:
        archive = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise UserError(f"cannot read {path}: not an npz archive ({exc})") from None
    limit = joblib_pickle.MAX_INFLATED_BYTES
    with archive:
        names = {n[:-4]: n for n in archive.namelist() if n.endswith(".npy")}
        wanted = names if keys is None else {k: names[k] for k in keys if k in names}
        out = {}
        for key, member in wanted.items():
            info = archive.getinfo(member)
            if info.compress_type != zipfile.ZIP_STORED and info.file_size > limit:
                raise UserError(
                    f"{path}: refusing to load this dataset file: {key} inflates to more than "
                    f"{joblib_pickle.size_text(limit)} (the cap on decompressed data)"
                )
            try:
                with archive.open(info) as f:
                    out[key] = npy_from_stream(f, f"{path}:{key}", info.file_size)
            except (OSError, zipfile.BadZipFile) as exc:
                raise UserError(f"cannot read array {path}:{key}: {exc}") from None
        return out


def npz_shapes(path: Path) -> dict[str, tuple[int, ...]]:
    """Shapes of the arrays in an ``.npz`` read from their headers only (no data is loaded)."""
    require_file(path, "npz file")
    try:
        with zipfile.ZipFile(path) as archive:
            out = {}
            for name in archive.namelist():
                if not name.endswith(".npy"):
                    continue
                with archive.open(name) as f:
                    shape, _, _ = _npy_header(f)
                out[name[:-4]] = tuple(int(s) for s in shape)
            return out
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise UserError(f"cannot read {path}: {exc}") from None


def as_text(value: Any) -> str:
    """A string stored as str, bytes or a 0-d / 1-element numpy array (e.g. AMASS ``gender``)."""
    if isinstance(value, np.ndarray):
        value = value.reshape(-1)[0] if value.size else ""
    if isinstance(value, (bytes, np.bytes_)):
        value = value.decode("utf-8", "replace")
    return str(value).strip()


def sorted_dirs(path: Path) -> list[Path]:
    return sorted((p for p in path.iterdir() if p.is_dir()), key=lambda p: p.name)
