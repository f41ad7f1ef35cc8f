"""The render's output folder under attack: foreign ``shard-*.zarr`` folders, symlinks, a second render,
a full disk, a failing ``--overwrite``, stale partials. hoilgen deletes only what it wrote, replaces a
shard only once its successor is complete, and locks ``--out`` against a second render."""

import errno
import fcntl
import json
import os
from pathlib import Path

import pytest

from hoilgen import shards
from hoilgen.cli import main
from hoilgen.shards import open_shard, validate_shard


def _run(argv, capsys):
    """Run the CLI in-process; (exit status, stdout, stderr)."""
    with pytest.raises(SystemExit) as exit_info:
        main([str(a) for a in argv])
    out = capsys.readouterr()
    return exit_info.value.code, out.out, out.err


def _args(out, *extra, frames=4):
    return ["render", "--dataset", "behave", "--frames", str(frames), "--shard-size", "2", "--out", out,
            "--range-min", "5", "--range-max", "8", *extra]


def _snapshot(root: Path) -> dict[str, object]:
    """Every file's bytes and every link's target under ``root`` (links not followed), hoilgen's locks aside."""
    found: dict[str, object] = {}
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            if name.startswith(".hoil-render") and name.endswith(".lock"):
                continue
            key = str(path.relative_to(root))
            if path.is_symlink():
                found[key] = ("link", os.readlink(path))
            elif path.is_file():
                found[key] = path.read_bytes()
    return found


def visible(stderr: str) -> str:
    """What a terminal shows of ``stderr``: the progress bar (``\r``-redrawn, cleared on close) overwritten."""
    return stderr.rsplit("\r", 1)[-1] if "\n" not in stderr.rsplit("\r", 1)[0] else stderr


def _one_error_line(code, stderr, *words):
    assert code == 2, stderr
    stderr = visible(stderr)
    assert stderr.startswith("hoilgen: error:") and stderr.count("\n") == 1, stderr
    assert "Traceback" not in stderr
    for word in words:
        assert word in stderr, stderr


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """A finished 2-shard render (seed 0), copied by tests that change it."""
    out = tmp_path_factory.mktemp("rendered") / "run"
    with pytest.raises(SystemExit) as exit_info:
        main([str(a) for a in _args(out)])
    assert exit_info.value.code == 0
    return out


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst, symlinks=True, ignore=shutil.ignore_patterns(".hoil-render*.lock"))
    return dst


@pytest.mark.parametrize("flag", [[], ["--resume"], ["--overwrite"]])
def test_a_users_folder_named_like_a_shard_is_never_deleted(tmp_path, capsys, flag):
    out = tmp_path / "run"
    thesis = out / "shard-00000.zarr" / "thesis.tex"
    thesis.parent.mkdir(parents=True)
    thesis.write_text("\\documentclass{book} years of work")
    code, _, stderr = _run(_args(out, *flag), capsys)
    _one_error_line(code, stderr, "shard-00000.zarr")
    assert thesis.read_text() == "\\documentclass{book} years of work"
    assert not (out / "shard-00001.zarr").exists()


@pytest.mark.parametrize("flag", ["--resume", "--overwrite"])
def test_a_shard_holding_a_users_file_is_not_a_shard(tmp_path, capsys, rendered, flag):
    out = _copy(rendered, tmp_path / "run")
    (out / "shard-00001.zarr" / "frames" / "notes.txt").write_text("mine")
    before = _snapshot(out)
    code, _, stderr = _run(_args(out, flag, "--seed", "3"), capsys)
    _one_error_line(code, stderr, "shard-00001.zarr", "not a hoil shard")
    assert _snapshot(out) == before


def test_a_foreign_zarr_group_is_not_a_shard(tmp_path, capsys):
    out = tmp_path / "run"
    group = out / "shard-00000.zarr"
    group.mkdir(parents=True)
    (group / "zarr.json").write_text(json.dumps({"zarr_format": 3, "node_type": "group",
                                                 "attributes": {"format": "their-format"}}))
    before = _snapshot(out)
    code, _, stderr = _run(_args(out, "--overwrite"), capsys)
    _one_error_line(code, stderr, "shard-00000.zarr", "not a hoil shard")
    assert _snapshot(out) == before


@pytest.mark.parametrize("flag", ["--resume", "--overwrite"])
def test_a_symlinked_shard_is_never_followed(tmp_path, capsys, rendered, flag):
    elsewhere = _copy(rendered / "shard-00000.zarr", tmp_path / "precious.zarr")
    (elsewhere / "frames" / "seed" / "c" / "0").write_bytes(b"damaged: --resume would redo it")
    out = tmp_path / "run"
    out.mkdir()
    (out / "shard-00000.zarr").symlink_to(elsewhere, target_is_directory=True)
    before, target = _snapshot(out), _snapshot(elsewhere)
    code, _, stderr = _run(_args(out, flag, "--seed", "3"), capsys)
    _one_error_line(code, stderr, "shard-00000.zarr", "symbolic link")
    assert _snapshot(out) == before and _snapshot(elsewhere) == target


