"""The local executor's processes: ``--workers W`` renders on the parent and ``W - 1`` ``spawn``-ed workers.

A spawned worker spends seconds importing (zarr, scipy, Open3D) and opening its source, so the pool
is started first (:func:`start_workers`; this module imports none of the render stack, so the command
spawns before it loads that itself) and each worker prepares its
:class:`~hoilgen.shard_renderer.Renderer` while the parent imports, checks the command, opens ``--out``
and takes its locks. Once
locked, the parent hands the lock files' descriptors to every worker over its own socket
(:meth:`WorkerPool.hand_locks`): a killed parent's folder stays locked until its last worker has gone.
Then shards go into one queue that the parent and the workers all take from (:meth:`WorkerPool.run`),
so the parent renders instead of waiting and a slow shard holds up no other. While it renders, the
parent forwards the workers' progress and notices their errors and deaths after each of its frames.

Workers start with one BLAS/OpenMP thread and SIGINT ignored (the parent stops them); SIGTERM, or
their parent's death, make them drop their partial shard and exit. A shard's bytes depend only on
its task, never on which process rendered it.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import os
import queue
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from multiprocessing import reduction
from typing import TYPE_CHECKING, Any

from hoilgen.plan import RenderConfig, RunOptions, resolve_backend
from hoilgen.threads import THREAD_VARIABLES

if TYPE_CHECKING:
    from hoilgen.render import ShardStats
    from hoilgen.shard_renderer import Renderer, ShardTask

STOP_SECONDS = 5.0  # how long stopped workers get before they are killed
PROGRESS_EVERY = 16  # frames between progress messages from a worker
CHECK_EVERY = 0.5  # seconds between the parent's looks at its workers' exit status while it renders


def spawned_workers(config: RenderConfig, options: RunOptions) -> int:
    """How many processes ``--workers W`` spawns beside this one: ``W - 1``, fewer when this part has fewer
    shards (counted from ``--frames``, an upper bound: the source may hold fewer); none for Ray (its
    ``--workers`` is 1)."""
    k, n = options.part
    shards = len(range(k - 1, math.ceil(config.frames / config.shard_size), n))
    return max(0, min(options.workers, shards) - 1)


def start_workers(config: RenderConfig, options: RunOptions) -> WorkerPool | contextlib.nullcontext[None]:
    """The pool of :func:`spawned_workers` workers for a render (a null context when there are none), to
    enter before the render stack is imported: this module imports none of it, so the ``hoilgen``
    command starts its workers before it loads zarr, scipy and Open3D itself."""
    spawned = spawned_workers(config, options)
    return WorkerPool(config, spawned) if spawned else contextlib.nullcontext()


class WorkerPool:
    """``n`` spawned workers preparing to render ``config``; use as a context manager (closing stops them)."""

    def __init__(self, config: RenderConfig, n: int) -> None:
        context = multiprocessing.get_context("spawn")
        self._todo, self._done = context.Queue(), context.Queue()
        self._todo.cancel_join_thread()  # never wait at exit to hand tasks to workers that are gone
        self._processes: list[Any] = []
        self._sockets: list[Any] = []
        self._checked = 0.0
        try:
            with child_environment():
                for _ in range(n):
                    mine, theirs = context.Pipe()
                    process = context.Process(target=_worker_loop, daemon=True,
                                              args=(config, self._todo, self._done, os.getpid(), theirs))
                    process.start()
                    theirs.close()
                    self._processes.append(process)
                    self._sockets.append(mine)
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def hand_locks(self, fds: list[int]) -> None:
        """Give every worker its own duplicate of the lock files' descriptors ``fds`` (flock locks belong to
        the open file, so a worker holding one keeps the folder locked). A worker already dead is
        reported by :meth:`run`."""
        for sock, process in zip(self._sockets, self._processes):
            with contextlib.suppress(BrokenPipeError, ConnectionResetError):
                sock.send(len(fds))
                for fd in fds:
                    reduction.send_handle(sock, fd, process.pid)

    def run(self, tasks: list[ShardTask], renderer: Renderer, on_progress: Callable[[int], None] | None,
            finished: list[int]) -> list[ShardStats]:
        """Render ``tasks`` on the workers and, with ``renderer``, in this process; the position of each task
        done is appended to ``finished``. Returns the tasks' stats in order."""
        for item in enumerate(tasks):
            self._todo.put(item)
        for _ in range(len(self._processes) + 1):  # one end-of-work mark for each worker and one for this process
            self._todo.put(None)
        results: dict[int, ShardStats] = {}

        def tick(n: int) -> None:
            if on_progress:
                on_progress(n)
            self._collect(results, finished, on_progress, block=False)

        try:
            while (item := self._todo.get()) is not None:
                index, task = item
                results[index] = renderer(task, tick)
                finished.append(index)
            while len(results) < len(tasks):
                self._collect(results, finished, on_progress, block=True)
            for process in self._processes:
                process.join()
        finally:  # however this ends (error, signal), no worker is left running
            self.close()
        return [results[i] for i in range(len(tasks))]

    def _collect(self, results: dict[int, ShardStats], finished: list[int],
                 on_progress: Callable[[int], None] | None, block: bool) -> None:
        """Take the workers' messages: all that wait (``block``: at least one, or a second's wait); raise a
        worker's error, or say that a worker died."""
        while True:
            try:
                kind, payload = self._done.get(timeout=1.0) if block else self._done.get_nowait()
            except queue.Empty:
                self._check(block)
                return
            block = False
            if kind == "progress" and on_progress:
                on_progress(payload)
            elif kind == "done":
                index, stats = payload
                results[index] = stats
                finished.append(index)
            elif kind == "error":
                raise payload

    def _check(self, idle: bool) -> None:
        """Raise if a worker died; while this process renders, only every :data:`CHECK_EVERY` seconds."""
        now = time.monotonic()
        if not idle and now - self._checked < CHECK_EVERY:
            return
        self._checked = now
        dead = [p for p in self._processes if p.exitcode not in (None, 0)]
        if dead:
            raise RuntimeError(f"a render worker died (exit status {dead[0].exitcode})")
        if idle and all(p.exitcode is not None for p in self._processes):
            raise RuntimeError("the render workers stopped before every shard was reported")

    def close(self) -> None:
        """Stop the workers still alive (SIGTERM, then SIGKILL after :data:`STOP_SECONDS`) and close the channels."""
        _stop(self._processes)
        for sock in self._sockets:
            sock.close()
        self._todo.close()
        self._done.close()


