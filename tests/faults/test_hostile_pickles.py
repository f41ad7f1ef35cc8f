"""Hostile pickles: every trick below must end in one UserError line naming the file, with nothing run or written.

Each attack is a handwritten opcode stream (nothing is downloaded or pickled from live objects
that could run): ``numpy.memmap`` opened ``w+`` and written through SETITEMS (how a data file
could drop a ``.pth`` into site-packages), the same constructor reached through NEWOBJ,
NEWOBJ_EX, INST and OBJ, forbidden callables (``os.system``, ``builtins.getattr``,
``operator.attrgetter``, ``functools.partial``, ``numpy.load``), BUILD / SETITEMS on objects
that are not plain containers, dtypes whose pickled state claims to hold Python objects,
object arrays holding callables, array headers claiming more bytes than exist, extension codes,
persistent ids, nested joblib pickles, and decompression bombs. Every attack is fed to the
dataset path (``joblib_pickle.load``, ``release_files.load_pickle``, ``hoilgen render --dataset
omomo``) and the body-model path (``load_pickle``, ``hoilgen body info``).
"""

from __future__ import annotations

import bz2
import gzip
import lzma
import pickle
import struct
import zipfile
import zlib
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from hoilgen.body import unpickle
from hoilgen.cli import main
from hoilgen.errors import UserError
from hoilgen.sources import joblib_pickle, release_files
from tests.helpers.datasets import dump_joblib

MULTIARRAY = "numpy.core.multiarray"
F8_STATE = (3, "<", None, None, None, -1, -1, 0)
OBJECT_STATE = (3, "|", None, None, None, -1, -1, 63)


# ---------------------------------------------------------------------------------------------
# A tiny pickle assembler: each helper returns the opcodes that push one value.


def glob(module: str, name: str) -> bytes:
    return b"c" + f"{module}\n{name}\n".encode()


def text(value: str) -> bytes:
    data = value.encode()
    return b"X" + struct.pack("<I", len(data)) + data


def raw(data: bytes) -> bytes:
    return b"B" + struct.pack("<I", len(data)) + data


def num(value: int) -> bytes:
    data = pickle.encode_long(value)
    return b"\x8a" + bytes([len(data)]) + data


def plain(value) -> bytes:
    """Opcodes for a small literal (None, bool, int, str, bytes, tuple, list, dict)."""
    if value is None:
        return b"N"
    if isinstance(value, bool):
        return b"\x88" if value else b"\x89"
    if isinstance(value, int):
        return num(value)
    if isinstance(value, str):
        return text(value)
    if isinstance(value, bytes):
        return raw(value)
    if isinstance(value, tuple):
        return b"(" + b"".join(plain(v) for v in value) + b"t"
    if isinstance(value, list):
        return b"](" + b"".join(plain(v) for v in value) + b"e"
    if isinstance(value, dict):
        return b"}(" + b"".join(plain(k) + plain(v) for k, v in value.items()) + b"u"
    raise TypeError(value)


def tup(*items: bytes) -> bytes:
    return b"(" + b"".join(items) + b"t"


def call(func: bytes, *args: bytes) -> bytes:
    return func + tup(*args) + b"R"


def dtype(spec: str, state=F8_STATE) -> bytes:
    return call(glob("numpy", "dtype"), text(spec), b"\x89", b"\x88") + plain(state) + b"b"


def array(spec: str, shape: tuple[int, ...], data: bytes, state=F8_STATE) -> bytes:
    head = call(glob(MULTIARRAY, "_reconstruct"), glob("numpy", "ndarray"), plain((0,)), raw(b"b"))
    return head + tup(num(1), plain(shape), dtype(spec, state), b"\x89", raw(data)) + b"b"


def object_array(shape: tuple[int, ...], items: bytes) -> bytes:
    """An object array whose state lists the values ``items`` pushes."""
    head = call(glob(MULTIARRAY, "_reconstruct"), glob("numpy", "ndarray"), plain((0,)), raw(b"b"))
    return head + tup(num(1), plain(shape), dtype("O8", OBJECT_STATE), b"\x89", b"](" + items + b"e") + b"b"


