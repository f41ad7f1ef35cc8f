"""Read joblib pickles (OMOMO's sequence files) safely, without joblib and without running their code.

``joblib.dump`` writes an ordinary pickle stream in which every numpy array is replaced by a
``joblib.numpy_pickle.NumpyArrayWrapper`` object (array subclass, shape, order, dtype, ...); the
array's raw bytes follow that object's BUILD opcode directly in the file. Since joblib 1.2 one
byte giving a padding length comes first, then that many ``0xff`` bytes, so the data starts
16-byte aligned. Arrays of Python objects are written as a nested pickle instead. A compressed
joblib file is a zlib / gzip / bz2 / xz / lzma stream of that same content.

Here the stream goes through a pure-Python unpickler whose globals are limited to numpy's array
reconstruction and to the wrapper class (replaced by an inert placeholder), so a hostile file can
build no other object. Uncompressed files may be read lazily: arrays come back as
:class:`ArrayRef` (file, offset, dtype, shape) that reads its bytes on demand, so indexing a
multi-gigabyte file costs only its pickle structure.
"""

from __future__ import annotations

import bz2
import gzip
import importlib
import io
import lzma
import os
import pickle
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from hoilgen.errors import UserError

_WRAPPERS = {("joblib.numpy_pickle", "NumpyArrayWrapper"), ("sklearn.externals.joblib.numpy_pickle", "NumpyArrayWrapper")}
_NUMPY_GLOBALS = {
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy", "matrix"),
    ("numpy", "memmap"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.numeric", "_frombuffer"),
}
_SAFE_BUILTINS = {("collections", "OrderedDict"), ("builtins", "slice"), ("builtins", "complex"), ("_codecs", "encode")}
_MAGIC = (
    (b"\x78", "zlib"),
    (b"\x1f\x8b", "gzip"),
    (b"BZ", "bz2"),
    (b"\xfd7zXZ", "xz"),
    (b"]\x00", "lzma"),
    (b"ZF", "old joblib zfile"),
)


@dataclass(frozen=True)
class ArrayRef:
    """A numpy array stored in an uncompressed joblib file, read when :meth:`read` is called."""

    path: str
    offset: int
    dtype: np.dtype
    shape: tuple[int, ...]
    order: str = "C"

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def read(self) -> np.ndarray:
        """The array, native byte order."""
        flat = np.fromfile(self.path, dtype=self.dtype, count=self.size, offset=self.offset)
        if flat.size != self.size:
            raise UserError(f"{self.path}: array data is truncated (joblib file cut short?)")
        array = flat.reshape(self.shape[::-1]).T if self.order == "F" else flat.reshape(self.shape)
        return _native(array)


class _ArrayWrapper:
    """Inert stand-in for ``NumpyArrayWrapper``: only carries the attributes BUILD sets."""

    subclass: Any
    shape: tuple[int, ...]
    order: str
    dtype: np.dtype


def _native(array: np.ndarray) -> np.ndarray:
    return array if array.dtype.isnative else array.astype(array.dtype.newbyteorder("="))


def restricted_class(module: str, name: str) -> Any:
    """The global a joblib/numpy pickle may name, or ``UnpicklingError`` for anything else."""
    key = (module, name)
    if key in _WRAPPERS:
        return _ArrayWrapper
    if key in _NUMPY_GLOBALS:
        if module == "numpy":
            return getattr(np, name)
        suffix = module.rsplit(".", 1)[1]
        for candidate in (f"numpy._core.{suffix}", f"numpy.core.{suffix}"):  # numpy 2 first, then 1.x
            try:
                return getattr(importlib.import_module(candidate), name)
            except (ImportError, AttributeError):
                continue
    if key in _SAFE_BUILTINS:
        return getattr(importlib.import_module(module), name)
    raise pickle.UnpicklingError(f"global {module}.{name} is not allowed in a data file")


class _Unpickler(pickle._Unpickler):  # the pure-Python unpickler, so BUILD can be intercepted
    dispatch = pickle._Unpickler.dispatch.copy()

    def __init__(self, handle: BinaryIO, path: str, lazy: bool) -> None:
        super().__init__(handle, encoding="latin1")
        self._handle = handle
        self._path = path
        self._lazy = lazy
        self._size = os.fstat(handle.fileno()).st_size if lazy else 0

    def find_class(self, module: str, name: str) -> Any:
        return restricted_class(module, name)

    def _load_build(self) -> None:
        pickle._Unpickler.load_build(self)
        if isinstance(self.stack[-1], _ArrayWrapper):
            self.stack[-1] = self._read_array(self.stack[-1])

    dispatch[pickle.BUILD[0]] = _load_build

    def _raw(self, n: int) -> bytes:
        data = self.read(n)  # the unframer: the current frame first, then the file
        if len(data) != n:
            raise UserError(f"{self._path}: array data is truncated (joblib file cut short?)")
        return data

    def _read_array(self, wrapper: _ArrayWrapper) -> np.ndarray | ArrayRef:
        dtype = np.dtype(wrapper.dtype)
        shape = tuple(int(s) for s in wrapper.shape)
        order = "F" if getattr(wrapper, "order", "C") == "F" else "C"
        if dtype.hasobject:
            nested = _Unpickler(self._handle, self._path, lazy=False)
            return nested.load()
        if getattr(wrapper, "numpy_array_alignment_bytes", None) is not None:
            self._raw(self._raw(1)[0])
        count = int(np.prod(shape, dtype=np.int64))
        nbytes = count * dtype.itemsize
        frame = self._unframer.current_frame
        in_frame = frame is not None and frame.tell() < len(frame.getbuffer())
        if self._lazy and not in_frame:
            offset = self._handle.tell()
            if offset + nbytes > self._size:
                raise UserError(f"{self._path}: array data is truncated (joblib file cut short?)")
            self._handle.seek(offset + nbytes)
            return ArrayRef(self._path, offset, dtype, shape, order)
        flat = np.frombuffer(self._raw(nbytes), dtype=dtype, count=count)
        array = flat.reshape(shape[::-1]).T if order == "F" else flat.reshape(shape)
        return _native(array.copy())


def _open_stream(path: Path) -> tuple[BinaryIO, bool]:
    """An open binary stream of the pickle content and whether it is the file itself (seekable)."""
    handle = open(path, "rb")
    head = handle.read(6)
    handle.seek(0)
    for magic, kind in _MAGIC:
        if head.startswith(magic):
            if kind == "old joblib zfile":
                handle.close()
                raise UserError(f"{path}: written by joblib < 0.10 (zfile format); re-save it with a current joblib")
            decompress = {"zlib": zlib.decompress, "gzip": gzip.decompress, "bz2": bz2.decompress}.get(kind, lzma.decompress)
            try:
                data = decompress(handle.read())
            except (OSError, EOFError, ValueError, zlib.error, lzma.LZMAError) as exc:
                raise UserError(f"{path}: cannot decompress this {kind} joblib file: {exc}") from None
            finally:
                handle.close()
            return io.BytesIO(data), False
    return handle, True


def load(path: str | os.PathLike[str], lazy: bool = False) -> Any:
    """The object stored in a joblib file; with ``lazy`` arrays of uncompressed files are ArrayRefs."""
    p = Path(path)
    if not p.is_file():
        raise UserError(f"joblib file not found: {p}")
    stream, is_file = _open_stream(p)
    try:
        return _Unpickler(stream, str(p), lazy=lazy and is_file).load()
    except UserError:
        raise
    except Exception as exc:  # anything a corrupt or hostile stream raises while loading
        raise UserError(f"{p}: not a readable joblib/pickle data file ({exc})") from None
    finally:
        stream.close()


def materialise(value: Any) -> Any:
    """``value`` with every ArrayRef inside (dicts, lists, tuples) read into a numpy array."""
    if isinstance(value, ArrayRef):
        return value.read()
    if isinstance(value, dict):
        return {k: materialise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(materialise(v) for v in value)
    return value
