"""Render leases in object storage (hoilgen.bucket_lock) against a real S3 endpoint (moto's server on
127.0.0.1): one whole render at a time, parts of one split side by side, stale leases taken over, a lease
taken over from a stalled render reported, and a render into a leased prefix refused in one line."""

import json
import secrets
import threading
import time

import pytest

pytest.importorskip("moto.server")
pytest.importorskip("s3fs")

from hoilgen import storage  # noqa: E402
from hoilgen.bucket_lock import WHOLE, BucketLease, lease_name  # noqa: E402
from hoilgen.cli import main  # noqa: E402
from hoilgen.errors import UserError  # noqa: E402
from tests.helpers.s3 import s3_endpoint  # noqa: E402


@pytest.fixture(scope="module")
def endpoint():
    with s3_endpoint("hoil-leases") as url:  # moto's buckets outlive a server: a name of this module's own
        yield url


@pytest.fixture
def bucket(endpoint):
    return storage.open_bucket(f"{endpoint}/{secrets.token_hex(4)}")


def test_a_second_whole_render_is_refused_and_the_lease_goes_at_the_end(bucket):
    with BucketLease(bucket, 1, 1):
        assert bucket.has(WHOLE)
        with pytest.raises(UserError) as refused:
            BucketLease(bucket, 1, 1).__enter__()
        assert WHOLE in str(refused.value) and "\n" not in str(refused.value)
    assert not bucket.has(WHOLE)
    with BucketLease(bucket, 1, 1):  # free again
        pass


def test_parts_of_one_split_run_together_and_nothing_else_beside_them(bucket):
    with BucketLease(bucket, 1, 3), BucketLease(bucket, 2, 3):
        for k, n in ((1, 1), (2, 3), (1, 2)):
            with pytest.raises(UserError):
                BucketLease(bucket, k, n).__enter__()
    with BucketLease(bucket, 1, 1):
        with pytest.raises(UserError):
            BucketLease(bucket, 1, 3).__enter__()
    assert bucket.names() == []


def test_a_stale_lease_of_a_killed_render_is_taken_over(bucket):
    bucket.write(WHOLE, json.dumps({"owner": "gone:1", "part": [1, 1], "expires": time.time() - 1}).encode())
    with BucketLease(bucket, 1, 1) as lease:
        assert json.loads(bucket.read(WHOLE))["owner"] == lease.owner
    bucket.write(lease_name(2, 4), json.dumps({"owner": "gone:2", "part": [2, 4], "expires": time.time() - 1}).encode())
    with BucketLease(bucket, 1, 1):  # a stale part does not block a whole render
        pass


def test_of_two_renders_starting_at_once_exactly_one_gets_the_lease(bucket):
    barrier, results = threading.Barrier(4), []

    def start():
        barrier.wait()
        lease = BucketLease(bucket, 1, 1)
        try:
            lease.__enter__()
        except UserError:
            results.append(None)
        else:
            results.append(lease)

    threads = [threading.Thread(target=start) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    held = [r for r in results if r is not None]
    assert len(held) == 1 and len(results) == 4
    held[0].__exit__(None, None, None)
    assert not bucket.has(WHOLE)


def test_a_renewed_lease_stays_and_one_taken_over_is_reported(bucket):
    with BucketLease(bucket, 1, 1, ttl_s=0.6, renew_every_s=0.1) as lease:
        time.sleep(1.0)  # longer than the ttl: only renewal keeps it live
        assert json.loads(bucket.read(WHOLE))["expires"] > time.time()
        with pytest.raises(UserError):
            BucketLease(bucket, 1, 1, ttl_s=0.6).__enter__()
        assert lease.owner in bucket.read(WHOLE).decode()

    lease = BucketLease(bucket, 1, 1, ttl_s=5.0, renew_every_s=0.1)
    lease.__enter__()
    bucket.write(WHOLE, json.dumps({"owner": "thief:1", "part": [1, 1], "expires": time.time() + 60}).encode())
    time.sleep(0.4)
    with pytest.raises(UserError) as lost:
        lease.__exit__(None, None, None)
    assert "taken over" in str(lost.value)
    assert json.loads(bucket.read(WHOLE))["owner"] == "thief:1"  # not ours: left alone


@pytest.mark.parametrize("content", [b"my notes", b"[1, 2]", b'{"owner": "x", "expires": "soon"}', b'{"owner": "x"}',
                                     b"\xff\xfe"])
def test_an_object_in_the_lease_s_place_that_is_not_a_lease_is_one_line(bucket, content):
    bucket.write(WHOLE, content)
    with pytest.raises(UserError) as refused:
        BucketLease(bucket, 1, 1).__enter__()
    assert "not a hoil render lease" in str(refused.value) and "\n" not in str(refused.value)
    assert bucket.read(WHOLE) == content


def test_a_render_into_a_leased_prefix_ends_in_one_line_and_writes_nothing(bucket, capsys):
    argv = ["render", "--dataset", "behave", "--frames", "2", "--shard-size", "2", "--out", bucket.url,
            "--range-min", "5", "--range-max", "8"]
    with BucketLease(bucket, 1, 1):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and err.count("\n") == 1 and "being rendered into" in err
        assert bucket.names() == [WHOLE]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 0
    assert bucket.names() == ["shard-00000.zarr"]