@pytest.mark.parametrize("flag", ["--resume", "--overwrite"])
def test_a_symlink_inside_a_shard_is_never_followed(tmp_path, capsys, rendered, flag):
    out = _copy(rendered, tmp_path / "run")
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "data.bin").write_bytes(b"\x00user bytes")
    chunk_dir = out / "shard-00001.zarr" / "points" / "xyz" / "c"
    import shutil

    shutil.rmtree(chunk_dir)
    chunk_dir.symlink_to(precious, target_is_directory=True)
    before, target = _snapshot(out), _snapshot(precious)
    code, _, stderr = _run(_args(out, flag, "--seed", "3"), capsys)
    _one_error_line(code, stderr, "shard-00001.zarr", "symbolic link")
    assert _snapshot(out) == before and _snapshot(precious) == target


@pytest.mark.parametrize("name, words", [
    ("shard-00000.zarr", ["shard-00000.zarr", "not a folder"]),  # a user's file
    (".shard-00000.zarr.partial", [".shard-00000.zarr.partial", "symbolic link"]),
    (".hoil-render.lock", ["lock file", ".hoil-render.lock"]),
])
def test_odd_entries_in_out_are_refused_untouched(tmp_path, capsys, name, words):
    out = tmp_path / "run"
    out.mkdir()
    precious = tmp_path / "precious.txt"
    precious.write_text("user bytes")
    if name.startswith("shard-"):
        (out / name).write_text("user bytes")
    else:
        (out / name).symlink_to(precious)
    code, _, stderr = _run(_args(out, "--resume"), capsys)
    _one_error_line(code, stderr, *words)
    assert precious.read_text() == "user bytes" and (out / name).read_text() == "user bytes"
    assert not list(out.glob("shard-0000[1-9].zarr"))


def test_a_partial_holding_a_users_file_is_not_hoils(tmp_path, capsys, rendered):
    out = _copy(rendered, tmp_path / "run")
    partial = out / ".shard-00001.zarr.partial"
    partial.mkdir()
    (partial / "diary.txt").write_text("not hoil's")
    before = _snapshot(out)
    code, _, stderr = _run(_args(out, "--resume"), capsys)
    _one_error_line(code, stderr, ".shard-00001.zarr.partial")
    assert _snapshot(out) == before


def test_a_dead_renders_partials_are_cleaned_by_resume(tmp_path, capsys, rendered):
    out = _copy(rendered, tmp_path / "run")
    import shutil

    for name in (".shard-00001.zarr.partial", ".shard-00001.zarr.4242-0123abcd.partial"):
        shutil.copytree(out / "shard-00001.zarr", out / name)
        (out / name / "zarr.json").unlink()  # killed before its attributes were written
    shutil.rmtree(out / "shard-00001.zarr")
    code, stdout, stderr = _run(_args(out, "--resume"), capsys)
    assert code == 0, stderr
    assert "1 shard(s) kept" in stdout
    assert sorted(p.name for p in out.iterdir() if not p.name.endswith(".lock")) == [
        "shard-00000.zarr", "shard-00001.zarr"]
    assert validate_shard(out / "shard-00001.zarr") == []


def test_a_shard_moved_aside_by_a_killed_swap_is_restored(tmp_path, capsys, rendered):
    out = _copy(rendered, tmp_path / "run")
    before = _snapshot(out / "shard-00001.zarr")
    os.rename(out / "shard-00001.zarr", out / ".shard-00001.zarr.4242-0123abcd.replaced")
    code, stdout, stderr = _run(_args(out, "--resume"), capsys)
    assert code == 0, stderr
    assert "2 shard(s) kept" in stdout
    assert _snapshot(out / "shard-00001.zarr") == before
    assert not [p for p in out.iterdir() if p.name.startswith(".shard")]


def test_a_failed_overwrite_keeps_every_old_shard_not_yet_replaced(tmp_path, capsys, monkeypatch):
    """Disk full while the second new shard is written: one line, its partial gone, the first shard new,
    the others (including those beyond the new render's count) exactly the old render."""
    out = tmp_path / "run"
    assert _run(_args(out, frames=8), capsys)[0] == 0
    old = {p.name: _snapshot(p) for p in out.glob("shard-*.zarr")}
    assert len(old) == 4
    real = shards.ShardWriter._flush_frames
    calls = []

    def flush_frames(self):
        calls.append(self.path.name)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self)

    monkeypatch.setattr(shards.ShardWriter, "_flush_frames", flush_frames)
    code, _, stderr = _run(_args(out, "--overwrite", "--seed", "5", frames=6), capsys)
    _one_error_line(code, stderr, "disk full", "shard-00001.zarr")
    assert open_shard(out / "shard-00000.zarr").attrs["generator"]["seed"] == 5
    for name in ("shard-00001.zarr", "shard-00002.zarr", "shard-00003.zarr"):
        assert _snapshot(out / name) == old[name]
    assert not [p for p in out.iterdir() if p.name.startswith(".shard")]

    monkeypatch.setattr(shards.ShardWriter, "_flush_frames", real)
    code, stdout, stderr = _run(_args(out, "--overwrite", "--seed", "5", frames=6), capsys)
    assert code == 0, stderr
    assert sorted(p.name for p in out.glob("shard-*")) == ["shard-00000.zarr", "shard-00001.zarr",
                                                           "shard-00002.zarr"]
    assert all(open_shard(p).attrs["generator"]["seed"] == 5 for p in out.glob("shard-*"))