def in_dict(payload: bytes) -> bytes:
    """A protocol-4 pickle of ``{"v_template": <payload>}``."""
    return b"\x80\x04}(" + text("v_template") + payload + b"u."


def memmap_args(canary: str) -> bytes:
    return text(canary) + text("uint8") + text("w+") + num(0) + plain((5,))


def wrapper(state: dict, after: bytes = b"") -> bytes:
    """A joblib ``NumpyArrayWrapper`` built with ``state``, then ``after`` (its data bytes)."""
    head = glob("joblib.numpy_pickle", "NumpyArrayWrapper") + b")\x81"
    body = b"}(" + b"".join(text(k) + v for k, v in state.items()) + b"u"
    return head + body + b"b" + after


def wrapper_state(spec: str, shape: tuple[int, ...], dtype_state=F8_STATE) -> dict[str, bytes]:
    return {"subclass": glob("numpy", "ndarray"), "shape": plain(shape), "order": text("C"),
            "dtype": dtype(spec, dtype_state), "allow_mmap": b"\x88"}


# ---------------------------------------------------------------------------------------------
# The corpus: name -> where it applies, what the error must name, the payload given the canary path.

BOTH, JOBLIB, BODY = ("dataset", "body"), ("dataset",), ("body",)
MEMMAP, NDARRAY, DTYPE = glob("numpy", "memmap"), glob("numpy", "ndarray"), glob("numpy", "dtype")
RECONSTRUCT, SCALAR = glob(MULTIARRAY, "_reconstruct"), glob(MULTIARRAY, "scalar")
FROMBUFFER, SLICE = glob("numpy.core.numeric", "_frombuffer"), glob("builtins", "slice")
HUGE = 2 ** 40


@dataclass(frozen=True)
class Attack:
    where: tuple[str, ...]
    fragment: str  # what the one-line error must name
    payload: Callable[[str], bytes]  # opcodes pushing the hostile value, given the canary path

    def pickle(self, canary: str) -> bytes:
        return in_dict(self.payload(canary))


def _write_through_memmap(c: str) -> bytes:
    data = plain(list(b"owned"))
    return call(MEMMAP, memmap_args(c)) + b"(" + call(SLICE, num(0), num(5), b"N") + data + b"u"


