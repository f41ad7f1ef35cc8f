"""The ``hoilgen`` command line: Typer commands that parse, call the library, and report.

No logic lives here beyond parsing the flags' text. The render options' defaults and help come from
:class:`hoilgen.plan.RenderConfig` and :data:`hoilgen.plan.HELP`. A command imports the library it
calls when it runs, so no command loads another's heavy dependencies (zarr, open3d, trimesh,
matplotlib). Every user mistake raises :class:`hoilgen.errors.UserError` (or is a Click usage
error) and ends as one line on stderr with exit status 2 (see :mod:`hoilgen.console`).
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict
from pathlib import Path
from typing import Any

import typer

from hoilgen import console
from hoilgen.errors import UserError
from hoilgen.plan import DEFAULT_BEAMS, HELP, RenderConfig, RunOptions, default_of, default_out, open_source
from hoilgen.sensors import describe, list_sensors, load_sensor
from hoilgen.sources.registry import reader_options

PREVIEW_RANGE = (6.0, 10.0)  # metres: near enough for the sheet's people to fill their columns
_PREVIEW_BEAMS_HELP = (f"uniform beams over {default_of('vfov')[0]:g}..{default_of('vfov')[1]:+g} deg "
                       f"(default {DEFAULT_BEAMS}; or --sensor)")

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
def validate_command(paths: list[str] = typer.Argument(..., help="shard directories or URLs to check")) -> None:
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
# The body commands share these options (a typer default is a plain value and may serve several commands).
_MODEL_OPTION = typer.Option("open", "--model", help=_MODEL_HELP)
_GENDER_OPTION = typer.Option("neutral", "--gender", help="neutral, male or female")
_FAMILY_OPTION = typer.Option(None, "--family", help="smpl, smplh or smplx (picks the file inside a folder)")
_POSE_OPTION = typer.Option("tpose", "--pose", help=_POSE_HELP)
_BETAS_OPTION = typer.Option("", "--betas", help="comma-separated shape coefficients, e.g. '1.5,-0.5'")


@body_app.command("info")
def body_info_command(
    model: str = _MODEL_OPTION,
    gender: str = _GENDER_OPTION,
    family: str = _FAMILY_OPTION,
) -> None:
    """Show a body model: family, vertices, faces, joints, betas, licence."""
    from hoilgen.body import load_body_model

    for label, text in load_body_model(model, gender, family).summary().items():
        print(f"{label + ':':<18}{text}")


@body_app.command("preview")
def body_preview_command(
    out: Path = typer.Option(..., "--out", help="PNG file to write"),
    model: str = _MODEL_OPTION,
    gender: str = _GENDER_OPTION,
    family: str = _FAMILY_OPTION,
    pose: str = _POSE_OPTION,
    betas: str = _BETAS_OPTION,
) -> None:
    """Draw the posed body, coloured by part with its joints, front and side views, into a PNG."""
    from hoilgen.body import preview

    print(f"wrote {preview.write_png(_posed_body(model, gender, family, pose, betas), out)}")


@body_app.command("export")
def body_export_command(
    out: Path = typer.Option(..., "--out", help="PLY file to write"),
    model: str = _MODEL_OPTION,
    gender: str = _GENDER_OPTION,
    family: str = _FAMILY_OPTION,
    pose: str = _POSE_OPTION,
    betas: str = _BETAS_OPTION,
) -> None:
    """Write the posed body as a PLY mesh coloured by part (vertex and face colours, part ids)."""
    from hoilgen.body import preview

    print(f"wrote {preview.write_ply(_posed_body(model, gender, family, pose, betas), out)}")


def _posed_body(model: str, gender: str, family: str | None, pose: str, betas: str) -> Any:
    """The body of the body commands' options, posed (:func:`hoilgen.body.preview.pose_body`)."""
    from hoilgen.body import load_body_model, preview

    return preview.pose_body(load_body_model(model, gender, family), pose, preview.parse_betas(betas))


# --- render, inspect shard, export (library: hoilgen.plan, hoilgen.workers, hoilgen.inspect) -----------


