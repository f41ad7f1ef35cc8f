"""Which faces of a mesh a set of sensor rays can reach: the ones worth putting in a BVH.

A LiDAR samples directions on a grid of beams (rows) and firing columns. A person at 5-20 m spans a
few thousand mesh faces but only about one in five lies across a ray; the others sit between two beams
or between two columns, and no ray can hit them. Building the ray-casting BVH over the reachable faces
alone gives the same first hits (the same face, at the same distance: the intersection of a ray with a
triangle does not depend on what else is in the scene) for a fraction of the build, which is most of a
frame's casting time.

The test is conservative, never exact in the other direction: a face is dropped only when the
rectangle of directions that bounds it, widened for curvature and rounding, holds no ray.

- Azimuth: a triangle's projection onto the ground plane is a triangle, so, seen from the rotation
  axis (which it must not surround), its azimuths span exactly those of its vertices. Azimuths are
  compared as ``tan`` of the angle from the rays' mean direction (monotonic over the half-plane ahead;
  faces reaching beyond it are kept).
- Elevation, as a tangent, per origin height: a ray of slope ``tau`` from ``(0, 0, h)`` meets a point ``p``
  where ``(z - h) = tau * rho(p)``, ``rho`` the point's distance from the axis. ``rho`` is convex, so
  over a triangle it lies at most ``gap`` below its linear interpolation, with
  ``gap <= L**2 / (2 * rho_min)`` for edges up to ``L`` long and a triangle ``rho_min`` or more from
  the axis (a segment's sag is ``L**2 / (8 * rho_min)``; the factor 4 is margin). The slopes a
  triangle covers are then within ``[min t_v - m, max t_v + m]`` with ``t_v = (z_v - h) / rho_v``
  and ``m = T * gap / rho_min``, ``T`` the steepest ray slope. Beams leaving from several heights on
  the axis (two blocks of lasers, or one height per laser) are tested in groups of nearby heights,
  ``h`` taken over each group's range.
- Rounding: Embree works in float32; both bounds are widened by :data:`SLACK` (radians or slope,
  about 0.1 mm at 10 m), far above float32 error and far below a beam or column spacing.

The rays are binned in (row, azimuth) cells, a row per beam (beams whose slopes overlap share one),
and a summed-area table over the cells answers every face's rectangle at once.
"""

from __future__ import annotations

import numpy as np

SLACK = 1e-5  # widening of every face's azimuth and slope bounds (radians; slope units)
MIN_FACES = 2000  # below this many candidates the BVH build costs less than the test: all are kept
AZIMUTH_BINS = 512  # azimuth cells over the rays' span: finer is tighter, any count is conservative


