"""Shard format v1 (the contract between hoilgen and hoil_model): label conventions, writer, reader, checks.

A shard is one Zarr v3 group directory holding a few hundred to a few thousand rendered frames, their
points concatenated: frame ``i`` owns points ``offsets[i]:offsets[i+1]``. Point arrays are chunked by
``chunk_points`` (about 65k) points, frame arrays by ``frame_chunk`` frames, all Blosc-Zstd compressed.
Every array is described in the group's ``schema`` attribute (meaning, units, frame), so a user can open a
shard with plain ``zarr`` and understand it from the attributes alone.

:class:`ShardWriter` buffers frames and writes whole chunks (per-frame appends are slow), under a
temporary name in the same folder (``.NAME.PID-TOKEN.partial``, unique per writer), renamed into place only
when complete: a crash never leaves a partial shard under the final name, and a replaced shard is swapped out
only then. Identical input gives byte-identical files (no clocks; only the temporary name is random).

This module stays light (numpy and zarr only): ``hoil_model`` imports it.
"""

from __future__ import annotations

import math
import os
import secrets
import shutil
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zarr
from zarr.codecs import BloscCodec, BloscShuffle

from hoilgen.errors import UserError

FORMAT = "hoil-shard"
VERSION = 1
READABLE_VERSIONS = (1,)

SMPL_JOINTS = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_hand", "right_hand",
)
N_PARTS = 24
OBJECT = 24  # class of object points
BACKGROUND = 25  # class of ground, wall and distractor points
CLASSES = SMPL_JOINTS + ("object", "background")
KEYPOINT_JOINTS = (0, 1, 2, 4, 5, 7, 8, 12, 15, 16, 17, 18, 19, 20, 21)  # SMPL joints used as keypoints
OBJECT_KEYPOINT = 15  # index of the object-centroid keypoint
KEYPOINTS = tuple(SMPL_JOINTS[j] for j in KEYPOINT_JOINTS) + ("object",)
N_KEYPOINTS = 16
CONTACT_UNDEFINED = 255  # contact value of background points
SOURCES = ("procedural", "real")


@dataclass(frozen=True)
class ArraySpec:
    """One array of the format: dtype, shape (``N`` points, ``F`` frames, ``B`` shape coefficients), docs."""

    name: str
    dtype: str
    shape: tuple[int | str, ...]
    units: str
    frame: str
    description: str
    optional: bool = False

    @property
    def group(self) -> str:
        return self.name.split("/")[0]

    @property
    def key(self) -> str:
        return self.name.split("/")[1]


