"""The render loop: source frames -> posed meshes -> rays -> labelled points -> one shard.

Work is cut into shards of ``shard_size`` consecutive source frames (the source's sequences
concatenated); a shard depends only on the configuration and its index, so shards can be
rendered in any order, by any number of workers, resumed, or split across machines
(:mod:`hoilgen.workers` runs them). Per sequence: the whole sequence's path places the sensor,
ground, wall and clutter (:mod:`hoilgen.placement`); the bodies of a sequence's frames are posed in
batches. Per frame: mesh scene (human + object BVH), analytic background, window rays with a
random phase, first hits, noise and dropout, labels (:mod:`hoilgen.labels`).

Every random draw comes from ``hoilgen.seeding`` streams named by (seed, dataset, sequence,
frame, purpose), so the same configuration gives byte-identical arrays whatever the worker count.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hoilgen import labels, raycast, scene, seeding, sensors
from hoilgen.body import BodyModel, load_body_model
from hoilgen.body.pose import axis_angle_to_matrix, matrix_to_axis_angle, to_smpl_pose
from hoilgen.errors import UserError
from hoilgen.placement import Box, PlacementConfig, Plane, SequencePlacement, place_sequence
from hoilgen.shards import BACKGROUND, OBJECT, FrameRecord, ShardWriter
from hoilgen.sources.base import SequenceRef, Source
from hoilgen.sources.frame import Frame, ObjectTemplate

SKIP_REASONS = ("invalid_input", "degenerate_mesh", "outside_fov", "too_few_points")
DEFAULT_BEAMS = 64
LBS_BATCH = 32  # frames posed at once: large enough to amortise, small enough to stay in cache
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
    "clutter_prob": Limit("clutter_prob", 0.0, 1.0),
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
    clutter_prob: float = 0.3
    backend: str = "auto"
    min_points: int = 10
    contact_threshold: float = labels.CONTACT_THRESHOLD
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

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values (tuples as lists)."""
        out = asdict(self)
        out["source_options"] = {k: v for k, v in self.source_options}
        return json_ready(out)


def json_ready(value: Any) -> Any:
    """``value`` with tuples turned into lists, recursively (what a JSON round trip gives back)."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value


def resolve_sensor(config: RenderConfig) -> sensors.Sensor:
    """The sensor a configuration renders with: the named preset or file, else uniform beams."""
    if config.sensor is not None:
        return sensors.load_sensor(config.sensor)
    return sensors.uniform_sensor(DEFAULT_BEAMS if config.beams is None else config.beams, vfov=config.vfov,
                                  azimuth_step_deg=config.azimuth_step)


# ----------------------------------------------------------------------------------------------- the plan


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


# ----------------------------------------------------------------------------------------------- one frame


@dataclass(frozen=True, eq=False)
class SequenceContext:
    """What every frame of one sequence shares."""

    ref: SequenceRef
    placement: SequencePlacement
    first_time: float
    beam_bias: np.ndarray
    object_kept: bool


@dataclass(frozen=True, eq=False)
class PosedFrame:
    """A frame with its body posed (native frame of the source)."""

    frame: Frame
    model: BodyModel
    vertices: np.ndarray  # (V, 3)
    joints24: np.ndarray  # (24, 3)
    rest_pelvis: np.ndarray  # (3,) pelvis at zero pose and zero translation
    closed: bool = False  # the body mesh is closed and consistently wound (see scene.visible_faces)


@dataclass
class ShardStats:
    """Counts of one shard's frames: written, skipped by reason, points per written frame."""

    written: int = 0
    skipped: Counter = field(default_factory=Counter)
    points: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))


