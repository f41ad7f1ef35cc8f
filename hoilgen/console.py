"""Run a Typer app so that every user mistake ends as one line on stderr and exit status 2.

Shared by the ``hoilgen`` and ``hoil`` console scripts; holds no command logic.
"""

from __future__ import annotations

import os
import sys

import typer

try:  # Typer >= 0.17 ships its own copy of Click; older releases use Click itself.
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - depends on the installed Typer
    from click import exceptions as click_exceptions

from hoilgen.errors import UserError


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
        print(f"{prog_name}: error: {exc}", file=sys.stderr)
        return 2
    except (typer.Abort, KeyboardInterrupt):
        print(f"{prog_name}: interrupted", file=sys.stderr)
        return 130
    return rc if isinstance(rc, int) else 0