ATTACKS = {
    "memmap w+ then SETITEMS": Attack(BOTH, "numpy.memmap", _write_through_memmap),
    "memmap through NEWOBJ": Attack(BOTH, "numpy.memmap", lambda c: MEMMAP + tup(memmap_args(c)) + b"\x81"),
    "memmap through NEWOBJ_EX": Attack(
        BOTH, "numpy.memmap", lambda c: MEMMAP + b")" + plain({"filename": c, "mode": "w+", "shape": (5,)}) + b"\x92"),
    "memmap through INST": Attack(BOTH, "numpy.memmap", lambda c: b"(" + memmap_args(c) + b"inumpy\nmemmap\n"),
    "memmap through OBJ": Attack(BOTH, "numpy.memmap", lambda c: b"(" + MEMMAP + memmap_args(c) + b"o"),
    "memmap through STACK_GLOBAL": Attack(
        BOTH, "numpy.memmap", lambda c: text("numpy") + text("memmap") + b"\x93" + tup(memmap_args(c)) + b"R"),
    "_reconstruct of a memmap": Attack(BOTH, "numpy.memmap", lambda c: call(RECONSTRUCT, MEMMAP, plain((0,)), raw(b"b"))),
    "os.system": Attack(BOTH, "os.system", lambda c: call(glob("os", "system"), text(f"touch {c}"))),
    "posix.system": Attack(BOTH, "posix.system", lambda c: call(glob("posix", "system"), text(f"touch {c}"))),
    "builtins.open": Attack(BOTH, "builtins.open", lambda c: call(glob("builtins", "open"), text(c), text("w"))),
    "builtins.eval": Attack(BOTH, "builtins.eval", lambda c: call(glob("builtins", "eval"), text(f"open({c!r}, 'w')"))),
    "copyreg.__newobj__ of a memmap": Attack(
        BOTH, "copyreg.__newobj__", lambda c: call(glob("copyreg", "__newobj__"), MEMMAP, memmap_args(c))),
    "builtins.getattr": Attack(BOTH, "builtins.getattr", lambda c: call(glob("builtins", "getattr"), NDARRAY, text("tofile"))),
    "operator.attrgetter": Attack(BOTH, "operator.attrgetter", lambda c: call(glob("operator", "attrgetter"), text("tofile"))),
    "functools.partial": Attack(BOTH, "functools.partial", lambda c: call(glob("functools", "partial"), NDARRAY)),
    "numpy.load of a nested pickle": Attack(
        BOTH, "numpy.load", lambda c: call(glob("numpy", "load"), text(c + ".npy"), b"N", b"\x88")),
    "numpy.frombuffer": Attack(
        BOTH, "numpy.frombuffer", lambda c: call(glob("numpy", "frombuffer"), raw(bytes(8)), text("f8"), num(HUGE))),
    "copyreg._reconstructor on ndarray": Attack(
        BOTH, "copyreg._reconstructor",
        lambda c: call(glob("copyreg", "_reconstructor"), NDARRAY, glob("builtins", "object"), b"N")),
    "_codecs.encode with rot13": Attack(BOTH, "_codecs.encode", lambda c: call(glob("_codecs", "encode"), text("a"), text("rot13"))),
    "SETITEMS on a reconstructed array": Attack(
        BOTH, "SETITEMS", lambda c: array("f8", (2,), bytes(16)) + b"(" + num(0) + num(7) + b"u"),
    "SETITEM on a dtype": Attack(BOTH, "SETITEM", lambda c: dtype("f8") + num(0) + num(7) + b"s"),
    "APPENDS on a dtype": Attack(BOTH, "APPENDS", lambda c: dtype("f8") + b"(" + num(1) + b"e"),
    "BUILD on an array twice": Attack(
        BOTH, "BUILD",
        lambda c: array("f8", (1,), bytes(8)) + tup(num(1), plain((1,)), dtype("f8"), b"\x89", raw(b"A" * 8)) + b"b"),
    "BUILD on a bare class": Attack(BOTH, "BUILD", lambda c: NDARRAY + plain((None, {"tofile": 1})) + b"b"),
    "BUILD on the chumpy class": Attack(BODY, "BUILD", lambda c: glob("chumpy.ch", "Ch") + plain((None, {"x": 1})) + b"b"),
    "BUILD on the joblib wrapper class": Attack(
        JOBLIB, "BUILD", lambda c: glob("joblib.numpy_pickle", "NumpyArrayWrapper") + plain((None, {"order": "F"})) + b"b"),
    "dtype state claiming objects": Attack(BOTH, "dtype", lambda c: array("f8", (1,), b"A" * 8, OBJECT_STATE)),
    "dtype state with fields": Attack(
        BOTH, "dtype", lambda c: dtype("V16", (3, "|", None, ("a", "b"), {"a": (1, 0), "b": (2, 0)}, 16, 1, 0))),
    "object array holding a callable": Attack(BOTH, "numpy.dtype", lambda c: object_array((1,), DTYPE)),
    "object scalar returning a callable": Attack(BOTH, "scalar", lambda c: call(SCALAR, dtype("O8", OBJECT_STATE), RECONSTRUCT)),
    "object array claiming 2**40 items": Attack(BOTH, "claims", lambda c: object_array((HUGE,), b"")),
    "_frombuffer claiming 2**40 items": Attack(
        BOTH, "claims", lambda c: call(FROMBUFFER, raw(bytes(8)), dtype("f8"), plain((HUGE,)), text("C"))),
    "array state claiming 2**40 items": Attack(BOTH, "claims", lambda c: array("f8", (HUGE,), bytes(8))),
    "extension code": Attack(BOTH, "extension", lambda c: b"\x82\x01"),
    "persistent id": Attack(BOTH, "persistent", lambda c: text("x") + b"Q"),
    "nested joblib pickle running code": Attack(
        JOBLIB, "posix.system",
        lambda c: wrapper(wrapper_state("O8", (1,), OBJECT_STATE), pickle.dumps(_Shell(c), protocol=2))),
    "joblib header claiming 2**40 items": Attack(JOBLIB, "claims", lambda c: wrapper(wrapper_state("f8", (HUGE,)), bytes(64))),
    "joblib wrapper in a body file": Attack(
        BODY, "joblib.numpy_pickle", lambda c: wrapper(wrapper_state("f8", (1,)), bytes(8))),
}