SCHEMA = (
    ArraySpec("points/xyz", "float32", ("N", 3), "m", "sensor", "point positions (x forward, y left, z up)"),
    ArraySpec("points/part", "uint8", ("N",), "", "", "class index into attrs classes: 0-23 SMPL body parts "
              "(SMPL joint order), 24 object, 25 background (ground, wall, distractors)"),
    ArraySpec("points/contact", "uint8", ("N",), "", "", "1 if the point's surface is in human-object contact "
              "(vertex-to-surface distance < 5 cm), 0 if not; 255 (undefined) exactly on background points"),
    ArraySpec("points/ring", "uint16", ("N",), "", "", "beam that measured the point: index into attrs "
              "sensor.elevations_deg (beams listed bottom to top)"),
    ArraySpec("points/intensity", "float32", ("N",), "", "", "return intensity in [0, 1]", optional=True),
    ArraySpec("frames/offsets", "int64", ("F+1",), "points", "", "frame i owns points offsets[i]:offsets[i+1]; "
              "offsets[0] = 0, offsets[F] = n_points"),
    ArraySpec("frames/keypoints", "float32", ("F", N_KEYPOINTS, 3), "m", "sensor", "the 16 keypoints of attrs "
              "keypoints: 15 SMPL joints, then the object centroid (zeros when there is no object)"),
    ArraySpec("frames/keypoint_visible", "bool", ("F", N_KEYPOINTS), "", "", "keypoint is valid; the object "
              "keypoint (15) is false when object_present is false"),
    ArraySpec("frames/keypoint_contact", "uint8", ("F", N_KEYPOINTS), "", "", "1 if any vertex of the "
              "keypoint's body part (or, for the object keypoint, of the object) is in contact, else 0"),
    ArraySpec("frames/joints", "float32", ("F", 24, 3), "m", "sensor", "the 24 SMPL joints"),
    ArraySpec("frames/body_pose", "float32", ("F", 72), "rad", "world", "axis-angle rotation of the 24 SMPL "
              "joints, root first (the root rotation is relative to the world frame)"),
    ArraySpec("frames/betas", "float32", ("F", "B"), "", "", "body shape coefficients of the body model"),
    ArraySpec("frames/transl", "float32", ("F", 3), "m", "world", "body translation"),
    ArraySpec("frames/object_present", "bool", ("F",), "", "", "the frame has an object"),
    ArraySpec("frames/object_id", "int16", ("F",), "", "", "key into attrs objects; -1 when no object"),
    ArraySpec("frames/object_pose", "float32", ("F", 4, 4), "m", "world", "object template-to-world "
              "transform (may scale); identity when no object"),
    ArraySpec("frames/sensor_pose", "float32", ("F", 4, 4), "m", "world", "rigid sensor-to-world transform: "
              "world = R @ sensor + t"),
    ArraySpec("frames/box", "float32", ("F", 7), "m, rad", "sensor", "human box: centre xyz, size (length, "
              "width, height), yaw about z"),
    ArraySpec("frames/sequence", "int32", ("F",), "", "", "index into attrs sequences"),
    ArraySpec("frames/frame_index", "int32", ("F",), "", "", "frame number within its sequence"),
    ArraySpec("frames/seed", "uint64", ("F",), "", "", "the frame's random seed (hoilgen.seeding.seed)"),
)
SPECS = {spec.name: spec for spec in SCHEMA}
POINT_KEYS = tuple(s.key for s in SCHEMA if s.group == "points")
FRAME_KEYS = tuple(s.key for s in SCHEMA if s.group == "frames" and s.key != "offsets")


def schema_attr() -> dict[str, dict[str, Any]]:
    """The ``schema`` group attribute: every array's dtype, shape, units, coordinate frame and meaning."""
    return {
        s.name: {"dtype": s.dtype, "shape": list(s.shape), "units": s.units, "frame": s.frame,
                 "description": s.description, "optional": s.optional}
        for s in SCHEMA
    }


# ----------------------------------------------------------------------------------------------- writer


@dataclass(eq=False)
class FrameRecord:
    """One rendered frame, as the render loop hands it to :class:`ShardWriter` (n points).

    ``sequence`` is the sequence id (the writer numbers sequences in order of appearance);
    ``object_id`` is -1 when the frame has no object, else a key of the writer's ``objects`` table.
    """

    xyz: np.ndarray
    part: np.ndarray
    contact: np.ndarray
    ring: np.ndarray
    keypoints: np.ndarray
    keypoint_visible: np.ndarray
    keypoint_contact: np.ndarray
    joints: np.ndarray
    body_pose: np.ndarray
    betas: np.ndarray
    transl: np.ndarray
    sensor_pose: np.ndarray
    box: np.ndarray
    sequence: str
    frame_index: int
    seed: int
    object_id: int = -1
    object_pose: np.ndarray | None = None
    intensity: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.xyz = _coerce(self.xyz, "float32", (-1, 3), "xyz")
        n = self.xyz.shape[0]
        self.part = _coerce(self.part, "uint8", (n,), "part")
        self.contact = _coerce(self.contact, "uint8", (n,), "contact")
        self.ring = _coerce(self.ring, "uint16", (n,), "ring")
        if self.intensity is not None:
            self.intensity = _coerce(self.intensity, "float32", (n,), "intensity")
        self.keypoints = _coerce(self.keypoints, "float32", (N_KEYPOINTS, 3), "keypoints")
        self.keypoint_visible = _coerce(self.keypoint_visible, "bool", (N_KEYPOINTS,), "keypoint_visible")
        self.keypoint_contact = _coerce(self.keypoint_contact, "uint8", (N_KEYPOINTS,), "keypoint_contact")
        self.joints = _coerce(self.joints, "float32", (24, 3), "joints")
        self.body_pose = _coerce(self.body_pose, "float32", (72,), "body_pose")
        self.betas = _coerce(self.betas, "float32", (-1,), "betas")
        self.transl = _coerce(self.transl, "float32", (3,), "transl")
        self.sensor_pose = _coerce(self.sensor_pose, "float32", (4, 4), "sensor_pose")
        self.box = _coerce(self.box, "float32", (7,), "box")
        pose = np.eye(4) if self.object_pose is None else self.object_pose
        self.object_pose = _coerce(pose, "float32", (4, 4), "object_pose")
        self.object_id = int(self.object_id)
        self.frame_index = int(self.frame_index)
        self.seed = int(self.seed)
        if not -1 <= self.object_id <= np.iinfo(np.int16).max:
            raise ValueError(f"object_id must be -1 or a non-negative int16, got {self.object_id}")
        if not 0 <= self.seed < 2**64:
            raise ValueError(f"seed must fit in uint64, got {self.seed}")

    @property
    def n_points(self) -> int:
        return int(self.xyz.shape[0])

    def frame_values(self) -> dict[str, np.ndarray]:
        """The per-frame arrays keyed as in :data:`FRAME_KEYS` (``sequence`` excluded: the writer numbers it)."""
        values = {k: getattr(self, k) for k in FRAME_KEYS if k not in ("sequence", "object_present")}
        values["object_present"] = np.bool_(self.object_id >= 0)
        return values


