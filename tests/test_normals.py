"""Vertex normals are bit for bit what the sparse incidence product gives (clothed surfaces, and so the
rendered bytes, are built on them), whatever the batch, winding, dtype or degenerate faces."""

from __future__ import annotations

import numpy as np
import pytest

from hoilgen.body import load_body_model
from hoilgen.body.normals import incidence_of, vertex_normals
from tests.helpers.normals import reference_normals


@pytest.fixture(scope="module")
def posed():
    model = load_body_model("open")
    rng = np.random.default_rng(7)
    out = model.forward(rng.normal(0.0, 0.5, (5, 72)), rng.normal(0.0, 1.0, (5, model.num_betas)),
                        rng.normal(0.0, 4.0, (5, 3)))
    return out.vertices, np.asarray(model.faces)


def test_posed_bodies_match_the_sparse_product_bit_for_bit(posed):
    vertices, faces = posed
    assert vertex_normals(vertices, faces).tobytes() == reference_normals(vertices, faces).tobytes()
    assert vertex_normals(vertices[2], faces).tobytes() == reference_normals(vertices[2], faces).tobytes()
    grid = vertices[:4].reshape(2, 2, -1, 3)
    assert vertex_normals(grid, faces).tobytes() == reference_normals(grid, faces).tobytes()


def test_inward_winding_float32_and_repeated_vertices_match_too(posed):
    vertices, faces = posed
    flipped = faces[:, ::-1]
    assert vertex_normals(vertices, flipped).tobytes() == reference_normals(vertices, flipped).tobytes()
    single = vertices.astype(np.float32)
    assert vertex_normals(single, faces).tobytes() == reference_normals(single, faces).tobytes()
    degenerate = faces.copy()
    degenerate[3] = [degenerate[3, 0], degenerate[3, 0], degenerate[3, 1]]  # a vertex named twice: weight 2
    assert incidence_of(degenerate, vertices.shape[1]).weights is not None
    assert vertex_normals(vertices, degenerate).tobytes() == reference_normals(vertices, degenerate).tobytes()


def test_a_result_does_not_depend_on_its_batch(posed):
    vertices, faces = posed
    alone = np.stack([vertex_normals(v, faces) for v in vertices])
    assert alone.tobytes() == vertex_normals(vertices, faces).tobytes()


def test_unused_vertices_get_zero_normals():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [5, 5, 5]])
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    n = vertex_normals(v, f)
    assert n.tobytes() == reference_normals(v, f).tobytes()
    assert np.all(n[4] == 0.0)
