"""Running a render: the output folder, ``--part`` slices, ``--resume``, a ``spawn`` process pool, progress.

Shard ``i`` of a render is written to ``OUT/shard-{i:05d}.zarr``; part ``K/N`` renders shards
``K-1, K-1+N, K-1+2N, ...`` so any number of machines can share one folder. A shard appears
under its final name only when complete (:class:`hoilgen.shards.ShardWriter`), so after an
interruption (even SIGKILL) ``--resume`` keeps every complete shard that validates and carries
this render's settings, removes partial ones, and renders the rest: the result is exactly what an
uninterrupted run gives. Workers are ``spawn``-ed processes (Open3D hangs across ``fork``).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import re
import shutil
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hoilgen import __version__, raycast, render
from hoilgen.errors import UserError
from hoilgen.shards import open_shard, validate_shard
from hoilgen.sources.base import Source
from hoilgen.sources.registry import open_source

SHARD_PATTERN = re.compile(r"^\.?shard-(\d{5,})\.zarr(\.partial|\.replaced)?$")
PROGRESS_EVERY = 16  # frames between progress messages from a worker
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def shard_name(index: int) -> str:
    return f"shard-{index:05d}.zarr"


def parse_part(text: str) -> tuple[int, int]:
    """``"K/N"`` -> ``(K, N)`` with ``1 <= K <= N``."""
    match = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text))
    if not match:
        raise UserError(f"--part must look like K/N (e.g. 2/8), got {text!r}")
    k, n = int(match.group(1)), int(match.group(2))
    if not 1 <= k <= n:
        raise UserError(f"--part {k}/{n}: K must lie between 1 and N")
    return k, n


def parse_pair(text: str, name: str) -> tuple[float, float]:
    """``"LO,HI"`` (or one value ``"V"`` for ``(V, V)``) -> ``(lo, hi)`` with ``lo <= hi``."""
    try:
        values = [float(v) for v in str(text).split(",")]
    except ValueError:
        raise UserError(f"{name} must be a number or LO,HI, got {text!r}") from None
    if len(values) == 1:
        values = values * 2
    if len(values) != 2 or values[0] > values[1]:
        raise UserError(f"{name} must be a number or LO,HI with LO <= HI, got {text!r}")
    return values[0], values[1]


def parse_span(text: str, name: str) -> tuple[float, float]:
    """``"H"`` or ``"LO,HI"`` of positive values -> ``(lo, hi)`` (a single value gives ``(H, H)``)."""
    lo, hi = parse_pair(text, name)
    if lo <= 0:
        raise UserError(f"{name} must be a positive number or LO,HI with LO <= HI, got {text!r}")
    return lo, hi


@dataclass(frozen=True)
class RunOptions:
    """How a render runs (never what it produces)."""

    out: Path
    workers: int = 1
    part: tuple[int, int] = (1, 1)
    resume: bool = False
    overwrite: bool = False

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise UserError(f"--workers must be at least 1, got {self.workers}")
        k, n = self.part
        if not 1 <= k <= n:
            raise UserError(f"--part {k}/{n}: K must lie between 1 and N")
        if self.resume and self.overwrite:
            raise UserError("--resume and --overwrite exclude each other")


@dataclass
class RenderSummary:
    """What a finished render reports."""

    out: Path
    shards: list[Path]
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


@dataclass(frozen=True)
class ShardTask:
    """One shard for one worker: everything needed to render it from scratch in a fresh process."""

    config: render.RenderConfig
    sensor: dict[str, Any]
    plan: render.ShardPlan
    path: Path
    generator: dict[str, Any]


def generator_attr(config: render.RenderConfig, plan: render.ShardPlan, n_shards: int) -> dict[str, Any]:
    """The shard's ``generator`` attribute: package, version, seed, resolved configuration, its place."""
    return render.json_ready({
        "package": "hoilgen",
        "version": __version__,
        "seed": config.seed,
        "config": config.to_dict(),
        "shard": {"index": plan.index, "count": n_shards, "first_frame": plan.index * config.shard_size,
                  "frames": plan.n_frames},
    })


