"""hoilgen.sources.amass: AMASS npz trees, resampled with quaternion slerp."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from hoilgen.body import load_body_model
from hoilgen.errors import UserError
from hoilgen.sources.amass import ROOT_LAYOUT, AmassSource
from tests.helpers.datasets import model_dir, write_amass
from tests.helpers.reader_checks import assert_on_ground, assert_params

SEQS = {"CMU/01/01_01_poses": (41, 120.0), "CMU/02/02_01_poses": (21, 60.0), "KIT/female3/walk_poses": (31, 120.0)}


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return model_dir(tmp_path_factory.mktemp("models"), "smplh", ("male", "female"), fmt="npz", num_betas=16)


@pytest.fixture(scope="module")
def tree(tmp_path_factory, models):
    root = tmp_path_factory.mktemp("amass")
    return root, write_amass(root, models, np.random.default_rng(9), SEQS)


def test_native_rate_reproduces_the_files(tree, models):
    root, truths = tree
    source = AmassSource(root, models, fps=None)
    refs = source.sequences()
    assert [(r.sequence, r.n_frames, r.fps) for r in refs] == [("CMU/01/01_01_poses", 41, 120.0), ("CMU/02/02_01_poses", 21, 60.0),
                                                               ("KIT/female3/walk_poses", 31, 120.0)]
    for ref in refs:
        frames = list(source.frames(ref))
        truth = truths[ref.sequence]
        assert_params(frames, truth, "smplh")
        assert all(f.object is None for f in frames) and frames[0].body.subject == ref.sequence.rsplit("/", 1)[0]
        assert_on_ground(frames, load_body_model(models, gender=truth.gender, family="smplh"), truth)


def test_resampling_is_slerp(tree, models):
    root, truths = tree
    source = AmassSource(root, models, fps=50.0, sequences="CMU/01/*")
    ref = source.sequences()[0]
    assert ref.n_frames == 17 and ref.fps == 50.0  # (41 - 1) / 120 s at 50 fps: 0 .. 0.32 s
    frames = list(source.frames(ref))
    truth = truths[ref.sequence]
    times = np.arange(17) / 50.0
    assert [f.timestamp for f in frames] == pytest.approx(times)
    source_times = np.arange(41) / 120.0
    pose = np.stack([f.body.pose for f in frames]).reshape(17, -1, 3)
    for joint in (0, 4, 30):
        expected = Slerp(source_times, Rotation.from_rotvec(truth.pose.reshape(41, -1, 3)[:, joint]))(times)
        got = Rotation.from_rotvec(pose[:, joint])
        assert (got.inv() * expected).magnitude().max() < 1e-9
    for axis in range(3):
        np.testing.assert_allclose([f.body.transl[axis] for f in frames], np.interp(times, source_times, truth.transl[:, axis]), atol=1e-12)


def test_every_and_subjects(tree, models):
    root, _ = tree
    source = AmassSource(root, models, subjects="CMU/*", every=2)
    assert [(r.sequence, r.n_frames, r.fps) for r in source.sequences()] == [("CMU/01/01_01_poses", 6, 15.0),
                                                                            ("CMU/02/02_01_poses", 6, 15.0)]
    assert [f.frame_index for f in source.frames(source.sequences()[1])] == [0, 2, 4, 6, 8, 10]


def test_bad_layouts(tmp_path, models):
    with pytest.raises(UserError, match="AMASS root not found"):
        AmassSource(tmp_path / "x", models)
    (tmp_path / "a").mkdir()
    np.savez(tmp_path / "a" / "shape.npz", betas=np.zeros(16))
    with pytest.raises(UserError, match="no motion .npz"):
        AmassSource(tmp_path / "a", models)
    np.savez(tmp_path / "a" / "x_poses.npz", poses=np.zeros((3, 100)), trans=np.zeros((3, 3)))
    with pytest.raises(UserError, match="156"):
        AmassSource(tmp_path / "a", models)
    with pytest.raises(UserError, match="fps"):
        AmassSource(tmp_path / "a", models, fps=0)
    assert "mocap_framerate" in ROOT_LAYOUT
