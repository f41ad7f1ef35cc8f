"""One frame's scene: the posed human with per-face parts, the object, the static background, the
rays, and their first hits.

The human and the object change every frame and go into a ray-casting scene (a BVH each, built
per frame), with the background's meshes (pedestrian occluders) in view. The rest of the background
(the tilted ground plane, walls, clutter and occluder boxes) never changes within a sequence and is
intersected analytically, exactly (ray-plane, ray-box slabs); a ray's first hit is the nearer of the
two. Hit kinds: human, object, background, or a miss.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hoilgen import raycast, seeding, sensors
from hoilgen.body import BodyModel
from hoilgen.errors import Skip
from hoilgen.frame import Frame, ObjectTemplate
from hoilgen.occluders import Occluder
from hoilgen.placement import Box, Plane, SequencePlacement
from hoilgen.ray_reach import reachable_faces
from hoilgen.plan import RenderConfig
from hoilgen.reflectivity import SceneReflectivity
from hoilgen.sources.base import SequenceRef

# Hit kinds (not the shard's classes: a human hit takes its face's part, see hoilgen.labels).
HIT_HUMAN, HIT_OBJECT, HIT_BACKGROUND, HIT_MISS = 0, 1, 2, -1
VIEW_MARGIN_DEG = 1.0  # background boxes this close to the rays' window stay in the scene (see box_in_view)


def intersect_plane(origins: np.ndarray, directions: np.ndarray, plane: Plane) -> np.ndarray:
    """Ray parameter of the first hit with ``plane`` (N,), ``inf`` where a ray is parallel or points away."""
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    denom = d @ plane.normal
    num = (plane.point - o) @ plane.normal
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / denom
    return np.where((denom != 0) & (t > 0), t, np.inf)


def intersect_box(origins: np.ndarray, directions: np.ndarray, box: Box) -> np.ndarray:
    """Ray parameter of the entry into the oriented ``box`` (N,), ``inf`` on a miss (slab test).

    Rays starting inside the box count as misses: placement keeps the sensor out of every box.
    """
    o = (np.asarray(origins, dtype=np.float64) - box.centre) @ box.rotation
    d = np.asarray(directions, dtype=np.float64) @ box.rotation
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (-box.half - o) * inv
        t2 = (box.half - o) * inv
    lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)  # NaN (a ray grazing a slab's plane) is ignored below
    near = np.fmax(np.fmax(lo[:, 0], lo[:, 1]), lo[:, 2])
    far = np.fmin(np.fmin(hi[:, 0], hi[:, 1]), hi[:, 2])
    return np.where((near <= far) & (near > 0), near, np.inf)


def intersect_background(origins: np.ndarray, directions: np.ndarray, ground: Plane, boxes: tuple[Box, ...]) -> np.ndarray:
    """Ray parameter of the first background hit (N,): ground plane or any box; ``inf`` on a miss."""
    origins, directions = np.asarray(origins, np.float64), np.asarray(directions, np.float64)
    t = intersect_plane(origins, directions, ground)
    for box in boxes:
        t = np.minimum(t, intersect_box(origins, directions, box))
    return t


@dataclass(frozen=True, eq=False)
class FirstHits:
    """First hits of a frame's rays: ray parameter ``t`` (N,) f8 (``inf`` on a miss), ``kind`` (N,) i1
    (HIT_HUMAN, HIT_OBJECT, HIT_BACKGROUND, HIT_MISS) and ``face`` (N,) i8 (face index within the hit mesh, -1 otherwise)."""

    t: np.ndarray
    kind: np.ndarray
    face: np.ndarray


def nearest_hits(mesh_t: np.ndarray, mesh_kind: np.ndarray, mesh_face: np.ndarray, background_t: np.ndarray) -> FirstHits:
    """Merge the mesh scene's hits with the analytic background's: the nearer one wins per ray.

    A tie (a foot exactly on the ground) goes to the mesh, so body surfaces are never lost to it.
    """
    mesh_t = np.asarray(mesh_t, dtype=np.float64)
    background_wins = background_t < mesh_t
    t = np.where(background_wins, background_t, mesh_t)
    kind = np.where(background_wins, HIT_BACKGROUND, mesh_kind).astype(np.int8)
    face = np.where(background_wins, -1, mesh_face).astype(np.int64)
    missed = ~np.isfinite(t)
    kind[missed] = HIT_MISS
    face[missed] = -1
    return FirstHits(t=t, kind=kind, face=face)


def is_closed(faces: np.ndarray) -> bool:
    """Whether ``faces`` form closed, consistently wound surfaces: every directed edge appears once and
    its reverse appears once (each edge joins exactly two faces, which traverse it in opposite ways)."""
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return False
    n = int(f.max()) + 1
    start = f.reshape(-1)
    end = f[:, [1, 2, 0]].reshape(-1)
    forward = start * n + end
    if len(np.unique(forward)) != len(forward):
        return False
    return bool(np.array_equal(np.sort(forward), np.sort(end * n + start)))


def visible_faces(vertices: np.ndarray, faces: np.ndarray, origin_heights: np.ndarray) -> np.ndarray:
    """Indices of the faces of a *closed* mesh that can be the first hit of a ray from any beam origin
    ``(0, 0, h)``: those facing at least one origin.

    A ray from outside a closed surface enters it through a face turned towards the ray's origin
    before it can meet any face turned away, so casting against the facing half gives the same first
    hits, for about half the BVH build. Orientation (outward or inward normals) is read from the sign
    of the enclosed volume. Only valid where :func:`is_closed` holds and the origins lie outside.
    """
    v = np.asarray(vertices, dtype=np.float64)
    x, y, z = (np.ascontiguousarray(v[:, k]) for k in range(3))  # column gathers are the fast ones
    i, j, k = faces[:, 0], faces[:, 1], faces[:, 2]
    ax, ay, az = x[i], y[i], z[i]
    ux, uy, uz = x[j] - ax, y[j] - ay, z[j] - az
    wx, wy, wz = x[k] - ax, y[k] - ay, z[k] - az
    nx, ny, nz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
    offset = nx * ax + ny * ay + nz * az  # normal . (a - o) = offset - nz * h for o = (0, 0, h)
    heights = np.asarray(origin_heights, dtype=np.float64)
    lo, hi = float(heights.min()), float(heights.max())
    towards_lo, towards_hi = offset - nz * lo, offset - nz * hi
    if offset.sum() >= 0:  # outward normals: a face looks at an origin when normal . (a - o) <= 0
        facing = np.minimum(towards_lo, towards_hi) <= 0
    else:
        facing = np.maximum(towards_lo, towards_hi) >= 0
    return np.flatnonzero(facing)


@dataclass(frozen=True, eq=False)
class BackgroundMesh:
    """A still mesh of the background (a pedestrian occluder) in the world: vertices, faces, whether it is
    closed and consistently wound (see :func:`visible_faces`), its material, and a sphere holding it."""

    vertices: np.ndarray
    faces: np.ndarray
    closed: bool
    material: str
    centre: np.ndarray
    radius: float

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray, closed: bool, material: str) -> BackgroundMesh:
        lo, hi = bounds(vertices)
        centre = 0.5 * (lo + hi)
        d = vertices - centre
        return cls(vertices, faces, closed, material, centre, float(np.sqrt((d * d).sum(axis=1).max())))


@dataclass(frozen=True, eq=False)
class SequenceContext:
    """What every frame of one sequence shares."""

    ref: SequenceRef
    placement: SequencePlacement
    first_time: float
    beam_bias: np.ndarray
    object_kept: bool
    occluders: tuple[Occluder, ...] = ()
    reflectivity: SceneReflectivity | None = None  # drawn when the sensor's effects need it
    background_meshes: tuple[BackgroundMesh, ...] = ()  # the pedestrian occluders' bodies


@dataclass(frozen=True, eq=False)
class PosedFrame:
    """A frame with its body posed (native frame of the source)."""

    frame: Frame
    model: BodyModel
    vertices: np.ndarray  # (V, 3)
    joints24: np.ndarray  # (24, 3)
    rest_pelvis: np.ndarray  # (3,) pelvis at zero pose and zero translation
    closed: bool = False  # the body mesh is closed and consistently wound (see visible_faces)
    surface: np.ndarray | None = None  # (V, 3) the clothed surface rays hit (None: the bare body)


@dataclass(frozen=True, eq=False)
class Scene:
    """One frame's scene in the sensor frame and the rays it casts (everything before ray casting): the
    placed human and object meshes, the background's ground plane and boxes, the window of rays."""

    frame: Frame
    sensor_pose: np.ndarray  # sensor -> world
    native_to_world: np.ndarray
    human_vertices: np.ndarray  # the bare body (contact is computed on it)
    human_faces: np.ndarray
    human_surface: np.ndarray  # what the rays hit: the clothed surface, or the bare body itself
    joints: np.ndarray  # (24, 3), sensor frame
    object_vertices: np.ndarray | None
    object_faces: np.ndarray | None
    ground: Plane
    boxes: tuple[Box, ...]
    rays: sensors.Rays
    farthest: float  # range of the farthest human or object vertex
    human_cast: np.ndarray  # indices of the human faces the rays are cast against
    object_cast: np.ndarray | None
    box_materials: tuple[str, ...] = ()  # material of each box: walls and clutter, then occluders
    human_face_parts: np.ndarray | None = None  # (F,) SMPL part of each human face
    background_meshes: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...] = ()  # in view: vertices, faces, cast
    background_materials: tuple[str, ...] = ()

    @property
    def meshes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Human (geometry 0) and, if present, object (geometry 1): the whole meshes."""
        human = [(self.human_vertices, self.human_faces)]
        return human if self.object_vertices is None else human + [(self.object_vertices, self.object_faces)]

    @property
    def cast_meshes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The faces that can be first hits (the facing half of closed meshes), same geometry order."""
        human = [(self.human_surface, self.human_faces[self.human_cast])]
        if self.object_vertices is None:
            return human
        return human + [(self.object_vertices, self.object_faces[self.object_cast])]


