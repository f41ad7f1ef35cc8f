"""Body-model files as SMPL-family releases really store them, and broken or hostile ones.

Kinematic tables come in every integer dtype (the SMPL website's files store uint32 with the
root's parent 4294967295; converted ones int32 or int64 with -1), in ``.pkl`` and ``.npz`` form,
and must all give the same tree. Broken files (a sparse regressor whose indices point outside
the matrix or whose shape would densify to terabytes, an ``.npz`` array header claiming more
bytes than its member holds) must end in one UserError line naming the file, exit status 2
from ``hoilgen body info``, no traceback and no huge allocation.
"""

from __future__ import annotations

import pickle
import struct
import zipfile

import numpy as np
import pytest
import scipy.sparse as sp

from hoilgen.body import load_body_model
from hoilgen.cli import main
from hoilgen.errors import UserError
from tests.helpers.body_files import family_parents, random_model, write_npz, write_pkl


def _table(family: str, dtype: str) -> np.ndarray:
    """The family's kintree table in ``dtype``, the root's parent as that dtype stores "none"."""
    parents = family_parents(family)
    root = np.iinfo(dtype).max if np.dtype(dtype).kind == "u" else -1
    return np.stack([np.where(parents < 0, root, parents), np.arange(len(parents))]).astype(dtype)


@pytest.mark.parametrize("dtype", ["uint32", "int32", "int64", "uint64", "uint16", "int16"])
@pytest.mark.parametrize("suffix", [".pkl", ".npz"])
@pytest.mark.parametrize("family", ["smpl", "smplh"])
def test_kintree_tables_of_every_integer_dtype_load(tmp_path, dtype, suffix, family):
    arrays = random_model(family, np.random.default_rng(3))
    arrays["kintree_table"] = _table(family, dtype)
    path = (write_pkl if suffix == ".pkl" else write_npz)(tmp_path / f"model{suffix}", arrays)
    model = load_body_model(path)
    np.testing.assert_array_equal(model.parents, family_parents(family))


def test_int64_table_with_the_uint32_root_value_loads(tmp_path):
    arrays = random_model("smpl", np.random.default_rng(4))
    arrays["kintree_table"] = _table("smpl", "uint32").astype(np.int64)  # 4294967295 as int64
    np.testing.assert_array_equal(load_body_model(write_pkl(tmp_path / "m.pkl", arrays)).parents, family_parents("smpl"))


@pytest.mark.parametrize("table, message", [
    (lambda t: np.where(t == t[0, 0], 7, t), "exactly one root"),  # the root given a parent
    (lambda t: t.astype(np.float64) + 0.5, "integer joint indices"),  # fractional parents
])
def test_broken_kintree_tables_are_one_line(tmp_path, table, message):
    arrays = random_model("smpl", np.random.default_rng(5))
    arrays["kintree_table"] = table(_table("smpl", "uint32"))
    path = write_npz(tmp_path / "m.npz", arrays)
    with pytest.raises(UserError, match=message) as err:
        load_body_model(path)
    assert str(err.value).startswith(f"{path}: ") and "\n" not in str(err.value)


def _info(capsys, path) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exit_info:
        main(["body", "info", "--model", str(path)])
    return exit_info.value.code, capsys.readouterr().err


def _assert_exit_2(capsys, path, fragment: str) -> None:
    code, err = _info(capsys, path)
    assert code == 2 and err.startswith(f"hoilgen: error: {path}") and err.count("\n") == 1, err
    assert fragment in err and "Traceback" not in err


def _sparse_model(tmp_path, regressor) -> object:
    arrays = random_model("smpl", np.random.default_rng(6))
    data = {**arrays, "J_regressor": regressor}
    path = tmp_path / "SMPL_NEUTRAL.pkl"
    path.write_bytes(pickle.dumps(data, protocol=2))
    return path


def test_sparse_regressor_indices_outside_the_matrix_are_refused(tmp_path, capsys):
    regressor = sp.csc_matrix(random_model("smpl", np.random.default_rng(6))["J_regressor"])
    regressor.indices[-1] = 10 ** 6  # a row far past the 24 joints
    path = _sparse_model(tmp_path, regressor)
    with pytest.raises(UserError, match="sparse matrix is malformed"):
        load_body_model(path)
    _assert_exit_2(capsys, path, "sparse matrix is malformed")


def test_sparse_regressor_too_large_to_densify_is_refused(tmp_path, capsys):
    huge = sp.csc_matrix((2 ** 20, 2 ** 20))  # 8 TiB once dense
    path = _sparse_model(tmp_path, huge)
    _assert_exit_2(capsys, path, "J_regressor has shape (1048576, 1048576), expected (24, ")


def _npy_header(shape: tuple[int, ...]) -> bytes:
    header = repr({"descr": "<f8", "fortran_order": False, "shape": shape}).encode()
    header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header


@pytest.mark.parametrize("compression", [zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED])
def test_npz_header_claiming_more_than_the_member_holds_is_refused(tmp_path, capsys, compression):
    path = write_npz(tmp_path / "SMPL_NEUTRAL.npz", random_model("smpl", np.random.default_rng(7)))
    with zipfile.ZipFile(path, "a", compression) as archive:
        archive.writestr("hands_meanl.npy", _npy_header((2 ** 40, 3)) + bytes(64))
    with pytest.raises(UserError, match="claims 26388279066624 bytes") as err:
        load_body_model(path)
    assert str(err.value).startswith(f"{path}: ")
    _assert_exit_2(capsys, path, "claims 26388279066624 bytes")
