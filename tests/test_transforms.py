import numpy as np
import pytest

from hoil_model.transforms import (
    KEYPOINT_FLIP, KEYPOINT_JOINTS, OBJECT_KEYPOINT, PART_FLIP, AugmentConfig, augment, center_on, crop_to_box, flip_y,
    grid_sample, jitter, point_dropout, remove_object, rotate_z, scale,
)
from hoilgen.errors import UserError


def _sample(n: int = 400, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    part = rng.integers(0, 26, n)
    contact = rng.integers(0, 2, n)
    contact[part == 25] = 255
    return {
        "coord": (rng.normal(size=(n, 3)) * 0.5 + [10.0, 2.0, 0.0]).astype(np.float32),
        "part": part,
        "contact": contact,
        "intensity": rng.random(n).astype(np.float32),
        "keypoints": (rng.normal(size=(16, 3)) + [10.0, 2.0, 0.0]).astype(np.float32),
        "keypoint_visible": np.ones(16, bool),
        "keypoint_contact": (rng.random(16) > 0.5).astype(np.float32),
        "object_present": True,
        "center": np.zeros(3, np.float32),
    }


def test_flip_tables_swap_left_and_right():
    left_right = {(1, 2), (4, 5), (7, 8), (10, 11), (13, 14), (16, 17), (18, 19), (20, 21), (22, 23)}
    for a, b in left_right:
        assert PART_FLIP[a] == b and PART_FLIP[b] == a
    centre = [0, 3, 6, 9, 12, 15, 24, 25]
    assert all(PART_FLIP[p] == p for p in centre)
    # keypoints: 0 pelvis, (1,2) hips, (3,4) knees, (5,6) ankles, 7 neck, 8 head, (9,10) shoulders,
    # (11,12) elbows, (13,14) wrists, 15 object
    assert KEYPOINT_FLIP.tolist() == [0, 2, 1, 4, 3, 6, 5, 7, 8, 10, 9, 12, 11, 14, 13, 15]
    assert [KEYPOINT_JOINTS[i] for i in KEYPOINT_FLIP[:15]] == [PART_FLIP[j] for j in KEYPOINT_JOINTS]


def test_flip_mirrors_y_swaps_labels_and_twice_is_identity():
    s = _sample()
    f = flip_y(s)
    assert np.array_equal(f["coord"][:, 1], -s["coord"][:, 1])
    assert np.array_equal(f["part"], PART_FLIP[s["part"]])
    left_wrist, right_wrist = KEYPOINT_JOINTS.index(20), KEYPOINT_JOINTS.index(21)
    assert np.allclose(f["keypoints"][right_wrist], s["keypoints"][left_wrist] * [1, -1, 1])
    assert f["keypoint_contact"][right_wrist] == s["keypoint_contact"][left_wrist]
    assert np.allclose(f["keypoints"][OBJECT_KEYPOINT], s["keypoints"][OBJECT_KEYPOINT] * [1, -1, 1])
    ff = flip_y(f)
    for key in ("coord", "part", "contact", "keypoints", "keypoint_visible", "keypoint_contact"):
        assert np.array_equal(ff[key], s[key]), key
    assert np.array_equal(s["part"], _sample()["part"])  # input untouched


def test_remove_object_drops_every_object_point_and_hides_its_keypoint():
    s = _sample()
    r = remove_object(s)
    assert not (r["part"] == 24).any()
    assert len(r["coord"]) == (s["part"] != 24).sum() == len(r["intensity"])
    assert not r["keypoint_visible"][OBJECT_KEYPOINT] and r["keypoint_visible"][:15].all()
    assert not r["object_present"]
    assert (r["keypoint_contact"] == 0).all()
    assert set(np.unique(r["contact"][r["part"] < 24])) == {0}
    assert (r["contact"][r["part"] == 25] == 255).all()
    assert s["keypoint_visible"][OBJECT_KEYPOINT] and s["object_present"]  # input untouched
    only_object = dict(s, part=np.full(len(s["part"]), 24))
    assert remove_object(only_object) is only_object


def test_rigid_transforms_move_points_and_keypoints_together():
    s = center_on(_sample(), np.array([10.0, 2.0, 0.0]))
    assert np.array_equal(s["center"], np.array([10.0, 2.0, 0.0], np.float32))
    before = np.linalg.norm(s["coord"][:, None] - s["keypoints"][None], axis=-1)
    moved = scale(rotate_z(s, 0.7), 1.0)
    after = np.linalg.norm(moved["coord"][:, None] - moved["keypoints"][None], axis=-1)
    assert np.allclose(before, after, atol=1e-5)
    assert np.allclose(moved["coord"][:, 2], s["coord"][:, 2])
    assert np.allclose(scale(s, 1.1)["keypoints"], s["keypoints"] * 1.1)


def test_jitter_is_clipped_and_leaves_keypoints():
    s = _sample()
    j = jitter(s, np.random.default_rng(0), sigma=0.01, clip=0.015)
    delta = np.abs(j["coord"] - s["coord"])
    assert delta.max() <= 0.015 + 1e-6 and delta.mean() > 0.004
    assert np.array_equal(j["keypoints"], s["keypoints"])


def test_point_dropout_keeps_labels_aligned():
    s = _sample()
    s["part"] = np.arange(len(s["part"])) % 26
    d = point_dropout(s, np.random.default_rng(1), 0.5)
    assert 120 < len(d["coord"]) < 280
    idx = np.nonzero((s["coord"][:, None] == d["coord"][None]).all(-1))[0]
    assert np.array_equal(s["part"][idx], d["part"])
    assert len(point_dropout(_sample(3), np.random.default_rng(0), 0.999)["coord"]) >= 1


def test_grid_sampling_keeps_one_point_per_voxel_with_its_labels():
    s = _sample(3000)
    s["coord"] = (np.random.default_rng(0).random((3000, 3)) * 0.1).astype(np.float32)  # dense: many per voxel
    s["part"] = np.arange(3000)  # identity labels reveal which point was kept
    for rng in (None, np.random.default_rng(0)):
        g = grid_sample(s, 0.01, rng)
        assert len(np.unique(g["grid_coord"], axis=0)) == len(g["grid_coord"]) < 3000
        assert np.array_equal(g["coord"], s["coord"][g["part"]])
        assert np.array_equal(g["intensity"], s["intensity"][g["part"]])
        expected = np.floor((g["coord"] - s["coord"].min(0)) / 0.01).astype(np.int64)
        assert np.array_equal(g["grid_coord"], expected)
        assert (g["grid_coord"].min(0) == 0).all()
    first = grid_sample(s, 0.01)
    assert np.array_equal(first["part"], grid_sample(s, 0.01)["part"])
    randomised = grid_sample(s, 0.01, np.random.default_rng(5))
    assert len(randomised["part"]) == len(first["part"]) and not np.array_equal(randomised["part"], first["part"])
    assert grid_sample(_sample(0), 0.01)["grid_coord"].shape == (0, 3)


def test_augment_is_deterministic_for_a_seed_and_respects_switches():
    s = center_on(_sample(), np.array([10.0, 2.0, 0.0]))
    config = AugmentConfig()
    a = augment(s, config, np.random.default_rng(3))
    b = augment(s, config, np.random.default_rng(3))
    assert all(np.array_equal(a[k], b[k]) for k in ("coord", "part", "contact", "keypoints"))
    off = AugmentConfig(object_removal=0, flip=0, rotate=False, scale_min=1, scale_max=1, jitter_sigma=0)
    same = augment(s, off, np.random.default_rng(3))
    assert np.array_equal(same["coord"], s["coord"]) and np.array_equal(same["part"], s["part"])
    removed = augment(s, AugmentConfig(object_removal=1.0), np.random.default_rng(0))
    assert not (removed["part"] == 24).any()


@pytest.mark.parametrize("bad", [{"flip": 1.5}, {"object_removal": -0.1}, {"scale_min": 1.2}, {"point_dropout": 1.0}])
def test_augment_config_rejects_bad_values(bad):
    with pytest.raises(UserError):
        AugmentConfig(**bad)


def test_crop_to_box_keeps_what_lies_in_the_grown_rotated_box():
    s = _sample(2000)
    rng = np.random.default_rng(1)
    s["coord"] = rng.uniform(-3, 3, (2000, 3)).astype(np.float32)
    s["part"] = np.arange(2000)
    yaw = 0.7
    box = np.array([0.5, -0.2, 0.1, 1.0, 0.4, 1.8, yaw])
    out = crop_to_box(s, box, 0.25)
    c, sn = np.cos(yaw), np.sin(yaw)
    rel = s["coord"] - box[:3]
    local = np.stack([c * rel[:, 0] + sn * rel[:, 1], -sn * rel[:, 0] + c * rel[:, 1], rel[:, 2]], 1)
    inside = np.all(np.abs(local) <= box[3:6] / 2 + 0.25, 1)
    assert 0 < inside.sum() < 2000
    assert np.array_equal(out["part"], np.flatnonzero(inside))  # labels follow their points
    assert np.array_equal(out["coord"], s["coord"][inside]) and np.array_equal(out["keypoints"], s["keypoints"])
    assert len(crop_to_box(s, box, 1.0)["coord"]) > len(out["coord"])  # the margin grows the box
    far = np.array([50.0, 50.0, 50.0, 0.1, 0.1, 0.1, 0.0])
    assert crop_to_box(s, far, 0.0)["coord"] is s["coord"]  # nothing inside: the sample stays whole


def _in_box_frame(points, box):
    c, s = np.cos(box[6]), np.sin(box[6])
    rel = np.asarray(points, np.float64) - box[:3]
    return np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], 1)


