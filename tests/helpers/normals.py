"""The definition vertex normals are held to (tests and the body benchmark): ``np.cross`` face normals,
the enclosed volume's sign, a SciPy CSR vertex-face incidence product and ``np.linalg.norm``."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def reference_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit area-weighted outward vertex normals (..., V, 3), spelled out as the sparse product."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a = v[..., f[:, 0], :]
    face_n = np.cross(v[..., f[:, 1], :] - a, v[..., f[:, 2], :] - a)
    volume = np.einsum("...fk,...fk->...", face_n, a)
    face_n = face_n * np.where(volume < 0, -1.0, 1.0)[..., None, None]
    n_vertices, n_faces = v.shape[-2], len(f)
    incidence = sp.csr_matrix((np.ones(3 * n_faces), (f.reshape(-1), np.repeat(np.arange(n_faces), 3))),
                              shape=(n_vertices, n_faces))
    batch = face_n.reshape(-1, n_faces, 3)
    columns = np.ascontiguousarray(batch.transpose(1, 0, 2).reshape(n_faces, -1))
    summed = np.asarray(incidence @ columns).reshape(n_vertices, -1, 3).transpose(1, 0, 2).reshape(v.shape)
    return summed / np.maximum(np.linalg.norm(summed, axis=-1, keepdims=True), 1e-12)
