"""Run a Typer app so that every user mistake ends as one line on stderr and exit status 2.

Shared by the ``hoilgen`` and ``hoil`` console scripts; holds no command logic. A command that must stop
cleanly on Ctrl-C or SIGTERM runs under :func:`interruptible`: the signal raises :class:`Interrupted`
(Typer would turn a ``KeyboardInterrupt`` into a silent exit 130), the command cleans up and re-raises it,
and :func:`run` prints its one line and exits 130 (SIGINT) or 143 (SIGTERM).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

import typer

try:  # Typer >= 0.17 ships its own copy of Click; older releases use Click itself.
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - depends on the installed Typer
    from click import exceptions as click_exceptions

from hoilgen.errors import Interrupted, UserError

_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def make_app(name: str, help: str) -> typer.Typer:
    """A Typer app with plain (non-rich) output and no pretty tracebacks."""
    return typer.Typer(
        name=name,
        help=help,
        no_args_is_help=True,
        pretty_exceptions_enable=False,
        rich_markup_mode=None,
        add_completion=False,
    )


def run(app: typer.Typer, prog_name: str, argv: list[str] | None = None) -> None:
    """Run ``app``; usage errors and :class:`UserError` become ``prog: error: ...`` and exit 2."""
    try:
        sys.exit(_run(app, prog_name, argv))
    except BrokenPipeError:  # output piped into e.g. `head`, which closed early
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)


def _run(app: typer.Typer, prog_name: str, argv: list[str] | None) -> int:
    try:
        rc = app(args=argv, prog_name=prog_name, standalone_mode=False)
    except click_exceptions.NoArgsIsHelpError as exc:
        print(exc.format_message())
        return 0
    except click_exceptions.ClickException as exc:
        print(f"{prog_name}: error: {exc.format_message()}", file=sys.stderr)
        return 2
    except UserError as exc:
        print(f"{prog_name}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(f"{prog_name}: {exc}", file=sys.stderr)
        return exc.status
    except (typer.Abort, KeyboardInterrupt):
        print(f"{prog_name}: interrupted", file=sys.stderr)
        return 130
    return rc if isinstance(rc, int) else 0


def one_line(exc: UserError) -> str:
    """The error's own message on one line.

    A DataLoader worker's error comes back re-raised with the worker's traceback in its message
    (torch's ``ExceptionWrapper``): its last line, ``hoilgen.errors.UserError: MESSAGE``, holds it.
    """
    lines = str(exc).strip().splitlines() or [""]
    last = lines[-1]
    for prefix in (f"{UserError.__module__}.{UserError.__qualname__}: ", f"{UserError.__qualname__}: "):
        if len(lines) > 1 and last.startswith(prefix):
            return last[len(prefix):]
    return " ".join(line.strip() for line in lines)


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` inside this block (main thread only). Only the first
    signal raises: later ones are ignored, so the cleanup it starts runs to its end."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {s: signal.getsignal(s) for s in _STOP_SIGNALS}
    received: list[int] = []

    def stop(signum: int, frame: Any) -> None:
        if not received:
            received.append(signum)
            raise Interrupted(signum)

    for s in _STOP_SIGNALS:
        signal.signal(s, stop)
    try:
        yield
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)
