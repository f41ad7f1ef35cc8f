"""The ``hoil`` command line: Typer commands that parse, call the library, and report."""

from __future__ import annotations

from pathlib import Path

import typer

from hoil_model import build_model, load_recipe
from hoilgen import console

app = console.make_app("hoil", "Train and evaluate the HOIL 3D human pose model on hoilgen shards.")


@app.callback()
def _root() -> None:
    """Train and evaluate the HOIL 3D human pose model on hoilgen shards."""


@app.command("info")
def info_command(recipe: Path = typer.Argument(..., help="recipe file (TOML), e.g. recipes/pretrain_cpu.toml")) -> None:
    """Show the network a recipe builds: input features and parameters per component."""
    loaded = load_recipe(recipe)
    counts = build_model(loaded).parameter_counts()
    total = counts.pop("total")
    print(f"recipe:          {recipe}")
    print(f"input features:  {', '.join(loaded.data.features)} ({loaded.in_channels} channels)")
    print(f"pooling:         {loaded.model.cppool.mode}")
    print("parameters:")
    for name, n in counts.items():
        print(f"  {name:<18} {n:>12,}")
    print(f"  {'total':<18} {total:>12,}  ({total / 1e6:.2f} M)")


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``hoil`` console script."""
    console.run(app, "hoil", argv)
