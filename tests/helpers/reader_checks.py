"""Assertions the dataset reader tests share: parameters reproduced, bodies standing on z = 0."""

from __future__ import annotations

import numpy as np

from tests.helpers.datasets import Truth


def assert_params(frames, truth: Truth, family: str, model: str = "user", atol: float = 1e-6) -> None:
    """The frames carry exactly the truth's parameters (the release's fits, hands resolved)."""
    assert len(frames) == len(truth.pose)
    for frame in frames:
        assert frame.body.family == family and frame.body.model == model
        assert frame.body.subject == truth.subject and frame.body.gender == truth.gender
    np.testing.assert_allclose(np.stack([f.body.pose for f in frames]), truth.pose, atol=atol)
    np.testing.assert_allclose(np.stack([f.body.betas for f in frames]), truth.betas, atol=atol)
    np.testing.assert_allclose(np.stack([f.body.transl for f in frames]), truth.transl, atol=atol)
    if truth.expression is not None:
        np.testing.assert_allclose(np.stack([f.body.expression for f in frames]), truth.expression, atol=atol)
    if truth.object_pose is not None:
        np.testing.assert_allclose(np.stack([f.object.pose for f in frames]), truth.object_pose, atol=atol)


def world_vertices(frames, model) -> np.ndarray:
    """The frames' bodies posed with ``model`` and moved by their ``to_world``, (T, V, 3)."""
    pose = np.stack([f.body.pose for f in frames])
    betas = np.stack([f.body.betas for f in frames])[:, : model.num_betas]
    transl = np.stack([f.body.transl for f in frames])
    expression = None
    if frames[0].body.expression is not None and model.num_expression:
        expression = np.stack([f.body.expression for f in frames])[:, : model.num_expression]
    native = model.forward(pose, betas, transl, expression=expression).vertices
    to_world = np.stack([f.to_world for f in frames])
    return np.einsum("tij,tvj->tvi", to_world[:, :3, :3], native) + to_world[:, None, :3, 3]


def assert_on_ground(frames, model, truth: Truth | None = None, tol: float = 0.015, max_tilt_deg: float = 1.5) -> None:
    """Every frame's lowest vertex lies at z = 0 and the native ground's up maps to +z."""
    to_world = frames[0].to_world
    for frame in frames:
        np.testing.assert_allclose(frame.to_world, to_world)
    np.testing.assert_allclose(to_world[:3, :3] @ to_world[:3, :3].T, np.eye(3), atol=1e-9)
    assert np.linalg.det(to_world[:3, :3]) > 0
    lowest = world_vertices(frames, model)[:, :, 2].min(axis=1)
    assert np.abs(lowest).max() < tol, lowest
    if truth is not None:
        up = to_world[:3, :3] @ truth.up
        assert np.degrees(np.arccos(np.clip(up[2], -1, 1))) < max_tilt_deg, up
