"""``--executor ray`` on a local two-CPU Ray cluster started by the test: the shards are byte for byte
those of the local executor, progress reaches the same total, and a worker killed mid-shard is
retried without leaving its partial behind."""

import os
import signal
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from hoilgen import storage  # noqa: E402
from hoilgen.plan import RenderConfig, RunOptions  # noqa: E402
from hoilgen.workers import run_render  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    sigterm = signal.getsignal(signal.SIGTERM)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()
    signal.signal(signal.SIGTERM, sigterm)  # ray.shutdown leaves ray.init's handler: later forks would keep it


@pytest.mark.slow
def test_a_render_that_starts_its_own_cluster_gives_back_the_sigterm_handler(tmp_path):
    """ray.init installs a SIGTERM handler that ray.shutdown leaves; a forked pool terminated later then
    hangs. run_render with the Ray executor puts the process's handler back."""
    assert not ray.is_initialized()
    before = signal.getsignal(signal.SIGTERM)
    run_render(RenderConfig(dataset="road", frames=2, shard_size=2, seed=1),
               RunOptions(out=tmp_path / "road", executor="ray"))
    assert not ray.is_initialized() and signal.getsignal(signal.SIGTERM) is before
    assert (tmp_path / "road" / "shard-00000.zarr").is_dir()


def _config(frames, shard_size):
    return RenderConfig(dataset="behave", frames=frames, shard_size=shard_size, range_min=5.0, range_max=8.0)


def _files(folder: Path) -> dict[str, bytes]:
    return {k: (folder / k).read_bytes() for k in sorted(storage.tree_keys(folder)) if not k.endswith(".lock")}


def _render(config, out, **options):
    frames = []
    summary = run_render(config, RunOptions(out=out, **options), on_progress=frames.append)
    return summary, sum(frames)


def test_ray_shards_are_the_local_executors_bytes(cluster, tmp_path):
    config = _config(frames=6, shard_size=2)
    summary, progressed = _render(config, tmp_path / "ray", executor="ray")
    assert summary.written == 6 and progressed == 6
    _render(config, tmp_path / "local")
    assert _files(tmp_path / "ray") == _files(tmp_path / "local")


def _render_task_pids() -> list[int]:
    """Ray workers executing a shard right now (Ray titles them after the task's function)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if b"ray::render_task" in (entry / "cmdline").read_bytes():
                    pids.append(int(entry.name))
            except OSError:
                continue
    return pids


def _kill_one_mid_shard(out: Path, killed: list[int], stop: threading.Event) -> None:
    """SIGKILL a worker as soon as a shard is being written (its partial exists)."""
    while not stop.is_set():
        if any(p.name.endswith(".partial") for p in out.glob(".shard-*")):
            pids = _render_task_pids()
            if pids:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
                return
        time.sleep(0.05)


@pytest.mark.slow
def test_a_worker_killed_mid_shard_is_retried_and_the_shards_are_unchanged(cluster, tmp_path):
    config = _config(frames=12, shard_size=6)
    out = tmp_path / "ray"
    out.mkdir()
    killed: list[int] = []
    stop = threading.Event()
    killer = threading.Thread(target=_kill_one_mid_shard, args=(out, killed, stop))
    killer.start()
    try:
        summary, progressed = _render(config, out, executor="ray")
    finally:
        stop.set()
        killer.join()
    assert killed, "no worker was caught mid-shard"
    assert summary.written == 12 and progressed == 12
    assert sorted(p.name for p in out.iterdir()) == [".hoil-render.lock", "shard-00000.zarr", "shard-00001.zarr"]
    _render(config, tmp_path / "local")
    assert _files(out) == _files(tmp_path / "local")