@dataclass(frozen=True, eq=False)
class FrameGeometry:
    """One frame's scene in the sensor frame and the rays it casts (everything before ray casting)."""

    frame: Frame
    sensor_pose: np.ndarray  # sensor -> world
    native_to_world: np.ndarray
    human_vertices: np.ndarray
    human_faces: np.ndarray
    joints: np.ndarray  # (24, 3), sensor frame
    object_vertices: np.ndarray | None
    object_faces: np.ndarray | None
    ground: Plane
    boxes: tuple[Box, ...]
    rays: sensors.Rays
    farthest: float  # range of the farthest human or object vertex
    human_cast: np.ndarray  # indices of the human faces the rays are cast against
    object_cast: np.ndarray | None

    @property
    def meshes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Human (geometry 0) and, if present, object (geometry 1): the whole meshes."""
        human = [(self.human_vertices, self.human_faces)]
        return human if self.object_vertices is None else human + [(self.object_vertices, self.object_faces)]

    @property
    def cast_meshes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The faces that can be first hits (the facing half of closed meshes), same geometry order."""
        human = [(self.human_vertices, self.human_faces[self.human_cast])]
        if self.object_vertices is None:
            return human
        return human + [(self.object_vertices, self.object_faces[self.object_cast])]


def frame_geometry(
    posed: PosedFrame,
    template: ObjectTemplate | None,
    context: SequenceContext,
    sensor: sensors.Sensor,
    config: RenderConfig,
    template_closed: bool = False,
) -> FrameGeometry | str:
    """Place one posed frame in front of the sensor and pick its rays; a skip reason instead when the
    input is not finite, a mesh is degenerate, or the human is outside the vertical field of view.
    Closed meshes (``posed.closed``, ``template_closed``) are cast against their facing half only."""
    frame = posed.frame
    body = frame.body
    if not (_finite(body.pose, body.betas, body.transl, frame.to_world) and (frame.object is None or _finite(frame.object.pose))):
        return "invalid_input"
    if not _finite(posed.vertices, posed.joints24):
        return "degenerate_mesh"

    placement = context.placement
    sensor_pose = placement.sensor_pose(frame.timestamp - context.first_time)
    native_to_world = _lifted(frame, placement)
    native_to_sensor = np.linalg.solve(sensor_pose, native_to_world)
    rot, shift = native_to_sensor[:3, :3], native_to_sensor[:3, 3]
    human_v = posed.vertices @ rot.T + shift
    lo, hi = labels.bounds(human_v)
    if _flat(lo, hi):
        return "degenerate_mesh"
    farthest = _farthest(human_v)
    obj_v = obj_f = None
    if template is not None:
        obj_v = template.posed_vertices(frame.object) @ rot.T + shift
        obj_f = template.faces
        if not _finite(obj_v) or len(obj_f) == 0 or obj_f.max() >= len(obj_v):
            return "degenerate_mesh"
        obj_lo, obj_hi = labels.bounds(obj_v)
        if _flat(obj_lo, obj_hi):
            return "degenerate_mesh"
        lo, hi = np.minimum(lo, obj_lo), np.maximum(hi, obj_hi)
        farthest = max(farthest, _farthest(obj_v))
    if not _in_vertical_fov(human_v, sensor):
        return "outside_fov"

    lo, hi = lo - config.window_margin, hi + config.window_margin
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    window = sensors.angular_window(corners, sensor, margin_deg=0.0)
    phase = sensors.random_phase(sensor, _stream(config, frame, "phase"))
    rays = sensors.sensor_rays(sensor, window, phase)
    if len(rays) == 0:
        return "outside_fov"
    ground, boxes = _background_in_sensor_frame(placement, sensor_pose)
    heights = sensor.origin_offsets_m
    faces = posed.model.faces
    return FrameGeometry(
        frame=frame, sensor_pose=sensor_pose, native_to_world=native_to_world,
        human_vertices=human_v, human_faces=faces, joints=posed.joints24 @ rot.T + shift,
        object_vertices=obj_v, object_faces=obj_f, ground=ground, boxes=boxes, rays=rays,
        farthest=math.sqrt(farthest),
        human_cast=scene.visible_faces(human_v, faces, heights) if posed.closed else np.arange(len(faces)),
        object_cast=None if obj_v is None else (
            scene.visible_faces(obj_v, obj_f, heights) if template_closed else np.arange(len(obj_f))),
    )


