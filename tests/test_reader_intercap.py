"""hoilgen.sources.intercap: the InterCap reader on fixture trees (per-frame and stacked fits)."""

import numpy as np
import pytest

from hoilgen.body import load_body_model
from hoilgen.errors import UserError
from hoilgen.sources.intercap import ROOT_LAYOUT, InterCapSource
from tests.helpers.datasets import dump_pickle, model_dir, write_intercap
from tests.helpers.reader_checks import assert_on_ground, assert_params

SEQS = {("01", "01", 0): 12, ("01", "02", 1): 9, ("03", "07", 0): 10}


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return model_dir(tmp_path_factory.mktemp("models"), "smplx", ("male", "female"))


@pytest.fixture(scope="module", params=["split", "stacked"])
def tree(request, tmp_path_factory, models):
    root = tmp_path_factory.mktemp(f"intercap_{request.param}")
    return root, write_intercap(root, models, np.random.default_rng(4), SEQS, layout=request.param)


def test_sequences_and_frames(tree, models):
    root, truths = tree
    source = InterCapSource(root, models)
    refs = source.sequences()
    assert [r.sequence for r in refs] == ["01_01_0", "01_02_1", "03_07_0"]
    assert [r.n_frames for r in refs] == [12, 9, 10] and all(r.fps == 30.0 for r in refs)
    for ref in refs:
        frames = list(source.frames(ref))
        truth = truths[ref.sequence]
        # PCA hands with the file's mean resolved into the absolute pose (smplx: flat_hand_mean=False)
        assert_params(frames, truth, "smplx", model="user", atol=2e-6)
        assert_on_ground(frames, load_body_model(models, gender=truth.gender, family="smplx"), truth)
        template = source.template(frames[0].object.template)
        posed = np.stack([template.posed_vertices(f.object) for f in frames])
        np.testing.assert_allclose(posed, truth.extra["posed_object"], atol=1e-5)
        assert np.abs(template.vertices.mean(axis=0)).max() < 1e-9  # templates are centred
        assert frames[0].object.template == truth.object


def test_gender_table_and_override(tree, models):
    root, _ = tree
    source = InterCapSource(root, models, subjects=["03"])
    frame = next(source.frames(source.sequences()[0]))
    assert frame.body.gender == "female" and frame.body.subject == "03"
    source = InterCapSource(root, models, subjects=["03"], genders={"03": "male"})
    assert next(source.frames(source.sequences()[0])).body.gender == "male"


def test_selection_every(tree, models):
    root, truths = tree
    source = InterCapSource(root, models, sequences="01_*", every=4)
    refs = source.sequences()
    assert [(r.sequence, r.n_frames, r.fps) for r in refs] == [("01_01_0", 3, 7.5), ("01_02_1", 3, 7.5)]
    frames = list(source.frames(refs[0]))
    assert [f.frame_index for f in frames] == [0, 4, 8]
    assert [f.timestamp for f in frames] == pytest.approx([0.0, 4 / 30, 8 / 30])


def test_bad_layouts(tmp_path, tree, models):
    root, _ = tree
    with pytest.raises(UserError, match="InterCap root not found"):
        InterCapSource(tmp_path / "nope", models)
    (tmp_path / "a" / "objs").mkdir(parents=True)
    with pytest.raises(UserError, match="Res/<subject>"):
        InterCapSource(tmp_path / "a", models)
    (tmp_path / "a" / "Res" / "01" / "01" / "Seg_0").mkdir(parents=True)
    with pytest.raises(UserError, match="no Seg_"):
        InterCapSource(tmp_path / "a", models)
    dump_pickle(tmp_path / "a" / "Res" / "01" / "01" / "Seg_0" / "res_1.pkl", {"ob_pose": np.zeros((3, 3))})
    source = InterCapSource(tmp_path / "a", models)
    with pytest.raises(UserError, match="no body fits"):
        source.sequences()
    with pytest.raises(UserError, match="SMPLX_FEMALE"):
        InterCapSource(root, model_dir(tmp_path / "m", "smplx", ("male",)))
    assert "res_1.pkl" in ROOT_LAYOUT


def test_frames_reproduce_the_smplx_package_on_the_raw_fits(tree, models):
    """The release's own recipe (smplx, 12 PCA components, flat_hand_mean=False) on the raw
    res_1 values gives the same meshes as our LBS on the frames' absolute poses."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("smplx")
    import dataclasses
    import pickle

    from tests.helpers.body_files import smplx_reference
    from tests.helpers.reader_checks import world_vertices

    root, truths = tree
    source = InterCapSource(root, models, sequences="01_01_0")
    frames = list(source.frames(source.sequences()[0]))
    raw_path = root / "Res" / "01" / "01" / "Seg_0" / ("res_1.pkl" if (root / "Res/01/01/Seg_0/res_1.pkl").is_file() else "res_2.pkl")
    raw = pickle.loads(raw_path.read_bytes())
    if isinstance(raw, dict):
        raw = [{k: np.asarray(v)[i : i + 1].reshape(1, -1) for k, v in raw.items()} for i in range(len(frames))]
    ref = smplx_reference(models / "smplx" / "SMPLX_MALE.npz", "smplx", len(frames), use_pca=True, num_pca_comps=12, flat_hand_mean=False)
    t = {k: torch.tensor(np.concatenate([np.asarray(r[k], dtype=np.float64).reshape(1, -1) for r in raw])) for k in (
        "global_orient", "body_pose", "jaw_pose", "leye_pose", "reye_pose", "left_hand_pose", "right_hand_pose", "betas",
        "expression", "transl")}
    with torch.no_grad():
        expected = ref(**t).vertices.numpy()
    model = load_body_model(models, gender="male", family="smplx")
    native = world_vertices([dataclasses.replace(f, to_world=np.eye(4)) for f in frames], model)
    np.testing.assert_allclose(native, expected, atol=2e-5)
