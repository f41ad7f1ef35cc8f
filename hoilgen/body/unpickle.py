"""A strict unpickler for data files: numpy arrays, plain containers, scipy sparse and chumpy arrays.

SMPL-family ``.pkl`` files, dataset pickles and the object arrays inside ``.npy`` / ``.npz``
files are pickles, and a pickle is a program: GLOBAL names any callable, REDUCE / NEWOBJ / INST /
OBJ call it, and BUILD / SETITEMS / APPENDS call methods of whatever object they meet (a
``numpy.memmap`` opened ``w+`` writes any file that way). This pure-Python machine keeps only
what data needs:

- a global resolves to an inert :class:`_Global` token, never to the real object, and only for the
  names in ``_GLOBALS`` (numpy's array, dtype and scalar reconstructors; set, frozenset, complex,
  slice, OrderedDict; the latin-1 encoder; copyreg's reconstructor) and the class names of scipy
  sparse matrices and chumpy arrays; any other global refuses the file before anything runs;
- REDUCE runs only our own versions of those reconstructors: arrays are rebuilt from the bytes
  given, after checking that shape x itemsize equals their length (an object array's item count
  equals its list's); dtypes from a plain type code, refusing pickled states that claim Python
  objects, fields or sub-arrays; NEWOBJ and copyreg make only inert stand-ins;
- BUILD applies only to a stand-in or to an array or dtype just reconstructed (once); SETITEM(S)
  only to dicts, APPEND(S) only to lists, ADDITEMS only to sets; INST, OBJ, extension codes and
  persistent ids are refused; no read asks for more bytes than the file still holds;
- after loading, the stand-ins become real objects explicitly (a sparse matrix from its checked
  arrays, a chumpy array the plain numpy array it wraps; chumpy is never imported), and a bare
  global left anywhere in the data (say, a callable inside an object array) refuses the file.

Every refusal or corrupt stream is one :class:`UserError` line naming the file and what it is.
"""

from __future__ import annotations

import io
import os
import pickle
import re
import struct
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import IO, Any

import numpy as np

from hoilgen.errors import UserError

ALLOWED_KINDS = "numpy arrays, plain Python containers, scipy sparse matrices and chumpy arrays"

_MULTIARRAY = ("numpy.core.multiarray", "numpy._core.multiarray")
_BUILTINS = ("builtins", "__builtin__")
_GLOBALS: Mapping[tuple[str, str], str] = MappingProxyType({
    ("numpy", "ndarray"): "ndarray",
    ("numpy", "dtype"): "dtype",
    **{(m, "_reconstruct"): "reconstruct" for m in _MULTIARRAY},
    **{(m, "scalar"): "scalar" for m in _MULTIARRAY},
    **{(m, "_frombuffer"): "frombuffer" for m in ("numpy.core.numeric", "numpy._core.numeric")},
    **{(b, name): name for b in _BUILTINS
       for name in ("set", "frozenset", "complex", "slice", "bytes", "bytearray", "object")},
    ("collections", "OrderedDict"): "OrderedDict",
    ("copyreg", "_reconstructor"): "reconstructor",
    ("copy_reg", "_reconstructor"): "reconstructor",
    ("_codecs", "encode"): "encode",
})
_DTYPE_CODE = re.compile(r"[?biufcSUVO]\d*")
_BYTE_ENCODINGS = ("latin1", "latin-1", "iso-8859-1", "iso8859-1", "utf-8", "utf8")
_PLAIN_TYPES = (str, bytes, bytearray, int, float, complex, bool, type(None))


@dataclass(frozen=True)
class _Global:
    """What an allowed GLOBAL pushes: a name and its role, never the object it names."""

    module: str
    name: str
    role: Any  # a _GLOBALS role, or the stand-in class NEWOBJ makes

    def __str__(self) -> str:
        return f"{self.module}.{self.name}"


class StandIn:
    """An inert stand-in for an allowed class: keeps whatever state the pickle gives it."""

    state: Any = None


class _SparseStandIn(StandIn):
    fmt = ""


class _CscStandIn(_SparseStandIn):
    fmt = "csc"


class _CsrStandIn(_SparseStandIn):
    fmt = "csr"


class _CooStandIn(_SparseStandIn):
    fmt = "coo"


class _ChumpyStandIn(StandIn):
    pass


