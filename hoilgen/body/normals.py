"""Area-weighted outward vertex normals of closed meshes, batched over frames.

The arithmetic is fixed because clothed surfaces (and so the rendered bytes) are built on it: face
normals are ``np.cross``'s products (``a1 b2 - a2 b1``, ... each product rounded), summed onto each
vertex from zero in increasing face order with the weights of a SciPy CSR vertex-face incidence
matrix (the order ``incidence @ face_normals`` adds them in), then divided by their length. This
module does exactly that, only faster: once per face array the incidence matrix becomes a table of
flat indices (:class:`Incidence`), and each frame is then a few one-dimensional gathers over
cache-sized, coordinate-major arrays.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp


@dataclass(frozen=True, eq=False)
class Incidence:
    """One face array's gathers, as flat indices into one frame's coordinate-major arrays.

    ``corners[k]`` (3F,) picks corner k of every face from the vertices laid out x, then y, then
    z (3V,). Vertices are ordered by falling valence (``order``); slot s of the incidence adds the
    s-th face of the first ``counts[s]`` of them, ``slots[s]`` (3, counts[s]) indexing the face
    normals laid out likewise ((3, F + 1), the last column zero), with the matrix's value there in
    ``weights[s]`` (None when every value is 1, as for any mesh without a face that names a vertex
    twice). ``inverse`` puts the vertices back in their order.
    """

    corners: np.ndarray  # (3, 3F) intp
    slots: tuple[np.ndarray, ...]  # (3, counts[s]) intp each
    weights: tuple[np.ndarray, ...] | None
    inverse: np.ndarray  # (V,) intp
    n_faces: int


def incidence_of(faces: np.ndarray, n_vertices: int) -> Incidence:
    """The gathers of ``faces`` (F, 3) on meshes of ``n_vertices`` (see :class:`Incidence`)."""
    f = np.asarray(faces, dtype=np.int64)
    n_faces = len(f)
    matrix = sp.csr_matrix((np.ones(3 * n_faces), (f.reshape(-1), np.repeat(np.arange(n_faces), 3))),
                           shape=(n_vertices, n_faces))
    valence = np.diff(matrix.indptr)
    order = np.argsort(-valence, kind="stable")
    component = np.arange(3)[:, None]
    corners = np.stack([(f[:, k][None, :] + component * n_vertices).reshape(-1) for k in range(3)]).astype(np.intp)
    slots, weights = [], []
    for s in range(int(valence.max(initial=0))):
        rows = order[valence[order] > s]
        entry = matrix.indptr[rows] + s
        slots.append((matrix.indices[entry][None, :] + component * (n_faces + 1)).astype(np.intp))
        weights.append(matrix.data[entry])
    uniform = all(np.all(w == 1.0) for w in weights)
    return Incidence(corners=corners, slots=tuple(slots), weights=None if uniform else tuple(weights),
                     inverse=np.argsort(order).astype(np.intp), n_faces=n_faces)


@lru_cache(maxsize=8)
def _cached_incidence(digest: bytes, shape: tuple[int, int], n_vertices: int, data: bytes) -> Incidence:
    return incidence_of(np.frombuffer(data, dtype=np.int64).reshape(shape), n_vertices)


def _incidence(faces: np.ndarray, n_vertices: int) -> Incidence:
    """:func:`incidence_of`, kept for the last few meshes (a body model's faces recur every batch)."""
    f = np.ascontiguousarray(faces, dtype=np.int64)
    data = f.tobytes()
    return _cached_incidence(hashlib.blake2b(data, digest_size=16).digest(), f.shape, n_vertices, data)


def _frame_normals(vertices: np.ndarray, table: Incidence) -> np.ndarray:
    """One mesh's unit vertex normals, coordinate-major (3, V), from its vertices (V, 3)."""
    n_faces = table.n_faces
    planar = np.ascontiguousarray(vertices.T).reshape(-1)
    a, b, c = (np.take(planar, table.corners[k]).reshape(3, n_faces) for k in range(3))
    e1, e2 = b - a, c - a
    face_n = np.empty((3, n_faces + 1))
    face_n[:, n_faces] = 0.0
    for out, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):  # np.cross: a_i b_j - a_j b_i
        np.multiply(e1[i], e2[j], out=face_n[out, :n_faces])
        face_n[out, :n_faces] -= e1[j] * e2[i]
    if np.einsum("kf,kf->", face_n[:, :n_faces], a) < 0:  # the enclosed volume's sign: inward winding
        face_n *= -1.0
    flat = face_n.reshape(-1)
    summed = np.zeros((3, len(table.inverse)))
    for s, index in enumerate(table.slots):
        term = np.take(flat, index)
        if table.weights is not None:
            term *= table.weights[s]
        summed[:, : index.shape[1]] += term
    summed = summed[:, table.inverse]
    x, y, z = summed
    length = np.sqrt(x * x + y * y + z * z)  # np.linalg.norm's sum over a last axis, in its order
    return summed / np.maximum(length, 1e-12)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit area-weighted outward vertex normals of closed meshes (..., V, 3) sharing ``faces`` (F, 3).

    Outward whichever way the faces are wound: the sign of the enclosed volume decides. Computed
    frame by frame: each frame's arrays stay in cache, and no sum depends on the batch.
    """
    v = np.asarray(vertices, dtype=np.float64)
    n_vertices = v.shape[-2]
    table = _incidence(faces, n_vertices)
    meshes = v.reshape(-1, n_vertices, 3)
    out = np.empty_like(meshes)
    for k, mesh in enumerate(meshes):
        out[k] = _frame_normals(mesh, table).T
    return out.reshape(v.shape)