def _config_option(name: str, default: Any = None, help: str | None = None) -> Any:
    """The option that sets RenderConfig's (or RunOptions') field ``name``: the field's default (pairs as ``LO,HI``)
    unless another is given, the help of :data:`hoilgen.plan.HELP` unless another is given."""
    value = default_of(name) if default is None else default
    text = ",".join(f"{v:g}" for v in value) if isinstance(value, tuple) else value
    shown = f"{text:.6g}" if isinstance(text, float) and len(repr(text)) > 8 else True  # 360/2650 as 0.135849
    return typer.Option(text, "--" + name.replace("_", "-"), help=help or HELP[name], show_default=shown)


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


@app.command("render")
def render_command(
    dataset: str = typer.Option(..., "--dataset", help=HELP["dataset"]),
    out: str = typer.Option(None, "--out", help="folder or fsspec URL (s3://...) for the shards (shard-00000.zarr, "
                            "...); default out/DATASET"),
    frames: int = _config_option("frames"),
    beams: int = _config_option("beams"),
    vfov: str = _config_option("vfov"),
    azimuth_step: float = _config_option("azimuth_step"),
    sensor: str = _config_option("sensor"),
    seed: int = _config_option("seed"),
    shard_size: int = _config_option("shard_size"),
    workers: int = _config_option("workers"),
    executor: str = _config_option("executor"),
    ray_address: str = _config_option("ray_address"),
    part: str = typer.Option("{}/{}".format(*default_of("part")), "--part", help=HELP["part"]),
    resume: bool = _config_option("resume"),
    overwrite: bool = _config_option("overwrite"),
    range_min: float = _config_option("range_min"),
    range_max: float = _config_option("range_max"),
    sensor_height: str = _config_option("sensor_height"),
    object_prob: float = _config_option("object_prob"),
    wall_prob: float = _config_option("wall_prob"),
    occluder_prob: float = _config_option("occluder_prob"),
    clothing_prob: float = _config_option("clothing_prob"),
    backend: str = _config_option("backend"),
    min_points: int = _config_option("min_points"),
    root: str = _config_option("root"),
    body_model: str = _config_option("body_model"),
    subjects: str = typer.Option(None, "--subjects", help="with --root: comma-separated subject ids or patterns"),
    sequences: str = typer.Option(None, "--sequences", help="with --root: comma-separated sequence ids or patterns"),
    every: int = typer.Option(None, "--every", help="with --root: keep every K-th frame of each sequence"),
) -> None:
    """Render labelled LiDAR frames of people with objects into Zarr shards."""
    from tqdm import tqdm

    from hoilgen.worker_pool import start_workers

    config = RenderConfig(
        dataset=dataset, frames=frames, beams=beams, sensor=sensor, seed=seed, shard_size=shard_size,
        range_min=range_min, range_max=range_max, sensor_height=parse_span(sensor_height, "--sensor-height"),
        object_prob=object_prob, wall_prob=wall_prob, occluder_prob=occluder_prob, clothing_prob=clothing_prob,
        backend=backend, min_points=min_points, root=root,
        body_model=body_model, vfov=parse_pair(vfov, "--vfov"), azimuth_step=azimuth_step,
        source_options=reader_options(subjects=subjects, sequences=sequences, every=every),
    )
    out = default_out(dataset) if out is None else out
    options = RunOptions(out=out, workers=workers, part=parse_part(part), resume=resume, overwrite=overwrite,
                         executor=executor, ray_address=ray_address)
    bars: list[tqdm] = []  # opened once every check has passed, so an error line stands alone

    def start(total: int) -> None:
        bars.append(tqdm(total=total, unit="frame", desc="render", smoothing=0.1, leave=False))

    try:
        with console.interruptible(), start_workers(config, options) as pool:  # workers first, then the heavy imports
            from hoilgen.workers import run_render

            summary = run_render(config, options, on_progress=lambda n: bars[0].update(n), on_start=start, pool=pool)
    finally:
        for bar in bars:
            bar.close()
    skipped = ", ".join(f"{reason} {n}" for reason, n in summary.skipped.items()) or "none"
    print(f"frames written:   {summary.written} of {summary.frames_planned}"
          + (f" ({summary.kept} shard(s) kept from before)" if summary.kept else ""))
    print(f"frames skipped:   {skipped}")
    if summary.points_per_frame:
        lo, median, hi = summary.points_per_frame
        print(f"points per frame: min {lo}, median {median:g}, max {hi}")
    print(f"elapsed:          {summary.elapsed:.1f} s ({summary.frames_per_second:.1f} frames/s)")
    print(f"shards:           {len(summary.shards)} in {summary.out}")


