"""Hostile input to the scale-out options: ``--executor``, ``--ray-address``, ``--out`` URLs and the
readers' URLs. Each ends in one ``hoilgen: error:`` line, exit status 2, nothing created."""

import importlib.util

import pytest

from hoil_model.data import DataConfig, resolve_shards
from hoilgen.errors import UserError
from tests.faults.test_bad_flags import _one_error_line, _render, _run


BAD = [
    (["--executor", "dask"], "--executor"),
    (["--executor", ""], "--executor"),
    (["--ray-address", "127.0.0.1:6379"], "--ray-address needs --executor ray"),
    (["--executor", "ray", "--ray-address", "not an address"], "--ray-address must"),
    (["--executor", "ray", "--ray-address", "127.0.0.1:6379; rm -rf /"], "--ray-address must"),
    (["--executor", "ray", "--workers", "2"], "--workers"),
]


@pytest.mark.parametrize("extra, words", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_scaleout_flags_are_one_line(tmp_path, capsys, extra, words):
    out = tmp_path / "out"
    code, _, stderr = _run(_render(out, *extra), capsys)
    _one_error_line(code, stderr, words)
    assert not out.exists()


URLS = [
    ("memory://one-process/out", ["--workers", "2"], "lives in one process"),
    ("nosuchproto://bucket/out", [], "nosuchproto://bucket/out"),
    ("file://otherhost/out", [], "file:///path"),
]


@pytest.mark.parametrize("url, extra, words", URLS, ids=[u for u, _, _ in URLS])
def test_bad_out_urls_are_one_line(capsys, url, extra, words):
    code, _, stderr = _run(_render(url, *extra), capsys)
    _one_error_line(code, stderr, words)


# fsspec protocols and the packages they need; the test takes one whose package is not installed
ABSENT = [(p, m) for p, m in (("az", "adlfs"), ("oci", "ocifs"), ("webdav", "webdav4")) if not importlib.util.find_spec(m)]


@pytest.mark.skipif(not ABSENT, reason="every candidate protocol's package is installed here")
def test_a_protocol_without_its_package_says_so(capsys):
    protocol = ABSENT[0][0]
    code, _, stderr = _run(_render(f"{protocol}://bucket/out"), capsys)
    _one_error_line(code, stderr, f"{protocol}://", "not installed")


def test_ray_missing_is_one_line(tmp_path, capsys, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    code, _, stderr = _run(_render(tmp_path / "out", "--executor", "ray"), capsys)
    _one_error_line(code, stderr, "hoil[ray]")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", [["validate"], ["inspect", "shard"], ["export", "--frame", "0", "--out", "f.ply"]])
def test_readers_given_an_empty_prefix_say_so(tmp_path, capsys, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    argv = command[:1] + (command[1:2] if command[0] == "inspect" else []) + ["memory://nothing-here/out"]
    argv += command[1:] if command[0] == "export" else []
    code, stdout, stderr = _run(argv, capsys)
    assert code == 2 and "Traceback" not in stderr + stdout
    assert "memory://nothing-here/out" in stderr + stdout
    assert not (tmp_path / "f.ply").exists()


def test_training_entries_that_name_no_shard_say_so():
    with pytest.raises(UserError, match="no hoil shards found"):
        resolve_shards("memory://nothing-here/train")


@pytest.mark.parametrize("value", [-1.0, float("inf"), float("nan")])
def test_a_bad_cache_size_is_refused(value):
    with pytest.raises(UserError, match="data.cache_mb"):
        DataConfig(cache_mb=value)
