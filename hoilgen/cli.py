"""The ``hoilgen`` command line: Typer commands that parse, call the library, and report.

No logic lives here. Every user mistake raises :class:`hoilgen.errors.UserError` (or is a Click
usage error) and ends as one line on stderr with exit status 2 (see :mod:`hoilgen.console`).
"""

from __future__ import annotations

from hoilgen import console

app = console.make_app("hoilgen", "Render synthetic human-object-interaction LiDAR data into Zarr shards.")


@app.callback()
def _root() -> None:
    """Render synthetic human-object-interaction LiDAR data into Zarr shards."""


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``hoilgen`` console script."""
    console.run(app, "hoilgen", argv)
