"""hoilgen.sources.hodome: the HODome reader on a fixture tree in the toolbox's npz layout."""

import numpy as np
import pytest

from hoilgen.body import load_body_model
from hoilgen.errors import UserError
from hoilgen.sources.hodome import ROOT_LAYOUT, HodomeSource
from tests.helpers.datasets import model_dir, write_hodome
from tests.helpers.reader_checks import assert_on_ground, assert_params

SEQS = {"subject01_desk": 8, "subject02_baseball": 6}


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return model_dir(tmp_path_factory.mktemp("models"), "smplx", ("neutral",))


@pytest.fixture(scope="module")
def tree(tmp_path_factory, models):
    root = tmp_path_factory.mktemp("hodome")
    return root, write_hodome(root, models, np.random.default_rng(5), SEQS)


def test_frames_reproduce_fits_on_the_y_up_ground(tree, models):
    root, truths = tree
    source = HodomeSource(root, models)
    refs = source.sequences()
    assert [(r.sequence, r.n_frames, r.fps) for r in refs] == [("subject01_desk", 8, 60.0), ("subject02_baseball", 6, 60.0)]
    model = load_body_model(models, gender="neutral", family="smplx")
    for ref in refs:
        frames = list(source.frames(ref))
        truth = truths[ref.sequence]
        assert_params(frames, truth, "smplx")
        assert [f.frame_index for f in frames] == list(truth.extra["frame_ids"])
        assert [f.timestamp for f in frames] == pytest.approx(truth.times)
        np.testing.assert_allclose(frames[0].to_world[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)
        assert frames[0].to_world[:3, 3] == pytest.approx([0, 0, 0])  # the release's ground, kept
        assert_on_ground(frames, model, truth, tol=1e-6)
        template = source.template(truth.object)
        posed = np.stack([template.posed_vertices(f.object) for f in frames])
        np.testing.assert_allclose(posed, truth.extra["posed_object"], atol=1e-9)


def test_missing_object_track_gives_frames_without_object(tmp_path, models):
    root = tmp_path / "h"
    write_hodome(root, models, np.random.default_rng(6), {"subject03_box": 4})
    (root / "object" / "subject03_box.npz").unlink()
    source = HodomeSource(root, models)
    assert all(f.object is None for f in source.frames(source.sequences()[0]))


def test_bad_layouts(tmp_path, models):
    with pytest.raises(UserError, match="HODome root not found"):
        HodomeSource(tmp_path / "x", models)
    (tmp_path / "h" / "smplx").mkdir(parents=True)
    with pytest.raises(UserError, match="no <sequence>.npz"):
        HodomeSource(tmp_path / "h", models)
    np.savez(tmp_path / "h" / "smplx" / "subject01_desk.npz", poses=np.zeros((3, 72)))
    with pytest.raises(UserError, match="not an SMPL-X fit"):
        HodomeSource(tmp_path / "h", models)
    with pytest.raises(UserError, match="SMPLX_NEUTRAL"):
        write_hodome(tmp_path / "g", models, np.random.default_rng(0), {"subject01_desk": 3})
        HodomeSource(tmp_path / "g", model_dir(tmp_path / "m", "smplx", ("male",)))
    assert "object_R" in ROOT_LAYOUT