class ShardWriter:
    """Write frames into a new shard at ``path``: ``add`` each record, then ``close`` (or use ``with``).

    ``sensor`` is the resolved sensor's ``to_dict()``; ``generator`` holds the package version, seed and
    resolved configuration; ``objects`` maps object ids to ``{"name", "category"}``. Memory stays bounded by
    one chunk of points and one chunk of frames, whatever the number of frames.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        dataset: str,
        source: str,
        sensor: Mapping[str, Any],
        fps: float,
        generator: Mapping[str, Any],
        objects: Mapping[int, Mapping[str, str]] | None = None,
        n_betas: int = 10,
        intensity: bool = False,
        chunk_points: int = 65536,
        frame_chunk: int = 256,
        overwrite: bool = False,
    ) -> None:
        if source not in SOURCES:
            raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
        if "elevations_deg" not in sensor:
            raise ValueError("sensor must be a Sensor.to_dict() (it has no elevations_deg)")
        if chunk_points < 1 or frame_chunk < 1 or n_betas < 0:
            raise ValueError("chunk_points and frame_chunk must be >= 1 and n_betas >= 0")
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise FileExistsError(f"{self.path} exists; pass overwrite=True to replace it")
        token = f"{os.getpid()}-{secrets.token_hex(4)}"  # two writers of one path never share a name
        self._tmp = self.path.with_name(f".{self.path.name}.{token}.partial")
        self._old = self.path.with_name(f".{self.path.name}.{token}.replaced")
        self._overwrite = bool(overwrite)
        self._attrs = {
            "format": FORMAT,
            "version": VERSION,
            "dataset": str(dataset),
            "source": source,
            "sensor": _plain(sensor),
            "classes": list(CLASSES),
            "keypoints": list(KEYPOINTS),
            "keypoint_joints": list(KEYPOINT_JOINTS),
            "n_frames": 0,
            "n_points": 0,
            "fps": float(fps),
            "sequences": [],
            "objects": {str(int(k)): {"name": str(v["name"]), "category": str(v["category"])}
                        for k, v in sorted((objects or {}).items())},
            "generator": _plain(generator),
            "skipped": {},
            "chunk_points": int(chunk_points),
            "frame_chunk": int(frame_chunk),
            "schema": schema_attr(),
        }
        self._n_betas = int(n_betas)
        self._intensity = bool(intensity)
        self._chunk_points = int(chunk_points)
        self._frame_chunk = int(frame_chunk)
        self._sequences: dict[str, int] = {}
        self._skipped: dict[str, int] = {}
        self._points_written = 0
        self._frames_written = 0
        self._point_buffer: dict[str, list[np.ndarray]] = {k: [] for k in self._point_keys()}
        self._buffered_points = 0
        self._frame_buffer: dict[str, list[Any]] = {k: [] for k in FRAME_KEYS + ("offsets",)}
        self._closed = False
        try:
            self._group = zarr.open_group(self._tmp, mode="w", zarr_format=3, attributes={"format": FORMAT})
            self._arrays = self._create_arrays()
        except BaseException:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise

    def _point_keys(self) -> tuple[str, ...]:
        return tuple(k for k in POINT_KEYS if k != "intensity" or self._intensity)

    def _create_arrays(self) -> dict[str, Any]:
        arrays = {}
        groups = {name: self._group.create_group(name) for name in ("points", "frames")}
        for spec in SCHEMA:
            if spec.key == "intensity" and not self._intensity:
                continue
            tail = tuple(self._n_betas if d == "B" else d for d in spec.shape[1:])
            chunk = self._chunk_points if spec.group == "points" else self._frame_chunk
            shape = (1 if spec.key == "offsets" else 0,) + tail
            dims = ("point",) if spec.group == "points" else ("frame",)
            dims += tuple(f"{spec.key}_{i}" for i in range(len(tail)))
            arrays[spec.key] = groups[spec.group].create_array(
                spec.key,
                shape=shape,
                dtype=spec.dtype,
                chunks=(chunk,) + tuple(int(t) for t in tail),
                compressors=[_codec(spec.dtype)],
                fill_value=0,
                dimension_names=dims,
                attributes={"units": spec.units, "frame": spec.frame, "description": spec.description},
            )
        arrays["offsets"][0:1] = np.zeros(1, np.int64)
        return arrays

    def add(self, record: FrameRecord) -> None:
        """Buffer one frame; full chunks are written as they fill."""
        if self._closed:
            raise RuntimeError("this ShardWriter is closed")
        if (record.intensity is not None) != self._intensity:
            raise ValueError(f"this shard was opened with intensity={self._intensity}")
        if record.betas.size != self._n_betas:
            raise ValueError(f"record has {record.betas.size} betas, the shard {self._n_betas}")
        if record.object_id >= 0 and str(record.object_id) not in self._attrs["objects"]:
            raise ValueError(f"object_id {record.object_id} is not in the shard's objects table")
        for key in self._point_keys():
            self._point_buffer[key].append(getattr(record, key))
        self._buffered_points += record.n_points
        values = record.frame_values()
        values["sequence"] = self._sequences.setdefault(record.sequence, len(self._sequences))
        for key in FRAME_KEYS:
            self._frame_buffer[key].append(values[key])
        self._frame_buffer["offsets"].append(self._points_written + self._buffered_points)
        if self._buffered_points >= self._chunk_points:
            self._flush_points(final=False)
        if len(self._frame_buffer["offsets"]) >= self._frame_chunk:
            self._flush_frames()

    def skip(self, reason: str, count: int = 1) -> None:
        """Count a frame that was not written (NaN pose, degenerate mesh, ...); stored in attrs ``skipped``."""
        self._skipped[reason] = self._skipped.get(reason, 0) + int(count)

    def _flush_points(self, final: bool) -> None:
        if self._buffered_points == 0:
            return
        n = self._buffered_points if final else (self._buffered_points // self._chunk_points) * self._chunk_points
        start = self._points_written
        for key in self._point_keys():
            data = np.concatenate(self._point_buffer[key])
            array = self._arrays[key]
            array.resize((start + n,) + array.shape[1:])
            array[start:start + n] = data[:n]
            self._point_buffer[key] = [data[n:]] if n < len(data) else []
        self._points_written += n
        self._buffered_points -= n

    def _flush_frames(self) -> None:
        m = len(self._frame_buffer["offsets"])
        if m == 0:
            return
        start = self._frames_written
        for key in FRAME_KEYS:
            array = self._arrays[key]
            array.resize((start + m,) + array.shape[1:])
            array[start:start + m] = np.stack(self._frame_buffer[key]).astype(array.dtype)
            self._frame_buffer[key] = []
        offsets = self._arrays["offsets"]
        offsets.resize((start + m + 1,))
        offsets[start + 1:start + m + 1] = np.asarray(self._frame_buffer["offsets"], np.int64)
        self._frame_buffer["offsets"] = []
        self._frames_written += m

    def close(self) -> Path:
        """Write what is buffered and the final attributes, then move the shard into place. A shard already
        at ``path`` (``overwrite=True``) is renamed aside, the new one renamed in, the old one deleted. Used
        as a context manager, a failure before that removes the partial and leaves the old shard as it was."""
        if self._closed:
            return self.path
        self._flush_points(final=True)
        self._flush_frames()
        attrs = dict(self._attrs)
        attrs["n_frames"] = self._frames_written
        attrs["n_points"] = self._points_written
        attrs["sequences"] = list(self._sequences)
        attrs["skipped"] = dict(sorted(self._skipped.items()))
        self._group.attrs.put(attrs)
        if os.path.lexists(self.path) and not self._overwrite:
            raise FileExistsError(f"{self.path} appeared while this shard was written; it was left as it is")
        self._closed = True
        if os.path.lexists(self.path):
            os.replace(self.path, self._old)
            os.replace(self._tmp, self.path)
            shutil.rmtree(self._old)
        else:
            os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop everything written so far; nothing appears under the final name."""
        self._closed = True
        if self._tmp.exists():
            shutil.rmtree(self._tmp)

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None:
            self.abort()
            return
        try:
            self.close()
        except BaseException:
            self.abort()
            raise