def _stop(processes: list[Any]) -> None:
    """Terminate (SIGTERM) the processes still alive; kill those that have not exited after :data:`STOP_SECONDS`."""
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + STOP_SECONDS
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join()


def _worker_loop(config: RenderConfig, todo: Any, done: Any, parent: int, sock: Any) -> None:
    """A worker process: prepare a renderer of ``config``, receive the render's locks on ``sock``, then render
    shards from ``todo`` until the end-of-work mark, reporting to ``done``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_now)
    # Locks made here (numcodecs' Blosc mutex) are then unnamed: a killed worker leaves no semaphore behind.
    multiprocessing.set_start_method("fork", force=True)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    renderer = _prepared(config)
    try:
        for _ in range(sock.recv()):
            reduction.recv_handle(sock)  # a lock file, held open (so locked) until this process exits
    except EOFError:  # the parent stopped before it had its locks (a user error, say): nothing to render
        return
    progress = _Batched(lambda n: done.put(("progress", n)))
    while (item := todo.get()) is not None:
        index, task = item
        try:
            if renderer is None or renderer.config != task.config:
                renderer = _renderer(task.config)
            stats = renderer(task, progress)
        except Exception as exc:  # reported to the parent, which stops the render
            progress.flush()
            done.put(("error", exc))
            return
        progress.flush()
        done.put(("done", (index, stats)))


def _prepared(config: RenderConfig) -> Renderer | None:
    """A renderer of ``config`` as the parent resolves it (its imports done, its source open); ``None`` when
    that fails: the parent's own checks report the reason, or the first task raises it again."""
    try:
        return _renderer(replace(config, backend=resolve_backend(config.backend)))
    except Exception:
        return None


def _renderer(config: RenderConfig) -> Renderer:
    from hoilgen.shard_renderer import Renderer  # in the worker only: the parent's import of the pool stays light

    return Renderer(config)


def _exit_now(signum: int, frame: Any) -> None:
    raise SystemExit(128 + signum)


def _watch_parent(parent: int, every: float = 0.25) -> None:
    """Stop this process as soon as ``parent`` is no longer its parent (it died: the orphan was re-parented):
    SIGTERM to itself, then, should that not end it within :data:`STOP_SECONDS`, an immediate exit."""
    while os.getppid() == parent:
        time.sleep(every)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(STOP_SECONDS)
    os._exit(128 + signal.SIGTERM)


@contextlib.contextmanager
def child_environment() -> Iterator[None]:
    """Spawned workers start with one BLAS/OpenMP thread each (N workers on N cores, no oversubscription)
    and with SIGINT ignored from their first instruction (a Ctrl-C during start-up prints no traceback);
    the parent's environment and SIGINT handler are restored afterwards."""
    saved = {k: os.environ.get(k) for k in THREAD_VARIABLES}
    os.environ.update({k: "1" for k in THREAD_VARIABLES})
    main = threading.current_thread() is threading.main_thread()
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        yield
    finally:
        if main and handler is not None:  # None: a handler not installed from Python, nothing to restore
            signal.signal(signal.SIGINT, handler)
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
