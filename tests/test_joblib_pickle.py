"""hoilgen.sources.joblib_pickle: joblib files read safely without joblib, eagerly or lazily."""

import gzip
import pickle
import zlib

import numpy as np
import pytest

from hoilgen.errors import UserError
from hoilgen.sources import joblib_pickle
from tests.helpers.datasets import dump_joblib

CONTENT = {
    0: {"seq_name": "sub1_box_000", "trans": np.arange(30, dtype=np.float32).reshape(10, 3),
        "fortran": np.asfortranarray(np.arange(12.0).reshape(3, 4)), "big_endian": np.arange(5, dtype=">f8"),
        "scalar": np.float64(2.5), "empty": np.zeros((0, 3)), "gender": "male"},
}


def _check(loaded):
    for key, want in CONTENT[0].items():
        got = loaded[0][key]
        assert got == want if isinstance(want, str) else np.array_equal(np.asarray(got), np.asarray(want)), key
    assert loaded[0]["big_endian"].dtype.isnative


@pytest.mark.parametrize("protocol", [2, 4, 5])
def test_reads_joblib_format_eager_and_lazy(tmp_path, protocol):
    path = dump_joblib(CONTENT, tmp_path / "x.p", protocol=protocol)
    _check(joblib_pickle.load(path))
    lazy = joblib_pickle.load(path, lazy=True)
    ref = lazy[0]["trans"]
    assert isinstance(ref, joblib_pickle.ArrayRef) and ref.shape == (10, 3) and ref.offset % 16 == 0
    _check(joblib_pickle.materialise(lazy))


def test_compressed_files_and_plain_pickles(tmp_path):
    raw = dump_joblib(CONTENT, tmp_path / "raw.p").read_bytes()
    (tmp_path / "z.p").write_bytes(zlib.compress(raw))
    (tmp_path / "g.p").write_bytes(gzip.compress(raw))
    for name in ("z.p", "g.p"):
        loaded = joblib_pickle.load(tmp_path / name, lazy=True)  # lazy is impossible: read at once
        assert isinstance(loaded[0]["trans"], np.ndarray)
        _check(loaded)
    (tmp_path / "plain.p").write_bytes(pickle.dumps(CONTENT, protocol=4))
    _check(joblib_pickle.load(tmp_path / "plain.p"))


def test_the_real_joblib_writes_what_we_read(tmp_path):
    joblib = pytest.importorskip("joblib")
    for compress in (0, 3):
        joblib.dump(CONTENT, tmp_path / "j.p", compress=compress)
        _check(joblib_pickle.materialise(joblib_pickle.load(tmp_path / "j.p", lazy=True)))


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("echo owned",))


def test_refuses_code_truncation_and_garbage(tmp_path):
    (tmp_path / "evil.p").write_bytes(pickle.dumps({"x": _Evil()}))
    with pytest.raises(UserError, match="asks for (posix|nt).system"):
        joblib_pickle.load(tmp_path / "evil.p")
    data = dump_joblib(CONTENT, tmp_path / "ok.p").read_bytes()
    (tmp_path / "cut.p").write_bytes(data[: len(data) // 2])
    with pytest.raises(UserError, match="truncated|not a readable"):
        joblib_pickle.load(tmp_path / "cut.p")
    (tmp_path / "noise.p").write_bytes(b"\x00\x01garbage")
    with pytest.raises(UserError, match="not a readable"):
        joblib_pickle.load(tmp_path / "noise.p")
    with pytest.raises(UserError, match="not found"):
        joblib_pickle.load(tmp_path / "missing.p")