# ----------------------------------------------------------------------------------------------- reader


class Shard:
    """An opened, checked shard. Arrays are read on demand; ``offsets`` is held in memory."""

    def __init__(self, path: Path, attrs: dict[str, Any], arrays: dict[str, Any], offsets: np.ndarray) -> None:
        self.path = path
        self.attrs = attrs
        self._arrays = arrays
        self.offsets = offsets
        self.offsets.setflags(write=False)

    @property
    def n_frames(self) -> int:
        return int(self.offsets.size - 1)

    @property
    def n_points(self) -> int:
        return int(self.offsets[-1])

    @property
    def version(self) -> int:
        return int(self.attrs["version"])

    @property
    def point_keys(self) -> tuple[str, ...]:
        return tuple(k for k in POINT_KEYS if k in self._arrays)

    @property
    def frame_chunk(self) -> int:
        """Frames per stored chunk: reading whole aligned blocks of this many frames is cheapest."""
        return int(self._arrays["keypoints"].chunks[0])

    @property
    def chunk_points(self) -> int:
        return int(self._arrays["xyz"].chunks[0])

    def __len__(self) -> int:
        return self.n_frames

    def points(self, start: int, stop: int, keys: Iterable[str] | None = None) -> dict[str, np.ndarray]:
        """Point arrays ``[start, stop)`` (point indices), one read per array; ``keys`` limits which."""
        start, stop = _check_range(start, stop, self.n_points, "point")
        return {k: self._arrays[k][start:stop] for k in self._select(self.point_keys, keys)}

    def frames(self, start: int, stop: int, keys: Iterable[str] | None = None) -> dict[str, np.ndarray]:
        """Frames ``[start, stop)``: their frame arrays, their points (concatenated) and ``offsets`` (relative,
        ``stop - start + 1`` values from 0). One read per array for the whole block; ``keys`` (point and frame
        array names) limits which arrays are read, e.g. to what a training loader needs."""
        start, stop = _check_range(start, stop, self.n_frames, "frame")
        keys = None if keys is None else set(keys)
        block = self.points(int(self.offsets[start]), int(self.offsets[stop]), keys)
        block.update({k: self._arrays[k][start:stop] for k in self._select(FRAME_KEYS, keys)})
        block["offsets"] = self.offsets[start:stop + 1] - self.offsets[start]
        return block

    def _select(self, available: tuple[str, ...], keys: set[str] | Iterable[str] | None) -> tuple[str, ...]:
        if keys is None:
            return available
        keys = set(keys)
        unknown = keys - set(self.point_keys) - set(FRAME_KEYS) - {"offsets"}
        if unknown:
            raise KeyError(f"{self.path} has no array(s) {sorted(unknown)}")
        return tuple(k for k in available if k in keys)

    def frame(self, i: int) -> dict[str, np.ndarray]:
        """Frame ``i``: its points and its per-frame values (leading frame axis dropped)."""
        i = int(i)
        if not 0 <= i < self.n_frames:
            raise IndexError(f"frame {i} is not in this shard ({self.n_frames} frames)")
        block = self.frames(i, i + 1)
        out = {k: block[k] for k in self.point_keys}
        out.update({k: block[k][0] for k in FRAME_KEYS})
        return out