def frame_scene(
    posed: PosedFrame,
    template: ObjectTemplate | None,
    context: SequenceContext,
    sensor: sensors.Sensor,
    config: RenderConfig,
    template_closed: bool = False,
) -> Scene:
    """Place one posed frame in front of the sensor and pick its rays; raises :class:`Skip` when the
    input is not finite, a mesh is degenerate, or the human is outside the vertical field of view.
    Closed meshes (``posed.closed``, ``template_closed``) are cast against their facing half only."""
    frame = posed.frame
    body = frame.body
    if not (finite(body.pose, body.betas, body.transl, frame.to_world) and (frame.object is None or finite(frame.object.pose))):
        raise Skip("invalid_input")
    if not finite(posed.vertices, posed.joints24) or (posed.surface is not None and not finite(posed.surface)):
        raise Skip("degenerate_mesh")

    placement = context.placement
    sensor_pose = placement.sensor_pose(frame.timestamp - context.first_time)
    native_to_world = lifted_to_world(frame, placement)
    native_to_sensor = np.linalg.solve(sensor_pose, native_to_world)
    rot, shift = native_to_sensor[:3, :3], native_to_sensor[:3, 3]
    human_v = posed.vertices @ rot.T + shift
    surface_v = human_v if posed.surface is None else posed.surface @ rot.T + shift
    lo, hi = bounds(surface_v)
    if _flat(lo, hi):
        raise Skip("degenerate_mesh")
    farthest = _farthest(surface_v)
    obj_v = obj_f = None
    if template is not None:
        obj_v = template.posed_vertices(frame.object) @ rot.T + shift
        obj_f = template.faces
        if not finite(obj_v) or len(obj_f) == 0 or obj_f.max() >= len(obj_v):
            raise Skip("degenerate_mesh")
        obj_lo, obj_hi = bounds(obj_v)
        if _flat(obj_lo, obj_hi):
            raise Skip("degenerate_mesh")
        lo, hi = np.minimum(lo, obj_lo), np.maximum(hi, obj_hi)
        farthest = max(farthest, _farthest(obj_v))
    if not _in_vertical_fov(surface_v, sensor):
        raise Skip("outside_fov")

    lo, hi = lo - config.window_margin, hi + config.window_margin
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    window = sensors.angular_window(corners, sensor, margin_deg=0.0)
    phase = sensors.random_phase(sensor, seeding.rng(config.seed, frame.dataset, frame.sequence, frame.frame_index, "phase"))
    rays = sensors.sensor_rays(sensor, window, phase)
    if len(rays) == 0:
        raise Skip("outside_fov")
    boxed = tuple(o for o in context.occluders if o.body is None)  # a pedestrian is its mesh, not its box
    ground, boxes = _background_in_sensor_frame(placement, sensor_pose, boxed)
    materials = ("wall",) * len(placement.boxes) + tuple(o.material for o in boxed)
    seen = [n for n, box in enumerate(boxes) if box_in_view(box, sensor, window)]
    boxes, materials = tuple(boxes[n] for n in seen), tuple(materials[n] for n in seen)
    heights = sensor.origin_offsets_m
    rot_w, t_w = sensor_pose[:3, :3], sensor_pose[:3, 3]
    meshes_seen = []
    for mesh in context.background_meshes:
        if sphere_in_view((mesh.centre - t_w) @ rot_w, mesh.radius, sensor, window):
            v = (mesh.vertices - t_w) @ rot_w
            cast = visible_faces(v, mesh.faces, heights) if mesh.closed else np.arange(len(mesh.faces))
            meshes_seen.append((mesh, (v, mesh.faces, cast)))
    faces = posed.model.faces
    return Scene(
        frame=frame, sensor_pose=sensor_pose, native_to_world=native_to_world,
        human_vertices=human_v, human_faces=faces, human_surface=surface_v, joints=posed.joints24 @ rot.T + shift,
        object_vertices=obj_v, object_faces=obj_f, ground=ground, boxes=boxes, rays=rays,
        farthest=math.sqrt(farthest),
        human_cast=visible_faces(surface_v, faces, heights) if posed.closed else np.arange(len(faces)),
        object_cast=None if obj_v is None else (
            visible_faces(obj_v, obj_f, heights) if template_closed else np.arange(len(obj_f))),
        box_materials=materials,
        human_face_parts=posed.model.face_parts,
        background_meshes=tuple(m for _, m in meshes_seen),
        background_materials=tuple(mesh.material for mesh, _ in meshes_seen),
    )