class _DtypeSpec:
    """A pickled ``numpy.dtype``: its type code and (after BUILD) its state, turned into a dtype on use."""

    def __init__(self, code: str) -> None:
        self.code = code
        self.state: Any = None
        self.dtype: np.dtype | None = None


_SPARSE_STAND_INS = {"csc": _CscStandIn, "csr": _CsrStandIn, "coo": _CooStandIn}


def _describe(obj: Any) -> str:
    if isinstance(obj, _Global):
        return str(obj)
    return "a numpy.dtype" if isinstance(obj, _DtypeSpec) else f"a {type(obj).__module__}.{type(obj).__qualname__}"


class _Stream:
    """The file as the unpickler sees it: no read asks for more bytes than remain (when known)."""

    def __init__(self, file: IO[bytes], unpickler: DataUnpickler) -> None:
        self.file = file
        self.unpickler = unpickler
        self.size = _size_of(file)

    def remaining(self) -> int | None:
        return None if self.size is None else self.size - self.file.tell()

    def _check(self, n: int) -> None:
        left = self.remaining()
        if left is not None and n > left:
            raise self.unpickler.corrupt(f"truncated or corrupt: {n} bytes claimed where {left} remain")

    def read(self, n: int = -1) -> bytes:
        if n >= 0:
            self._check(n)
        return self.file.read(n)

    def readline(self) -> bytes:
        return self.file.readline()


def _size_of(file: IO[bytes]) -> int | None:
    if isinstance(file, io.BytesIO):
        return len(file.getbuffer())
    try:
        return os.fstat(file.fileno()).st_size
    except (AttributeError, OSError, io.UnsupportedOperation):
        return None


