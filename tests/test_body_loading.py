"""hoilgen.body.loading: finding model files, reading pkl/npz safely, one-line errors for bad files."""

import pickle
import sys

import numpy as np
import pytest
import scipy.sparse as sp

from hoilgen.body import load_body_model
from hoilgen.body import loading
from hoilgen.errors import UserError
from tests.helpers.body_files import random_model, write_model_dir, write_model_file, write_npz, write_pkl


def _one_line_error(fn, *args, match=None, **kwargs):
    with pytest.raises(UserError, match=match) as err:
        fn(*args, **kwargs)
    assert "\n" not in str(err.value)
    return str(err.value)


# -- finding files ------------------------------------------------------------------------------

def test_folder_layout_as_smplx_expects(tmp_path):
    rng = np.random.default_rng(0)
    smplh = write_model_dir(tmp_path, "smplh", "male", rng)
    smplx = write_model_dir(tmp_path, "smplx", "female", rng)
    assert smplh == tmp_path / "smplh" / "SMPLH_MALE.pkl" and smplx == tmp_path / "smplx" / "SMPLX_FEMALE.npz"
    assert load_body_model(tmp_path, "male", "smplh").path == smplh
    assert load_body_model(tmp_path, "female").family == "smplx"  # the only female model
    write_model_dir(tmp_path, "smpl", "male", rng)
    _one_line_error(load_body_model, tmp_path, "male", match="several families")
    assert load_body_model(tmp_path, "male", "smpl").family == "smpl"


def test_file_directly_in_the_folder_and_amass_layout(tmp_path):
    rng = np.random.default_rng(1)
    direct = write_model_file(tmp_path / "SMPL_NEUTRAL.pkl", "smpl", rng)
    assert load_body_model(tmp_path, "neutral", "smpl").path == direct
    amass = write_model_file(tmp_path / "smplh" / "female" / "model.npz", "smplh", rng)
    assert load_body_model(tmp_path, "female", "smplh").path == amass


def test_missing_model_files_name_what_was_looked_for(tmp_path):
    write_model_dir(tmp_path, "smplh", "male", np.random.default_rng(2))
    msg = _one_line_error(load_body_model, tmp_path, "female", "smplh", match="no female smplh model")
    assert "SMPLH_FEMALE.pkl" in msg
    _one_line_error(load_body_model, tmp_path / "nope", match="not found")
    _one_line_error(load_body_model, tmp_path, "other", match="unknown gender")
    _one_line_error(load_body_model, tmp_path, "male", "star", match="unknown body family")


def test_family_is_inferred_from_the_arrays_and_checked(tmp_path):
    rng = np.random.default_rng(3)
    for family in ("smpl", "smplh", "smplx"):
        path = write_model_file(tmp_path / f"model_{family}.npz", family, rng)
        assert load_body_model(path).family == family
    _one_line_error(load_body_model, tmp_path / "model_smpl.npz", family="smplx", match="is an smpl model")


def test_wrong_suffix_and_non_dict_pickles(tmp_path):
    (tmp_path / "model.obj").write_text("v 0 0 0\n")
    _one_line_error(load_body_model, tmp_path / "model.obj", match=".pkl or .npz")
    (tmp_path / "list.pkl").write_bytes(pickle.dumps([1, 2, 3]))
    _one_line_error(load_body_model, tmp_path / "list.pkl", match="not a body-model file")
    (tmp_path / "garbage.npz").write_bytes(b"PK\x03\x04 this is not really a zip")
    _one_line_error(load_body_model, tmp_path / "garbage.npz", match="not a readable .npz")
    np.save(tmp_path / "plain.npy", np.zeros(3))
    (tmp_path / "plain.npz").write_bytes((tmp_path / "plain.npy").read_bytes())
    _one_line_error(load_body_model, tmp_path / "plain.npz", match="not an .npz archive")


@pytest.mark.parametrize("suffix", [".pkl", ".npz"])
def test_truncated_files(tmp_path, suffix):
    path = write_model_file(tmp_path / f"SMPLH_MALE{suffix}", "smplh", np.random.default_rng(4))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    _one_line_error(load_body_model, path, match="truncated or corrupt")


