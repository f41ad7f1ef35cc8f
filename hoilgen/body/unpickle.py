"""A restricted unpickler for body-model files: numpy arrays, scipy sparse matrices, chumpy arrays.

SMPL-family ``.pkl`` files (and object arrays inside ``.npz`` files) are pickles, and a pickle
can run any code while it loads. This unpickler resolves only the few globals those files use:

- numpy's array, dtype and scalar reconstructors (the real ones: they only build arrays);
- ``set`` / ``frozenset`` and the latin-1 string encoder that protocol-2 pickles use for bytes;
- scipy sparse matrices and chumpy arrays, as inert stand-ins that record their pickled state.

After loading, the stand-ins are turned into real objects explicitly: a sparse matrix is
constructed from its (data, indices, indptr, shape) arrays, a chumpy array becomes the plain
numpy array it wraps (its ``x``), so neither scipy's nor chumpy's classes ever see the pickled
state, and chumpy is never imported. Any other global refuses the file before anything runs.
"""

from __future__ import annotations

import codecs
import pickle
from pathlib import Path
from typing import IO, Any

import numpy as np

from hoilgen.errors import UserError

try:  # numpy >= 2 moved its internals to numpy._core; old pickles still name numpy.core
    from numpy._core import multiarray as _multiarray
    from numpy._core import numeric as _numeric
except ImportError:  # pragma: no cover - numpy < 2
    from numpy.core import multiarray as _multiarray
    from numpy.core import numeric as _numeric

ALLOWED_KINDS = "numpy arrays, scipy sparse matrices and chumpy arrays"


class _Stub:
    """An inert stand-in for a whitelisted class: keeps whatever state the pickle gives it."""

    state: Any = None

    def __new__(cls, *args: Any, **kwargs: Any) -> _Stub:
        return super().__new__(cls)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        self.state = state


class _SparseStub(_Stub):
    fmt = ""


class _CscStub(_SparseStub):
    fmt = "csc"


class _CsrStub(_SparseStub):
    fmt = "csr"


class _CooStub(_SparseStub):
    fmt = "coo"


class _ChumpyStub(_Stub):
    pass


def _reconstructor(cls: Any, base: Any, state: Any) -> _Stub:
    """``copy_reg._reconstructor`` restricted to the stand-ins (protocol 0/1 pickles use it)."""
    if not (isinstance(cls, type) and issubclass(cls, _Stub)) or base is not object or state is not None:
        raise pickle.UnpicklingError("copy_reg._reconstructor used on something other than a model array")
    return cls()


def _encode(text: Any, encoding: str = "utf-8") -> bytes:
    """``_codecs.encode`` as protocol-2 pickles use it for bytes: a str to its latin-1 bytes."""
    if not isinstance(text, str) or codecs.lookup(encoding).name not in ("latin-1", "iso8859-1", "utf-8"):
        raise pickle.UnpicklingError("_codecs.encode used on something other than a byte string")
    return text.encode(encoding)


_NUMPY_GLOBALS = {
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("numpy.core.multiarray", "_reconstruct"): _multiarray._reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _multiarray._reconstruct,
    ("numpy.core.multiarray", "scalar"): _multiarray.scalar,
    ("numpy._core.multiarray", "scalar"): _multiarray.scalar,
    ("numpy.core.numeric", "_frombuffer"): _numeric._frombuffer,
    ("numpy._core.numeric", "_frombuffer"): _numeric._frombuffer,
}
_PLAIN_GLOBALS = {
    ("builtins", "set"): set,
    ("__builtin__", "set"): set,
    ("builtins", "frozenset"): frozenset,
    ("__builtin__", "frozenset"): frozenset,
    ("builtins", "object"): object,
    ("__builtin__", "object"): object,
    ("copyreg", "_reconstructor"): _reconstructor,
    ("copy_reg", "_reconstructor"): _reconstructor,
    ("_codecs", "encode"): _encode,
}
_SPARSE_STUBS = {"csc": _CscStub, "csr": _CsrStub, "coo": _CooStub}


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file: IO[bytes], source: str) -> None:
        super().__init__(file, encoding="latin1")
        self.source = source

    def find_class(self, module: str, name: str) -> Any:
        found = _NUMPY_GLOBALS.get((module, name)) or _PLAIN_GLOBALS.get((module, name))
        if found is not None:
            return found
        if module == "chumpy" or module.startswith("chumpy."):
            return _ChumpyStub
        if module == "scipy.sparse" or module.startswith("scipy.sparse."):
            stub = _SPARSE_STUBS.get(name.split("_")[0]) if name.endswith(("_matrix", "_array")) else None
            if stub is not None:
                return stub
        raise UserError(
            f"{self.source}: refusing to load: the pickle asks for {module}.{name}; "
            f"body-model files may only hold {ALLOWED_KINDS}"
        )

    def persistent_load(self, pid: Any) -> Any:
        raise UserError(f"{self.source}: refusing to load: the pickle uses persistent ids")