class _Shell:
    """Pickles as ``os.system("touch <path>")``: the classic payload."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.path}",))


DATASET_CASES = [name for name, attack in ATTACKS.items() if "dataset" in attack.where]
BODY_CASES = [name for name, attack in ATTACKS.items() if "body" in attack.where]


def _classes_state() -> dict:
    """Every class attribute of the two unpickler modules, to prove no file mutated them."""
    return {(m.__name__, name): dict(vars(obj)) for m in (joblib_pickle, unpickle)
            for name, obj in vars(m).items() if isinstance(obj, type) and obj.__module__ == m.__name__}


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def _assert_refused(load, path: Path, canary: Path, fragment: str, what: str) -> None:
    before_files, before_classes = _files(path.parent), _classes_state()
    with pytest.raises(UserError) as err:
        load(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(str(path)), message
    assert what in message and fragment in message, message
    assert not canary.exists() and not Path(str(canary) + ".npy").exists()
    assert _files(path.parent) == before_files
    assert _classes_state() == before_classes


@pytest.mark.parametrize("name", DATASET_CASES)
def test_dataset_files_refuse_the_attack(tmp_path, name):
    attack = ATTACKS[name]
    canary = tmp_path / "evil.pth"
    data = attack.pickle(str(canary))
    for suffix, load in ((".p", joblib_pickle.load), (".pkl", release_files.load_pickle)):
        path = tmp_path / f"hostile{suffix}"
        path.write_bytes(data)
        _assert_refused(load, path, canary, attack.fragment, "dataset file")


@pytest.mark.parametrize("name", BODY_CASES)
def test_body_model_files_refuse_the_attack(tmp_path, name):
    attack = ATTACKS[name]
    canary = tmp_path / "evil.pth"
    path = tmp_path / "SMPL_NEUTRAL.pkl"
    path.write_bytes(attack.pickle(str(canary)))
    _assert_refused(unpickle.load_pickle, path, canary, attack.fragment, "body-model file")


def _cli(capsys, argv) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exit_info:
        main([str(a) for a in argv])
    return exit_info.value.code, capsys.readouterr().err


def _assert_cli_refused(code: int, err: str, path: Path, canary: Path) -> None:
    assert code == 2 and err.startswith(f"hoilgen: error: {path}: ") and err.count("\n") == 1, err
    assert "Traceback" not in err and not canary.exists()


@pytest.mark.parametrize("name", DATASET_CASES)
def test_render_of_a_hostile_omomo_release_exits_2(tmp_path, capsys, name):
    canary = tmp_path / "evil.pth"
    path = tmp_path / "omomo" / "data" / "train_diffusion_manip_seq_joints24.p"
    path.parent.mkdir(parents=True)
    path.write_bytes(ATTACKS[name].pickle(str(canary)))
    out = tmp_path / "out"
    code, err = _cli(capsys, ["render", "--dataset", "omomo", "--root", tmp_path / "omomo", "--frames", "2", "--out", out])
    _assert_cli_refused(code, err, path, canary)
    assert not list(out.glob("shard-*")) if out.exists() else True


@pytest.mark.parametrize("name", BODY_CASES)
def test_body_info_of_a_hostile_model_exits_2(tmp_path, capsys, name):
    canary = tmp_path / "evil.pth"
    path = tmp_path / "SMPL_NEUTRAL.pkl"
    path.write_bytes(ATTACKS[name].pickle(str(canary)))
    _assert_cli_refused(*_cli(capsys, ["body", "info", "--model", path]), path, canary)


# ---------------------------------------------------------------------------------------------
# Decompression bombs: inflated incrementally, refused past the cap before it is all in memory.

COMPRESSORS = {
    "zlib": lambda: zlib.compressobj(9),
    "gzip": lambda: zlib.compressobj(9, zlib.DEFLATED, 31),
    "bz2": lambda: bz2.BZ2Compressor(9),
    "xz": lambda: lzma.LZMACompressor(),
    "lzma": lambda: lzma.LZMACompressor(lzma.FORMAT_ALONE),
}


def _bomb(kind: str, inflated: int) -> bytes:
    """A compressed pickle of one bytes object ``inflated`` long, compressed chunk by chunk."""
    compressor = COMPRESSORS[kind]()
    head = b"\x80\x04\x8e" + struct.pack("<Q", inflated)  # BINBYTES8
    parts = [compressor.compress(head)]
    chunk = bytes(1 << 20)
    for _ in range(inflated >> 20):
        parts.append(compressor.compress(chunk))
    parts.append(compressor.compress(b"."))
    parts.append(compressor.flush())
    return b"".join(parts)


def test_the_documented_cap_is_what_the_module_uses():
    assert joblib_pickle.MAX_INFLATED_BYTES == 2 << 30
    assert f"{joblib_pickle.MAX_INFLATED_BYTES >> 30} GiB" in joblib_pickle.__doc__


@pytest.mark.parametrize("kind", list(COMPRESSORS))
def test_decompression_bombs_stop_at_the_cap(tmp_path, capsys, monkeypatch, kind):
    monkeypatch.setattr(joblib_pickle, "MAX_INFLATED_BYTES", 4 << 20, raising=False)
    path = tmp_path / "omomo" / "train_diffusion_manip_seq_joints24.p"
    path.parent.mkdir()
    path.write_bytes(_bomb(kind, 16 << 20))
    assert path.stat().st_size < 1 << 20
    for load in (joblib_pickle.load, release_files.load_pickle):
        with pytest.raises(UserError, match="inflates to more than 4 MiB") as err:
            load(path)
        assert str(err.value).startswith(f"{path}: ") and "\n" not in str(err.value)
    code, err = _cli(capsys, ["render", "--dataset", "omomo", "--root", path.parent, "--out", tmp_path / "out"])
    _assert_cli_refused(code, err, path, tmp_path / "evil.pth")
    path.write_bytes(_bomb(kind, 3 << 20))
    assert len(joblib_pickle.load(path)) == 3 << 20  # below the cap: read whole


# ---------------------------------------------------------------------------------------------
# Legitimate files keep loading: real joblib dumps, compressed and not, and plain pickles.

CONTENT = {"seq": {"trans": np.arange(30, dtype=np.float32).reshape(10, 3), "rot": np.eye(3)[None].repeat(4, 0),
                   "big": np.arange(6, dtype=">i4"), "fortran": np.asfortranarray(np.arange(12.0).reshape(3, 4)),
                   "names": np.array(["a", "bc"], dtype=object), "unicode": np.array(["x", "yz"]),
                   "flag": np.bool_(True), "scale": np.float64(1.5), "n": 3, "pair": (1.0, 2j), "tags": {"a", "b"},
                   "empty": np.zeros((0, 3)), "blob": b"", "buffer": bytearray(b"ab"), "dtype": np.dtype(">f4"),
                   "ordered": OrderedDict(b=1, a=2), "regressor": sp.csc_matrix(np.eye(3)[:2])}}


def _same(loaded, want) -> None:
    if isinstance(want, dict):
        assert type(loaded) is type(want) and list(loaded) == list(want)
        for key in want:
            _same(loaded[key], want[key])
    elif sp.issparse(want):
        assert sp.issparse(loaded) and loaded.format == want.format and (loaded != want).nnz == 0
    elif isinstance(want, np.ndarray):
        assert isinstance(loaded, np.ndarray) and loaded.shape == want.shape and loaded.dtype.kind == want.dtype.kind
        assert loaded.tolist() == want.tolist()
    else:
        assert loaded == want and type(loaded) is type(want)


@pytest.mark.parametrize("compress", [0, 3, ("zlib", 3), ("gzip", 3), ("bz2", 3), ("xz", 3), ("lzma", 3), ("lz4", 3)])
def test_real_joblib_dumps_load(tmp_path, compress):
    joblib = pytest.importorskip("joblib")
    if compress == ("lz4", 3):
        pytest.importorskip("lz4")
    path = tmp_path / "seq.pkl"
    joblib.dump(CONTENT, path, compress=compress)
    _same(joblib_pickle.load(path), CONTENT)
    _same(release_files.load_pickle(path), CONTENT)


def test_lz4_without_the_module_is_one_line(tmp_path):
    path = tmp_path / "seq.p"
    path.write_bytes(b"\x04\x22\x4d\x18" + b"\0" * 16)
    try:
        import lz4  # noqa: F401
    except ImportError:
        with pytest.raises(UserError, match="lz4"):
            joblib_pickle.load(path)
    else:
        with pytest.raises(UserError, match="cannot decompress"):
            joblib_pickle.load(path)


@pytest.mark.parametrize("protocol", [0, 2, 4, 5])
def test_plain_and_handwritten_joblib_pickles_load(tmp_path, protocol):
    plain_content = {k: v for k, v in CONTENT["seq"].items()}
    (tmp_path / "plain.pkl").write_bytes(pickle.dumps(plain_content, protocol=protocol))
    _same(release_files.load_pickle(tmp_path / "plain.pkl"), plain_content)
    _same(unpickle.load_pickle(tmp_path / "plain.pkl"), plain_content)
    numeric = {k: v for k, v in plain_content.items() if not (isinstance(v, np.ndarray) and v.dtype.hasobject)}
    path = dump_joblib({"seq": numeric}, tmp_path / "ours.p", protocol=max(protocol, 2))
    _same(joblib_pickle.load(path), {"seq": numeric})


def test_a_dumped_memmap_loads_as_a_plain_array_and_touches_nothing(tmp_path):
    joblib = pytest.importorskip("joblib")
    mapped = np.memmap(tmp_path / "source.dat", dtype=np.float32, mode="w+", shape=(4,))
    mapped[:] = [1, 2, 3, 4]
    joblib.dump({"m": mapped}, tmp_path / "m.pkl")
    del mapped
    (tmp_path / "source.dat").unlink()
    before = _files(tmp_path)
    loaded = release_files.load_pickle(tmp_path / "m.pkl")["m"]
    assert type(loaded) is np.ndarray and loaded.tolist() == [1, 2, 3, 4] and _files(tmp_path) == before


# ---------------------------------------------------------------------------------------------
# Array files of a release: headers claiming more than the file holds, compressed members past the cap.


def _npy(shape: tuple[int, ...], data: bytes, descr: str = "<f8") -> bytes:
    header = repr({"descr": descr, "fortran_order": False, "shape": shape}).encode()
    header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + data


def test_npy_and_npz_headers_claiming_more_than_they_hold_are_refused(tmp_path):
    (tmp_path / "x.npy").write_bytes(_npy((HUGE,), bytes(64)))
    with pytest.raises(UserError, match="header claims 8796093022208 bytes of data where 64 remain"):
        release_files.load_npy(tmp_path / "x.npy")
    for compression in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        with zipfile.ZipFile(tmp_path / "x.npz", "w", compression) as archive:
            archive.writestr("poses.npy", _npy((HUGE, 3), bytes(64)))
        with pytest.raises(UserError, match="claims 26388279066624 bytes") as err:
            release_files.load_npz(tmp_path / "x.npz")
        assert str(tmp_path / "x.npz") in str(err.value) and "\n" not in str(err.value)


def test_compressed_npz_members_past_the_cap_are_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(joblib_pickle, "MAX_INFLATED_BYTES", 1 << 20)
    path = tmp_path / "smpl_fit_all.npz"
    np.savez_compressed(path, poses=np.zeros((1 << 18) + 1), betas=np.ones(10))
    assert release_files.load_npz(path, ["betas"])["betas"].tolist() == [1.0] * 10
    with pytest.raises(UserError, match="refusing to load this dataset file: poses inflates to more than 1 MiB"):
        release_files.load_npz(path)


def test_npz_object_members_go_through_the_strict_unpickler(tmp_path):
    canary = tmp_path / "evil.pth"
    path = tmp_path / "info.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("meta.npy", _npy((), ATTACKS["memmap through NEWOBJ"].pickle(str(canary)), descr="|O"))
    with pytest.raises(UserError, match="refusing to load this dataset file: .*numpy.memmap") as err:
        release_files.load_npz(path)
    assert str(err.value).startswith(f"{path}:meta: ") and not canary.exists()
