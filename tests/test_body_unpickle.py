"""hoilgen.body.unpickle: only numpy, scipy sparse and chumpy arrays come back; nothing else runs."""

import io
import os
import pickle
import struct
import sys

import numpy as np
import pytest
import scipy.sparse as sp

from hoilgen.body.unpickle import load_pickle, restricted_load
from hoilgen.errors import UserError
from tests.helpers.body_files import fake_chumpy


def _load(data: bytes):
    return restricted_load(io.BytesIO(data), "test.pkl")


class _CreatesFile:
    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


class _RunsShell:
    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


@pytest.mark.parametrize("payload", [_CreatesFile, _RunsShell])
@pytest.mark.parametrize("protocol", [0, 2, 5])
def test_malicious_pickle_is_refused_before_it_runs(tmp_path, payload, protocol):
    target = tmp_path / "pwned"
    data = pickle.dumps({"v_template": np.zeros((3, 3)), "evil": payload(target)}, protocol=protocol)
    path = tmp_path / "model.pkl"
    path.write_bytes(data)
    with pytest.raises(UserError, match="refusing to load") as err:
        load_pickle(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    assert not target.exists()


def test_numpy_functions_other_than_the_reconstructors_are_refused(tmp_path):
    class CallsNumpyLoad:
        def __reduce__(self):
            return (np.load, (str(tmp_path / "x.npy"),))

    with pytest.raises(UserError, match="numpy.load"):
        _load(pickle.dumps(CallsNumpyLoad()))


@pytest.mark.parametrize("data", [
    b"ccopy_reg\n_reconstructor\n(c__builtin__\nset\nc__builtin__\nobject\nNtR.",  # not a model class
    b"c_codecs\nencode\n(Vabc\nVrot13\ntR.",  # an encoder other than latin-1 / utf-8
])
def test_allowed_helpers_refuse_other_uses(data):
    with pytest.raises(UserError):
        _load(data)


def test_persistent_ids_are_refused():
    class WithPid(pickle.Pickler):
        def persistent_id(self, obj):
            return "x" if isinstance(obj, str) and obj == "ref" else None

    buf = io.BytesIO()
    WithPid(buf, protocol=2).dump({"a": "ref"})
    with pytest.raises(UserError, match="persistent"):
        _load(buf.getvalue())


@pytest.mark.parametrize("protocol", [0, 1, 2, 3, 4, 5])
def test_arrays_sparse_matrices_sets_and_scalars_round_trip(protocol):
    rng = np.random.default_rng(0)
    dense = rng.normal(size=(4, 6)) * (rng.uniform(size=(4, 6)) > 0.5)
    obj = {
        "a": rng.normal(size=(3, 2)).astype(np.float32),
        "i": np.arange(5, dtype=np.uint32),
        "csc": sp.csc_matrix(dense), "csr": sp.csr_matrix(dense), "coo": sp.coo_matrix(dense),
        "s": {1, 2}, "scalar": np.float64(2.5), "text": "lbs", "nested": [np.ones(2), (np.zeros(1),)],
        "objects": np.array([sp.csc_matrix(dense), None], dtype=object),
    }
    out = _load(pickle.dumps(obj, protocol=protocol))
    np.testing.assert_array_equal(out["a"], obj["a"])
    assert out["a"].dtype == np.float32 and out["i"].dtype == np.uint32
    for key in ("csc", "csr", "coo"):
        assert sp.issparse(out[key]) and out[key].format == key
        np.testing.assert_array_equal(out[key].toarray(), dense)
    assert out["s"] == {1, 2} and out["scalar"] == 2.5 and out["text"] == "lbs"
    np.testing.assert_array_equal(out["nested"][1][0], np.zeros(1))
    np.testing.assert_array_equal(out["objects"][0].toarray(), dense)
    assert out["objects"][1] is None


def _py2_array_pickle(values: np.ndarray) -> bytes:
    """A Python 2 cPickle (protocol 2) of a float64 array: numpy.core names, str (not bytes) data."""
    raw = values.astype("<f8").tobytes()

    def short(s: bytes) -> bytes:
        return b"U" + bytes([len(s)]) + s

    return b"".join([
        b"\x80\x02", b"cnumpy.core.multiarray\n_reconstruct\n", b"cnumpy\nndarray\n",
        b"K\x00\x85", short(b"b"), b"\x87R",
        b"(K\x01", b"K" + bytes([len(values)]) + b"\x85",
        b"cnumpy\ndtype\n", short(b"f8"), b"K\x00K\x01\x87R",
        b"(K\x03", short(b"<"), b"NNNJ" + struct.pack("<i", -1) + b"J" + struct.pack("<i", -1) + b"K\x00tb",
        b"\x89", short(raw), b"tb.",
    ])


def test_python2_pickles_with_latin1_array_data_load():
    values = np.array([1.5, -2.0, 3.25])
    out = _load(_py2_array_pickle(values))
    np.testing.assert_array_equal(out, values)


def test_chumpy_arrays_become_numpy_without_importing_chumpy():
    with fake_chumpy() as ch:
        data = pickle.dumps({"v": ch.Ch(np.arange(6.0).reshape(2, 3)), "same": None}, protocol=2)
    assert "chumpy" not in sys.modules
    out = _load(data)
    assert type(out["v"]) is np.ndarray
    np.testing.assert_array_equal(out["v"], np.arange(6.0).reshape(2, 3))
    assert "chumpy" not in sys.modules and "chumpy.ch" not in sys.modules


def test_shared_chumpy_references_stay_shared():
    with fake_chumpy() as ch:
        arr = ch.Ch(np.ones(3))
        data = pickle.dumps([arr, arr], protocol=2)
    out = _load(data)
    assert out[0] is out[1]


def test_chumpy_expressions_are_refused_with_advice():
    with fake_chumpy() as ch:
        data = pickle.dumps({"shapedirs": ch.add(ch.Ch(np.ones(3)), ch.Ch(np.ones(3)))}, protocol=2)
    with pytest.raises(UserError, match="chumpy expression"):
        _load(data)


@pytest.mark.parametrize("data", [b"", b"\x80\x02}q\x00(X\x01", b"not a pickle at all", b"\x80\x05\x95"])
def test_truncated_or_garbage_streams_are_one_line_errors(data):
    with pytest.raises(UserError, match="truncated or corrupt") as err:
        _load(data)
    assert "\n" not in str(err.value)


def test_missing_file_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="cannot read"):
        load_pickle(tmp_path / "nope.pkl")
