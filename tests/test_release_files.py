"""hoilgen.sources.release_files: safe reads of release pickles and arrays, shapes from headers."""

import pickle

import numpy as np
import pytest

from hoilgen.errors import UserError
from hoilgen.sources import release_files as rf
from tests.helpers.datasets import dump_joblib


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("echo owned",))


def test_npz_shapes_from_headers_and_object_arrays_restricted(tmp_path):
    path = tmp_path / "a.npz"
    np.savez(path, poses=np.zeros((7, 156)), gender=np.array("female"), names=np.array(["t0001.000", "t0002.000"]),
             meta=np.array({"fps": 30}, dtype=object))
    assert rf.npz_shapes(path) == {"poses": (7, 156), "gender": (), "names": (2,), "meta": ()}
    data = rf.load_npz(path)
    assert rf.as_text(data["gender"]) == "female" and data["meta"].item() == {"fps": 30}
    assert set(rf.load_npz(path, ["poses", "nope"])) == {"poses"}
    evil = tmp_path / "evil.npz"
    np.savez(evil, x=np.array([_Evil()], dtype=object))
    with pytest.raises(UserError, match="refusing"):
        rf.load_npz(evil)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(UserError, match="not an npz"):
        rf.load_npz(tmp_path / "bad.npz")


def test_npy_object_arrays_and_memory_maps(tmp_path):
    np.save(tmp_path / "info.npy", {"object_ids": np.array([3, 5])}, allow_pickle=True)
    assert rf.load_npy(tmp_path / "info.npy").item()["object_ids"].tolist() == [3, 5]
    np.save(tmp_path / "x.npy", np.arange(12.0).reshape(4, 3))
    mapped = rf.open_npy(tmp_path / "x.npy")
    assert isinstance(mapped, np.memmap) and mapped[[2]].tolist() == [[6.0, 7.0, 8.0]]
    np.save(tmp_path / "evil.npy", np.array([_Evil()], dtype=object), allow_pickle=True)
    with pytest.raises(UserError, match="refusing"):
        rf.open_npy(tmp_path / "evil.npy")


def test_load_pickle_plain_joblib_and_refused(tmp_path):
    (tmp_path / "fit.pkl").write_bytes(pickle.dumps({"pose": np.zeros(156), "trans": [0.0, 1.0, 2.0]}, protocol=2))
    assert rf.load_pickle(tmp_path / "fit.pkl")["pose"].shape == (156,)
    dump_joblib({"betas": np.ones((1, 16))}, tmp_path / "meta.pkl")
    assert rf.load_pickle(tmp_path / "meta.pkl")["betas"].shape == (1, 16)
    (tmp_path / "evil.pkl").write_bytes(pickle.dumps(_Evil()))
    with pytest.raises(UserError, match="refusing"):
        rf.load_pickle(tmp_path / "evil.pkl")
    with pytest.raises(UserError, match="not found"):
        rf.load_pickle(tmp_path / "missing.pkl")
