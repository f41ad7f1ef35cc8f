"""What a render will do, decided before any frame is drawn: its configuration, how it runs, the
source and the sensor it opens, and the cut of the source's frames into shards.

:class:`RenderConfig` is everything that decides a render's bytes, :class:`RunOptions` how it runs
(never what it produces); their fields' defaults are the only ones (the command line builds its
render options from them and from :data:`HELP`). A shard depends
only on the configuration and its index (:class:`ShardPlan`), so shards can be rendered in any
order, by any number of workers, resumed, or split across machines.
"""

from __future__ import annotations

import importlib.util
import math
import re
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from hoilgen import raycast, sensors, storage
from hoilgen.errors import UserError
from hoilgen.occluders import OccluderConfig
from hoilgen.placement import PlacementConfig
from hoilgen.sources import registry
from hoilgen.sources.base import SequenceRef, Source

DEFAULT_BEAMS = 64
CONTACT_THRESHOLD = 0.05  # metres (paper S4)
MAX_FRAMES = 10**8  # frames of one render: frames/frame_index is i4, and 10^8 frames are ~3 TB of shards
MAX_SHARDS = 100_000  # shards of one render: their 5-digit names (shard-00000.zarr) sort in order up to here
MAX_SENSOR_HEIGHT_M = 100.0  # a roof or a mast; from higher no beam reaches a person at the placement ranges


@dataclass(frozen=True)
class Limit:
    """The values one render option accepts, and the flag that sets it: ``low`` to ``high``, an end
    excluded where it is ``*_open``; a ``whole`` option takes whole numbers only."""

    flag: str
    low: float
    high: float
    unit: str = ""
    low_open: bool = False
    high_open: bool = False
    whole: bool = False

    def __str__(self) -> str:
        low, high = (f"{int(v)}" if self.whole else f"{v:g}" for v in (self.low, self.high))
        text = f"{'(' if self.low_open else '['}{low}, {high}{')' if self.high_open else ']'}"
        return f"{text} {self.unit}" if self.unit else text

    def check(self, value: Any) -> None:
        """A one-line UserError naming the flag and its range unless ``value`` lies in the range."""
        whole = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
        number = whole or (not self.whole and isinstance(value, (float, np.floating)) and math.isfinite(value))
        if not (number
                and (self.low < value if self.low_open else self.low <= value)
                and (value < self.high if self.high_open else value <= self.high)):
            what = "a whole number" if self.whole else "a number"
            raise UserError(f"{self.flag} must be {what} in {self}, got {value!r}")


# The numeric options of RenderConfig (a pair's limit holds for both its values); defaults are the fields'.
LIMITS: dict[str, Limit] = {
    "frames": Limit("--frames", 1, MAX_FRAMES, whole=True),
    "beams": Limit("--beams", 1, sensors.MAX_BEAMS, whole=True),
    "vfov": Limit("--vfov", -90.0, 90.0, "deg", low_open=True, high_open=True),
    "azimuth_step": Limit("--azimuth-step", sensors.MIN_AZIMUTH_STEP_DEG, 360.0, "deg"),
    "shard_size": Limit("--shard-size", 1, MAX_FRAMES, whole=True),
    "range_min": Limit("--range-min", 0.0, sensors.MAX_RANGE_M, "m", low_open=True),
    "range_max": Limit("--range-max", 0.0, sensors.MAX_RANGE_M, "m", low_open=True),
    "sensor_height": Limit("--sensor-height", 0.0, MAX_SENSOR_HEIGHT_M, "m", low_open=True),
    "object_prob": Limit("--object-prob", 0.0, 1.0),
    "wall_prob": Limit("--wall-prob", 0.0, 1.0),
    "clothing_prob": Limit("--clothing-prob", 0.0, 1.0),
    "clutter_prob": Limit("clutter_prob", 0.0, 1.0),
    "occluder_prob": Limit("--occluder-prob", 0.0, 1.0),
    "min_points": Limit("--min-points", 1, sensors.MAX_RAYS_PER_TURN, whole=True),
    "contact_threshold": Limit("contact_threshold", 0.0, 1.0, "m", low_open=True),
    "window_margin": Limit("window_margin", 0.0, 10.0, "m"),
    "background_depth": Limit("background_depth", 0.0, sensors.MAX_RANGE_M, "m"),
}


