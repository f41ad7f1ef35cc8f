"""Running a render: the output folder, ``--part`` slices, ``--resume``, a ``spawn`` process pool, progress.

Shard ``i`` of a render is written to ``OUT/shard-{i:05d}.zarr``; part ``K/N`` renders shards
``K-1, K-1+N, K-1+2N, ...`` so any number of machines can share one folder. A shard appears
under its final name only when complete (:class:`hoilgen.shards.ShardWriter`), so after an
interruption (even SIGKILL) ``--resume`` keeps every complete shard that validates and carries
this render's settings, removes partial ones, and renders the rest: the result is exactly what an
uninterrupted run gives. ``--workers W`` renders in this process and ``W - 1`` ``spawn``-ed ones
(Open3D hangs across ``fork``; :mod:`hoilgen.worker_pool`), started before the planning so their
start-up overlaps it; ``--executor ray`` runs Ray tasks (:mod:`hoilgen.ray_executor`). Either way a
shard's bytes depend only on the configuration and its index. ``--out`` may be an object-store URL:
the same rules over a bucket prefix (:mod:`hoilgen.bucket_out`), leases instead of locks (:mod:`hoilgen.bucket_lock`).

The output folder:

* Everything is checked (dataset, sensor, flags, the source's frames) before ``--out`` is created.
* Locks (``flock``, released by the OS when the last process holding them dies, so a killed render leaves
  no stale lock): a whole render holds ``OUT/.hoil-render.lock`` exclusively; part ``K/N`` holds it shared
  plus ``OUT/.hoil-render-part-K-of-N.lock`` exclusively, and refuses to run beside a part of another
  ``N`` (their shards overlap). So parts of one array run side by side, a second render of the same
  part or a whole render beside any part ends in one line. Workers get the locks' descriptors before their
  first shard: a killed parent's folder stays locked until its last worker has gone.
* hoilgen deletes only what it wrote: a ``shard-NNNNN.zarr`` folder whose ``zarr.json`` says format
  ``hoil-shard`` and that holds only a shard's files, or its own ``.shard-NNNNN.zarr.PID-TOKEN.partial``
  (``.replaced``: an old shard moved aside during a swap). Anything else there, or any symbolic link,
  is refused with one line before anything is touched. Holding the lock of a shard's part proves no
  live process writes its partials, so ``--resume`` and ``--overwrite`` may remove them.
* ``--overwrite`` and ``--resume`` replace an old shard only once its successor is complete (rename the
  old aside, the new in, delete the old); shards beyond the new render's count go only at the end of a
  successful ``--overwrite``. A failed or interrupted run keeps every old shard not yet replaced.
* SIGINT / SIGTERM (under :func:`hoilgen.console.interruptible`) stop every worker within seconds,
  remove this run's partials and end in one line with exit status 130 / 143. Workers ignore SIGINT
  (the parent stops them) and exit by themselves when their parent dies.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import shutil
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from hoilgen import __version__, bucket_out, render, storage
from hoilgen.bucket_lock import BucketLease
from hoilgen.errors import Interrupted, UserError
from hoilgen.plan import RenderConfig, RunOptions, ShardPlan, open_sensor, open_source, plan_shards, resolve_backend
from hoilgen.shard_names import format_in, parse, shard_holds, shard_name
from hoilgen.shards import FORMAT, json_ready, open_shard, validate_shard
from hoilgen.sources.base import Source
from hoilgen.shard_renderer import Renderer, ShardTask
from hoilgen.worker_pool import WorkerPool, start_workers
from hoilgen.worker_pool import child_environment as _child_environment  # noqa: F401  (tests/bench/render.py)

LOCK_NAME = ".hoil-render.lock"
PART_LOCK_PATTERN = re.compile(r"^\.hoil-render-part-(\d+)-of-(\d+)\.lock$")


@dataclass
class RenderSummary:
    """What a finished render reports."""

    out: storage.Target
    shards: list[storage.Target]
    kept: int
    written: int
    skipped: dict[str, int]
    points_per_frame: tuple[int, float, int] | None
    elapsed: float
    frames_planned: int
    rendered: int  # frames rendered by this run (written or skipped), kept shards not counted

    @property
    def frames_per_second(self) -> float:
        return self.rendered / self.elapsed if self.elapsed > 0 else 0.0


def generator_attr(config: RenderConfig, plan: ShardPlan, n_shards: int) -> dict[str, Any]:
    """The shard's ``generator`` attribute: package, version, seed, resolved configuration, its place."""
    return json_ready({
        "package": "hoilgen",
        "version": __version__,
        "seed": config.seed,
        "config": config.to_dict(),
        "shard": {"index": plan.index, "count": n_shards, "first_frame": plan.index * config.shard_size,
                  "frames": plan.n_frames},
    })