def reached_meshes(scene: Scene) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[np.ndarray]]:
    """What the frame's rays are cast against: per mesh (human, object, then background meshes from geometry 2
    on) its surface with only the faces a ray can reach (:mod:`hoilgen.ray_reach`), and those faces' numbers
    in the whole mesh."""
    rays = scene.rays
    casts = [reachable_faces(scene.human_surface, scene.human_faces, scene.human_cast, rays.origins,
                             rays.directions, rays.ring)]
    meshes = [(scene.human_surface, scene.human_faces[casts[0]])]
    if scene.object_vertices is not None:
        casts.append(reachable_faces(scene.object_vertices, scene.object_faces, scene.object_cast,
                                     rays.origins, rays.directions, rays.ring))
        meshes.append((scene.object_vertices, scene.object_faces[casts[1]]))
    for v, f, cast in scene.background_meshes:  # pedestrian occluders: geometries 2, 3, ...
        if len(casts) == 1:
            meshes.append((np.zeros((0, 3)), np.zeros((0, 3), np.int64)))  # no object: keep geometry numbers
            casts.append(np.zeros(0, np.int64))
        casts.append(reachable_faces(v, f, cast, rays.origins, rays.directions, rays.ring))
        meshes.append((v, f[casts[-1]]))
    return meshes, casts


