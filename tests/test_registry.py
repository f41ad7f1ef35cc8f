"""``open_source`` (hoilgen.sources.registry): names, the procedural default, readers under --root."""

import pytest

from hoilgen.errors import UserError
from hoilgen.sources.registry import DATASETS, RELEASE_ONLY, dataset_names, open_source


def test_every_dataset_name_opens_a_procedural_source_without_root():
    for name in set(dataset_names()) - set(RELEASE_ONLY):
        source = open_source(name, seed=3)
        assert source.kind == "procedural" and source.fps > 0
        ref = next(iter(source.sequences()))
        assert ref.n_frames > 0


def test_release_only_datasets_need_a_root():
    with pytest.raises(UserError, match="give --root"):
        open_source("amass")


@pytest.mark.parametrize("name", DATASETS + RELEASE_ONLY)
def test_readers_name_the_missing_release(name, tmp_path):
    with pytest.raises(UserError, match="root"):
        open_source(name, root=str(tmp_path / "missing"))


def test_unknown_names_and_procedural_only_roots_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="unknown dataset"):
        open_source("nosuch")
    with pytest.raises(UserError, match="procedural only"):
        open_source("road", root=str(tmp_path))
    with pytest.raises(UserError, match="--root"):
        open_source("behave", body_model=str(tmp_path))  # a user's SMPL folder means nothing to procedural data