# -- formats ------------------------------------------------------------------------------------

def test_chumpy_pickles_load_like_plain_ones_without_chumpy(tmp_path):
    arrays = random_model("smpl", np.random.default_rng(5))
    plain = load_body_model(write_pkl(tmp_path / "plain.pkl", arrays))
    chumpy = load_body_model(write_pkl(tmp_path / "chumpy.pkl", arrays, chumpy=True))
    assert "chumpy" not in sys.modules
    pose = np.random.default_rng(6).normal(0, 0.5, (2, 72))
    np.testing.assert_array_equal(chumpy.forward(pose).vertices, plain.forward(pose).vertices)


def test_npz_object_arrays_go_through_the_restricted_unpickler(tmp_path):
    arrays = random_model("smpl", np.random.default_rng(7))
    holder = np.empty((), dtype=object)
    holder[()] = sp.csc_matrix(arrays["J_regressor"])
    path = tmp_path / "sparse_regressor.npz"
    np.savez(path, **{**{k: v for k, v in arrays.items() if k != "J_regressor"}, "J_regressor": holder})
    model = load_body_model(path)
    np.testing.assert_allclose(model.rest_joints()[0], arrays["J_regressor"] @ arrays["v_template"], atol=1e-12)

    class Evil:
        def __reduce__(self):
            return (open, (str(tmp_path / "pwned"), "w"))

    evil = np.empty((), dtype=object)
    evil[()] = Evil()
    np.savez(tmp_path / "evil.npz", **{**arrays, "weights": evil})
    _one_line_error(load_body_model, tmp_path / "evil.npz", match="refusing to load")
    assert not (tmp_path / "pwned").exists()


def test_smplx_npz_object_entries_are_readable(tmp_path):
    path = write_model_file(tmp_path / "SMPLX_NEUTRAL.npz", "smplx", np.random.default_rng(8))
    raw = loading.read_npz(path, ("joint2num", "v_template", "absent"))
    assert raw["joint2num"].item()["joint3"] == 3 and "absent" not in raw


def test_shape_and_expression_split_like_smplx(tmp_path):
    rng = np.random.default_rng(9)
    small = load_body_model(write_model_file(tmp_path / "a.npz", "smplx", rng))
    assert (small.num_betas, small.num_expression) == (10, 10)
    big = load_body_model(write_model_file(tmp_path / "b.npz", "smplx", rng, num_betas=300, num_expression=100))
    assert (big.num_betas, big.num_expression) == (300, 100)
    smplh16 = load_body_model(write_model_file(tmp_path / "c.npz", "smplh", rng, num_betas=16))
    assert (smplh16.num_betas, smplh16.num_expression) == (16, 0)


def test_zero_pose_correctives_are_detected(tmp_path):
    rng = np.random.default_rng(10)
    assert not load_body_model(write_model_file(tmp_path / "z.npz", "smpl", rng, posedirs=False)).has_pose_correctives
    assert load_body_model(write_model_file(tmp_path / "p.npz", "smpl", rng)).has_pose_correctives


def test_integral_float_faces_are_accepted(tmp_path):
    arrays = random_model("smpl", np.random.default_rng(16))
    model = load_body_model(write_npz(tmp_path / "m.npz", {**arrays, "f": arrays["f"].astype(np.float32)}))
    np.testing.assert_array_equal(model.faces, arrays["f"])


def test_root_parent_may_be_minus_one(tmp_path):
    arrays = random_model("smpl", np.random.default_rng(11))
    arrays["kintree_table"] = arrays["kintree_table"].copy()
    arrays["kintree_table"][0, 0] = -1
    assert load_body_model(write_npz(tmp_path / "m.npz", arrays)).parents[0] == -1


def _broken(arrays, key, change):
    arrays = dict(arrays)
    arrays[key] = change(np.asarray(arrays[key]))
    return arrays