def reachable_faces(vertices: np.ndarray, faces: np.ndarray, candidates: np.ndarray, origins: np.ndarray,
                    directions: np.ndarray, ring: np.ndarray, min_faces: int = MIN_FACES) -> np.ndarray:
    """The subset of ``candidates`` (indices into ``faces``, kept in their order) that some ray may hit.

    The rays are a sensor's (:class:`hoilgen.sensors.Rays`): ray ``n`` leaves ``origins[n]`` along
    ``directions[n]`` and belongs to beam ``ring[n]``. Every face a ray can hit is kept; all candidates
    are kept when there are fewer than ``min_faces`` (a small object's BVH is built faster than it is
    tested), an origin is off the z axis (not the sensor frame), a ray points straight up or down, or the
    mesh comes near the axis.

    Two passes: faces whose three vertices lie in one gap between beam rows (no row within a vertex's
    margin) go at once, on integer codes of the vertices; the rest get the (row, azimuth) rectangle test.
    """
    candidates = np.asarray(candidates, dtype=np.int64)
    if len(directions) == 0:
        return candidates[:0]
    if len(candidates) < max(min_faces, 1):
        return candidates
    o = np.asarray(origins)
    if np.any(o[:, 0] != 0) or np.any(o[:, 1] != 0):
        return candidates
    d = np.asarray(directions, dtype=np.float64)
    dx, dy, dz = (np.ascontiguousarray(d[:, n]) for n in range(3))
    d_rho = np.sqrt(dx * dx + dy * dy)
    if not d_rho.min() > 0.0:
        return candidates
    v = np.asarray(vertices, dtype=np.float64)
    x, y, z = (np.ascontiguousarray(v[:, n]) for n in range(3))
    f = np.asarray(faces)
    i, j, k = (f[:, n][candidates] for n in range(3))

    rho = np.sqrt(x * x + y * y)
    longest = np.sqrt(_longest_edge_sq(x, y, z, i, j, k))
    rho_min = float(rho.min()) - longest  # no point of any face is nearer the axis
    if not rho_min > 0.0:
        return candidates
    ray_slope = dz / d_rho
    margin = float(np.abs(ray_slope).max()) * longest * longest / (2.0 * rho_min) / rho_min + SLACK

    # Per group of beams leaving from about one height: each vertex's rows (the first it reaches, one
    # past the last) and a gap code (the gap's index when no row is within the margin, else unique).
    ring = np.asarray(ring)
    groups = []
    open_mask = np.zeros(len(candidates), dtype=bool)
    for rays_of, h_lo, h_hi in _height_groups(ring, o[:, 2], ray_slope, rho_min):
        rows_lo, rows_hi, row = _rows(ray_slope[rays_of], ring[rays_of])
        first_row = np.searchsorted(rows_hi, (z - h_hi) / rho - margin, side="left")
        past_row = np.searchsorted(rows_lo, (z - h_lo) / rho + margin, side="right")
        code = np.where(first_row == past_row, first_row, -1 - np.arange(len(x)))
        ci, cj, ck = code[i], code[j], code[k]
        open_mask |= (ci != cj) | (ci != ck) | (ci < 0)
        groups.append((rays_of, row, len(rows_lo), first_row, past_row))
    open_ = np.flatnonzero(open_mask)
    if len(open_) == 0:
        return candidates[:0]
    i, j, k = i[open_], j[open_], k[open_]

    reference = np.array([dx.sum(), dy.sum()])  # azimuths measured from the rays' mean direction
    ray_az = _azimuth_slope(dx, dy, reference)
    if not np.all(np.isfinite(ray_az)):
        return candidates
    az_v = _azimuth_slope(x, y, reference)
    az_lo = np.minimum(np.minimum(az_v[i], az_v[j]), az_v[k])
    az_hi = np.maximum(np.maximum(az_v[i], az_v[j]), az_v[k])
    az_lo = az_lo - SLACK * (1.0 + az_lo * az_lo)  # SLACK radians, in tan units
    az_hi = az_hi + SLACK * (1.0 + az_hi * az_hi)
    keep = ~np.isfinite(az_lo + az_hi)  # a vertex 90 degrees or more off the rays' direction: keep
    for rays_of, row, n_rows, first_row, past_row in groups:
        r0 = np.minimum(np.minimum(first_row[i], first_row[j]), first_row[k])
        r1 = np.maximum(np.maximum(past_row[i], past_row[j]), past_row[k])
        keep |= _any_ray_in(row, n_rows, ray_az[rays_of], r0, r1, az_lo, az_hi)
    return candidates[open_[keep]]


def _height_groups(ring: np.ndarray, origin_z: np.ndarray, slope: np.ndarray, rho_min: float
                   ) -> list[tuple[np.ndarray, float, float]]:
    """The rays grouped by origin height: each group's ray indices and its lowest and highest origin.
    Heights closer than a quarter of the narrowest gap between beams (as a height at ``rho_min``) share a
    group, so a sensor whose every laser sits at its own height is tested in a few groups, not one each."""
    beams, first, beam_of = np.unique(ring, return_index=True, return_inverse=True)
    heights = origin_z[first].astype(np.float64)
    if heights.min() == heights.max():
        return [(np.arange(len(ring)), float(heights[0]), float(heights[0]))]
    beam_slopes = np.sort(slope[first])
    gaps = np.diff(beam_slopes)
    gaps = gaps[gaps > 1e-6]
    tolerance = 0.25 * (float(gaps.min()) if len(gaps) else 1.0) * rho_min
    order = np.argsort(heights, kind="stable")
    sorted_h = heights[order]
    cluster_sorted = np.zeros(len(order), dtype=np.int64)
    start = sorted_h[0]
    for n in range(1, len(order)):  # beams, not points: at most a few hundred
        if sorted_h[n] - start > tolerance:
            start = sorted_h[n]
            cluster_sorted[n] = cluster_sorted[n - 1] + 1
        else:
            cluster_sorted[n] = cluster_sorted[n - 1]
    cluster_of_beam = np.empty(len(beams), dtype=np.int64)
    cluster_of_beam[order] = cluster_sorted
    group = cluster_of_beam[beam_of]
    rays = np.argsort(group, kind="stable")
    out = []
    for members in np.split(rays, np.flatnonzero(np.diff(group[rays])) + 1):
        h = heights[cluster_of_beam == group[members[0]]]
        out.append((members, float(h.min()), float(h.max())))
    return out


