"""Evaluation: known-answer metrics from a fake predictor, the mean-pose floors, per-joint groups."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from hoil_model.data import DataConfig
from hoil_model.evaluate import ANKLES, WRISTS, MeanPose, clean_json, eval_dataset, evaluate
from hoilgen.shards import KEYPOINTS, OBJECT_KEYPOINT, ShardWriter
from tests.helpers.shards import OBJECTS, SENSOR, synthetic_frame, write_shard

DATA = DataConfig(batch_size=4, workers=0)


def _same_pose_shard(path, n_frames=6):
    """One body pose placed at different positions and yaws; the box is set exactly from the pose."""
    rng = np.random.default_rng(0)
    with ShardWriter(path, dataset="behave", source="procedural", sensor=SENSOR, fps=30.0,
                     generator={"seed": 0}, objects=OBJECTS) as writer:
        for i in range(n_frames):
            yaw = -2.5 + 1.0 * i
            frame = synthetic_frame(rng, t=0.0, place=np.array([6.0 + 2 * i, -1.0 + 0.4 * i]), yaw=yaw, phase=0.0,
                                    n_points=250, with_object=True, intensity=False, sequence="s0", frame_index=i,
                                    dataset="behave", seed=0)
            pelvis = frame.keypoints[0]
            box = np.concatenate([pelvis + [0.0, 0.0, 0.05], [0.5, 0.6, 1.8], [yaw]])
            writer.add(replace(frame, box=box.astype(np.float32)))
    return path


def _gt_predictor(offset_m=0.0):
    """Returns ground truth (+ a fixed offset) and perfect point / contact logits."""

    def predict(batch):
        part = batch["part"]
        contact = batch["contact"].float()
        return {
            "keypoints": batch["keypoints"] + torch.tensor([offset_m, 0.0, 0.0]),
            "seg_logits": torch.nn.functional.one_hot(part, 26).float() * 10.0,
            "contact_logits": torch.where(contact == 1, 5.0, -5.0),
            "keypoint_contact_logits": batch["keypoint_contact"] * 10.0 - 5.0,
        }

    return predict


@pytest.fixture(scope="module")
def same_pose(tmp_path_factory):
    return _same_pose_shard(tmp_path_factory.mktemp("pose") / "same.zarr")


def test_a_fixed_30_mm_offset_scores_30_mm_everywhere(same_pose):
    mean = MeanPose.from_shards([str(same_pose)], [1.0])
    result = evaluate(_gt_predictor(0.030), eval_dataset([str(same_pose)], DATA), mean, batch_size=4)
    assert result["frames"] == 6
    assert result["mpjpe_mm"] == pytest.approx(30.0, abs=1e-3)
    assert result["wrists_mm"] == pytest.approx(30.0, abs=1e-3) and result["ankles_mm"] == pytest.approx(30.0, abs=1e-3)
    assert set(result["per_joint_mm"]) == set(KEYPOINTS)
    assert all(v == pytest.approx(30.0, abs=1e-3) for v in result["per_joint_mm"].values())
    assert result["pck3"] == 100.0 and result["pck5"] == 100.0
    assert result["seg_miou"] == pytest.approx(100.0) and result["contact_f1"] == pytest.approx(100.0)
    assert result["keypoint_contact_f1"] == pytest.approx(100.0)
    # 30 mm is 0.06 torso: a 160 mm offset (0.31 torso) fails PCK-3 but passes PCK-5.
    far = evaluate(_gt_predictor(0.160), eval_dataset([str(same_pose)], DATA), mean, batch_size=4)
    assert far["pck3"] == 0.0 and far["pck5"] == 100.0 and far["mpjpe_mm"] == pytest.approx(160.0, abs=1e-3)


def test_the_floor_is_zero_for_one_pose_moved_and_turned_and_not_without_yaw(same_pose):
    mean = MeanPose.from_shards([str(same_pose)], [1.0])
    result = evaluate(_gt_predictor(), eval_dataset([str(same_pose)], DATA), mean, batch_size=4)
    assert result["mpjpe_mm"] == pytest.approx(0.0, abs=1e-3)
    assert result["baseline_mpjpe_mm"] == pytest.approx(0.0, abs=0.05)
    assert result["baseline_pck3"] == 100.0
    assert result["baseline_centre_mpjpe_mm"] > 50.0  # the same pose turned by up to 5 rad: yaw matters


def test_mean_pose_averages_the_object_only_where_visible():
    kp = np.zeros((3, 16, 3), np.float32)
    kp[:, :, 0] = [[1.0], [2.0], [3.0]]
    kp[2, OBJECT_KEYPOINT] = 100.0  # hidden: must not count
    visible = np.ones((3, 16), bool)
    visible[2, OBJECT_KEYPOINT] = False
    box = np.zeros((3, 7), np.float32)
    mean = MeanPose.from_arrays(kp, visible, box, weight=np.array([1.0, 1.0, 2.0]))
    assert mean.box[0, 0] == pytest.approx((1 + 2 + 2 * 3) / 4)
    assert mean.box[OBJECT_KEYPOINT, 0] == pytest.approx(1.5)
    # Placing back: a box turned by 90° carries the body-frame +x to the sensor's +y.
    with_yaw, centre = mean.predict(np.array([[0.0, 0.0, 0.0, 1, 1, 1, np.pi / 2]]))  # a centred box
    np.testing.assert_allclose(with_yaw[0, 0], [0.0, mean.box[0, 0], 0.0], atol=1e-6)
    np.testing.assert_allclose(centre[0, 0], [mean.box[0, 0], 0.0, 0.0], atol=1e-6)


def test_groups_and_json_cleaning(tmp_path):
    assert [KEYPOINTS[i] for i in WRISTS] == ["left_wrist", "right_wrist"]
    assert [KEYPOINTS[i] for i in ANKLES] == ["left_ankle", "right_ankle"]
    assert clean_json({"a": float("nan"), "b": [1.0, float("inf")], "c": "x"}) == {"a": None, "b": [1.0, None], "c": "x"}


def test_any_shard_works_including_frames_without_an_object(tmp_path):
    shard = write_shard(tmp_path / "mixed.zarr", n_frames=8, n_sequences=4, object_probability=0.0)
    mean = MeanPose.from_shards([str(shard)], [1.0])
    result = evaluate(_gt_predictor(0.01), eval_dataset([str(shard)], DATA), mean, batch_size=3)
    assert result["frames"] == 8 and result["mpjpe_mm"] == pytest.approx(10.0, abs=1e-3)
    assert result["object_mm"] != result["object_mm"]  # NaN: the object is never visible
    assert result["baseline_mpjpe_mm"] > 0
