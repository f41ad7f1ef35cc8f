"""A render stopped from outside: Ctrl-C (SIGINT), SIGTERM, SIGKILL of the parent. Every worker stops
within seconds, the parent prints one line and exits 130 / 143, only partials that ``--resume`` cleans
are left, and ``--resume`` then gives the bytes of an uninterrupted render."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hoilgen import shards
from hoilgen.cli import main
from hoilgen.errors import Interrupted
from hoilgen.shards import open_shard, validate_shard
from tests.faults.test_output_folder import visible

REPO = Path(__file__).resolve().parents[2]
CODE = "import sys; from hoilgen.cli import main; main(sys.argv[1:])"
ARGS = ["render", "--dataset", "behave", "--frames", "24", "--shard-size", "1", "--range-min", "5",
        "--range-max", "8"]



def _start(out: Path, *extra: str) -> subprocess.Popen:
    """The render in a new session (as a shell job); stderr as bytes, so tqdm's ``\r`` stays a ``\r``."""
    return subprocess.Popen([sys.executable, "-c", CODE, *ARGS, "--out", str(out), *extra], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)


def _children(pid: int) -> set[int]:
    found = set()
    for task in Path(f"/proc/{pid}/task").glob("*/children"):
        found.update(int(c) for c in task.read_text().split())
    return found


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _wait_for_shard(proc: subprocess.Popen, out: Path, spawned: int) -> set[int]:
    """Wait until a shard is complete (and ``spawned`` children run: ``--workers W`` spawns W - 1 beside the
    parent, which renders too); the children's pids."""
    deadline = time.monotonic() + 180
    children: set[int] = set()
    while not list(out.glob("shard-*.zarr")) or len(children) < spawned:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline
        children |= _children(proc.pid)
        time.sleep(0.02)
    return children


def _stopped(proc: subprocess.Popen, sig: int, children: set[int], to_group: bool,
             within: float = 10) -> tuple[int, str]:
    (os.killpg if to_group else os.kill)(proc.pid, sig)
    start = time.monotonic()
    try:
        _, stderr = proc.communicate(timeout=within)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise AssertionError(f"the render did not stop within {within:g} s") from None
    while any(_alive(c) for c in children) and time.monotonic() < start + 10:
        time.sleep(0.05)
    assert not [c for c in children if _alive(c)], "workers still running"
    return proc.returncode, stderr.decode()


def _assert_resume_equals_clean(out: Path, tmp_path: Path) -> None:
    leftovers = [p.name for p in out.iterdir() if not p.name.startswith(".hoil-render")]
    assert all(name.startswith("shard-") or name.endswith(".partial") for name in leftovers), leftovers
    resumed = subprocess.run([sys.executable, "-c", CODE, *ARGS, "--out", str(out), "--resume", "--workers", "2"],
                             cwd=REPO, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    clean = tmp_path / "clean"
    done = subprocess.run([sys.executable, "-c", CODE, *ARGS, "--out", str(clean)], cwd=REPO,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    names = sorted(p.name for p in clean.glob("shard-*.zarr"))
    assert len(names) == 24
    assert names == sorted(p.name for p in out.iterdir() if not p.name.startswith(".hoil-render"))
    for name in names:
        a, b = open_shard(out / name), open_shard(clean / name)
        x, y = a.frames(0, a.n_frames), b.frames(0, b.n_frames)
        assert x.keys() == y.keys()
        for key in x:
            np.testing.assert_array_equal(x[key], y[key])
        assert a.attrs == b.attrs


@pytest.mark.slow
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_every_worker_with_one_line(tmp_path, sig, status):
    out = tmp_path / "run"
    proc = _start(out, "--workers", "3")
    children = _wait_for_shard(proc, out, 2)
    code, stderr = _stopped(proc, sig, children, to_group=sig == signal.SIGINT)  # Ctrl-C reaches the group
    assert code == status, stderr
    stderr = visible(stderr)
    assert stderr.count("\n") == 1 and "Traceback" not in stderr, stderr
    assert stderr.startswith("hoilgen: interrupted:") and "of 24 shards complete" in stderr
    assert "--resume" in stderr
    _assert_resume_equals_clean(out, tmp_path)


@pytest.mark.slow
def test_ctrl_c_with_one_worker_prints_the_line(tmp_path):
    out = tmp_path / "run"
    proc = _start(out)
    _wait_for_shard(proc, out, 0)
    code, stderr = _stopped(proc, signal.SIGINT, set(), to_group=True)
    assert code == 130, stderr
    stderr = visible(stderr)
    assert stderr.count("\n") == 1 and stderr.startswith("hoilgen: interrupted:"), stderr
    assert not [p for p in out.iterdir() if p.name.startswith(".shard")]


@pytest.mark.slow
def test_workers_of_a_killed_parent_stop(tmp_path):
    out = tmp_path / "run"
    proc = _start(out, "--workers", "3")
    children = _wait_for_shard(proc, out, 2)
    assert len(children) >= 2
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 8
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [c for c in children if _alive(c)], "workers outlived their parent"
    _assert_resume_equals_clean(out, tmp_path)


def test_a_signal_inside_a_shard_drops_its_partial_and_ends_in_one_line(tmp_path, capsys, monkeypatch):
    """In-process: the signal (as :func:`hoilgen.console.interruptible` raises it) lands while shard 1 is written."""
    real = shards.ShardWriter.add

    def add(self, record):
        if self.path.name == "shard-00001.zarr":
            raise Interrupted(signal.SIGTERM)
        real(self, record)

    monkeypatch.setattr(shards.ShardWriter, "add", add)
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exit_info:
        main(["render", "--dataset", "behave", "--frames", "4", "--shard-size", "2", "--range-min", "5",
              "--range-max", "8", "--out", str(out)])
    stderr = visible(capsys.readouterr().err)
    assert exit_info.value.code == 143
    assert stderr == f"hoilgen: interrupted: 1 of 2 shards complete in {out}; rerun with --resume to continue\n"
    assert sorted(p.name for p in out.iterdir()) == [".hoil-render.lock", "shard-00000.zarr"]
    assert validate_shard(out / "shard-00000.zarr") == []


def _session_render_tasks(session: int) -> list[int]:
    """Ray workers of the render started as session leader ``session`` still executing a shard."""
    found = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and b"ray::render_task" in (entry / "cmdline").read_bytes():
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[3]) == session:
                    found.append(int(entry.name))
        except (OSError, ValueError):
            continue
    return found


@pytest.mark.slow
def test_ctrl_c_stops_a_ray_render_with_one_line(tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "run"
    proc = _start(out, "--executor", "ray")
    _wait_for_shard(proc, out, 0)
    code, stderr = _stopped(proc, signal.SIGINT, set(), to_group=True, within=60)  # Ray's shutdown takes seconds
    stderr = visible(stderr)
    assert code == 130, stderr[-3000:]
    assert stderr.count("\n") == 1 and stderr.startswith("hoilgen: interrupted:") and "--resume" in stderr, stderr
    assert not _session_render_tasks(proc.pid), "Ray workers still render"
    _assert_resume_equals_clean(out, tmp_path)