def cast_rays(geometry: FrameGeometry, backend: str) -> scene.Hits:
    """First hit of every ray: the mesh scene (a BVH over human and object) or the analytic background."""
    rays = geometry.rays
    meshes = geometry.cast_meshes
    hits = raycast.build_scene(meshes, backend=backend, threads=1).cast(rays.origins, rays.directions)
    face = np.full(len(hits.face), -1, dtype=np.int64)
    for g, cast in enumerate((geometry.human_cast, geometry.object_cast)[: len(meshes)]):
        on = hits.geometry == g
        face[on] = cast[hits.face[on]]  # back to the whole mesh's face numbers
    background_t = scene.intersect_background(rays.origins, rays.directions, geometry.ground, geometry.boxes)
    return scene.nearest_hits(hits.t, hits.geometry, face, background_t)


def vertex_contact(geometry: FrameGeometry, threshold: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Human and object vertex contact (exact vertex-to-surface distance below ``threshold``)."""
    if geometry.object_vertices is None:
        return np.zeros(len(geometry.human_vertices), dtype=bool), None
    return labels.mesh_contact(geometry.human_vertices, geometry.human_faces, geometry.object_vertices,
                               geometry.object_faces, threshold)


def render_frame(
    posed: PosedFrame,
    template: ObjectTemplate | None,
    object_id: int,
    context: SequenceContext,
    sensor: sensors.Sensor,
    config: RenderConfig,
    n_betas: int,
    template_closed: bool = False,
) -> FrameRecord | str:
    """Render one posed frame into a shard record; a skip reason (one of :data:`SKIP_REASONS`) instead
    when it cannot or should not be written. ``object_id`` keys the shard's objects table; betas are
    zero-padded to the shard's ``n_betas``."""
    geometry = frame_geometry(posed, template, context, sensor, config, template_closed)
    if isinstance(geometry, str):
        return geometry
    frame, rays = geometry.frame, geometry.rays
    hits = cast_rays(geometry, config.backend)
    ranges, keep = sensors.apply_sensor_noise(sensor, rays, hits.t, _stream(config, frame, "noise"), context.beam_bias)
    keep &= hits.kind != scene.MISS
    keep &= (hits.kind != scene.BACKGROUND) | (hits.t <= geometry.farthest + config.background_depth)
    kind, face = hits.kind[keep], hits.face[keep]
    if int((kind == scene.HUMAN).sum()) < config.min_points:
        return "too_few_points"

    human_vc, object_vc = vertex_contact(geometry, config.contact_threshold)
    human_fc = labels.face_contact(human_vc, geometry.human_faces)
    object_fc = np.zeros(0, dtype=bool) if object_vc is None else labels.face_contact(object_vc, geometry.object_faces)
    part, contact = _hit_labels(kind, face, posed.model.face_parts, human_fc, object_fc)

    obj_v = geometry.object_vertices
    centroid = None if obj_v is None else labels.surface_centroid(obj_v, geometry.object_faces)
    keypoints, visible = labels.keypoints(geometry.joints, centroid, object_visible=bool((kind == scene.OBJECT).any()))
    body = frame.body
    body_pose, transl = _placed_body(body.pose, body.family, posed, geometry.native_to_world)
    betas = np.zeros(n_betas, dtype=np.float32)
    betas[: min(n_betas, body.betas.size)] = body.betas[:n_betas]
    return FrameRecord(
        xyz=sensors.points_along_rays(rays.origins[keep], rays.directions[keep], ranges[keep]),
        part=part,
        contact=contact,
        ring=rays.ring[keep],
        keypoints=keypoints,
        keypoint_visible=visible,
        keypoint_contact=labels.keypoint_contact(human_vc, posed.model.vertex_parts, object_vc),
        joints=geometry.joints,
        body_pose=body_pose,
        betas=betas,
        transl=transl,
        sensor_pose=geometry.sensor_pose,
        box=labels.human_box(geometry.human_vertices, geometry.joints),
        sequence=frame.sequence,
        frame_index=int(frame.frame_index),
        seed=seeding.seed(config.seed, frame.dataset, frame.sequence, frame.frame_index),
        object_id=object_id if template is not None else -1,
        object_pose=None if template is None else geometry.native_to_world @ frame.object.pose,
    )


def _stream(config: RenderConfig, frame: Frame, purpose: str) -> np.random.Generator:
    """The frame's random stream for one purpose (``phase``, ``noise``)."""
    return seeding.rng(config.seed, frame.dataset, frame.sequence, frame.frame_index, purpose)


def _hit_labels(
    kind: np.ndarray, face: np.ndarray, human_face_parts: np.ndarray, human_fc: np.ndarray, object_fc: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-hit part and contact: the hit human face's part and contact, the object's part and its hit
    face's contact, background elsewhere."""
    part = np.full(len(kind), BACKGROUND, dtype=np.uint8)
    contact = np.zeros(len(kind), dtype=bool)
    human, obj = kind == scene.HUMAN, kind == scene.OBJECT
    part[human] = human_face_parts[face[human]]
    contact[human] = human_fc[face[human]]
    part[obj] = OBJECT
    contact[obj] = object_fc[face[obj]]
    return labels.point_labels(part, contact)


def _finite(*arrays: np.ndarray) -> bool:
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


def _flat(lo: np.ndarray, hi: np.ndarray) -> bool:
    """A mesh with no extent (every vertex in one place, bounds ``lo``..``hi``) cannot be hit meaningfully."""
    return bool((hi - lo).max() < 1e-6)


def _farthest(vertices: np.ndarray) -> float:
    """The largest squared distance of a vertex from the sensor."""
    x, y, z = vertices[:, 0], vertices[:, 1], vertices[:, 2]
    return float((x * x + y * y + z * z).max())


def _lifted(frame: Frame, placement: SequencePlacement) -> np.ndarray:
    """Native -> world: the source's ``to_world``, then lifted onto the tilted ground at the body's position."""
    world_transl = frame.to_world[:3, :3] @ frame.body.transl + frame.to_world[:3, 3]
    out = frame.to_world.copy()
    out[2, 3] += float(placement.lift(world_transl[:2]))
    return out


def _in_vertical_fov(vertices: np.ndarray, sensor: sensors.Sensor) -> bool:
    """Whether any beam's elevation falls inside the human's elevation span (sensor frame)."""
    r = np.hypot(vertices[:, 0], vertices[:, 1])
    lo_el, hi_el = math.inf, -math.inf
    for offset in np.unique(sensor.origin_offsets_m):
        slope = (vertices[:, 2] - offset) / np.maximum(r, 1e-12)  # elevation grows with z / r
        lo_el = min(lo_el, math.degrees(math.atan(float(slope.min()))))
        hi_el = max(hi_el, math.degrees(math.atan(float(slope.max()))))
    beams = sensor.elevations_deg
    return bool(np.any((beams >= lo_el) & (beams <= hi_el)))


def _background_in_sensor_frame(placement: SequencePlacement, sensor_pose: np.ndarray) -> tuple[Plane, tuple[Box, ...]]:
    rot, t = sensor_pose[:3, :3], sensor_pose[:3, 3]
    ground = Plane(point=(placement.ground.point - t) @ rot, normal=placement.ground.normal @ rot)
    boxes = tuple(Box(centre=(b.centre - t) @ rot, rotation=rot.T @ b.rotation, half=b.half) for b in placement.boxes)
    return ground, boxes


def _placed_body(pose: np.ndarray, family: str, posed: PosedFrame, native_to_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SMPL-72 pose and translation that pose the body where it was rendered, in the world frame.

    The root rotation is composed with the native -> world rotation; the translation is chosen so
    that the rotated root joint lands where it is: ``transl = R (J0 + t) + s - J0``.
    """
    pose72 = to_smpl_pose(pose, family).astype(np.float64)
    rot = native_to_world[:3, :3]
    pose72[:3] = matrix_to_axis_angle(rot @ axis_angle_to_matrix(pose72[:3]))
    pelvis = posed.joints24[0] @ rot.T + native_to_world[:3, 3]
    return pose72, pelvis - posed.rest_pelvis


# ----------------------------------------------------------------------------------------------- one shard


def sequence_context(
    source: Source, ref: SequenceRef, start: int, stop: int, config: RenderConfig, sensor: sensors.Sensor
) -> tuple[SequenceContext, list[Frame]]:
    """Read one sequence once: its whole path places it; frames ``start..stop`` are kept to render."""
    path: list[np.ndarray] = []
    kept: list[Frame] = []
    first_time = last_time = None
    for i, frame in enumerate(source.frames(ref)):
        if i >= ref.n_frames:
            break
        if first_time is None:
            first_time = float(frame.timestamp)
        last_time = float(frame.timestamp)
        to_world = frame.to_world
        points = [frame.body.transl]
        if frame.object is not None:
            points.append(frame.object.pose[:3, 3])
        for p in points:
            world = to_world[:3, :3] @ p + to_world[:3, 3]
            if np.all(np.isfinite(world)):
                path.append(world[:2])
        if start <= i < stop:
            kept.append(frame)
    if first_time is None:
        raise UserError(f"{config.dataset}: sequence {ref.sequence!r} yielded no frames (it claims {ref.n_frames})")
    path_xy = np.array(path) if path else np.zeros((1, 2))
    rng = seeding.rng(config.seed, ref.dataset, ref.sequence, seeding.SEQUENCE_LEVEL, "placement")
    placement = place_sequence(rng, config.placement(), path_xy, max(last_time - first_time, 0.0), ref.wall)
    bias_rng = seeding.rng(config.seed, ref.dataset, ref.sequence, seeding.SEQUENCE_LEVEL, "beam-bias")
    object_rng = seeding.rng(config.seed, ref.dataset, ref.sequence, seeding.SEQUENCE_LEVEL, "object")
    context = SequenceContext(
        ref=ref,
        placement=placement,
        first_time=first_time,
        beam_bias=sensors.draw_beam_bias(sensor.noise, sensor.n_beams, bias_rng),
        object_kept=bool(object_rng.random() < config.object_prob),
    )
    return context, kept


def pose_frames(frames: list[Frame], models: Callable[[Frame], BodyModel]) -> Iterator[PosedFrame]:
    """Pose frames in batches of up to :data:`LBS_BATCH` consecutive frames sharing one body model."""
    i = 0
    while i < len(frames):
        model = models(frames[i])
        j = i + 1
        while j < len(frames) and j - i < LBS_BATCH and models(frames[j]) is model and _same_shape(frames[i], frames[j]):
            j += 1
        batch = frames[i:j]
        pose = np.stack([f.body.pose for f in batch])
        betas = np.stack([f.body.betas for f in batch])
        transl = np.stack([f.body.transl for f in batch])
        expression = None
        if model.family == "smplx" and batch[0].body.expression is not None:
            expression = np.stack([f.body.expression for f in batch])
        with np.errstate(invalid="ignore", over="ignore"):
            out = model.forward(pose, betas[:, : model.num_betas], transl, expression=expression)
            rest = model.rest_joints(betas[:, : model.num_betas])[:, 0]
        closed = models.closed(model)
        for k, frame in enumerate(batch):
            yield PosedFrame(frame=frame, model=model, vertices=out.vertices[k], joints24=out.joints24[k],
                             rest_pelvis=rest[k], closed=closed)
        i = j


def _same_shape(a: Frame, b: Frame) -> bool:
    ea, eb = a.body.expression, b.body.expression
    return a.body.betas.shape == b.body.betas.shape and (ea is None) == (eb is None) and (ea is None or ea.shape == eb.shape)


class BodyModels:
    """The body models one shard needs, loaded once each: (model, family, gender) -> BodyModel."""

    def __init__(self, body_model: str) -> None:
        self._user = body_model
        self._loaded: dict[tuple[str, str, str], BodyModel] = {}
        self._closed: dict[int, bool] = {}

    def closed(self, model: BodyModel) -> bool:
        """Whether ``model``'s mesh is closed and consistently wound (checked once per model)."""
        if id(model) not in self._closed:
            self._closed[id(model)] = scene.is_closed(model.faces)
        return self._closed[id(model)]

    def __call__(self, frame: Frame) -> BodyModel:
        body = frame.body
        key = (body.model, body.family, body.gender)
        if key not in self._loaded:
            if body.model == "open":
                self._loaded[key] = load_body_model("open", gender=body.gender)
            else:
                if self._user == "open":
                    raise UserError(
                        f"{frame.dataset} frames need a {body.family} body model file; pass --body-model DIR"
                    )
                self._loaded[key] = load_body_model(self._user, gender=body.gender, family=body.family)
        return self._loaded[key]


def render_shard(
    source: Source,
    plan: ShardPlan,
    config: RenderConfig,
    sensor: sensors.Sensor,
    path: str | os.PathLike[str],
    generator: dict[str, Any],
    on_frame: Callable[[], None] | None = None,
    models: BodyModels | None = None,
    overwrite: bool = False,
) -> ShardStats:
    """Render one shard's frames into a new shard at ``path`` (written under a temporary name and
    renamed into place when complete; ``overwrite`` replaces a shard already there only then); skipped
    frames are counted in the shard's ``skipped``. ``models`` may carry body models loaded for earlier shards."""
    sequences = [
        sequence_context(source, piece.ref, piece.start, piece.stop, config, sensor) for piece in plan.slices
    ]
    names = sorted({f.object.template for context, frames in sequences if context.object_kept
                    for f in frames if f.object is not None})
    templates = {name: source.template(name) for name in names}
    closed = {name: scene.is_closed(t.faces) for name, t in templates.items()}
    object_ids = {name: i for i, name in enumerate(names)}
    objects = {i: {"name": name, "category": templates[name].category} for name, i in object_ids.items()}
    n_betas = max((f.body.betas.size for _, frames in sequences for f in frames), default=10)

    models = models or BodyModels(config.body_model)
    stats = ShardStats()
    points: list[int] = []
    writer = ShardWriter(
        path, dataset=source.name, source=source.kind, sensor=sensor.to_dict(), fps=float(source.fps),
        generator=generator, objects=objects, n_betas=n_betas, overwrite=overwrite,
    )
    with writer:
        for context, frames in sequences:
            valid = [f for f in frames if _finite(f.body.pose, f.body.betas, f.body.transl)]
            _skip(writer, stats, "invalid_input", len(frames) - len(valid), on_frame)
            for posed in pose_frames(valid, models):
                template = None
                state = posed.frame.object
                if state is not None and context.object_kept:
                    template = templates[state.template]
                object_id = -1 if template is None else object_ids[template.name]
                result = render_frame(posed, template, object_id, context, sensor, config, n_betas,
                                      template is not None and closed[template.name])
                if isinstance(result, str):
                    _skip(writer, stats, result, 1, on_frame)
                    continue
                writer.add(result)
                stats.written += 1
                points.append(result.n_points)
                if on_frame:
                    on_frame()
    stats.points = np.asarray(points, dtype=np.int32)
    return stats


def _skip(writer: ShardWriter, stats: ShardStats, reason: str, count: int, on_frame: Callable[[], None] | None) -> None:
    if count <= 0:
        return
    writer.skip(reason, count)
    stats.skipped[reason] += count
    if on_frame:
        for _ in range(count):
            on_frame()