def run_render(
    config: render.RenderConfig,
    options: RunOptions,
    on_progress: Callable[[int], None] | None = None,
    on_start: Callable[[int], None] | None = None,
) -> RenderSummary:
    """Render ``config`` into ``options.out``. Once every check has passed, ``on_start(n)`` gets the
    number of frames this run covers (this part's, kept shards included); ``on_progress(n)`` is called
    as frames finish (kept shards count at once)."""
    start = time.perf_counter()
    sensor = render.resolve_sensor(config)
    config = replace(config, backend=_resolve_backend(config.backend))
    out = _prepare_out(options.out)
    source = open_source(config.dataset, root=config.root, body_model=config.body_model, seed=config.seed,
                         **dict(config.source_options))
    plans = render.plan_shards(source.sequences(), config.frames, config.shard_size)
    if not plans:
        raise UserError(f"{config.dataset}: the source has no frames to render (check --root and the selection)")
    k, n = options.part
    mine = [p for p in plans if p.index % n == k - 1]
    generators = {p.index: generator_attr(config, p, len(plans)) for p in mine}

    leftovers = _own_entries(out, k, n)
    if leftovers and not (options.resume or options.overwrite):
        raise UserError(
            f"{out} already holds shards of a render ({leftovers[0].name}, ...); "
            "pass --resume to continue it or --overwrite to replace it"
        )
    if options.overwrite:
        for entry in leftovers:
            if entry.is_dir():
                shutil.rmtree(entry)
            else:
                entry.unlink()
    kept = _keep_complete(out, mine, generators, leftovers) if options.resume else set()

    todo = [p for p in mine if p.index not in kept]
    tasks = [ShardTask(config, sensor.to_dict(), p, out / shard_name(p.index), generators[p.index]) for p in todo]
    if on_start:
        on_start(sum(p.n_frames for p in mine))
    if on_progress:
        on_progress(sum(p.n_frames for p in mine if p.index in kept))
    stats = _run_tasks(tasks, options.workers, on_progress, source)

    skipped: Counter = Counter()
    points = [s.points for s in stats]
    for s in stats:
        skipped.update(s.skipped)
    kept_frames = 0
    for index in sorted(kept):
        shard = open_shard(out / shard_name(index))
        points.append(np.diff(shard.offsets).astype(np.int32))
        skipped.update({str(r): int(c) for r, c in shard.attrs.get("skipped", {}).items()})
        kept_frames += shard.n_frames
    counts = np.concatenate(points) if points else np.zeros(0, np.int32)
    summary_points = (int(counts.min()), float(np.median(counts)), int(counts.max())) if counts.size else None
    return RenderSummary(
        out=out,
        shards=[out / shard_name(p.index) for p in mine],
        kept=len(kept),
        written=sum(s.written for s in stats) + kept_frames,
        skipped=dict(sorted(skipped.items())),
        points_per_frame=summary_points,
        elapsed=time.perf_counter() - start,
        frames_planned=sum(p.n_frames for p in mine),
        rendered=sum(s.written + sum(s.skipped.values()) for s in stats),
    )


def _resolve_backend(backend: str) -> str:
    """``auto`` -> the primary backend that imports here; a named one must import."""
    available = raycast.available_backends()
    if backend == "auto":
        if not available:
            raise UserError("no ray-casting backend can be imported (neither open3d nor embreex)")
        return available[0]
    if backend not in available:
        raise UserError(f"--backend {backend} cannot be imported here; available: {', '.join(available) or 'none'}")
    return backend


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


def _own_entries(out: Path, k: int, n: int) -> list[Path]:
    """Shards and partial shards in ``out`` that belong to part ``k/n`` (index = k-1 mod n)."""
    found = []
    for entry in sorted(out.iterdir()):
        match = SHARD_PATTERN.match(entry.name)
        if match and int(match.group(1)) % n == k - 1:
            found.append(entry)
    return found


def _keep_complete(
    out: Path, mine: list[render.ShardPlan], generators: dict[int, dict[str, Any]], leftovers: list[Path]
) -> set[int]:
    """Indices of complete shards to keep; this part's partial leftovers are removed (other parts'
    may be in progress on other machines). A complete shard of other settings is an error (mixing
    renders would corrupt the dataset), an invalid one is redone."""
    kept = set()
    for entry in leftovers:
        if SHARD_PATTERN.match(entry.name).group(2):
            shutil.rmtree(entry, ignore_errors=True)
    for plan in mine:
        path = out / shard_name(plan.index)
        if not path.exists():
            continue
        if validate_shard(path):
            shutil.rmtree(path)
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
        else:
            shutil.rmtree(path)  # same settings, other --frames: this shard's frame range changed
    return kept


