"""One frame's scene: the posed human with per-face parts, the object, and the static background.

The human and the object change every frame and go into a ray-casting scene (a BVH each, built
per frame). The background (the tilted ground plane, walls, clutter boxes) never changes within
a sequence and is intersected analytically, exactly (ray-plane, ray-box slabs); a ray's first hit
is the nearer of the two. Hit kinds: human, object, background, or a miss.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoilgen.placement import Box, Plane

HUMAN, OBJECT, BACKGROUND, MISS = 0, 1, 2, -1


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
    t = intersect_plane(origins, directions, ground)
    for box in boxes:
        t = np.minimum(t, intersect_box(origins, directions, box))
    return t


@dataclass(frozen=True, eq=False)
class Hits:
    """First hits of a frame's rays: ray parameter ``t`` (N,) f8 (``inf`` on a miss), ``kind`` (N,) i1
    (HUMAN, OBJECT, BACKGROUND, MISS) and ``face`` (N,) i8 (face index within the hit mesh, -1 otherwise)."""

    t: np.ndarray
    kind: np.ndarray
    face: np.ndarray


def nearest_hits(mesh_t: np.ndarray, mesh_kind: np.ndarray, mesh_face: np.ndarray, background_t: np.ndarray) -> Hits:
    """Merge the mesh scene's hits with the analytic background's: the nearer one wins per ray.

    A tie (a foot exactly on the ground) goes to the mesh, so body surfaces are never lost to it.
    """
    mesh_t = np.asarray(mesh_t, dtype=np.float64)
    background_wins = background_t < mesh_t
    t = np.where(background_wins, background_t, mesh_t)
    kind = np.where(background_wins, BACKGROUND, mesh_kind).astype(np.int8)
    face = np.where(background_wins, -1, mesh_face).astype(np.int64)
    missed = ~np.isfinite(t)
    kind[missed] = MISS
    face[missed] = -1
    return Hits(t=t, kind=kind, face=face)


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