class DataUnpickler(pickle._Unpickler):  # the pure-Python machine, so every opcode can be checked
    """The strict unpickler (see the module docstring); :meth:`load_data` is its entry point.

    ``source`` names the file in errors, ``what`` says what it is ("body-model file",
    "dataset file"). Subclasses add globals through ``extra_globals`` and handle BUILD on their
    own stand-ins in :meth:`build_stand_in`.
    """

    dispatch = dict(pickle._Unpickler.dispatch)
    extra_globals: Mapping[tuple[str, str], Any] = MappingProxyType({})

    def __init__(self, file: IO[bytes], source: str, what: str) -> None:
        self.stream = _Stream(file, self)
        super().__init__(self.stream, encoding="latin1")
        self.source, self.what = source, what
        self._fresh: dict[int, Any] = {}  # arrays and dtypes reconstructed, not yet BUILT

    def refuse(self, reason: str) -> UserError:
        return UserError(f"{self.source}: refusing to load this {self.what}: {reason}")

    def corrupt(self, reason: str) -> UserError:
        return UserError(f"{self.source}: not a readable {self.what} ({reason})")

    def load_data(self) -> Any:
        """Unpickle one object and turn its stand-ins into real objects."""
        try:
            return self.materialise(self.load(), {})
        except UserError:
            raise
        except Exception as exc:  # anything a corrupt untrusted stream can raise while loading
            detail = " ".join(f"{type(exc).__name__}: {exc}".split())  # one line, whatever the exception says
            raise self.corrupt(f"truncated or corrupt: {detail}") from None

    # -- globals and calls ----------------------------------------------------------------

    def find_class(self, module: str, name: str) -> _Global:
        key = (module, name)
        role = _GLOBALS.get(key) or self.extra_globals.get(key)
        if role is None and (module == "chumpy" or module.startswith("chumpy.")):
            role = _ChumpyStandIn
        if role is None and (module == "scipy.sparse" or module.startswith("scipy.sparse.")):
            role = _SPARSE_STAND_INS.get(name.split("_")[0]) if name.endswith(("_matrix", "_array")) else None
        if role is None:
            raise self.refuse(
                f"the pickle asks for {module}.{name}, which is not allowed: a {self.what} may only hold {ALLOWED_KINDS}"
            )
        return _Global(module, name, role)

    def _load_reduce(self) -> None:
        args = self.stack.pop()
        func = self.stack[-1]
        call = self._REDUCERS.get(func.role) if isinstance(func, _Global) and isinstance(func.role, str) else None
        if call is None:
            raise self.refuse(f"it calls {_describe(func)} (REDUCE)")
        if not isinstance(args, tuple):
            raise self.corrupt(f"the arguments of {func} are not a tuple")
        self.stack[-1] = call(self, *args)

    def _new_stand_in(self, cls: Any, opcode: str) -> StandIn:
        if not (isinstance(cls, _Global) and isinstance(cls.role, type) and issubclass(cls.role, StandIn)):
            raise self.refuse(f"it applies {opcode} to {_describe(cls)}")
        return cls.role()

    def _load_newobj(self) -> None:
        self.stack.pop()  # the stand-ins take no arguments
        self.stack[-1] = self._new_stand_in(self.stack[-1], "NEWOBJ")

    def _load_newobj_ex(self) -> None:
        del self.stack[-2:]
        self.stack[-1] = self._new_stand_in(self.stack[-1], "NEWOBJ_EX")

    def _load_inst(self) -> None:
        module = self.readline()[:-1].decode("ascii", "replace")
        name = self.readline()[:-1].decode("ascii", "replace")
        raise self.refuse(f"it applies INST to {module}.{name}")

    def _load_obj(self) -> None:
        args = self.pop_mark()
        raise self.refuse(f"it applies OBJ to {_describe(args[0]) if args else 'nothing'}")

    def _refuse_ext(self) -> None:
        raise self.refuse("it uses copyreg extension codes (EXT1/EXT2/EXT4)")

    def persistent_load(self, pid: Any) -> Any:
        raise self.refuse("the pickle uses persistent ids")

    # -- opcodes that mutate what is on the stack -----------------------------------------

    def _load_build(self) -> None:
        state = self.stack.pop()
        inst = self.stack[-1]
        if isinstance(inst, StandIn):
            self.build_stand_in(inst, state)
        elif self._fresh.get(id(inst)) is inst:
            del self._fresh[id(inst)]
            if isinstance(inst, _DtypeSpec):
                inst.state = state
            else:
                self._fill_array(inst, state)
        else:
            raise self.refuse(f"it applies BUILD to {_describe(inst)}")

    def build_stand_in(self, stand_in: StandIn, state: Any) -> None:
        """BUILD on a stand-in: keep the state (subclasses read their own stand-ins here)."""
        stand_in.state = state

    def _target(self, allowed: tuple[type, ...], opcode: str) -> Any:
        target = self.stack[-1]
        if type(target) not in allowed:
            raise self.refuse(f"it applies {opcode} to {_describe(target)}")
        return target

    def _load_setitem(self) -> None:
        value = self.stack.pop()
        key = self.stack.pop()
        self._target((dict, OrderedDict), "SETITEM")[key] = value

    def _load_setitems(self) -> None:
        items = self.pop_mark()
        target = self._target((dict, OrderedDict), "SETITEMS")
        for i in range(0, len(items), 2):
            target[items[i]] = items[i + 1]

    def _load_append(self) -> None:
        value = self.stack.pop()
        self._target((list,), "APPEND").append(value)

    def _load_appends(self) -> None:
        items = self.pop_mark()
        self._target((list,), "APPENDS").extend(items)

    def _load_additems(self) -> None:
        items = self.pop_mark()
        self._target((set,), "ADDITEMS").update(items)

    def _load_bytearray8(self) -> None:
        """BYTEARRAY8 without allocating the claimed size first (reads are bounded by the file)."""
        (n,) = struct.unpack("<Q", self.read(8))
        self.append(bytearray(self.read(n)))

    # -- the reconstructors REDUCE may run --------------------------------------------------

    def _fresh_value(self, value: Any) -> Any:
        self._fresh[id(value)] = value
        return value

    def _r_reconstruct(self, cls: Any, shape: Any = None, code: Any = None) -> np.ndarray:
        if not (isinstance(cls, _Global) and cls.role == "ndarray"):
            raise self.refuse(f"it reconstructs {_describe(cls)}; only plain numpy arrays are allowed")
        return self._fresh_value(np.empty(0, np.uint8))

    def _r_dtype(self, code: Any, align: Any = False, copy: Any = True) -> _DtypeSpec:
        if isinstance(code, bytes):
            code = code.decode("latin1")
        if not (isinstance(code, str) and _DTYPE_CODE.fullmatch(code)):
            raise self.refuse(f"it asks for dtype {code!r}; only plain numeric, text and object dtypes are allowed")
        return self._fresh_value(_DtypeSpec(code))

    def dtype_of(self, value: Any) -> np.dtype:
        """The numpy dtype a pickled dtype stands for, its state checked (see the module docstring)."""
        if not isinstance(value, _DtypeSpec):
            raise self.refuse(f"it gives {_describe(value)} where a dtype belongs")
        if value.dtype is None:
            value.dtype = self._checked_dtype(value.code, value.state)
        return value.dtype

    def _checked_dtype(self, code: str, state: Any) -> np.dtype:
        dtype = np.dtype(code)
        if state is not None:
            dtype = self._apply_dtype_state(dtype, state)
        if dtype.itemsize == 0:
            raise self.refuse(f"a {dtype} dtype has items of no size")
        return dtype

    def _apply_dtype_state(self, base: np.dtype, state: Any) -> np.dtype:
        """``base`` with the byte order and size of its pickled state, which must describe a plain dtype."""
        if not (isinstance(state, tuple) and len(state) in (8, 9) and state[0] in (3, 4)):
            raise self.refuse(f"a {base} dtype has an unreadable pickled state")
        order, subarray, names, fields, elsize, _, flags = state[1:8]
        metadata = state[8] if len(state) == 9 else None
        if subarray is not None or names is not None or fields is not None or metadata is not None:
            raise self.refuse(f"a {base} dtype claims fields, sub-arrays or metadata; only plain dtypes are allowed")
        if order not in ("<", ">", "|", "=") or not isinstance(elsize, int) or not isinstance(flags, int):
            raise self.refuse(f"a {base} dtype has an unreadable pickled state")
        if bool(flags & 1) != base.hasobject:  # NPY_ITEM_REFCOUNT: "holds Python objects"
            claim = "does not hold" if base.hasobject else "holds"
            raise self.refuse(f"a {base} dtype's pickled state claims it {claim} Python objects")
        if base.kind in "SUV" and elsize > 0:
            base = np.dtype(f"{base.kind}{elsize // 4 if base.kind == 'U' else elsize}")
        return base.newbyteorder(order) if order in "<>" and base.byteorder != "|" else base

    def shape_of(self, value: Any) -> tuple[int, ...]:
        if not (isinstance(value, tuple) and all(type(n) is int and n >= 0 for n in value)):
            raise self.corrupt(f"an array shape {value!r} is not a tuple of sizes")
        return value

    def _fill_array(self, array: np.ndarray, state: Any) -> None:
        if not isinstance(state, tuple) or len(state) not in (4, 5) or (len(state) == 5 and state[0] != 1):
            raise self.corrupt("an array has an unreadable pickled state")
        shape, dtype_value, fortran, data = state[-4:]
        shape, dtype = self.shape_of(shape), self.dtype_of(dtype_value)
        count = int(np.prod(shape, dtype=object))
        if dtype.hasobject:
            if not isinstance(data, list) or len(data) != count:
                listed = len(data) if isinstance(data, list) else "none"
                raise self.corrupt(f"an object array claims {count} items but lists {listed}")
        else:
            data = data.encode("latin1") if isinstance(data, str) else data
            if not isinstance(data, (bytes, bytearray)) or len(data) != count * dtype.itemsize:
                given = len(data) if isinstance(data, (bytes, bytearray)) else 0
                raise self.corrupt(f"an array claims {count * dtype.itemsize} bytes but holds {given}")
        array.__setstate__((1, shape, dtype, bool(fortran), bytes(data) if isinstance(data, bytearray) else data))

    def _r_scalar(self, dtype_value: Any, data: Any = None) -> np.generic:
        dtype = self.dtype_of(dtype_value)
        if dtype.hasobject:
            raise self.refuse("it holds an object scalar; scalars must be numeric or text")
        data = data.encode("latin1") if isinstance(data, str) else data
        if not isinstance(data, bytes) or len(data) != dtype.itemsize:
            raise self.corrupt(f"a {dtype} scalar claims {dtype.itemsize} bytes but holds another amount")
        return np.frombuffer(data, dtype=dtype, count=1)[0]

    def _r_frombuffer(self, buffer: Any, dtype_value: Any, shape: Any, order: Any = "C") -> np.ndarray:
        dtype, shape = self.dtype_of(dtype_value), self.shape_of(shape)
        count = int(np.prod(shape, dtype=object))
        if dtype.hasobject or not isinstance(buffer, (bytes, bytearray)) or order not in ("C", "F"):
            raise self.refuse("it rebuilds an array from a buffer that is not plain numeric bytes")
        if len(buffer) != count * dtype.itemsize:
            raise self.corrupt(f"an array claims {count * dtype.itemsize} bytes but holds {len(buffer)}")
        return np.frombuffer(buffer, dtype=dtype).reshape(shape, order=order)

    def _r_set(self, items: Any = ()) -> set:
        if not isinstance(items, (list, tuple)):
            raise self.corrupt("a set is not built from a list")
        return set(items)

    def _r_frozenset(self, items: Any = ()) -> frozenset:
        return frozenset(self._r_set(items))

    def _r_complex(self, real: Any = 0.0, imag: Any = 0.0) -> complex:
        if not all(type(v) in (int, float) for v in (real, imag)):
            raise self.corrupt("a complex number is not built from two numbers")
        return complex(real, imag)

    def _r_slice(self, *bounds: Any) -> slice:
        if not (1 <= len(bounds) <= 3 and all(v is None or type(v) is int for v in bounds)):
            raise self.corrupt("a slice is not built from integers")
        return slice(*bounds)

    def _r_bytes(self, *args: Any) -> bytes:
        """``bytes()``: how protocol-2 pickles write an empty bytes object."""
        if args:
            raise self.corrupt("bytes are built with arguments")
        return b""

    def _r_bytearray(self, data: Any = b"") -> bytearray:
        if not isinstance(data, bytes):
            raise self.corrupt("a bytearray is not built from bytes")
        return bytearray(data)

    def _r_ordered_dict(self, *args: Any) -> OrderedDict:
        if args:
            raise self.corrupt("an OrderedDict is built with arguments")
        return OrderedDict()

    def _r_encode(self, text: Any, encoding: str = "utf-8") -> bytes:
        """``_codecs.encode`` as protocol-0..2 pickles use it for bytes: a str to its latin-1 bytes."""
        if not (isinstance(text, str) and isinstance(encoding, str) and encoding.lower() in _BYTE_ENCODINGS):
            raise self.refuse("it calls _codecs.encode on something other than a byte string")
        return text.encode(encoding)

    def _r_reconstructor(self, cls: Any, base: Any, state: Any) -> StandIn:
        """``copyreg._reconstructor`` (protocol 0/1) restricted to the stand-ins."""
        if not (isinstance(base, _Global) and base.role == "object") or state is not None:
            raise self.refuse(f"it calls copyreg._reconstructor on {_describe(cls)}")
        return self._new_stand_in(cls, "copyreg._reconstructor")

    _REDUCERS = {
        "reconstruct": _r_reconstruct, "dtype": _r_dtype, "scalar": _r_scalar, "frombuffer": _r_frombuffer,
        "set": _r_set, "frozenset": _r_frozenset, "complex": _r_complex, "slice": _r_slice, "bytes": _r_bytes,
        "bytearray": _r_bytearray, "OrderedDict": _r_ordered_dict, "encode": _r_encode, "reconstructor": _r_reconstructor,
    }

    # -- after loading: stand-ins to real objects, nothing but data left ---------------------

    def materialise(self, obj: Any, done: dict[int, Any]) -> Any:
        """``obj`` with the stand-ins replaced by real objects (shared references stay shared)."""
        key = id(obj)
        if key in done:
            return done[key]
        kind = type(obj)
        if isinstance(obj, _SparseStandIn):
            out: Any = self._sparse_from_state(obj, done)
        elif isinstance(obj, _ChumpyStandIn):
            out = self._array_from_chumpy(obj, done)
        elif isinstance(obj, _DtypeSpec):
            out = self.dtype_of(obj)
        elif kind in (dict, OrderedDict):
            out = kind((self.materialise(k, done), self.materialise(v, done)) for k, v in obj.items())
        elif kind in (list, tuple, set, frozenset):
            out = kind(self.materialise(v, done) for v in obj)
        elif kind is np.ndarray and obj.dtype.hasobject:
            out = np.empty(obj.shape, dtype=object)
            for index, value in np.ndenumerate(obj):
                out[index] = self.materialise(value, done)
        elif kind is slice:
            out = slice(*(self.materialise(v, done) for v in (obj.start, obj.stop, obj.step)))
        elif kind is np.ndarray or kind in _PLAIN_TYPES or isinstance(obj, np.generic):
            out = obj  # numpy scalars come only from _r_scalar, which refuses object dtypes
        else:
            out = self.materialise_other(obj)
        done[key] = out
        return out

    def materialise_other(self, obj: Any) -> Any:
        """A value of no data type (a bare global, a stand-in of a subclass): refused."""
        raise self.refuse(f"the data holds {_describe(obj)} itself, which is not data")

    def _state_dict(self, stand_in: StandIn, what: str) -> dict:
        state = stand_in.state
        if isinstance(state, tuple) and len(state) == 2 and isinstance(state[0], dict):
            state = state[0]  # (dict state, slot state)
        if not isinstance(state, dict):
            raise self.corrupt(f"a pickled {what} has no readable state")
        return state

    def _sparse_from_state(self, stand_in: _SparseStandIn, done: dict[int, Any]) -> Any:
        import scipy.sparse as sp  # scipy is only needed when a file holds sparse matrices

        state = {k: self.materialise(v, done) for k, v in self._state_dict(stand_in, "sparse matrix").items()}
        try:
            shape = tuple(int(n) for n in state.get("_shape", state.get("shape")))
            if stand_in.fmt == "coo":
                coords = state.get("coords") or (state["row"], state["col"])
                rows, cols = (np.asarray(c) for c in coords)
                return sp.coo_matrix((np.asarray(state["data"]), (rows, cols)), shape=shape)
            build = sp.csc_matrix if stand_in.fmt == "csc" else sp.csr_matrix
            matrix = build((np.asarray(state["data"]), np.asarray(state["indices"]), np.asarray(state["indptr"])), shape=shape)
            matrix.check_format(full_check=True)  # indices in range: scipy's kernels do not check them
            return matrix
        except (KeyError, TypeError, ValueError) as exc:
            raise self.corrupt(f"a pickled {stand_in.fmt} sparse matrix is malformed: {exc}") from None

    def _array_from_chumpy(self, stand_in: _ChumpyStandIn, done: dict[int, Any]) -> np.ndarray:
        state = self._state_dict(stand_in, "chumpy array")
        if "x" not in state:
            raise UserError(
                f"{self.source}: the file holds a chumpy expression, not a plain chumpy array; "
                "save the model with numpy arrays (e.g. np.array(value)) and try again"
            )
        value = self.materialise(state["x"], done)
        if not isinstance(value, np.ndarray) or value.dtype.hasobject:
            raise self.corrupt("a pickled chumpy array does not wrap a numeric numpy array")
        return value


