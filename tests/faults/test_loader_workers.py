"""A corrupt shard read by DataLoader worker processes still ends in one error line naming it."""

import pytest
import zarr

from hoil_model.data import DataConfig, make_loader
from hoilgen.console import one_line
from hoilgen.errors import UserError
from tests.helpers.shard_fixtures import write_shard


def _error(path, workers):
    config = DataConfig(val=(str(path),), block_frames=8, cache_blocks=2, batch_size=2, workers=workers)
    with pytest.raises(UserError) as info:
        for _ in make_loader(config, train=False):
            pass
    return info.value


def test_a_workers_error_is_the_same_one_line_as_in_process(tmp_path):
    path = write_shard(tmp_path / "bad.zarr", 20, points_per_frame=(80, 300))
    zarr.open_array(path / "points/part", mode="r+")[5] = 40  # a class outside 0..25
    direct = one_line(_error(path, workers=0))
    from_worker = _error(path, workers=1)
    assert "\n" in str(from_worker)  # torch re-raises with the worker's traceback in the message
    assert one_line(from_worker) == direct
    assert "\n" not in direct and str(path) in direct and "points/part" in direct