def first_hits(scene: Scene, backend: str) -> FirstHits:
    """First hit of every ray: the mesh scene (a BVH over the human's and the object's faces the rays can
    reach, :func:`reached_meshes`) or the analytic background."""
    rays = scene.rays
    meshes, casts = reached_meshes(scene)
    hits = raycast.build_scene(meshes, backend=backend, threads=1).cast(rays.origins, rays.directions)
    return merged_hits(scene, hits, casts)


def merged_hits(scene: Scene, hits: raycast.MeshHits, casts: list[np.ndarray]) -> FirstHits:
    """The mesh hits of :func:`first_hits` (face numbers within ``casts``) merged with the analytic background."""
    rays = scene.rays
    face = np.full(len(hits.face), -1, dtype=np.int64)
    for g, cast in enumerate(casts[:2]):
        on = hits.geometry == g
        face[on] = cast[hits.face[on]]  # back to the whole mesh's face numbers
    kind = np.where(hits.geometry >= 2, HIT_BACKGROUND, hits.geometry)  # background meshes: no face labels
    background_t = intersect_background(rays.origins, rays.directions, scene.ground, scene.boxes)
    return nearest_hits(hits.t, kind, face, background_t)


def finite(*arrays: np.ndarray) -> bool:
    """Whether every value of every array is finite."""
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


