"""The ``hoilgen`` command line: Typer commands that parse, call the library, and report.

No logic lives here. Every user mistake raises :class:`hoilgen.errors.UserError` (or is a Click
usage error) and ends as one line on stderr with exit status 2 (see :mod:`hoilgen.console`).
"""

from __future__ import annotations

from pathlib import Path

import typer

from hoilgen import console

app = console.make_app("hoilgen", "Render synthetic human-object-interaction LiDAR data into Zarr shards.")


@app.callback()
def _root() -> None:
    """Render synthetic human-object-interaction LiDAR data into Zarr shards."""


# --- sensors, validate (library: hoilgen.sensors, hoilgen.shards) ------------------------------------


@app.command("sensors")
def sensors_command(
    names: list[str] = typer.Argument(None, help="presets or sensor .toml files to show (default: all presets)"),
) -> None:
    """List sensor presets (or check user sensor files): channels, vertical FOV, azimuth step, rate, range."""
    from hoilgen.sensors import describe, list_sensors, load_sensor

    sensors = [load_sensor(n) for n in names] if names else list_sensors()
    print(f"{'name':<12}{'channels':>9}  {'vertical FOV (deg)':<20}{'azimuth step':>13}{'columns':>9}"
          f"{'rate':>8}  {'range (m)':<14}description")
    for row in map(describe, sensors):
        lo, hi = row["vfov_deg"]
        near, far = row["range_m"]
        print(f"{row['name']:<12}{row['channels']:>9}  {f'{lo:+.2f} .. {hi:+.2f}':<20}"
              f"{row['azimuth_step_deg']:>12.4f}°{row['columns']:>9}{row['rotation_hz']:>6g} Hz"
              f"  {f'{near:g} .. {far:g}':<14}{row['description']}")


@app.command("validate")
def validate_command(paths: list[Path] = typer.Argument(..., help="shard directories to check")) -> None:
    """Check shards deeply; print OK or one line per problem. Exit status 2 if any shard is bad."""
    from hoilgen.shards import validate_shard

    bad = 0
    for path in paths:
        problems = validate_shard(path)
        print("\n".join(problems) if problems else f"{path}: OK")
        bad += bool(problems)
    if bad:
        raise typer.Exit(2)


# --- body: info, preview, export (library: hoilgen.body) -----------------------------------------

body_app = console.make_app("body", "Inspect, preview and export the body model.")
app.add_typer(body_app, name="body")
_MODEL_HELP = "'open' (the built-in open body), a SMPL/SMPL-H/SMPL-X .pkl/.npz file, or a folder of them"
_POSE_HELP = "named pose: tpose, apose, sit, walk"


@body_app.command("info")
def body_info_command(
    model: str = typer.Option("open", "--model", help=_MODEL_HELP),
    gender: str = typer.Option("neutral", "--gender", help="neutral, male or female"),
    family: str = typer.Option(None, "--family", help="smpl, smplh or smplx (picks the file inside a folder)"),
) -> None:
    """Show a body model: family, vertices, faces, joints, betas, licence."""
    from hoilgen.body import load_body_model

    for label, text in load_body_model(model, gender, family).summary().items():
        print(f"{label + ':':<18}{text}")


@body_app.command("preview")
def body_preview_command(
    out: Path = typer.Option(..., "--out", help="PNG file to write"),
    model: str = typer.Option("open", "--model", help=_MODEL_HELP),
    gender: str = typer.Option("neutral", "--gender", help="neutral, male or female"),
    family: str = typer.Option(None, "--family", help="smpl, smplh or smplx (picks the file inside a folder)"),
    pose: str = typer.Option("tpose", "--pose", help=_POSE_HELP),
    betas: str = typer.Option("", "--betas", help="comma-separated shape coefficients, e.g. '1.5,-0.5'"),
) -> None:
    """Draw the posed body, coloured by part with its joints, front and side views, into a PNG."""
    from hoilgen.body import load_body_model, preview

    posed = preview.pose_body(load_body_model(model, gender, family), pose, preview.parse_betas(betas))
    print(f"wrote {preview.write_png(posed, out)}")


@body_app.command("export")
def body_export_command(
    out: Path = typer.Option(..., "--out", help="PLY file to write"),
    model: str = typer.Option("open", "--model", help=_MODEL_HELP),
    gender: str = typer.Option("neutral", "--gender", help="neutral, male or female"),
    family: str = typer.Option(None, "--family", help="smpl, smplh or smplx (picks the file inside a folder)"),
    pose: str = typer.Option("tpose", "--pose", help=_POSE_HELP),
    betas: str = typer.Option("", "--betas", help="comma-separated shape coefficients, e.g. '1.5,-0.5'"),
) -> None:
    """Write the posed body as a PLY mesh coloured by part (vertex and face colours, part ids)."""
    from hoilgen.body import load_body_model, preview

    posed = preview.pose_body(load_body_model(model, gender, family), pose, preview.parse_betas(betas))
    print(f"wrote {preview.write_ply(posed, out)}")


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``hoilgen`` console script."""
    console.run(app, "hoilgen", argv)