def run_render(
    config: RenderConfig,
    options: RunOptions,
    on_progress: Callable[[int], None] | None = None,
    on_start: Callable[[int], None] | None = None,
    pool: WorkerPool | None = None,
) -> RenderSummary:
    """Render ``config`` into ``options.out``. Once every check has passed, ``on_start(n)`` gets the
    number of frames this run covers (this part's, kept shards included); ``on_progress(n)`` is called
    as frames finish (kept shards count at once). ``pool``: the workers the caller started with
    :func:`hoilgen.worker_pool.start_workers` (else they are started here, first, so they prepare while
    this process plans). An :class:`Interrupted` raised inside (see :func:`hoilgen.console.interruptible`)
    stops the workers and comes back saying how far the render got."""
    start = time.perf_counter()
    with contextlib.nullcontext(pool) if pool is not None else start_workers(config, options) as pool:
        return _render(config, options, on_progress, on_start, pool, start)


def _render(
    config: RenderConfig,
    options: RunOptions,
    on_progress: Callable[[int], None] | None,
    on_start: Callable[[int], None] | None,
    pool: WorkerPool | None,
    start: float,
) -> RenderSummary:
    sensor = open_sensor(config)
    config = replace(config, backend=resolve_backend(config.backend))
    source = open_source(config)
    plans = plan_shards(source.sequences(), config.frames, config.shard_size)
    if not plans:
        raise UserError(f"{config.dataset}: the source has no frames to render (check --root and the selection)")
    k, n = options.part
    mine = [p for p in plans if p.index % n == k - 1]
    generators = {p.index: generator_attr(config, p, len(plans)) for p in mine}
    out = options.out
    bucket = bucket_out.prepare(out) if isinstance(out, str) else None
    if bucket is None:
        out = _prepare_out(out)
        if options.executor == "ray":
            out = out.resolve()  # Ray workers need not share this process's working directory
    with _render_lock(out, k, n) if bucket is None else _bucket_lease(bucket, k, n) as lock:
        if pool is not None:
            pool.hand_locks(lock.fds)
        shards = (_claim_leftovers(out, k, n, options) if bucket is None
                  else bucket_out.claim_leftovers(bucket, k, n, options))
        kept = _keep_complete(out, mine, generators) if options.resume else set()
        todo = [p for p in mine if p.index not in kept]
        tasks = [ShardTask(config, sensor.to_dict(), p, storage.join(out, shard_name(p.index)), generators[p.index],
                           replace=p.index in shards) for p in todo]
        if on_start:
            on_start(sum(p.n_frames for p in mine))
        if on_progress:
            on_progress(sum(p.n_frames for p in mine if p.index in kept))
        finished: list[int] = []
        remove_partials = (partial(_remove_partials, out) if bucket is None
                           else partial(bucket_out.remove_partials, bucket))
        try:
            stats = _run_tasks(tasks, options, on_progress, source, pool, finished)
        except BaseException as exc:
            remove_partials({p.index for p in todo})
            if isinstance(exc, Interrupted):
                complete = [t for i, t in enumerate(tasks) if i in finished or (not t.replace and _exists(t.path))]
                raise Interrupted(exc.signum, _interrupted_line(out, len(kept) + len(complete), len(mine),
                                                                options.overwrite)) from None
            raise
        remove_partials({p.index for p in todo})  # a worker lost mid-shard (the task retried) leaves one
        if options.overwrite:
            wanted = {p.index for p in mine}
            for index in sorted(set(shards) - wanted):
                if bucket is None:
                    shutil.rmtree(shards[index])
                else:
                    bucket.remove(storage.name_of(shards[index]))

    skipped: Counter = Counter()
    points = [s.points for s in stats]
    for s in stats:
        skipped.update(s.skipped)
    kept_frames = 0
    for index in sorted(kept):
        shard = open_shard(storage.join(out, shard_name(index)))
        points.append(np.diff(shard.offsets).astype(np.int32))
        skipped.update({str(r): int(c) for r, c in shard.attrs.get("skipped", {}).items()})
        kept_frames += shard.n_frames
    counts = np.concatenate(points) if points else np.zeros(0, np.int32)
    summary_points = (int(counts.min()), float(np.median(counts)), int(counts.max())) if counts.size else None
    return RenderSummary(
        out=out,
        shards=[storage.join(out, shard_name(p.index)) for p in mine],
        kept=len(kept),
        written=sum(s.written for s in stats) + kept_frames,
        skipped=dict(sorted(skipped.items())),
        points_per_frame=summary_points,
        elapsed=time.perf_counter() - start,
        frames_planned=sum(p.n_frames for p in mine),
        rendered=sum(s.written + sum(s.skipped.values()) for s in stats),
    )


