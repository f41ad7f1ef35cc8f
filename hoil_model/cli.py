"""The ``hoil`` command line: Typer commands that parse, call the library, and report."""

from __future__ import annotations

from hoilgen import console

app = console.make_app("hoil", "Train and evaluate the HOIL 3D human pose model on hoilgen shards.")


@app.callback()
def _root() -> None:
    """Train and evaluate the HOIL 3D human pose model on hoilgen shards."""


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``hoil`` console script."""
    console.run(app, "hoil", argv)