# --- import (library: hoilgen.importers) ------------------------------------------------------------

import_app = console.make_app("import", "Import real LiDAR datasets into shards (source real).")
app.add_typer(import_app, name="import")
_IMPORT_OUT = typer.Option(..., "--out", help="folder for the shards (shard-00000.zarr, ...)")
_IMPORT_SHARD_SIZE = typer.Option(500, "--shard-size", help="frames per shard")
_IMPORT_MIN_POINTS = typer.Option(1, "--min-points", help="leave out frames whose person has fewer points")
_IMPORT_OVERWRITE = typer.Option(False, "--overwrite", help="replace the shards already in --out")


@import_app.command("sloper4d")
def import_sloper4d_command(
    root: Path = typer.Option(..., "--root", help="a *_labels.pkl file or a folder of them"),
    out: Path = _IMPORT_OUT,
    body_model: str = typer.Option(..., "--body-model", help="SMPL model folder or file, or open (hoil's open body)"),
    sensor: str = typer.Option("os1-128", "--sensor", help="preset or sensor file whose beams number the rings"),
    shard_size: int = _IMPORT_SHARD_SIZE, min_points: int = _IMPORT_MIN_POINTS, overwrite: bool = _IMPORT_OVERWRITE,
) -> None:
    """SLOPER4D labels (SMPL fits + segmented human points) into shards."""
    from hoilgen.importers.run import import_sloper4d

    _print_import(import_sloper4d(root, out, body_model=body_model, sensor=sensor, shard_size=shard_size,
                                  min_points=min_points, overwrite=overwrite))


@import_app.command("waymo")
def import_waymo_command(
    root: Path = typer.Option(..., "--root", help="Waymo v2 split folder: lidar/, lidar_box/, lidar_calibration/, lidar_hkp/"),
    out: Path = _IMPORT_OUT,
    shard_size: int = _IMPORT_SHARD_SIZE, min_points: int = _IMPORT_MIN_POINTS, overwrite: bool = _IMPORT_OVERWRITE,
) -> None:
    """Waymo Open Dataset v2 people with laser keypoints into shards."""
    from hoilgen.importers.run import import_waymo

    _print_import(import_waymo(root, out, shard_size=shard_size, min_points=min_points, overwrite=overwrite))


@import_app.command("crops")
def import_crops_command(
    path: Path = typer.Argument(..., help="crops .npz: points, offsets, keypoints, keypoint_names, ..."),
    out: Path = _IMPORT_OUT,
    sensor: str = typer.Option(..., "--sensor", help="preset or sensor file that measured the points"),
    fps: float = typer.Option(10.0, "--fps", help="frames per second of the sequences"),
    dataset: str = typer.Option("crops", "--dataset", help="dataset name stored in the shards"),
    shard_size: int = _IMPORT_SHARD_SIZE, min_points: int = _IMPORT_MIN_POINTS, overwrite: bool = _IMPORT_OVERWRITE,
) -> None:
    """Labelled person crops (any dataset converted to one .npz) into shards."""
    from hoilgen.importers.run import import_crops

    _print_import(import_crops(path, out, sensor=sensor, fps=fps, dataset=dataset, shard_size=shard_size,
                               min_points=min_points, overwrite=overwrite))