def _flat(lo: np.ndarray, hi: np.ndarray) -> bool:
    """A mesh with no extent (every vertex in one place, bounds ``lo``..``hi``) cannot be hit meaningfully."""
    return bool((hi - lo).max() < 1e-6)


def _farthest(vertices: np.ndarray) -> float:
    """The largest squared distance of a vertex from the sensor."""
    x, y, z = vertices[:, 0], vertices[:, 1], vertices[:, 2]
    return float((x * x + y * y + z * z).max())


def lifted_to_world(frame: Frame, placement: SequencePlacement) -> np.ndarray:
    """Native -> world: the source's ``to_world``, then lifted onto the tilted ground at the body's position."""
    world_transl = frame.to_world[:3, :3] @ frame.body.transl + frame.to_world[:3, 3]
    out = frame.to_world.copy()
    out[2, 3] += float(placement.lift(world_transl[:2]))
    return out


def _in_vertical_fov(vertices: np.ndarray, sensor: sensors.Sensor) -> bool:
    """Whether any beam's elevation falls inside the human's elevation span (sensor frame), seen from every
    beam origin. A vertex's slope ``(z - h) / r`` falls as the origin height ``h`` rises, so the span over
    all origins is that of the lowest origin at the top and the highest at the bottom: two heights decide."""
    x, y, z = (np.ascontiguousarray(vertices[:, k]) for k in range(3))
    r = np.maximum(np.sqrt(x * x + y * y), 1e-12)
    offsets = sensor.origin_offsets_m
    lo_el = math.degrees(math.atan(float(((z - float(offsets.max())) / r).min())))
    hi_el = math.degrees(math.atan(float(((z - float(offsets.min())) / r).max())))
    beams = sensor.elevations_deg
    return bool(np.any((beams >= lo_el) & (beams <= hi_el)))


def box_in_view(box: Box, sensor: sensors.Sensor, window: sensors.AngularWindow,
                margin_deg: float = VIEW_MARGIN_DEG) -> bool:
    """Whether any direction into ``box`` (sensor frame) may lie within ``margin_deg`` of ``window``: a box
    outside it cannot meet a ray of the window, nor a beam footprint around one (footprints spread by
    milliradians), so the scene leaves it out. Judged on the box's bounding sphere (:func:`sphere_in_view`)."""
    return sphere_in_view(box.centre, float(np.sqrt(box.half @ box.half)), sensor, window, margin_deg)