BROKEN = [
    ("v_template", lambda a: a[:, :2], "v_template has shape"),
    ("v_template", lambda a: np.where(np.arange(a.size).reshape(a.shape) == 4, np.nan, a), "NaN"),
    ("weights", lambda a: a[1:], "weights has shape"),
    ("J_regressor", lambda a: np.pad(a, ((0, 0), (0, 1))), "J_regressor has shape"),
    ("kintree_table", lambda a: a[:, :23], "23 joints"),
    ("kintree_table", lambda a: np.where(np.arange(a.size).reshape(a.shape) == 5, 4294967295, a), "one root"),
    ("kintree_table", lambda a: np.where(np.arange(a.size).reshape(a.shape) == 1, 4, a), "not a tree"),
    ("f", lambda a: a.astype(np.int64) + 100000, "vertex indices"),
    ("f", lambda a: a.astype(np.float64) + 0.5, "vertex indices"),
    ("shapedirs", lambda a: a[:, :2], "shapedirs has shape"),
    ("posedirs", lambda a: a[:, :, :100], "posedirs has shape"),
    ("hands_componentsl", lambda a: a[:, :44], "hands_componentsl has shape"),
    ("hands_meanr", lambda a: a[:40], "hands_meanr has shape"),
]


@pytest.mark.parametrize("key,change,message", BROKEN)
def test_wrong_shaped_files_are_one_line_errors(tmp_path, key, change, message):
    family = "smplh" if key.startswith("hands") else "smpl"
    arrays = _broken(random_model(family, np.random.default_rng(12)), key, change)
    msg = _one_line_error(load_body_model, write_npz(tmp_path / "m.npz", arrays), match=message)
    assert "m.npz" in msg


def test_missing_entries_and_non_numeric_values(tmp_path):
    arrays = random_model("smpl", np.random.default_rng(13))
    del arrays["weights"]
    _one_line_error(load_body_model, write_npz(tmp_path / "a.npz", arrays), match="no 'weights' entry")
    arrays = random_model("smpl", np.random.default_rng(13))
    arrays["shapedirs"] = {"not": "an array"}
    _one_line_error(load_body_model, write_pkl(tmp_path / "b.pkl", arrays), match="shapedirs is not a numeric array")


def test_vertex_parts_from_the_file_are_used_and_checked(tmp_path):
    arrays = random_model("smpl", np.random.default_rng(14))
    parts = np.arange(len(arrays["v_template"])) % 24
    model = load_body_model(write_npz(tmp_path / "a.npz", {**arrays, "vertex_parts": parts}))
    np.testing.assert_array_equal(model.vertex_parts, parts)
    _one_line_error(load_body_model, write_npz(tmp_path / "b.npz", {**arrays, "vertex_parts": parts + 1}), match="0-23")


# -- the open body --------------------------------------------------------------------------------

def test_missing_open_body_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(loading, "open_body_file", lambda: tmp_path / "open_body.npz")
    _one_line_error(load_body_model, "open", match="open body file .* is missing")


def test_open_body_like_file_carries_licence_and_parts(tmp_path, monkeypatch):
    arrays = random_model("smpl", np.random.default_rng(15), posedirs=False)
    parts = np.argmax(arrays["weights"], axis=1)
    path = write_npz(tmp_path / "open_body.npz", {**arrays, "vertex_parts": parts, "licence": "CC0-1.0 assets",
                                                  "attribution": "derived from anny"})
    monkeypatch.setattr(loading, "open_body_file", lambda: path)
    model = load_body_model("open", gender="female")
    assert (model.source, model.family, model.gender) == ("open", "smpl", "female")
    assert model.licence == "CC0-1.0 assets" and model.attribution == "derived from anny"
    assert model.summary()["model"] == "open" and not model.has_pose_correctives


def test_the_shipped_open_body_loads():
    if not loading.open_body_file().is_file():
        pytest.skip("the open body file has not been built yet (hoilgen/body/data/open_body.npz)")
    model = load_body_model("open")
    assert model.family == "smpl" and model.num_joints == 24 and model.num_vertices >= 6788
    assert model.licence and set(np.unique(model.vertex_parts)) == set(range(24))
    out = model.forward(np.zeros(72))
    assert np.isfinite(out.vertices).all()