def open_shard(path: str | os.PathLike[str]) -> Shard:
    """Open a shard, checking format, version, array dtypes and shapes and the offsets; ``UserError`` if not."""
    path = Path(path)
    if not path.is_dir():
        raise UserError(f"{path} is not a hoil shard: no such directory")
    if not (path / "zarr.json").is_file():
        raise UserError(f"{path} is not a hoil shard: no zarr.json (not a Zarr v3 group)")
    try:
        group = zarr.open_group(path, mode="r", zarr_format=3)
        attrs = dict(group.attrs)
    except Exception as exc:  # zarr raises several types for a folder that is not a group
        raise UserError(f"{path} is not a hoil shard: {type(exc).__name__}: {exc}") from None
    if attrs.get("format") != FORMAT:
        found = "missing" if "format" not in attrs else repr(attrs["format"])
        raise UserError(f"{path} is not a hoil shard: its format attribute is {found}, expected {FORMAT!r}")
    version = attrs.get("version")
    if version not in READABLE_VERSIONS:
        readable = ", ".join(str(v) for v in READABLE_VERSIONS)
        raise UserError(f"{path}: unsupported shard version {version} (this hoil reads {readable})")

    arrays: dict[str, Any] = {}
    sizes: dict[str, int] = {}
    for spec in SCHEMA:
        try:
            array = group[spec.name]
        except KeyError:
            if spec.optional:
                continue
            raise UserError(f"{path} is not a valid hoil shard: array {spec.name} is missing") from None
        if not isinstance(array, zarr.Array):
            raise UserError(f"{path} is not a valid hoil shard: {spec.name} is not an array")
        if np.dtype(array.dtype) != np.dtype(spec.dtype):
            raise UserError(f"{path} is not a valid hoil shard: {spec.name} has dtype {array.dtype}, "
                            f"expected {spec.dtype}")
        _check_shape(path, spec, tuple(array.shape), sizes)
        arrays[spec.key] = array
    offsets = np.asarray(arrays["offsets"][:], np.int64)
    problem = _offsets_problem(offsets, sizes["N"])
    if problem:
        raise UserError(f"{path} is not a valid hoil shard: frames/offsets {problem}")
    for key, size in (("n_frames", sizes["F"]), ("n_points", sizes["N"])):
        if attrs.get(key) != size:
            raise UserError(f"{path} is not a valid hoil shard: attribute {key} is {attrs.get(key)!r}, "
                            f"the arrays hold {size}")
    return Shard(path, attrs, arrays, offsets)


