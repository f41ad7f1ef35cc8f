"""``--executor ray``: a render's shards as Ray tasks, one CPU each, on a local or a remote cluster.

Each task renders one :class:`~hoilgen.shard_renderer.ShardTask` from scratch (its own source and body
models), so a shard's bytes are those of the local executor. A task whose worker process dies (killed,
out of memory, its node lost) is run again by Ray, up to :data:`MAX_RETRIES` times; the retry writes a
new partial and the dead one's is removed at the end (:func:`hoilgen.workers.run_render`). An error
raised by the render itself (a :class:`UserError`, a bug) is not retried: it stops the render.

Progress: every task reports its frames so far to one small actor; the driver polls it and advances
the caller's bar, by the most any attempt of a shard has reached (a retried shard never counts twice).
Needs the optional extra ``hoil[ray]``; the output must be reachable from every node (a shared folder
or an object-store URL).
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any

from hoilgen import render
from hoilgen.errors import Interrupted, UserError
from hoilgen.shard_renderer import Renderer, ShardTask
from hoilgen.worker_pool import PROGRESS_EVERY

try:
    import ray
    from ray.exceptions import RayTaskError, WorkerCrashedError
except ImportError:  # the optional extra is not installed
    ray = None

MAX_RETRIES = 3  # runs of a shard after its worker died
POLL_SECONDS = 0.2


def _progress_actor() -> Any:
    @ray.remote(num_cpus=0)
    class Progress:
        """Frames done per shard position: the most any attempt has reported."""

        def __init__(self) -> None:
            self.frames: dict[int, int] = {}

        def report(self, position: int, frames: int) -> None:
            self.frames[position] = max(self.frames.get(position, 0), frames)

        def total(self) -> int:
            return sum(self.frames.values())

    return Progress.remote()


def render_task(task: ShardTask, position: int, progress: Any) -> render.ShardStats:
    """One shard in a Ray worker: render it, reporting frames to ``progress`` every :data:`PROGRESS_EVERY`."""
    done = 0

    def tick(n: int) -> None:
        nonlocal done
        done += n
        if done % PROGRESS_EVERY == 0:
            progress.report.remote(position, done)

    stats = Renderer(task.config)(task, tick)
    progress.report.remote(position, done)
    return stats


def connect(address: str | None) -> bool:
    """Join the cluster at ``address`` (none: start a local one) unless this process already has; whether
    this call started the connection (and so should end it)."""
    if ray is None:
        raise UserError("--executor ray needs Ray: pip install 'hoil[ray]'")
    if ray.is_initialized():
        return False
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING,
                 configure_logging=True)
    except (ConnectionError, ValueError, RuntimeError, TimeoutError) as exc:
        where = f"at {address}" if address else "here"
        raise UserError(f"cannot start or join a Ray cluster {where}: {' '.join(str(exc).split())[:200]}") from None
    return True


def run_on_ray(
    tasks: list[ShardTask],
    address: str | None,
    on_progress: Callable[[int], None] | None,
    finished: list[int],
) -> list[render.ShardStats]:
    """Render ``tasks`` as Ray tasks; the position of each one done is appended to ``finished`` as it
    finishes. However this ends (error, signal), the tasks still running are cancelled. A cluster this call
    started is shut down, and the SIGTERM handler ``ray.init`` installs (and ``ray.shutdown`` leaves) is put
    back, so the process's own signal handling (and forked children's) is as it was."""
    sigterm = signal.getsignal(signal.SIGTERM)
    started = connect(address)
    pending: list[Any] = []
    try:
        with _signals_through_ray():
            progress = _progress_actor()
            remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(render_task)
            positions = {}
            for i, task in enumerate(tasks):
                ref = remote.remote(task, i, progress)
                positions[ref] = i
                pending.append(ref)
            results: dict[int, render.ShardStats] = {}
            shown = 0
            while pending:
                ready, pending = ray.wait(pending, num_returns=len(pending), timeout=POLL_SECONDS)
                for ref in ready:
                    i = positions[ref]
                    results[i] = _result(ref, tasks[i])
                    finished.append(i)
                total = ray.get(progress.total.remote())
                if on_progress and total > shown:
                    on_progress(total - shown)
                    shown = total
        frames = sum(s.written + sum(s.skipped.values()) for s in results.values())
        if on_progress and frames > shown:  # the last reports may still be on their way to the actor
            on_progress(frames - shown)
        return [results[i] for i in range(len(tasks))]
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGTERM, sigterm)


@contextlib.contextmanager
def _signals_through_ray() -> Iterator[None]:
    """Let an exception raised by a signal handler (:class:`hoilgen.errors.Interrupted`) inside one of
    Ray's compiled calls come out as itself: Ray reports it as a ``SystemError`` around it."""
    try:
        yield
    except SystemError as exc:
        inner = exc.__cause__ or exc.__context__
        if isinstance(inner, Interrupted):
            raise inner from None
        raise


def _result(ref: Any, task: ShardTask) -> render.ShardStats:
    """A finished task's stats; its error as raised in the worker, or one line if its worker kept dying."""
    try:
        return ray.get(ref)
    except RayTaskError as exc:
        raise exc.cause from None
    except WorkerCrashedError:
        raise UserError(f"the Ray worker rendering {task.path} died {MAX_RETRIES + 1} times; "
                        "rerun with --resume to continue") from None