_OVERRIDES = {
    pickle.REDUCE: DataUnpickler._load_reduce, pickle.NEWOBJ: DataUnpickler._load_newobj,
    pickle.NEWOBJ_EX: DataUnpickler._load_newobj_ex, pickle.INST: DataUnpickler._load_inst,
    pickle.OBJ: DataUnpickler._load_obj, pickle.BUILD: DataUnpickler._load_build,
    pickle.SETITEM: DataUnpickler._load_setitem, pickle.SETITEMS: DataUnpickler._load_setitems,
    pickle.APPEND: DataUnpickler._load_append, pickle.APPENDS: DataUnpickler._load_appends,
    pickle.ADDITEMS: DataUnpickler._load_additems, pickle.BYTEARRAY8: DataUnpickler._load_bytearray8,
    pickle.EXT1: DataUnpickler._refuse_ext, pickle.EXT2: DataUnpickler._refuse_ext, pickle.EXT4: DataUnpickler._refuse_ext,
}
DataUnpickler.dispatch.update({opcode[0]: fn for opcode, fn in _OVERRIDES.items()})


def restricted_load(file: IO[bytes], source: str, what: str = "body-model file") -> Any:
    """One object unpickled from ``file`` by :class:`DataUnpickler`, stand-ins made real.

    ``source`` names the file in error messages and ``what`` says what it is. A refused
    global or opcode, a truncated or corrupt stream, or a malformed sparse / chumpy payload is a
    :class:`UserError`.
    """
    return DataUnpickler(file, source, what).load_data()


def load_pickle(path: str | Path, what: str = "body-model file") -> Any:
    """The object in the pickle file ``path``, through :func:`restricted_load`."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return restricted_load(f, str(path), what)
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