def sphere_in_view(centre: np.ndarray, radius: float, sensor: sensors.Sensor, window: sensors.AngularWindow,
                   margin_deg: float = VIEW_MARGIN_DEG) -> bool:
    """Whether any direction into the sphere (sensor frame) may lie within ``margin_deg`` of ``window``, from
    every beam origin."""
    x, y, z = (float(c) for c in centre)
    across = math.hypot(x, y)
    if across <= radius or window.azimuth_span_deg >= 360.0:
        return True  # the sphere surrounds the rotation axis, or every azimuth is cast
    spread = math.degrees(math.asin(radius / across)) + margin_deg  # the sphere's angular radius, at most
    azimuth = math.degrees(math.atan2(y, x))
    offset = math.fmod(azimuth - window.azimuth_start_deg + 720.0, 360.0)  # from the window's start
    if spread < offset - window.azimuth_span_deg and spread < 360.0 - offset:
        return False
    heights = sensor.origin_offsets_m  # the centre's elevation falls as the origin rises
    lowest = math.degrees(math.atan2(z - float(heights.max()), across))
    highest = math.degrees(math.atan2(z - float(heights.min()), across))
    return highest + spread >= window.elevation_min_deg and lowest - spread <= window.elevation_max_deg


def _background_in_sensor_frame(placement: SequencePlacement, sensor_pose: np.ndarray, occluders: tuple[Occluder, ...]
                                 ) -> tuple[Plane, tuple[Box, ...]]:
    """Ground, walls and clutter, then the occluders' boxes, in the sensor frame."""
    rot, t = sensor_pose[:3, :3], sensor_pose[:3, 3]
    ground = Plane(point=(placement.ground.point - t) @ rot, normal=placement.ground.normal @ rot)
    world = placement.boxes + tuple(o.box for o in occluders)
    boxes = tuple(Box(centre=(b.centre - t) @ rot, rotation=rot.T @ b.rotation, half=b.half) for b in world)
    return ground, boxes


def bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest coordinate per axis of (N, 3) points; column by column, which is an order of
    magnitude faster than ``points.min(axis=0)`` on a C-ordered array."""
    lo = np.array([points[:, k].min() for k in range(3)])
    hi = np.array([points[:, k].max() for k in range(3)])
    return lo, hi


# ----------------------------------------------------------------------------------------------- surfaces
# What the sensor effects (hoilgen.returns) need beyond the first hit: the surface's material and how
# squarely the ray meets it. Kept apart from first_hits, which stays the path of a sensor without effects.


@dataclass(frozen=True, eq=False)
class SurfaceHits:
    """First hits with their surfaces: ``hits`` (:class:`FirstHits`), ``cos_incidence`` (N,) f8 (|cos| of
    the angle between ray and surface normal, 0 on a miss) and ``reflectivity`` (N,) f8 (0 on a miss)."""

    hits: FirstHits
    cos_incidence: np.ndarray
    reflectivity: np.ndarray


def background_hits(origins: np.ndarray, directions: np.ndarray, ground: Plane, boxes: tuple[Box, ...]
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First background hit per ray: ray parameter (N,) (inf on a miss), which surface (N,) i8 (-1 the
    ground, ``i`` box ``i``) and its unit normal (N, 3). The same ``t`` as :func:`intersect_background`."""
    t = intersect_plane(origins, directions, ground)
    which = np.full(len(t), -1, dtype=np.int64)
    for i, box in enumerate(boxes):
        tb = intersect_box(origins, directions, box)
        nearer = tb < t
        t = np.where(nearer, tb, t)
        which[nearer] = i
    normal = np.broadcast_to(ground.normal, (len(t), 3)).copy()
    for i, box in enumerate(boxes):
        on = np.flatnonzero(which == i)
        if on.size:
            normal[on] = _box_normal(origins[on] + directions[on] * t[on, None], box)
    return t, which, normal


