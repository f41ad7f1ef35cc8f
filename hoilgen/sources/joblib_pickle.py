"""Read joblib pickles (OMOMO's sequence files, and any dataset pickle) safely, without joblib.

``joblib.dump`` writes an ordinary pickle stream in which every numpy array is replaced by a
``joblib.numpy_pickle.NumpyArrayWrapper`` object (array subclass, shape, order, dtype, ...); the
array's raw bytes follow that object's BUILD opcode directly in the file. Since joblib 1.2 one
byte giving a padding length comes first, then that many ``0xff`` bytes, so the data starts
16-byte aligned. Arrays of Python objects are written as a nested pickle instead. A compressed
joblib file is a zlib / gzip / bz2 / xz / lzma / lz4 stream of that same content.

The stream goes through the strict unpickler of :mod:`hoilgen.body.unpickle` (inert globals, no
calls but our own array reconstructors), extended by the wrapper: its BUILD reads the raw bytes
that follow, once the header's shape x itemsize is known to fit in what the file still holds
(a ``numpy.memmap`` subclass is read as a plain array; nothing is ever mapped or written).
A compressed file is inflated incrementally and refused once it passes ``MAX_INFLATED_BYTES``
(2 GiB), before the rest is in memory. Uncompressed files may be read lazily: arrays come back
as :class:`ArrayRef` (file, offset, dtype, shape) that reads its bytes on demand, so indexing a
multi-gigabyte file costs only its pickle structure.
"""

from __future__ import annotations

import bz2
import io
import lzma
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, BinaryIO

import numpy as np

from hoilgen.body.unpickle import DataUnpickler, StandIn
from hoilgen.errors import UserError