def _print_import(summary: Any) -> None:
    skipped = ", ".join(f"{reason} {n}" for reason, n in summary.skipped.items()) or "none"
    print(f"frames written:   {summary.frames} in {summary.sequences} sequence(s)")
    print(f"frames skipped:   {skipped}")
    print(f"foot contact:     {summary.contact_frames} frame(s) (zero-velocity rule)")
    if summary.points:
        print(f"points per frame: min {min(summary.points)}, median {sorted(summary.points)[len(summary.points) // 2]}, "
              f"max {max(summary.points)}")
    print(f"shards:           {len(summary.shards)} in {summary.out}")


inspect_app = console.make_app("inspect", "Look inside rendered data.")
app.add_typer(inspect_app, name="inspect")


@inspect_app.command("shard")
def inspect_shard_command(
    path: str = typer.Argument(None, help="a shard, or a folder of shards, or their URL (default: out/DATASET of "
                               "--dataset)"),
    dataset: str = _config_option("dataset", help="without PATH: inspect the render of this dataset in out/DATASET"),
    frame: int = typer.Option(None, "--frame", help="also describe this frame"),
    as_json: bool = typer.Option(False, "--json", help="print JSON instead of text"),
    png: Path = typer.Option(None, "--png", help="draw a frame (--frame, default 0) of the first shard into this PNG"),
) -> None:
    """Schema, counts, points per frame, class histogram, contact, keypoint visibility, skipped frames."""
    from hoilgen import inspect

    shards = inspect.shard_paths(default_out(dataset) if path is None else path)
    reports = [inspect.shard_report(shard, frame=frame) for shard in shards]
    if as_json:
        print(json.dumps(reports[0] if len(reports) == 1 else reports, indent=2))
    else:
        print("\n\n".join(inspect.format_report(report) for report in reports))
    if png is not None:
        print(f"wrote {inspect.draw_frame(shards[0], 0 if frame is None else frame, png)}")


@inspect_app.command("release")
def inspect_release_command(
    dataset: str = typer.Option(..., "--dataset", help=HELP["dataset"]),
    root: str = _config_option("root", help="the dataset release's folder"),
    body_model: str = _config_option("body_model"),
    as_json: bool = typer.Option(False, "--json", help="print JSON instead of text"),
) -> None:
    """A release's sequences as the reader sees them: frames, rate and its notes on each (where a
    subject's gender came from, frames without an object, how a capture was placed in the world)."""
    from hoilgen import inspect

    if not root:
        raise UserError("inspect release reads a dataset release: give its folder with --root")
    source = open_source(RenderConfig(dataset=dataset, root=root, body_model=body_model))
    report = inspect.release_report(source)
    print(json.dumps(report, indent=2) if as_json else inspect.format_release_report(report))