def _box_normal(points: np.ndarray, box: Box) -> np.ndarray:
    """Outward unit normal of the box face each surface point lies on (the axis it is farthest out along)."""
    local = (np.asarray(points, np.float64) - box.centre) @ box.rotation
    axis = np.argmax(np.abs(local) / box.half, axis=1)
    sign = np.sign(local[np.arange(len(local)), axis])
    return box.rotation[:, axis].T * sign[:, None]


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals (F, 3) of the given faces (zero for a degenerate face)."""
    v = np.asarray(vertices, np.float64)
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    n = np.cross(b - a, c - a)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def surface_hits(scene: Scene, origins: np.ndarray, directions: np.ndarray, backend: str,
                 reflectivity: SceneReflectivity, shift: tuple[np.ndarray, np.ndarray | None] | None = None
                 ) -> SurfaceHits:
    """First hits of arbitrary rays (e.g. a beam's footprint) in ``scene``, with each hit surface's
    incidence cosine and reflectivity; ``shift`` moves the human's and the object's vertices by these
    offsets first (their meshes at another instant of the sweep, :mod:`hoilgen.sweep`). Rays meet the
    surface the first hits meet: the clothed one (``human_surface``)."""
    human_v, object_v = scene.human_surface, scene.object_vertices
    if shift is not None:
        human_v = human_v + shift[0]
        object_v = None if object_v is None else object_v + shift[1]
    meshes = [(human_v, scene.human_faces[scene.human_cast])]
    meshes.append((np.zeros((0, 3)), np.zeros((0, 3), np.int64)) if object_v is None
                  else (object_v, scene.object_faces[scene.object_cast]))
    meshes += [(v, f[cast]) for v, f, cast in scene.background_meshes]  # geometries 2, 3, ...
    o = np.ascontiguousarray(origins, np.float32)
    d = np.ascontiguousarray(directions, np.float32)
    cast = raycast.build_scene(meshes, backend=backend, threads=1).cast(o, d)
    face = np.full(len(cast.face), -1, dtype=np.int64)
    for g, faces_cast in enumerate((scene.human_cast, scene.object_cast)):
        on = cast.geometry == g
        if faces_cast is not None and on.any():
            face[on] = faces_cast[cast.face[on]]
    o64, d64 = o.astype(np.float64), d.astype(np.float64)
    bt, which, normal = background_hits(o64, d64, scene.ground, scene.boxes)
    kind = np.where(cast.geometry >= 2, HIT_BACKGROUND, cast.geometry)
    hits = nearest_hits(cast.t, kind, face, bt)

    rho = np.zeros(len(bt))
    box_rho = reflectivity.of(scene.box_materials)
    background = hits.kind == HIT_BACKGROUND
    rho[background] = np.where(which[background] < 0, reflectivity.values["ground"],
                               box_rho[np.maximum(which[background], 0)] if box_rho.size else 0.0)
    mesh_rho = reflectivity.of(scene.background_materials)
    for n, (v, f, faces_cast) in enumerate(scene.background_meshes):  # a background mesh nearer than the rest
        on = np.flatnonzero(background & (cast.geometry == n + 2) & (hits.t == cast.t.astype(np.float64)))
        rho[on] = mesh_rho[n]
        normal[on] = face_normals(v, f[faces_cast[cast.face[on]]])
    human, obj = hits.kind == HIT_HUMAN, hits.kind == HIT_OBJECT
    rho[human] = reflectivity.parts(scene.human_face_parts[hits.face[human]])
    rho[obj] = reflectivity.values["object"]
    normal[human] = face_normals(human_v, scene.human_faces[hits.face[human]])
    if object_v is not None:
        normal[obj] = face_normals(object_v, scene.object_faces[hits.face[obj]])
    cos = np.abs((normal * d64).sum(axis=1))
    cos[hits.kind == HIT_MISS] = 0.0
    rho[hits.kind == HIT_MISS] = 0.0
    return SurfaceHits(hits=hits, cos_incidence=cos, reflectivity=rho)