def _hold(path: Path, mode: int):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, mode | fcntl.LOCK_NB)
    return fd


def test_a_second_render_into_a_locked_folder_ends_in_one_line(tmp_path, capsys):
    out = tmp_path / "run"
    fd = _hold(out / ".hoil-render.lock", fcntl.LOCK_EX)
    try:
        for flag in ([], ["--resume"], ["--overwrite"], ["--part", "1/2"]):
            code, _, stderr = _run(_args(out, *flag), capsys)
            _one_error_line(code, stderr, str(out), "another render")
    finally:
        os.close(fd)
    assert sorted(p.name for p in out.iterdir()) == [".hoil-render.lock"]
    assert _run(_args(out), capsys)[0] == 0


def test_parts_of_one_array_run_side_by_side_but_exclude_a_whole_render(tmp_path, capsys):
    out = tmp_path / "run"
    shared = _hold(out / ".hoil-render.lock", fcntl.LOCK_SH)  # as a running part holds it
    part = _hold(out / ".hoil-render-part-1-of-2.lock", fcntl.LOCK_EX)
    try:
        code, _, stderr = _run(_args(out), capsys)
        _one_error_line(code, stderr, str(out), "another render")
        code, _, stderr = _run(_args(out, "--part", "1/2"), capsys)
        _one_error_line(code, stderr, str(out), "another render", "1/2")
        code, _, stderr = _run(_args(out, "--part", "1/3"), capsys)  # overlaps part 1/2 at shard 0
        _one_error_line(code, stderr, str(out), "another render")
        code, stdout, stderr = _run(_args(out, "--part", "2/2"), capsys)
        assert code == 0, stderr
        assert sorted(p.name for p in out.glob("shard-*")) == ["shard-00001.zarr"]
    finally:
        os.close(part)
        os.close(shared)


@pytest.mark.parametrize("extra", [["--dataset", "nosuch"], ["--sensor", "no-such-sensor"], ["--part", "3/2"],
                                   ["--workers", "0"], ["--resume", "--overwrite"], ["--backend", "gpu"]])
def test_a_rejected_command_leaves_no_trace_in_out(tmp_path, capsys, extra):
    out = tmp_path / "new" / "run"
    code, _, stderr = _run(_args(out, *extra), capsys)
    _one_error_line(code, stderr)
    assert not (tmp_path / "new").exists()


@pytest.mark.slow
def test_the_losing_render_of_a_race_ends_in_one_line(tmp_path):
    """Two real renders into one folder: while the first is at work (frozen with SIGSTOP, so the race cannot
    end by itself), a second one, and a part render beside it, stop at once with one line naming the folder;
    the first then finishes untouched."""
    import signal
    import subprocess
    import sys
    import time

    code = "import sys; from hoilgen.cli import main; main(sys.argv[1:])"
    out = tmp_path / "run"
    args = [sys.executable, "-c", code, "render", "--dataset", "behave", "--frames", "8", "--shard-size", "1",
            "--out", str(out), "--range-min", "5", "--range-max", "8", "--workers", "2"]
    repo = Path(__file__).resolve().parents[2]
    first = subprocess.Popen(args, cwd=repo, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while not list(out.glob(".shard-*.partial")) and not list(out.glob("shard-*.zarr")):
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        os.killpg(first.pid, signal.SIGSTOP)
        for extra in (["--resume"], ["--overwrite"], ["--part", "1/2", "--resume"]):
            second = subprocess.run(args + extra, cwd=repo, capture_output=True, text=True, timeout=120)
            _one_error_line(second.returncode, second.stderr, "another render", str(out))
        os.killpg(first.pid, signal.SIGCONT)
        assert first.wait(timeout=300) == 0
    finally:
        if first.poll() is None:
            os.killpg(first.pid, signal.SIGKILL)
            first.wait()
    assert sorted(p.name for p in out.glob("shard-*")) == [f"shard-{i:05d}.zarr" for i in range(8)]
    assert all(validate_shard(p) == [] for p in out.glob("shard-*"))