def _check_shape(path: Path, spec: ArraySpec, shape: tuple[int, ...], sizes: dict[str, int]) -> None:
    if len(shape) != len(spec.shape):
        raise UserError(f"{path} is not a valid hoil shard: {spec.name} has shape {shape}, expected "
                        f"{_shape_text(spec.shape)}")
    for axis, (dim, want) in enumerate(zip(shape, spec.shape)):
        if want == "F+1":
            want, dim = "F", dim - 1
        if isinstance(want, int):
            ok = dim == want
        else:
            ok = sizes.setdefault(str(want), dim) == dim
        if not ok:
            raise UserError(f"{path} is not a valid hoil shard: {spec.name} has shape {shape}, expected "
                            f"{_shape_text(spec.shape)} with {_sizes_text(sizes)}")


def _offsets_problem(offsets: np.ndarray, n_points: int) -> str | None:
    if offsets.size == 0 or offsets[0] != 0:
        return "must start at 0"
    if np.any(np.diff(offsets) < 0):
        return f"decrease at frame {int(np.argmax(np.diff(offsets) < 0))}"
    if offsets[-1] != n_points:
        return f"end at {int(offsets[-1])}, but there are {n_points} points"
    return None


# ----------------------------------------------------------------------------------------------- validation


def validate_shard(path: str | os.PathLike[str], block_frames: int = 4096, block_points: int = 1 << 20) -> list[str]:
    """Every problem found in the shard at ``path``, one line each (empty when it is valid).

    Beyond :func:`open_shard`'s checks: attributes, finite values, label ranges (part, contact, ring),
    contact 255 exactly on background points, object ids and object-keypoint visibility, rigid sensor
    poses, box sizes. Arrays are read in blocks, so memory stays bounded whatever the shard's size.
    """
    try:
        shard = open_shard(path)
    except UserError as exc:
        return [str(exc)]
    problems = _attribute_problems(shard.attrs)
    tally = _Tally()
    for start in range(0, shard.n_frames, max(1, int(block_frames))):
        stop = min(start + max(1, int(block_frames)), shard.n_frames)
        _check_frames({k: shard._arrays[k][start:stop] for k in FRAME_KEYS}, shard.attrs, start, tally)
    n_beams = _n_beams(shard.attrs)
    for start in range(0, shard.n_points, max(1, int(block_points))):
        stop = min(start + max(1, int(block_points)), shard.n_points)
        _check_points(shard.points(start, stop), n_beams, start, tally)
    return [f"{shard.path}: {p}" for p in problems + tally.lines()]


