"""hoilgen.body.preview: posed-body pictures (PNG views) and part-coloured PLY export."""

import io

import numpy as np
import pytest

from hoilgen.body import load_body_model, preview
from hoilgen.body.pose import named_pose
from hoilgen.errors import UserError
from hoilgen.palette import palette
from tests.helpers.body_files import write_model_file


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    path = write_model_file(tmp_path_factory.mktemp("m") / "SMPL_NEUTRAL.pkl", "smpl", np.random.default_rng(30), posedirs=False)
    return load_body_model(path)


def test_pose_body_finds_the_body_axes(model):
    body = preview.pose_body(model, "walk", np.array([0.5, -0.5]))
    assert body.vertices.shape == (model.num_vertices, 3) and body.joints24.shape == (24, 3)
    np.testing.assert_allclose(body.up, [0, 1, 0], atol=0.1)  # SMPL-like files stand along +y
    np.testing.assert_allclose(body.left, [1, 0, 0], atol=0.1)
    assert abs(np.dot(body.up, body.left)) < 1e-12
    walk = model.forward(named_pose("walk"), np.array([0.5, -0.5]))
    np.testing.assert_allclose(body.vertices, walk.vertices[0])


@pytest.mark.parametrize("view", ["front", "side"])
def test_views_are_proper_rotations(model, view):
    axes = preview.view_axes(preview.pose_body(model), view)
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(axes) == pytest.approx(1.0)  # not a mirror image


def test_front_view_shows_the_bodys_left_on_the_right_and_side_view_looks_from_the_left(model):
    body = preview.pose_body(model)
    front = body.joints24 @ preview.view_axes(body, "front").T
    assert front[16, 0] > front[17, 0]  # left shoulder drawn right of the right shoulder
    side = body.joints24 @ preview.view_axes(body, "side").T
    assert side[16, 2] > side[17, 2]  # the left shoulder is nearer the viewer


def test_triangles_are_painted_back_to_front_with_shaded_part_colours(model):
    body = preview.pose_body(model, "sit")
    axes = preview.view_axes(body, "front")
    tri, colours = preview.shaded_triangles(body, axes)
    depth = (body.vertices @ axes.T)[body.faces][:, :, 2].mean(axis=1)
    assert np.all(np.diff(np.sort(depth)) >= 0) and tri.shape == (len(body.faces), 3, 2)
    order = np.argsort(depth, kind="stable")
    base = palette(as_float=True)[body.face_parts[order]]
    ratio = colours / np.where(base > 0, base, np.nan)
    assert np.nanmax(np.nanmax(ratio, axis=1) - np.nanmin(ratio, axis=1)) < 1e-12  # same shade per channel
    assert 0.3 - 1e-12 <= np.nanmin(ratio) and np.nanmax(ratio) <= 1 + 1e-12


def test_png_has_both_views_in_part_colours_and_is_deterministic(model):
    from matplotlib.image import imread

    body = preview.pose_body(model, "apose")
    data = preview.render_png(body)
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and preview.render_png(body) == data
    image = imread(io.BytesIO(data))[..., :3]
    height, width = image.shape[:2]
    painted = image.min(axis=2) < 0.97
    assert painted[:, : width // 2].mean() > 0.01 and painted[:, width // 2 :].mean() > 0.01
    colours = image[painted].reshape(-1, 3)
    unit = colours / np.maximum(np.linalg.norm(colours, axis=1, keepdims=True), 1e-6)
    parts = palette(as_float=True)[:24]
    parts_unit = parts / np.linalg.norm(parts, axis=1, keepdims=True)
    seen = (unit @ parts_unit.T > 0.9995).any(axis=0)
    assert seen.sum() >= 16


def test_ply_export_reads_back_with_trimesh(model, tmp_path):
    import trimesh

    body = preview.pose_body(model, "sit")
    path = preview.write_ply(body, tmp_path / "body.ply")
    mesh = trimesh.load(path, process=False)
    np.testing.assert_allclose(mesh.vertices, body.vertices, atol=1e-6)
    np.testing.assert_array_equal(mesh.faces, body.faces)
    np.testing.assert_array_equal(mesh.visual.vertex_colors[:, :3], palette()[body.vertex_parts])
    raw = mesh.metadata["_ply_raw"]
    np.testing.assert_array_equal(raw["face"]["data"]["part"].ravel(), body.face_parts)
    np.testing.assert_array_equal(raw["face"]["data"]["red"].ravel(), palette()[body.face_parts, 0])


def test_output_paths_are_checked_before_rendering(model, tmp_path):
    body = preview.pose_body(model)
    with pytest.raises(UserError, match="must end in .png"):
        preview.write_png(body, tmp_path / "body.jpg")
    with pytest.raises(UserError, match="does not exist"):
        preview.write_png(body, tmp_path / "missing" / "body.png")
    (tmp_path / "dir.ply").mkdir()
    with pytest.raises(UserError, match="cannot write"):
        preview.write_ply(body, tmp_path / "dir.ply")


def test_parse_betas():
    np.testing.assert_array_equal(preview.parse_betas(" 1.5, -2 "), [1.5, -2.0])
    assert preview.parse_betas("") is None and preview.parse_betas(None) is None
    with pytest.raises(UserError, match="comma-separated"):
        preview.parse_betas("1,two")