def restricted_load(file: IO[bytes], source: str) -> Any:
    """Unpickle one object from ``file`` with the restricted unpickler, stand-ins made real.

    ``source`` names the file in error messages. A refused global, a truncated or corrupt
    stream, or a malformed sparse / chumpy payload is a :class:`UserError`.
    """
    try:
        loaded = _RestrictedUnpickler(file, source).load()
        return _materialise(loaded, {})
    except UserError:
        raise
    except Exception as exc:  # anything a corrupt untrusted stream can raise while loading
        raise UserError(f"{source}: not a readable body-model pickle (truncated or corrupt: {exc})") from None


def load_pickle(path: str | Path) -> Any:
    """The object in the pickle file ``path``, through :func:`restricted_load`."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return restricted_load(f, str(path))
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None


def _materialise(obj: Any, done: dict[int, Any]) -> Any:
    """Replace the stand-ins inside ``obj`` by real objects (shared references stay shared)."""
    key = id(obj)
    if key in done:
        return done[key]
    if isinstance(obj, _SparseStub):
        out: Any = _sparse_from_state(obj, done)
    elif isinstance(obj, _ChumpyStub):
        out = _array_from_chumpy(obj, done)
    elif isinstance(obj, dict):
        out = {k: _materialise(v, done) for k, v in obj.items()}
    elif isinstance(obj, (list, tuple)):
        out = type(obj)(_materialise(v, done) for v in obj)
    elif isinstance(obj, np.ndarray) and obj.dtype.hasobject:
        out = np.empty(obj.shape, dtype=object)
        for index, value in np.ndenumerate(obj):
            out[index] = _materialise(value, done)
    else:
        out = obj
    done[key] = out
    return out


def _state_dict(stub: _Stub, what: str) -> dict:
    state = stub.state
    if isinstance(state, tuple) and len(state) == 2 and isinstance(state[0], dict):
        state = state[0]  # (dict state, slot state)
    if not isinstance(state, dict):
        raise UserError(f"a pickled {what} has no readable state")
    return state


def _sparse_from_state(stub: _SparseStub, done: dict[int, Any]) -> Any:
    import scipy.sparse as sp  # scipy is only needed when a file holds sparse matrices

    state = {k: _materialise(v, done) for k, v in _state_dict(stub, "sparse matrix").items()}
    shape = state.get("_shape", state.get("shape"))
    try:
        shape = tuple(int(n) for n in shape)
        if stub.fmt == "coo":
            coords = state.get("coords") or (state["row"], state["col"])
            rows, cols = (np.asarray(c) for c in coords)
            return sp.coo_matrix((np.asarray(state["data"]), (rows, cols)), shape=shape)
        build = sp.csc_matrix if stub.fmt == "csc" else sp.csr_matrix
        arrays = (np.asarray(state["data"]), np.asarray(state["indices"]), np.asarray(state["indptr"]))
        return build(arrays, shape=shape)
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"a pickled {stub.fmt} sparse matrix is malformed ({exc})") from None


def _array_from_chumpy(stub: _ChumpyStub, done: dict[int, Any]) -> np.ndarray:
    state = _state_dict(stub, "chumpy array")
    if "x" not in state:
        raise UserError(
            "the file holds a chumpy expression, not a plain chumpy array; "
            "save the model with numpy arrays (e.g. np.array(value)) and try again"
        )
    value = _materialise(state["x"], done)
    if not isinstance(value, np.ndarray) or value.dtype.hasobject:
        raise UserError("a pickled chumpy array does not wrap a numeric numpy array")
    return value