def _longest_edge_sq(x, y, z, i, j, k) -> float:
    best = 0.0
    for a, b in ((i, j), (j, k), (k, i)):
        ex, ey, ez = x[a] - x[b], y[a] - y[b], z[a] - z[b]
        best = max(best, float((ex * ex + ey * ey + ez * ez).max()))
    return best


def _azimuth_slope(x: np.ndarray, y: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``tan`` of the azimuth of ``(x, y)`` measured from the direction ``reference`` (2,): increasing with the
    azimuth over the half-plane ahead of ``reference``, ``inf`` on and behind its edge. Cheaper than
    ``arctan2``, and any increasing function of the azimuth serves the test."""
    c, s = reference / np.sqrt(reference @ reference)
    ahead = x * c + y * s
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ahead > 0.0, (y * c - x * s) / ahead, np.inf)


def _any_ray_in(row: np.ndarray, n_rows: int, ray_az: np.ndarray, r0: np.ndarray, r1: np.ndarray,
                az_lo: np.ndarray, az_hi: np.ndarray) -> np.ndarray:
    """Whether any ray (its ``row``, its azimuth) falls in each rectangle of rows ``r0 .. r1 - 1`` and
    azimuths ``az_lo .. az_hi`` (conservatively: a rectangle that shares a cell with a ray counts)."""
    az_min, az_max = float(ray_az.min()), float(ray_az.max())
    width = max((az_max - az_min) / AZIMUTH_BINS, 1e-12)
    n_bins = AZIMUTH_BINS + 1
    cell = np.minimum(((ray_az - az_min) / width).astype(np.int64), n_bins - 1)
    counts = np.bincount(row * n_bins + cell, minlength=n_rows * n_bins).reshape(n_rows, n_bins)
    table = np.zeros((n_rows + 1, n_bins + 1), dtype=np.int64)
    np.cumsum(counts, axis=0, out=table[1:, 1:])
    np.cumsum(table, axis=1, out=table)
    c0 = np.clip(np.floor((az_lo - az_min) / width), 0, n_bins).astype(np.int64)
    c1 = np.clip(np.floor((az_hi - az_min) / width) + 1, 0, n_bins).astype(np.int64)
    flat, stride = table.reshape(-1), n_bins + 1
    top, bottom = r1 * stride, r0 * stride
    total = flat[top + c1] - flat[bottom + c1] - flat[top + c0] + flat[bottom + c0]
    return (r1 > r0) & (c1 > c0) & (total > 0)


def _rows(slope: np.ndarray, ring: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays grouped into rows of disjoint slope intervals, sorted by slope: each row's lowest and highest
    slope, and each ray's row. A row is a beam (``ring``); beams whose slopes overlap (the same elevation
    from two origins or azimuth offsets, or rounding) merge into one."""
    beams, beam_of = np.unique(ring, return_inverse=True)
    lo = np.full(len(beams), np.inf)
    hi = np.full(len(beams), -np.inf)
    np.minimum.at(lo, beam_of, slope)
    np.maximum.at(hi, beam_of, slope)
    order = np.argsort(lo, kind="stable")
    lo, hi = lo[order], hi[order]
    reach = np.maximum.accumulate(hi)
    new_row = np.ones(len(lo), dtype=bool)
    new_row[1:] = lo[1:] > reach[:-1]
    row_of_sorted = np.cumsum(new_row) - 1
    starts = np.flatnonzero(new_row)
    rows_lo = lo[starts]
    rows_hi = np.maximum.reduceat(hi, starts)
    row_of_beam = np.empty(len(beams), dtype=np.int64)
    row_of_beam[order] = row_of_sorted
    return rows_lo, rows_hi, row_of_beam[beam_of]