class _Tally:
    """Counts of each kind of bad value and where the first one is, gathered block by block."""

    def __init__(self) -> None:
        self._counts: dict[str, list[Any]] = {}

    def note(self, label: str, bad: np.ndarray, offset: int, unit: str) -> None:
        hits = np.flatnonzero(bad)
        if hits.size:
            entry = self._counts.setdefault(label, [0, offset + int(hits[0]), unit])
            entry[0] += int(hits.size)

    def lines(self) -> list[str]:
        return [f"{label.format(n=n)} (first at {unit} {first})" for label, (n, first, unit) in self._counts.items()]


def _n_beams(attrs: Mapping[str, Any]) -> int:
    sensor = attrs.get("sensor")
    table = sensor.get("elevations_deg") if isinstance(sensor, Mapping) else None
    return len(table) if isinstance(table, list) else 0


def _attribute_problems(attrs: Mapping[str, Any]) -> list[str]:
    problems = []
    if attrs.get("source") not in SOURCES:
        problems.append(f"attribute source is {attrs.get('source')!r}, expected one of {', '.join(SOURCES)}")
    if list(attrs.get("classes", [])) != list(CLASSES):
        problems.append("attribute classes differs from the 26 classes of format v1")
    if list(attrs.get("keypoints", [])) != list(KEYPOINTS):
        problems.append("attribute keypoints differs from the 16 keypoints of format v1")
    if _n_beams(attrs) == 0:
        problems.append("attribute sensor has no beam table (elevations_deg)")
    fps = attrs.get("fps")
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0:
        problems.append(f"attribute fps is {fps!r}, expected a positive number")
    if not isinstance(attrs.get("sequences"), list):
        problems.append("attribute sequences is not a list")
    objects = attrs.get("objects")
    if not isinstance(objects, Mapping) or not all(
            isinstance(v, Mapping) and {"name", "category"} <= set(v) for v in objects.values()):
        problems.append("attribute objects is not a table of {name, category}")
    skipped = attrs.get("skipped")
    if not isinstance(skipped, Mapping) or not all(isinstance(v, int) and v >= 0 for v in skipped.values()):
        problems.append("attribute skipped is not a table of counts")
    for key in ("dataset", "generator", "schema"):
        if key not in attrs:
            problems.append(f"attribute {key} is missing")
    return problems


