import math

import numpy as np
import pytest
import torch

from hoil_model.metrics import TORSO_LENGTH, PoseMetrics, mpjpe, pck, per_joint


def _example():
    """Two samples, three joints; errors in metres chosen by hand."""
    gt = np.zeros((2, 3, 3))
    pred = gt.copy()
    pred[0, 0, 0] = 0.030  # 30 mm
    pred[0, 1, 1] = 0.200  # 200 mm: beyond PCK-3 (153.8 mm), within PCK-5 (256.4 mm)
    pred[0, 2, 2] = 0.400  # 400 mm: wrong for both
    pred[1, 0, 0] = 0.060
    pred[1, 1] = [0.0, 0.3, 0.4]  # 500 mm but hidden
    visible = np.array([[True, True, True], [True, False, True]])
    return pred, gt, visible


def test_mpjpe_averages_visible_joints_per_sample_then_samples():
    pred, gt, visible = _example()
    sample0 = (30 + 200 + 400) / 3
    sample1 = (60 + 0) / 2
    assert mpjpe(pred, gt, visible) == pytest.approx((sample0 + sample1) / 2)
    assert mpjpe(pred, gt) == pytest.approx((sample0 + (60 + 500 + 0) / 3) / 2)


def test_pck_uses_the_dapt_torso_length():
    pred, gt, visible = _example()
    assert 0.3 * TORSO_LENGTH == pytest.approx(0.15381201)
    assert pck(pred, gt, visible, 0.3) == pytest.approx(100 * (1 / 3 + 1.0) / 2)
    assert pck(pred, gt, visible, 0.5) == pytest.approx(100 * (2 / 3 + 1.0) / 2)


def test_per_joint_figures_average_over_samples_where_the_joint_is_visible():
    pred, gt, visible = _example()
    joints = per_joint(pred, gt, visible)
    assert joints["mpjpe"].tolist() == pytest.approx([45.0, 200.0, 200.0])
    assert joints["pck3"].tolist() == pytest.approx([100.0, 0.0, 50.0])
    assert joints["pck5"].tolist() == pytest.approx([100.0, 100.0, 50.0])


def test_torch_inputs_and_single_pose_work_like_numpy():
    pred, gt, visible = _example()
    assert mpjpe(torch.tensor(pred), torch.tensor(gt), torch.tensor(visible)) == pytest.approx(mpjpe(pred, gt, visible))
    assert mpjpe(pred[0], gt[0]) == pytest.approx((30 + 200 + 400) / 3)


def test_samples_without_visible_joints_are_left_out():
    pred, gt, visible = _example()
    visible[1] = False
    assert mpjpe(pred, gt, visible) == pytest.approx((30 + 200 + 400) / 3)
    assert math.isnan(mpjpe(pred, gt, np.zeros_like(visible)))


def test_accumulator_matches_a_single_call_and_reports_names():
    rng = np.random.default_rng(0)
    pred, gt = rng.normal(size=(10, 4, 3)) * 0.2, rng.normal(size=(10, 4, 3)) * 0.2
    visible = rng.random((10, 4)) > 0.3
    acc = PoseMetrics(joint_names=("pelvis", "l_wrist", "r_wrist", "head"))
    for start in range(0, 10, 3):
        acc.update(pred[start:start + 3], gt[start:start + 3], visible[start:start + 3])
    out = acc.compute()
    assert out["mpjpe"] == pytest.approx(mpjpe(pred, gt, visible))
    assert out["pck5"] == pytest.approx(pck(pred, gt, visible, 0.5))
    report = acc.report()
    assert report["per_joint"]["l_wrist"]["mpjpe"] == pytest.approx(per_joint(pred, gt, visible)["mpjpe"][1])
    with pytest.raises(ValueError):
        acc.update(pred[:, :3], gt[:, :3])


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError):
        mpjpe(np.zeros((2, 3, 3)), np.zeros((2, 4, 3)))


def test_hidden_nan_placeholders_do_not_leak():
    pred, gt, visible = _example()
    gt[1, 1] = np.nan
    assert math.isfinite(mpjpe(pred, gt, visible)) and math.isfinite(pck(pred, gt, visible))
    assert np.isfinite(per_joint(pred, gt, visible)["mpjpe"]).all()