def _interrupted_line(out: storage.Target, done: int, total: int, overwrite: bool) -> str:
    if overwrite:
        return (f"interrupted: {done} of {total} shards replaced in {out}, the others still hold the old "
                "render; rerun with --overwrite to finish")
    return f"interrupted: {done} of {total} shards complete in {out}; rerun with --resume to continue"


def _prepare_out(out: Path) -> Path:
    """Create ``out`` if needed and prove it is writable; a clear error otherwise."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise UserError(f"cannot write to --out {out}: {exc.strerror or exc}") from None
    return out


class _Locks:
    """Open, ``flock``-ed lock files (their descriptors go to the workers too: :meth:`WorkerPool.hand_locks`)."""

    def __init__(self, fds: list[int]) -> None:
        self.fds = fds

    def close(self) -> None:
        for fd in self.fds:
            os.close(fd)
        self.fds = []


@contextlib.contextmanager
def _bucket_lease(bucket: storage.Bucket, k: int, n: int) -> Iterator[_Locks]:
    """Hold part ``k/n``'s lease on an object-store prefix (:mod:`hoilgen.bucket_lock`) for the block; no
    file locks for workers to inherit."""
    with BucketLease(bucket, k, n):
        yield _Locks([])


@contextlib.contextmanager
def _render_lock(out: Path, k: int, n: int) -> Iterator[_Locks]:
    """Hold ``out``'s render locks for the block (see the module docstring); one line if another render has them."""
    locks = _Locks([])
    busy = f"another render is writing into {out}"
    try:
        whole = n == 1
        locks.fds.append(_lock_file(out / LOCK_NAME, fcntl.LOCK_EX if whole else fcntl.LOCK_SH,
                                    f"{busy}; wait for it to end or choose another --out"))
        if not whole:
            locks.fds.append(_lock_file(out / f".hoil-render-part-{k}-of-{n}.lock", fcntl.LOCK_EX,
                                        f"{busy} as --part {k}/{n}; wait for it to end or choose another --out"))
            for entry in sorted(out.iterdir()):
                match = PART_LOCK_PATTERN.match(entry.name)
                if match and int(match.group(2)) != n and _locked(entry):
                    raise UserError(f"{busy} as --part {match.group(1)}/{match.group(2)}: parts of a different N "
                                    f"overlap --part {k}/{n}; use one N for every part of a render")
        yield locks
    finally:
        locks.close()