@dataclass(frozen=True)
class RenderConfig:
    """Everything that decides a render's content (stored in every shard's ``generator`` attribute).

    How the work is run (output folder, workers, part, resume) is not part of it: it never changes
    a byte of the result.
    """

    dataset: str = "behave"
    frames: int = 1000
    beams: int | None = None  # uniform beams over ``vfov`` (64 when neither beams nor sensor is given)
    sensor: str | None = None  # preset name or TOML path
    vfov: tuple[float, float] = (-25.0, 3.0)
    azimuth_step: float = 360.0 / 2650  # degrees between firings of the uniform sensor (DAPT's 2650 columns)
    seed: int = 0
    shard_size: int = 500
    range_min: float = 5.0
    range_max: float = 25.0
    sensor_height: tuple[float, float] = (1.6, 2.0)
    object_prob: float = 1.0
    wall_prob: float = 0.3
    clothing_prob: float = 1.0  # share of sequences whose person wears clothing, hair and shoes (hoilgen.body.clothing)
    clutter_prob: float = 0.3
    occluder_prob: float = 0.2
    backend: str = "auto"
    min_points: int = 10
    contact_threshold: float = CONTACT_THRESHOLD
    window_margin: float = 0.3  # metres around the human and object's box that rays still cover
    background_depth: float = 3.0  # background farther than this behind the human and object is dropped
    root: str | None = None
    body_model: str = "open"
    source_options: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.beams is not None and self.sensor is not None:
            raise UserError("give --beams (uniform beams) or --sensor (a preset or file), not both")
        for name, limit in LIMITS.items():
            value = getattr(self, name)
            if isinstance(value, (tuple, list)) and len(value) != 2:
                raise UserError(f"{limit.flag} needs two values LO,HI, got {value!r}")
            for v in value if isinstance(value, (tuple, list)) else () if value is None else (value,):
                limit.check(v)
        if not self.range_min <= self.range_max:
            raise UserError(f"need --range-min <= --range-max, got {self.range_min:g} and {self.range_max:g}")
        if not self.sensor_height[0] <= self.sensor_height[1]:
            raise UserError(f"--sensor-height needs LO <= HI, got {self.sensor_height[0]:g},{self.sensor_height[1]:g}")
        if not self.vfov[0] < self.vfov[1]:
            raise UserError(f"--vfov needs LO < HI, got {self.vfov[0]:g},{self.vfov[1]:g}")
        shards = -(-self.frames // self.shard_size)
        if shards > MAX_SHARDS:
            raise UserError(f"--frames {self.frames} in shards of --shard-size {self.shard_size} make {shards} "
                            f"shards; at most {MAX_SHARDS} (a --shard-size of {-(-self.frames // MAX_SHARDS)} or more)")
        if self.sensor is None:
            beams = DEFAULT_BEAMS if self.beams is None else self.beams
            columns = sensors.columns_per_turn(self.azimuth_step)
            if beams * columns > sensors.MAX_RAYS_PER_TURN:
                raise UserError(f"--beams {beams} x {columns} columns (--azimuth-step {self.azimuth_step:g}) make "
                                f"{beams * columns} rays per turn; at most {sensors.MAX_RAYS_PER_TURN}")
        if self.backend not in ("auto",) + raycast.BACKENDS:
            raise UserError(f"unknown --backend {self.backend!r}; choose one of {', '.join(raycast.BACKENDS)}")

    def placement(self) -> PlacementConfig:
        return PlacementConfig(
            range_min=self.range_min,
            range_max=self.range_max,
            sensor_height=self.sensor_height,
            wall_prob=self.wall_prob,
            clutter_prob=self.clutter_prob,
        )

    def occluders(self) -> OccluderConfig:
        return OccluderConfig(prob=self.occluder_prob)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values (pairs as lists, the source options as a mapping)."""
        out = asdict(self)
        out.update(vfov=list(self.vfov), sensor_height=list(self.sensor_height), source_options=dict(self.source_options))
        return out

EXECUTORS = ("local", "ray")
_RAY_ADDRESS = re.compile(r"^(auto|local|(ray://)?[A-Za-z0-9.-]+:\d{1,5})$")


@dataclass(frozen=True)
class RunOptions:
    """How a render runs (never what it produces). ``out`` is a folder or an object-store URL
    (:func:`hoilgen.storage.resolve`); ``executor`` runs the shards in local ``spawn``-ed processes
    (``workers`` of them) or as Ray tasks on the cluster at ``ray_address`` (none: a local one)."""

    out: Path | str
    workers: int = 1
    part: tuple[int, int] = (1, 1)
    resume: bool = False
    overwrite: bool = False
    executor: str = "local"
    ray_address: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", storage.resolve(self.out))
        if self.workers < 1:
            raise UserError(f"--workers must be at least 1, got {self.workers}")
        if self.executor not in EXECUTORS:
            raise UserError(f"unknown --executor {self.executor!r}; choose one of {', '.join(EXECUTORS)}")
        if self.ray_address is not None and self.executor != "ray":
            raise UserError("--ray-address needs --executor ray")
        if self.ray_address is not None and not _RAY_ADDRESS.match(self.ray_address):
            raise UserError(f"--ray-address must be HOST:PORT, ray://HOST:PORT or auto, got {self.ray_address!r}")
        if self.executor == "ray" and importlib.util.find_spec("ray") is None:
            raise UserError("--executor ray needs Ray: pip install 'hoil[ray]'")
        if self.executor == "ray" and self.workers != 1:
            raise UserError("--workers sets the local executor's processes; with --executor ray the cluster's "
                            "CPUs run one shard each")
        if (isinstance(self.out, str) and storage.protocol(self.out) in storage.SINGLE_PROCESS
                and (self.workers > 1 or self.executor != "local")):
            raise UserError(f"--out {self.out}: {storage.protocol(self.out)}:// lives in one process; render into "
                            "it with --executor local --workers 1")
        k, n = self.part
        if not 1 <= k <= n:
            raise UserError(f"--part {k}/{n}: K must lie between 1 and N")
        if self.resume and self.overwrite:
            raise UserError("--resume and --overwrite exclude each other")


# The command line's help for the RenderConfig and RunOptions fields it sets (flag: the field's name
# with dashes); the defaults it shows are the fields' own.
HELP = {
    "dataset": (f"{', '.join(registry.DATASETS)}: procedural, or their release with --root; "
                f"{', '.join(registry.RELEASE_ONLY)}: --root only; {', '.join(registry.PROCEDURAL_ONLY)}: procedural only"),
    "frames": "source frames to render (skipped ones are not replaced)",
    "beams": f"uniform beams over --vfov (default {DEFAULT_BEAMS}; or --sensor)",
    "vfov": "LO,HI: vertical field of view of --beams, deg",
    "azimuth_step": "azimuth step of --beams, deg",
    "sensor": "sensor preset name or .toml file (see hoilgen sensors)",
    "seed": "global seed: same seed, same bytes",
    "shard_size": "source frames per shard",
    "range_min": "nearest human range, m",
    "range_max": "farthest human range, m",
    "sensor_height": "mounting height H or LO,HI, m",
    "object_prob": "share of sequences rendered with their object",
    "wall_prob": "share of sequences with a wall behind the human",
    "occluder_prob": "share of sequences with occluders (cars, poles, bins, people) before the human",
    "clothing_prob": "share of sequences whose person wears clothes, hair and shoes (0: bare bodies)",
    "backend": f"ray casting: {', '.join(raycast.BACKENDS)} or auto",
    "min_points": "skip frames whose human gets fewer points",
    "root": "dataset release folder (default: procedural source)",
    "body_model": "with --root: 'open' or a folder of SMPL-family files",
    "workers": "rendering processes: this one and W-1 spawned workers, each taking whole shards",
    "part": "K/N: render only shards K-1, K-1+N, ... (cluster jobs)",
    "resume": "keep complete shards, redo the rest",
    "overwrite": "replace the shards already in --out",
    "executor": "local (spawn worker processes) or ray (shards as Ray tasks; pip install 'hoil[ray]')",
    "ray_address": "with --executor ray: the cluster, HOST:PORT or auto (default: start a local one)",
}


def default_of(name: str) -> Any:
    """The default of RenderConfig's or RunOptions' field ``name``."""
    return next(f.default for cls in (RenderConfig, RunOptions) for f in fields(cls) if f.name == name)


def default_out(dataset: str) -> Path:
    """Where a render of ``dataset`` goes when no folder is named: ``out/DATASET``."""
    return Path("out") / dataset


def open_sensor(config: RenderConfig) -> sensors.Sensor:
    """The sensor a configuration renders with: the named preset or file, else uniform beams."""
    if config.sensor is not None:
        return sensors.load_sensor(config.sensor)
    return sensors.uniform_sensor(DEFAULT_BEAMS if config.beams is None else config.beams, vfov=config.vfov,
                                  azimuth_step_deg=config.azimuth_step)


def resolve_backend(backend: str) -> str:
    """``auto`` -> the primary ray-casting backend that imports here; a named one must import."""
    available = raycast.available_backends()
    if backend == "auto":
        if not available:
            raise UserError("no ray-casting backend can be imported (neither open3d nor embreex)")
        return available[0]
    if backend not in available:
        raise UserError(f"--backend {backend} cannot be imported here; available: {', '.join(available) or 'none'}")
    return backend


def open_source(config: RenderConfig) -> Source:
    """The source a configuration renders: the dataset's reader under ``root``, else procedural."""
    return registry.open_source(config.dataset, root=config.root, body_model=config.body_model, seed=config.seed,
                                **dict(config.source_options))


@dataclass(frozen=True)
class SequenceSlice:
    """Frames ``start <= i < stop`` of one sequence."""

    ref: SequenceRef
    start: int
    stop: int


@dataclass(frozen=True)
class ShardPlan:
    """Shard ``index`` covers source frames ``[index * shard_size, ...)``: these slices."""

    index: int
    slices: tuple[SequenceSlice, ...]

    @property
    def n_frames(self) -> int:
        return sum(s.stop - s.start for s in self.slices)


def iter_shard_plans(sequences: Iterable[SequenceRef], frames: int, shard_size: int) -> Iterator[ShardPlan]:
    """Cut the first ``frames`` frames of the concatenated sequences into shards of ``shard_size``,
    yielding each shard as soon as its last slice is known (memory holds one shard's slices).

    Only ``SequenceRef.n_frames`` is read, so no frame is generated to find where a shard starts, and
    no sequence is read past the last frame wanted. A source with fewer frames gives fewer (or smaller) shards.
    """
    index, pieces, room, left = 0, [], shard_size, frames
    for ref in sequences:
        n = min(max(int(ref.n_frames), 0), left)
        left -= n
        start = 0
        while start < n:
            stop = min(n, start + room)
            pieces.append(SequenceSlice(ref=ref, start=start, stop=stop))
            room -= stop - start
            start = stop
            if room == 0:
                yield ShardPlan(index=index, slices=tuple(pieces))
                index, pieces, room = index + 1, [], shard_size
        if left <= 0:
            break
    if pieces:
        yield ShardPlan(index=index, slices=tuple(pieces))


def plan_shards(sequences: Iterable[SequenceRef], frames: int, shard_size: int) -> list[ShardPlan]:
    """Every shard of :func:`iter_shard_plans`: at most :data:`MAX_SHARDS`, as RenderConfig bounds them."""
    return list(iter_shard_plans(sequences, frames, shard_size))