@app.command("export")
def export_command(
    paths: list[str] = typer.Argument(..., help="shard directories or URLs (mcap: also folders of shards)"),
    out: Path = typer.Option(..., "--out", help="file to write"),
    format_: str = typer.Option("ply", "--format", help="ply: one frame's points; mcap: sequences for Foxglove"),
    frame: int = typer.Option(None, "--frame", help="ply: the frame to export"),
    frames: str = typer.Option(None, "--frames", help="mcap: frames A:B of each sequence (A to B-1; default all)"),
    sequence: str = typer.Option(None, "--sequence", help="mcap: only this sequence"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace --out if it exists"),
) -> None:
    """Write one frame as a PLY point cloud coloured by part, or sequences as MCAP for Foxglove."""
    if format_ == "mcap":
        from hoilgen.viewers import mcap_export
        from hoilgen.viewers.sequence import Selection, parse_frames, read_sequences

        if frame is not None:
            raise UserError("--frame is for --format ply; select MCAP frames with --frames A:B")
        sequences = read_sequences(paths, Selection(*parse_frames(frames), sequence=sequence))
        print(f"wrote {mcap_export.write_mcap(sequences, out, overwrite=overwrite)}")
        return
    if format_ != "ply":
        raise UserError(f"--format {format_!r}: choose ply or mcap")
    if len(paths) != 1 or frame is None or frames is not None or sequence is not None:
        raise UserError("--format ply writes one frame of one shard: give one PATH and --frame I")
    from hoilgen import inspect

    print(f"wrote {inspect.export_ply(paths[0], frame, out, overwrite=overwrite)}")


@app.command("view")
def view_command(
    paths: list[str] = typer.Argument(..., help="shards, or folders of shards, or their URLs"),
    frames: str = typer.Option(None, "--frames", help="frames A:B of each sequence (A to B-1; default all)"),
    sequence: str = typer.Option(None, "--sequence", help="only this sequence"),
    save: Path = typer.Option(None, "--save", help="write a Rerun .rrd file"),
    web: bool = typer.Option(False, "--web", help="serve Rerun's web viewer on 127.0.0.1 until Ctrl-C"),
    port: int = typer.Option(9090, "--port", help="--web: the web viewer's port"),
    body_model: str = typer.Option("auto", "--body-model", help="meshes: auto (the open body when the shards "
                                   "used it), open, none, or a SMPL model file or folder"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace --save if it exists"),
) -> None:
    """Log sequences to Rerun: points by part with contact, meshes, skeleton, box, sensor, on a timeline."""
    from hoilgen.viewers import meshes, rerun_log, rerun_output
    from hoilgen.viewers.optional import require
    from hoilgen.viewers.sequence import Selection, parse_frames, read_sequences

    if (save is None) == (not web):
        raise UserError("give one of --save OUT.rrd and --web")
    selection = Selection(*parse_frames(frames), sequence=sequence)
    require("rerun", "hoilgen view")
    sequences = read_sequences(paths, selection)
    model, note = meshes.body_model_for(body_model, sequences)
    if note:
        print(note)
    options = rerun_log.LogOptions(body_model=model)
    if web:
        rerun_output.serve_web(sequences, options, port)
        return
    written, notes = rerun_output.save_rrd(sequences, save, options, overwrite=overwrite)
    print("\n".join(notes + [f"wrote {written} ({len(sequences)} sequence(s), "
                              f"{sum(s.n_frames for s in sequences)} frames)"]))


# --- datasets, preview (library: hoilgen.sources.procedural.listing, hoilgen.contact_sheet) ---------


@app.command("datasets")
def datasets_command(
    names: list[str] = typer.Argument(None, help="datasets to show (default: all)"),
    detail: bool = typer.Option(False, "--detail", help="every object, what each action does, the --root layout"),
    as_json: bool = typer.Option(False, "--json", help="print JSON instead of text"),
) -> None:
    """List the datasets: procedural profiles (objects, actions, frame rates) and what --root expects."""
    from hoilgen.sources.procedural.listing import dataset_infos, format_datasets

    infos = dataset_infos()
    unknown = sorted(set(names or ()) - {i.name for i in infos})
    if unknown:
        raise UserError(f"unknown dataset {unknown[0]!r}; choose from {', '.join(i.name for i in infos)}")
    infos = [i for i in infos if not names or i.name in names]
    print(json.dumps([asdict(i) for i in infos], indent=2) if as_json else format_datasets(infos, detail))


@app.command("preview")
def preview_command(
    dataset: str = typer.Option(..., "--dataset", help=HELP["dataset"]),
    out: Path = typer.Option(..., "--out", help="PNG file to write"),
    frames: int = typer.Option(6, "--frames", help="sample frames (one per sequence, 1-12)"),
    seed: int = _config_option("seed", help="global seed"),
    beams: int = _config_option("beams", help=_PREVIEW_BEAMS_HELP),
    sensor: str = _config_option("sensor"),
    range_min: float = _config_option("range_min", PREVIEW_RANGE[0]),
    range_max: float = _config_option("range_max", PREVIEW_RANGE[1]),
    root: str = _config_option("root"),
    body_model: str = _config_option("body_model"),
) -> None:
    """Draw a contact sheet of sample frames: meshes and LiDAR points coloured by part, contact marked."""
    from hoilgen.contact_sheet import contact_sheet

    config = RenderConfig(dataset=dataset, beams=beams, sensor=sensor, seed=seed, range_min=range_min,
                          range_max=range_max, wall_prob=0.0, root=root, body_model=body_model)
    print(f"wrote {contact_sheet(config, out, frames)}")


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``hoilgen`` console script."""
    console.run(app, "hoilgen", argv)
