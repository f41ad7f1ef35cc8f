"""The local executor's pool (hoilgen.worker_pool): how many workers a render spawns, the locks they are
handed, the parent rendering beside them, a worker's death and a user error while they start."""

import fcntl
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hoilgen import workers
from hoilgen.cli import main
from hoilgen.errors import UserError
from hoilgen.plan import RenderConfig, RunOptions
from hoilgen.shards import open_shard
from hoilgen.worker_pool import WorkerPool, spawned_workers


def _config(**kw) -> RenderConfig:
    values = dict(dataset="behave", frames=12, shard_size=4, range_min=5.0, range_max=8.0, seed=5)
    values.update(kw)
    return RenderConfig(**values)


@pytest.mark.parametrize("workers_, frames, part, spawned", [
    (1, 12, (1, 1), 0),   # one worker: the parent alone
    (2, 12, (1, 1), 1),   # the parent and one spawned worker
    (4, 12, (1, 1), 2),   # three shards: no fourth process
    (3, 4, (1, 1), 0),    # one shard
    (2, 12, (2, 2), 0),   # part 2/2 of three shards holds one
    (2, 24, (2, 3), 1),   # part 2/3 of six shards holds two
])
def test_a_render_spawns_one_worker_fewer_than_it_runs_and_none_idle(workers_, frames, part, spawned):
    assert spawned_workers(_config(frames=frames), RunOptions(out=Path("out"), workers=workers_, part=part)) == spawned


def test_a_worker_holds_the_locks_it_was_handed_until_it_stops(tmp_path):
    path = tmp_path / "lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    with WorkerPool(_config(), 1) as pool:
        pool.hand_locks([fd])
        os.close(fd)  # the parent lets go: the worker's duplicate keeps the file locked
        assert workers._locked(path)
    assert not workers._locked(path)
    assert not multiprocessing.active_children()


def test_two_workers_render_the_bytes_of_one_with_the_parent_rendering_too(tmp_path):
    config = _config()
    one = workers.run_render(config, RunOptions(out=tmp_path / "w1", workers=1))
    counts: list[int] = []
    two = workers.run_render(config, RunOptions(out=tmp_path / "w2", workers=2), on_progress=counts.append)
    assert sum(counts) == 12 and 1 in counts  # the parent reports its own frames one by one
    assert not multiprocessing.active_children()
    for p, q in zip(one.shards, two.shards, strict=True):
        a, b = open_shard(p), open_shard(q)
        x, y = a.frames(0, a.n_frames), b.frames(0, b.n_frames)
        for key in x:
            np.testing.assert_array_equal(x[key], y[key])
        assert a.attrs == b.attrs


def test_a_worker_killed_while_the_parent_renders_stops_the_render(tmp_path):
    killed = []

    def kill_the_worker(n: int) -> None:
        if not killed:
            for child in multiprocessing.active_children():
                child.kill()
                killed.append(child.pid)

    out = tmp_path / "run"
    config = _config(frames=24, shard_size=12)
    with pytest.raises(RuntimeError, match="a render worker died"):
        workers.run_render(config, RunOptions(out=out, workers=2), on_progress=kill_the_worker)
    assert killed and not multiprocessing.active_children()
    assert not [p.name for p in out.iterdir() if p.name.endswith(".partial")]


def test_a_user_error_while_the_workers_start_stops_them_with_one_line(tmp_path):
    out = tmp_path / "a-file"
    out.write_text("not a folder")
    with pytest.raises(UserError, match="exists and is not a folder"):
        workers.run_render(_config(), RunOptions(out=out, workers=2))
    assert not multiprocessing.active_children()
    assert out.read_text() == "not a folder"


def test_the_command_can_start_its_workers_before_it_loads_the_render_stack():
    """``hoilgen render`` imports the pool first (to spawn early): that import loads no zarr, scipy or Open3D."""
    code = ("import sys, hoilgen.cli, hoilgen.worker_pool\n"
            "print(' '.join(sorted({m.split('.')[0] for m in sys.modules} & {'zarr', 'scipy', 'open3d', 'trimesh'})))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "", f"the pool's import pulled in: {proc.stdout.strip()}"


@pytest.mark.parametrize("flags, words", [
    (["--out", "{file}"], "exists and is not a folder"),
    (["--root", "{missing}"], "root not found"),
])
def test_the_command_stops_its_early_workers_on_a_user_error_with_one_line(tmp_path, capsys, flags, words):
    afile = tmp_path / "a-file"
    afile.write_text("not a folder")
    values = {"file": str(afile), "missing": str(tmp_path / "missing")}
    args = ["render", "--dataset", "behave", "--frames", "8", "--shard-size", "4", "--workers", "2",
            "--out", str(tmp_path / "out"), *(f.format(**values) for f in flags)]
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    stderr = capsys.readouterr().err
    assert exit_info.value.code == 2
    assert stderr.startswith("hoilgen: error:") and stderr.count("\n") == 1 and words in stderr, stderr
    assert not multiprocessing.active_children()
    assert afile.read_text() == "not a folder"