def _settings(generator: dict[str, Any]) -> dict[str, Any]:
    """The parts of a generator attribute that must agree for shards to belong to one render
    (``frames`` may grow between runs: shards whose range is unchanged stay valid)."""
    config = dict(generator.get("config", {}))
    config.pop("frames", None)
    return {"version": generator.get("version"), "config": config}


def _run_tasks(
    tasks: list[ShardTask], workers: int, on_progress: Callable[[int], None] | None, source: Source
) -> list[render.ShardStats]:
    """Render every task: in this process (with its already open ``source``) for one worker, else in
    ``spawn``-ed worker processes that take shards from a queue (a slow shard holds up no other)."""
    if not tasks:
        return []
    if workers == 1 or len(tasks) == 1:
        renderer = Renderer(tasks[0].config, source)
        return [renderer(task, on_progress) for task in tasks]
    context = multiprocessing.get_context("spawn")
    todo, done = context.Queue(), context.Queue()
    for item in enumerate(tasks):
        todo.put(item)
    n = min(workers, len(tasks))
    for _ in range(n):
        todo.put(None)
    with _single_threaded_children():
        processes = [context.Process(target=_worker_loop, args=(todo, done), daemon=True) for _ in range(n)]
        for process in processes:
            process.start()
    results: dict[int, render.ShardStats] = {}
    try:
        while len(results) < len(tasks):
            try:
                kind, payload = done.get(timeout=1.0)
            except queue.Empty:
                dead = [p for p in processes if p.exitcode not in (None, 0)]
                if dead:
                    raise RuntimeError(f"a render worker died (exit status {dead[0].exitcode})") from None
                if all(p.exitcode is not None for p in processes):
                    raise RuntimeError("the render workers stopped before every shard was reported") from None
                continue
            if kind == "progress" and on_progress:
                on_progress(payload)
            elif kind == "done":
                index, stats = payload
                results[index] = stats
            elif kind == "error":
                raise payload
        for process in processes:
            process.join()
    finally:
        for process in processes:
            if process.is_alive():
                process.terminate()
                process.join()
    return [results[i] for i in range(len(tasks))]


def _worker_loop(todo: Any, done: Any) -> None:
    """A worker process: render shards from ``todo`` until the sentinel, report to ``done``."""
    progress = _Batched(lambda n: done.put(("progress", n)))
    renderer: Renderer | None = None
    while (item := todo.get()) is not None:
        index, task = item
        try:
            renderer = renderer or Renderer(task.config)
            stats = renderer(task, progress)
        except Exception as exc:  # reported to the parent, which stops the render
            progress.flush()
            done.put(("error", exc))
            return
        progress.flush()
        done.put(("done", (index, stats)))


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Spawned workers start with one BLAS/OpenMP thread each (N workers on N cores, no oversubscription);
    the parent's environment is restored afterwards."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARIABLES}
    os.environ.update({k: "1" for k in _THREAD_VARIABLES})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _Batched:
    """Forwards frame counts in batches of :data:`PROGRESS_EVERY` (each message crosses processes)."""

    def __init__(self, send: Callable[[int], None]) -> None:
        self._send = send
        self._count = 0

    def __call__(self, n: int = 1) -> None:
        self._count += n
        if self._count >= PROGRESS_EVERY:
            self.flush()

    def flush(self) -> None:
        if self._count:
            self._send(self._count)
            self._count = 0


class Renderer:
    """One process's render of one configuration: the source and body models, opened once and
    reused for every shard the process renders (sources are deterministic, so reuse changes nothing)."""

    def __init__(self, config: render.RenderConfig, source: Source | None = None) -> None:
        self.config = config
        self.source = source or open_source(config.dataset, root=config.root, body_model=config.body_model,
                                            seed=config.seed, **dict(config.source_options))
        self.models = render.BodyModels(config.body_model)

    def __call__(self, task: ShardTask, on_progress: Callable[[int], None] | None = None) -> render.ShardStats:
        if task.config != self.config:
            raise ValueError("this Renderer belongs to another configuration")
        sensor = render.sensors.Sensor.from_dict(task.sensor)
        tick = (lambda: on_progress(1)) if on_progress else None
        return render.render_shard(self.source, task.plan, self.config, sensor, task.path, task.generator, tick,
                                   models=self.models)