def _lock_file(path: Path, mode: int, busy: str) -> int:
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    except OSError as exc:
        raise UserError(f"cannot open the lock file {path}: {exc.strerror or exc}") from None
    try:
        fcntl.flock(fd, mode | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise UserError(busy) from None
    return fd


def _locked(path: Path) -> bool:
    """Whether some process holds ``path`` exclusively (the probe takes no lock that blocks a reader)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def _own_entries(out: Path, k: int, n: int) -> list[tuple[Path, int, str]]:
    """``(path, index, kind)`` of the shards (``kind`` "shard") and partial or moved-aside shards
    ("partial", "replaced") in ``out`` that belong to part ``k/n`` (index = k-1 mod n)."""
    found = []
    for entry in sorted(out.iterdir()):
        parsed = parse(entry.name)
        if parsed and parsed[0] % n == k - 1:
            found.append((entry, *parsed))
    return found


def _claim_leftovers(out: Path, k: int, n: int, options: RunOptions) -> dict[int, Path]:
    """Check what this part finds in ``out`` and tidy it for ``--resume`` / ``--overwrite``: a shard moved
    aside by a swap that was cut short goes back in place, dead renders' partials go. Returns this part's
    shards by index. Refuses (before touching anything) what hoilgen did not write."""
    leftovers = _own_entries(out, k, n)
    for path, _, kind in leftovers:
        problem = _not_ours(path, partial=kind == "partial")
        if problem:
            raise UserError(f"{problem}; hoilgen deletes only what it wrote: move it out of {out} or use another --out")
    if leftovers and not (options.resume or options.overwrite):
        raise UserError(
            f"{out} already holds shards of a render ({leftovers[0][0].name}, ...); "
            "pass --resume to continue it or --overwrite to replace it"
        )
    for path, index, kind in leftovers:
        final = out / shard_name(index)
        if kind == "replaced" and not os.path.lexists(final):
            os.rename(path, final)
        elif kind != "shard":
            shutil.rmtree(path)
    return {index: path for path, index, kind in _own_entries(out, k, n) if kind == "shard"}


def _not_ours(path: Path, partial: bool) -> str | None:
    """Why ``path`` is not a shard hoilgen wrote (or, ``partial``, one it was writing); ``None`` if it is.
    Nothing is followed: any symbolic link inside, any name a shard does not hold, disqualifies. A partial
    may have been cut off anywhere, so its ``zarr.json`` may be missing or incomplete, but never foreign."""
    if path.is_symlink():
        return f"{path} is a symbolic link, not a hoil shard"
    if not path.is_dir():
        return f"{path} is not a hoil shard (not a folder)"
    try:
        found = _format_of(path / "zarr.json")
        if found != FORMAT and not (partial and found is None):
            return f"{path} is not a hoil shard (its zarr.json does not say format {FORMAT!r})"
        for dirpath, dirnames, filenames in os.walk(path, onerror=_raise):
            parts = Path(dirpath).relative_to(path).parts
            for name in dirnames + filenames:
                entry = Path(dirpath, name)
                if entry.is_symlink():
                    return f"{path} is not a hoil shard: {entry.relative_to(path)} is a symbolic link"
                if not (entry.is_dir() or entry.is_file()) or not shard_holds(parts + (name,), entry.is_dir()):
                    return f"{path} is not a hoil shard: it holds {entry.relative_to(path)}"
    except OSError as exc:
        return f"{path} cannot be checked: {exc.strerror or exc}"
    return None


def _format_of(path: Path) -> str | None:
    """The ``format`` attribute a group's ``zarr.json`` states; ``None`` if it is missing or says none,
    ``""`` if it is not a Zarr group's (or is a link)."""
    if not os.path.lexists(path):
        return None
    if path.is_symlink() or not path.is_file():
        return ""
    return format_in(path.read_bytes())


def _raise(exc: OSError) -> None:
    raise exc


def _remove_partials(out: Path, indices: set[int]) -> None:
    """Remove the partials of ``indices`` (this render holds their lock, so their writers are gone)."""
    for path, index, kind in _own_entries(out, 1, 1):
        if kind == "partial" and index in indices and _not_ours(path, partial=True) is None:
            shutil.rmtree(path, ignore_errors=True)


def _keep_complete(out: storage.Target, mine: list[ShardPlan], generators: dict[int, dict[str, Any]]) -> set[int]:
    """Indices of complete shards to keep. A complete shard of other settings is an error (mixing renders
    would corrupt the dataset); an invalid one, or one of another frame range, is redone (and replaced
    only once its successor is complete)."""
    kept = set()
    for plan in mine:
        path = storage.join(out, shard_name(plan.index))
        if not _exists(path) or validate_shard(path):
            continue
        stored = open_shard(path).attrs.get("generator", {})
        want = generators[plan.index]
        if _settings(stored) != _settings(want):
            raise UserError(
                f"{path} was rendered with other settings than this command's; "
                "use --overwrite to replace that render, or another --out"
            )
        if stored.get("shard") == want["shard"]:
            kept.add(plan.index)
    return kept


def _settings(generator: dict[str, Any]) -> dict[str, Any]:
    """The parts of a generator attribute that must agree for shards to belong to one render
    (``frames`` may grow between runs: shards whose range is unchanged stay valid)."""
    config = dict(generator.get("config", {}))
    config.pop("frames", None)
    return {"version": generator.get("version"), "config": config}


def _exists(path: storage.Target) -> bool:
    """Whether a shard is at ``path``: anything at a local path, a published shard in a bucket."""
    if isinstance(path, Path):
        return path.exists()
    bucket, name = storage.open_bucket(path.rsplit("/", 1)[0]), storage.name_of(path)
    return bucket.has(f"{name}/{storage.ROOT_METADATA}")


def _run_tasks(
    tasks: list[ShardTask],
    options: RunOptions,
    on_progress: Callable[[int], None] | None,
    source: Source,
    pool: WorkerPool | None,
    finished: list[int],
) -> list[render.ShardStats]:
    """Render every task: as Ray tasks (``--executor ray``, :mod:`hoilgen.ray_executor`); else in this process
    (with its already open ``source``), beside the ``pool``'s workers if there is one. The position of each
    task done is appended to ``finished``."""
    if not tasks:
        return []
    if options.executor == "ray":
        from hoilgen import ray_executor  # Ray is an optional extra, and heavy to import

        return ray_executor.run_on_ray(tasks, options.ray_address, on_progress, finished)
    renderer = Renderer(tasks[0].config, source)
    if pool is not None:
        return pool.run(tasks, renderer, on_progress, finished)
    stats = []
    for task in tasks:
        stats.append(renderer(task, on_progress))
        finished.append(len(stats) - 1)
    return stats
