"""hoilgen.sources.chairs: CHAIRS per-image arrays, deduplicated cameras, articulated chairs."""

import numpy as np
import pytest

from hoilgen.body import load_body_model
from hoilgen.errors import UserError
from hoilgen.sources.chairs import ROOT_LAYOUT, ChairsSource, euler_xyz
from tests.helpers.datasets import euler_xyz_scipy, model_dir, write_chairs
from tests.helpers.reader_checks import assert_on_ground, assert_params

SEQS = {"0001": (9, 17), "0002": (7, 24)}


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return model_dir(tmp_path_factory.mktemp("models"), "smplx", ("male",))


@pytest.fixture(scope="module", params=["info", "pkl", "meshes"])
def tree(request, tmp_path_factory, models):
    root = tmp_path_factory.mktemp(f"chairs_{request.param}")
    return root, write_chairs(root, models, np.random.default_rng(10), SEQS, meta=request.param)


def test_euler_matches_scipy():
    angles = np.random.default_rng(0).normal(0, 2, (50, 3))
    np.testing.assert_allclose(euler_xyz(angles), euler_xyz_scipy(angles), atol=1e-12)


def test_sequences_deduplicate_cameras(tree, models):
    root, truths = tree
    source = ChairsSource(root, models)
    refs = source.sequences()
    assert [(r.sequence, r.n_frames) for r in refs] == [("0001", 9), ("0002", 7)]
    assert refs[0].fps == pytest.approx(6.0)  # frames numbered every 5 at the assumed 30 fps capture


def test_frames_and_articulated_chair(tree, models):
    root, truths = tree
    source = ChairsSource(root, models)
    model = load_body_model(models, gender="male", family="smplx")
    for ref in source.sequences():
        frames = list(source.frames(ref))
        truth = truths[ref.sequence]
        assert_params(frames, truth, "smplx", atol=1e-5)  # zero hands + the file's mean hand
        assert [f.frame_index for f in frames] == list(truth.extra["frame_numbers"])
        assert_on_ground(frames, model, truth)
        template = source.template(truth.object)
        assert source.template(truth.object) is template  # built once
        assert template.part_names[4] == "chair_seat" and set(np.unique(template.face_part)) == {1, 2, 3, 4, 5}
        posed = np.stack([template.posed_vertices(f.object) for f in frames])
        np.testing.assert_allclose(posed, truth.extra["posed_object"], atol=1e-4)


def test_rigid_chairs_from_root_arrays(tmp_path, models):
    root = tmp_path / "c"
    truths = write_chairs(root, models, np.random.default_rng(11), {"0005": (5, 3)}, articulated=False)
    source = ChairsSource(root, models)
    frames = list(source.frames(source.sequences()[0]))
    assert frames[0].object.part_poses is None
    template = source.template(frames[0].object.template)
    posed = np.stack([template.posed_vertices(f.object) for f in frames])
    np.testing.assert_allclose(posed, truths["0005"].extra["posed_object"], atol=1e-4)


def test_bad_layouts(tmp_path, tree, models):
    root, _ = tree
    with pytest.raises(UserError, match="CHAIRS root not found"):
        ChairsSource(tmp_path / "x", models)
    (tmp_path / "c" / "DATA_FOLDER").mkdir(parents=True)
    with pytest.raises(UserError, match="AHOI_ROOT/Metas"):
        ChairsSource(tmp_path / "c", models)
    (tmp_path / "c" / "AHOI_ROOT" / "Metas").mkdir(parents=True)
    with pytest.raises(UserError, match="human_pose.npy"):
        ChairsSource(tmp_path / "c", models)
    with pytest.raises(UserError, match="chair_<id>"):
        ChairsSource(root, models).template("sofa")
    with pytest.raises(UserError, match="not in the object metadata|no init_shift"):
        ChairsSource(root, models).template("chair_999")
    with pytest.raises(UserError, match="capture_fps"):
        ChairsSource(root, models, capture_fps=0)
    with pytest.raises(UserError, match="SMPLX_MALE"):
        ChairsSource(root, model_dir(tmp_path / "m", "smplx", ("female",)))
    assert "object_info.npy" in ROOT_LAYOUT
