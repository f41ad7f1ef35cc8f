"""hoilgen.sources.omomo: the OMOMO reader on joblib fixture files (lazy, restricted reading)."""

import numpy as np
import pytest

from hoilgen.body import load_body_model
from hoilgen.errors import UserError
from hoilgen.sources.omomo import ROOT_LAYOUT, OmomoSource
from tests.helpers.datasets import model_dir, write_omomo
from tests.helpers.reader_checks import assert_on_ground, assert_params

SEQS = {"sub1_largebox_000": 9, "sub2_vacuum_001": 7, "sub3_woodchair_002": 8}


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return model_dir(tmp_path_factory.mktemp("models"), "smplx", ("male", "female"))


@pytest.fixture(scope="module")
def tree(tmp_path_factory, models):
    root = tmp_path_factory.mktemp("omomo")
    return root, write_omomo(root, models, np.random.default_rng(7), SEQS)


def test_sequences_from_both_files(tree, models):
    root, _ = tree
    refs = OmomoSource(root, models).sequences()
    assert [(r.sequence, r.n_frames, r.fps) for r in refs] == [("sub1_largebox_000", 9, 30.0), ("sub2_vacuum_001", 7, 30.0),
                                                               ("sub3_woodchair_002", 8, 30.0)]
    assert [r.sequence for r in OmomoSource(root / "data", models).sequences()] == sorted(SEQS)  # data/ itself as root


def test_frames_objects_and_floor(tree, models):
    root, truths = tree
    source = OmomoSource(root, models)
    for ref in source.sequences():
        frames = list(source.frames(ref))
        truth = truths[ref.sequence]
        assert_params(frames, truth, "smplx")
        model = load_body_model(models, gender=truth.gender, family="smplx")
        assert_on_ground(frames, model, truth)  # the floor 5 cm above z = 0 is found and moved to z = 0
        np.testing.assert_allclose(frames[0].to_world[:3, :3], np.eye(3))
        assert frames[0].to_world[2, 3] == pytest.approx(-0.05, abs=0.01)
        template = source.template(frames[0].object.template)
        posed = np.stack([template.posed_vertices(f.object) for f in frames])
        np.testing.assert_allclose(posed, truth.extra["posed_object"], atol=1e-9)  # v = s R v_file + t
        if "vacuum" in ref.sequence:
            assert template.part_names == ("top", "bottom") and frames[0].object.part_poses.shape == (2, 4, 4)


def test_real_joblib_files_read_the_same(tmp_path, models):
    joblib = pytest.importorskip("joblib")
    ours, theirs = tmp_path / "ours", tmp_path / "theirs"
    write_omomo(ours, models, np.random.default_rng(8), {"sub1_largebox_000": 5})
    write_omomo(theirs, models, np.random.default_rng(8), {"sub1_largebox_000": 5}, writer=lambda v, p: joblib.dump(v, p))
    a, b = (list(OmomoSource(r, models).frames(OmomoSource(r, models).sequences()[0])) for r in (ours, theirs))
    for fa, fb in zip(a, b):
        np.testing.assert_array_equal(fa.body.pose, fb.body.pose)
        np.testing.assert_array_equal(fa.object.pose, fb.object.pose)


def test_bad_layouts(tmp_path, models):
    with pytest.raises(UserError, match="OMOMO root not found"):
        OmomoSource(tmp_path / "x", models)
    (tmp_path / "o" / "data").mkdir(parents=True)
    with pytest.raises(UserError, match="train_diffusion_manip_seq_joints24.p"):
        OmomoSource(tmp_path / "o", models)
    (tmp_path / "o" / "data" / "train_diffusion_manip_seq_joints24.p").write_bytes(b"\x80\x04cposix\nsystem\n.")
    with pytest.raises(UserError, match="not allowed|not a readable"):
        OmomoSource(tmp_path / "o", models)
    assert "captured_objects" in ROOT_LAYOUT