def test_the_box_moves_with_the_sample():
    """Centring, rotation, scaling and flipping carry the human box along: keypoints seen from the box
    stay where they were (scaled, or mirrored across the box's own y)."""
    s = _sample()
    s["box"] = np.array([10.3, 1.8, 0.9, 0.4, 0.6, 1.7, 2.5], np.float32)
    before = _in_box_frame(s["keypoints"], s["box"])
    moved = scale(rotate_z(center_on(s, s["box"][:3]), 1.9), 1.1)
    assert np.allclose(moved["box"][:3], 0.0, atol=1e-5)  # centred on the box
    assert -np.pi <= moved["box"][6] <= np.pi
    np.testing.assert_allclose(_in_box_frame(moved["keypoints"], moved["box"]), 1.1 * before, atol=1e-4)
    np.testing.assert_allclose(moved["box"][3:6], 1.1 * s["box"][3:6], rtol=1e-6)
    aligned = rotate_z(center_on(s, s["box"][:3]), -float(s["box"][6]))
    assert abs(aligned["box"][6]) < 1e-6  # turned into the box's heading: the person faces +x
    flipped = flip_y(s)
    mirrored = _in_box_frame(flipped["keypoints"], flipped["box"])[KEYPOINT_FLIP]
    np.testing.assert_allclose(mirrored, before * [1.0, -1.0, 1.0], atol=1e-4)
    assert "box" not in rotate_z(_sample(), 0.3)  # samples without a box stay without one