MAX_INFLATED_BYTES = 2 << 30  # a compressed joblib file may inflate to at most this many bytes
WHAT = "dataset file"
_CHUNK = 1 << 20
_MAGIC = (
    (b"\x78", "zlib"),
    (b"\x1f\x8b", "gzip"),
    (b"BZ", "bz2"),
    (b"\xfd7zXZ", "xz"),
    (b"]\x00", "lzma"),
    (b"\x04\x22\x4d\x18", "lz4"),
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


class _ArrayWrapper(StandIn):
    """Inert stand-in for ``NumpyArrayWrapper``; its BUILD reads the array that follows."""


def _native(array: np.ndarray) -> np.ndarray:
    return array if array.dtype.isnative else array.astype(array.dtype.newbyteorder("="))


class _Unpickler(DataUnpickler):
    """The strict unpickler plus joblib's array wrapper (and ``numpy.memmap`` as its subclass)."""

    extra_globals = MappingProxyType({
        ("joblib.numpy_pickle", "NumpyArrayWrapper"): _ArrayWrapper,
        ("sklearn.externals.joblib.numpy_pickle", "NumpyArrayWrapper"): _ArrayWrapper,
        ("numpy", "memmap"): "memmap",  # only as a wrapper's subclass: read as a plain array
    })

    def __init__(self, handle: BinaryIO, path: str, lazy: bool) -> None:
        super().__init__(handle, path, WHAT)
        self._handle = handle
        self._lazy = lazy

    def build_stand_in(self, stand_in: StandIn, state: Any) -> None:
        if isinstance(stand_in, _ArrayWrapper):
            self.stack[-1] = self._read_array(state)
        else:
            super().build_stand_in(stand_in, state)

    def materialise_other(self, obj: Any) -> Any:
        return obj if isinstance(obj, ArrayRef) else super().materialise_other(obj)

    def _raw(self, n: int) -> bytes:
        data = self.read(n)  # the unframer: the current frame first, then the (bounded) file
        if len(data) != n:
            raise self.corrupt("array data is truncated (joblib file cut short?)")
        return data

    def _read_array(self, state: Any) -> np.ndarray | ArrayRef:
        if not isinstance(state, dict):
            raise self.corrupt("a joblib array header is not a dict")
        subclass = state.get("subclass")
        if getattr(subclass, "role", None) not in ("ndarray", "memmap"):
            raise self.refuse(f"a joblib array claims the class {subclass}; only numpy arrays are allowed")
        dtype, shape = self.dtype_of(state.get("dtype")), self.shape_of(state.get("shape"))
        order = "F" if state.get("order") == "F" else "C"
        if dtype.hasobject:
            return _Unpickler(self._handle, self.source, lazy=False).load()
        if state.get("numpy_array_alignment_bytes") is not None:
            self._raw(self._raw(1)[0])
        nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
        frame = self._unframer.current_frame
        in_frame = len(frame.getbuffer()) - frame.tell() if frame is not None else 0
        remaining = self.stream.remaining()
        left = None if remaining is None else in_frame + remaining
        if left is not None and nbytes > left:
            raise self.corrupt(f"array data is truncated: a header claims {nbytes} bytes where {left} remain")
        if self._lazy and not in_frame:
            offset = self._handle.tell()
            self._handle.seek(offset + nbytes)
            return ArrayRef(self.source, offset, dtype, shape, order)
        flat = np.frombuffer(self._raw(nbytes), dtype=dtype)
        array = flat.reshape(shape[::-1]).T if order == "F" else flat.reshape(shape)
        return _native(array.copy())


def size_text(n: int) -> str:
    """``n`` bytes as people write caps: "2 GiB", "4 MiB", else a byte count."""
    for unit, shift in (("GiB", 30), ("MiB", 20), ("KiB", 10)):
        if n >= 1 << shift and n % (1 << shift) == 0:
            return f"{n >> shift} {unit}"
    return f"{n} bytes"


class _ZlibInflater:
    """zlib's decompressor behind the bz2 / lzma interface (``needs_input``, ``eof``, max_length)."""

    def __init__(self, wbits: int) -> None:
        self._inflater = zlib.decompressobj(wbits)
        self.needs_input = True

    @property
    def eof(self) -> bool:
        return self._inflater.eof

    def decompress(self, data: bytes, max_length: int) -> bytes:
        out = self._inflater.decompress(self._inflater.unconsumed_tail + data, max_length)
        self.needs_input = not self._inflater.unconsumed_tail
        return out


def _inflater(kind: str, path: Path) -> Any:
    if kind == "lz4":
        try:
            import lz4.frame  # optional: only lz4-compressed joblib files need it
        except ImportError:
            raise UserError(f"{path}: this joblib file is lz4-compressed; install the lz4 package to read it") from None
        return lz4.frame.LZ4FrameDecompressor()
    if kind in ("zlib", "gzip"):
        return _ZlibInflater(zlib.MAX_WBITS | (16 if kind == "gzip" else 0))
    if kind == "bz2":
        return bz2.BZ2Decompressor()
    return lzma.LZMADecompressor(lzma.FORMAT_XZ if kind == "xz" else lzma.FORMAT_ALONE)


def _inflate(handle: BinaryIO, kind: str, path: Path) -> io.BytesIO:
    """The decompressed content, read chunk by chunk; past ``MAX_INFLATED_BYTES`` a UserError."""
    limit = MAX_INFLATED_BYTES
    inflater = _inflater(kind, path)
    out = io.BytesIO()
    try:
        while not inflater.eof:
            data = handle.read(_CHUNK) if inflater.needs_input else b""
            if inflater.needs_input and not data:
                raise EOFError("the compressed stream ends early")
            out.write(inflater.decompress(data, limit + 1 - out.tell()))
            if out.tell() > limit:
                raise UserError(
                    f"{path}: refusing to load this {WHAT}: it inflates to more than {size_text(limit)} "
                    "(the cap on decompressed joblib files)"
                )
    except (OSError, EOFError, ValueError, RuntimeError, zlib.error, lzma.LZMAError) as exc:
        raise UserError(f"{path}: cannot decompress this {kind} joblib file: {exc}") from None
    out.seek(0)
    return out


def _open_stream(path: Path) -> tuple[BinaryIO, bool]:
    """An open binary stream of the pickle content and whether it is the file itself (seekable)."""
    handle = open(path, "rb")
    head = handle.read(6)
    handle.seek(0)
    for magic, kind in _MAGIC:
        if head.startswith(magic):
            with handle:
                if kind == "old joblib zfile":
                    raise UserError(f"{path}: written by joblib < 0.10 (zfile format); re-save it with a current joblib")
                return _inflate(handle, kind, path), False
    return handle, True


def load(path: str | os.PathLike[str], lazy: bool = False) -> Any:
    """The object stored in a joblib (or plain pickle) file; with ``lazy`` arrays of uncompressed
    files are ArrayRefs. Anything hostile, corrupt or over the caps is a one-line UserError."""
    p = Path(path)
    if not p.is_file():
        raise UserError(f"joblib file not found: {p}")
    try:
        stream, is_file = _open_stream(p)
    except OSError as exc:
        raise UserError(f"{p}: cannot read ({exc.strerror or exc})") from None
    with stream:
        return _Unpickler(stream, str(p), lazy=lazy and is_file).load_data()


def materialise(value: Any) -> Any:
    """``value`` with every ArrayRef inside (dicts, lists, tuples) read into a numpy array."""
    if isinstance(value, ArrayRef):
        return value.read()
    if isinstance(value, dict):
        return type(value)((k, materialise(v)) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return type(value)(materialise(v) for v in value)
    return value