def _check_frames(f: Mapping[str, np.ndarray], attrs: Mapping[str, Any], start: int, tally: _Tally) -> None:
    def note(label: str, bad: np.ndarray) -> None:
        tally.note(label, bad, start, "frame")

    n = len(f["sequence"])
    for key in ("keypoints", "joints", "body_pose", "betas", "transl", "object_pose", "sensor_pose", "box"):
        note(f"frames/{key}: {{n}} frame(s) with non-finite values", ~np.isfinite(f[key].reshape(n, -1)).all(axis=1))
    note("frames/keypoint_contact: {n} frame(s) with values other than 0 and 1",
         (f["keypoint_contact"] > 1).any(axis=1))
    present = f["object_present"]
    note("frames/keypoint_visible: {n} frame(s) with a visible object keypoint but no object",
         ~present & f["keypoint_visible"][:, OBJECT_KEYPOINT])
    note("frames/object_id: {n} frame(s) where object_id and object_present disagree (-1 means no object)",
         present != (f["object_id"] >= 0))
    objects = attrs.get("objects")
    known = np.array([int(k) for k in objects], np.int64) if isinstance(objects, Mapping) else np.zeros(0, np.int64)
    note("frames/object_id: {n} frame(s) whose object is not in attribute objects",
         present & ~np.isin(f["object_id"], known))
    for key in ("sensor_pose", "object_pose"):
        bottom = np.abs(f[key][:, 3] - np.array([0, 0, 0, 1], np.float32)).max(axis=1)
        note(f"frames/{key}: {{n}} frame(s) whose last row is not 0 0 0 1", ~(bottom <= 1e-5))
    rot = f["sensor_pose"][:, :3, :3].astype(np.float64)
    with np.errstate(invalid="ignore"):
        err = np.abs(rot @ np.swapaxes(rot, 1, 2) - np.eye(3)).max(axis=(1, 2))
        rigid = (err < 1e-4) & (np.linalg.det(np.nan_to_num(rot)) > 0)
        sizes_ok = (f["box"][:, 3:6] > 0).all(axis=1)
    note("frames/sensor_pose: {n} frame(s) that are not rigid (rotation + translation)", ~rigid)
    note("frames/box: {n} frame(s) with a box size <= 0", ~sizes_ok)
    sequences = attrs.get("sequences")
    n_seq = len(sequences) if isinstance(sequences, list) else 0
    note(f"frames/sequence: {{n}} frame(s) whose sequence is not an index into attribute sequences ({n_seq})",
         (f["sequence"] < 0) | (f["sequence"] >= n_seq))
    note("frames/frame_index: {n} frame(s) with a negative frame index", f["frame_index"] < 0)


def _check_points(p: Mapping[str, np.ndarray], n_beams: int, start: int, tally: _Tally) -> None:
    def note(label: str, bad: np.ndarray) -> None:
        tally.note(label, bad, start, "point")

    note("points/xyz: {n} point(s) with non-finite coordinates", ~np.isfinite(p["xyz"]).all(axis=1))
    note("points/part: {n} value(s) outside 0..25", p["part"] > BACKGROUND)
    contact = p["contact"]
    note("points/contact: {n} value(s) other than 0, 1 and 255", (contact > 1) & (contact != CONTACT_UNDEFINED))
    note("points/contact: {n} point(s) where contact 255 (undefined) and part 25 (background) disagree",
         (contact == CONTACT_UNDEFINED) != (p["part"] == BACKGROUND))
    note(f"points/ring: {{n}} value(s) not below the sensor's {n_beams} beams", p["ring"] >= n_beams)
    if "intensity" in p:
        note("points/intensity: {n} non-finite value(s)", ~np.isfinite(p["intensity"]))


# ----------------------------------------------------------------------------------------------- helpers


def _codec(dtype: str) -> BloscCodec:
    shuffle = BloscShuffle.bitshuffle if np.dtype(dtype).itemsize == 1 else BloscShuffle.shuffle
    return BloscCodec(cname="zstd", clevel=3, shuffle=shuffle)


def _coerce(value: Any, dtype: str, shape: tuple[int, ...], name: str) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype == object:
        raise ValueError(f"{name} must be a numeric array")
    want = np.dtype(dtype)
    if want.kind in "ui" and array.dtype.kind == "f":
        raise ValueError(f"{name} must hold integers, got {array.dtype}")
    if want.kind in "ui" and array.size and (array.min() < np.iinfo(want).min or array.max() > np.iinfo(want).max):
        raise ValueError(f"{name} values do not fit in {dtype}")
    try:
        array = np.array(array.reshape(shape), dtype=want, order="C", copy=True)  # the record owns its data
    except ValueError:
        raise ValueError(f"{name} has shape {np.shape(value)}, expected {shape}") from None
    return array


def _plain(value: Any) -> Any:
    """JSON-able copy of nested mappings, sequences and numpy scalars/arrays (for zarr attributes)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, Path):
        return str(value)
    return value


def _check_range(start: int, stop: int, n: int, what: str) -> tuple[int, int]:
    start, stop = int(start), int(stop)
    if not 0 <= start <= stop <= n:
        raise IndexError(f"{what} range {start}:{stop} is outside 0:{n}")
    return start, stop


def _shape_text(shape: Iterable[int | str]) -> str:
    return "(" + ", ".join(str(d) for d in shape) + ")"


def _sizes_text(sizes: Mapping[str, int]) -> str:
    return ", ".join(f"{k}={v}" for k, v in sizes.items())
