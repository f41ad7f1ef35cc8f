"""Shards in Google Cloud Storage (``gs://``) through gcsfs against a local GCS emulator: written, published,
validated and read back exactly as on the file system, and a render there resumes as it does on a disk."""

import secrets

import numpy as np
import pytest

from tests.helpers.gcs import gcs_endpoint  # noqa: I001 (before gcsfs: see the helper)

pytest.importorskip("gcsfs")
pytest.importorskip("gcp_storage_emulator")

from hoil_model.data import DataConfig, ShardDataset  # noqa: E402
from hoilgen import storage  # noqa: E402
from hoilgen.cli import main  # noqa: E402
from hoilgen.shards import open_shard, validate_shard  # noqa: E402
from tests.helpers.shards import write_shard  # noqa: E402


@pytest.fixture(scope="module")
def endpoint():
    with gcs_endpoint() as url:
        yield url


@pytest.fixture
def prefix(endpoint):
    return f"{endpoint}/{secrets.token_hex(4)}"


def test_a_shard_written_to_gcs_reads_and_validates_as_on_disk(prefix, tmp_path):
    remote, local = f"{prefix}/shard-00000.zarr", tmp_path / "shard-00000.zarr"
    for target in (remote, local):
        write_shard(storage.resolve(str(target)), n_frames=12, seed=3, frame_chunk=4, chunk_points=1024)
    bucket = storage.open_bucket(prefix)
    assert bucket.names() == ["shard-00000.zarr"]  # published: no partial left
    assert not validate_shard(remote) and not validate_shard(local)
    a, b = open_shard(remote), open_shard(local)
    assert a.n_frames == b.n_frames == 12
    for i in range(12):
        fa, fb = a.frame(i), b.frame(i)
        assert all(np.array_equal(fa[k], fb[k]) for k in ("xyz", "part", "contact", "keypoints"))
    config = DataConfig(block_frames=4, cache_blocks=1, cache_mb=16)
    read = ShardDataset.from_entries([prefix], config, train=False)
    assert len(read) == 12 and np.array_equal(read[5]["coord"], ShardDataset.from_entries(
        [str(tmp_path)], config, train=False)[5]["coord"])


@pytest.mark.slow
def test_a_render_into_gcs_is_the_local_render_and_resumes_there(prefix, tmp_path, capsys):
    def render(out, *extra):
        with pytest.raises(SystemExit) as exit_info:
            main(["render", "--dataset", "behave", "--frames", "4", "--shard-size", "2", "--out", str(out),
                  "--range-min", "5", "--range-max", "8", *extra])
        return exit_info.value.code

    url = f"{prefix}/behave"
    assert render(url) == 0 and render(tmp_path / "local") == 0
    bucket = storage.open_bucket(url)
    local = {k: (tmp_path / "local" / k).read_bytes() for k in sorted(storage.tree_keys(tmp_path / "local"))
             if not k.endswith(".lock")}
    assert {k: bucket.read(k) for k in sorted(bucket.keys())} == local
    capsys.readouterr()
    assert render(url) == 2 and "pass --resume" in capsys.readouterr().err
    bucket.fs.rm_file(bucket.path("shard-00001.zarr/zarr.json"))  # a publish cut short
    assert render(url, "--resume") == 0
    assert {k: bucket.read(k) for k in sorted(bucket.keys())} == local


def test_a_gcs_bucket_that_does_not_exist_is_one_line(endpoint, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["render", "--dataset", "road", "--frames", "2", "--out", "gs://no-such-bucket-here/out"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.startswith("hoilgen: error: cannot write to --out gs://no-such-bucket-here")
    assert err.count("\n") == 1 and "Traceback" not in err
