"""3D pose metrics: MPJPE (mm), PCK-3 and PCK-5 (%), overall and per joint, visibility-aware.

Conventions (DAPT's, which the paper follows): no root alignment; a joint is correct for PCK-t
when its error is below ``t × 0.5127067 m`` (a constant torso length); each sample is averaged over
its visible joints, then samples are averaged (samples without a visible joint are left out).
Per-joint figures average each joint over the samples where it is visible, so wrists and ankles
can be reported apart. Inputs may be numpy arrays or torch tensors, (S, K, 3) or one (K, 3) pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

TORSO_LENGTH = 0.5127067
PCK_THRESHOLDS = {"pck3": 0.3, "pck5": 0.5}


def _array(x: Any, dtype: type = np.float64) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=dtype)


def _inputs(pred: Any, gt: Any, visible: Any | None) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint errors (S, K) in metres and the visibility mask (S, K)."""
    pred, gt = _array(pred), _array(gt)
    if pred.shape != gt.shape or pred.shape[-1] != 3 or pred.ndim not in (2, 3):
        raise ValueError(f"pred and gt must both be (S, K, 3) or (K, 3); got {pred.shape} and {gt.shape}")
    if pred.ndim == 2:
        pred, gt = pred[None], gt[None]
    vis = np.ones(pred.shape[:2], bool) if visible is None else _array(visible, bool).reshape(pred.shape[:2])
    return np.linalg.norm(pred - gt, axis=-1), vis


def _sample_mean(values: np.ndarray, vis: np.ndarray) -> float:
    n = vis.sum(1)
    keep = n > 0
    if not keep.any():
        return float("nan")
    return float((np.where(vis, values, 0.0).sum(1)[keep] / n[keep]).mean())


def mpjpe(pred: Any, gt: Any, visible: Any | None = None) -> float:
    """Mean per-joint position error in millimetres (NaN when no joint is visible)."""
    err, vis = _inputs(pred, gt, visible)
    return 1000.0 * _sample_mean(err, vis)


def pck(pred: Any, gt: Any, visible: Any | None = None, threshold: float = 0.3, torso: float = TORSO_LENGTH) -> float:
    """Percentage of visible joints with error < ``threshold × torso`` (PCK-3: 0.3, PCK-5: 0.5)."""
    err, vis = _inputs(pred, gt, visible)
    return 100.0 * _sample_mean(err < threshold * torso, vis)


def per_joint(pred: Any, gt: Any, visible: Any | None = None, torso: float = TORSO_LENGTH) -> dict[str, np.ndarray]:
    """Per-joint ``mpjpe`` (mm), ``pck3`` and ``pck5`` (%) arrays (K,), NaN for never-visible joints."""
    acc = PoseMetrics(torso=torso)
    acc.update(pred, gt, visible)
    return acc.compute_per_joint()


@dataclass
class PoseMetrics:
    """Accumulates the metrics over batches; ``compute()`` gives the same numbers as one big call."""

    torso: float = TORSO_LENGTH
    joint_names: tuple[str, ...] = ()
    _samples: int = 0
    _sample_sums: dict[str, float] = field(default_factory=lambda: {"mpjpe": 0.0, "pck3": 0.0, "pck5": 0.0})
    _joint_sums: dict[str, np.ndarray] = field(default_factory=dict)
    _joint_counts: np.ndarray | None = None

    def update(self, pred: Any, gt: Any, visible: Any | None = None) -> None:
        """Add a batch of predictions and ground truth, (S, K, 3) each, with visibility (S, K)."""
        err, vis = _inputs(pred, gt, visible)
        per_metric = {"mpjpe": 1000.0 * err}
        per_metric.update({k: 100.0 * (err < t * self.torso) for k, t in PCK_THRESHOLDS.items()})
        n = vis.sum(1)
        keep = n > 0
        self._samples += int(keep.sum())
        if self._joint_counts is None:
            self._joint_counts = np.zeros(err.shape[1], np.int64)
            self._joint_sums = {k: np.zeros(err.shape[1]) for k in per_metric}
        if len(self._joint_counts) != err.shape[1]:
            raise ValueError(f"batch has {err.shape[1]} joints, earlier batches had {len(self._joint_counts)}")
        self._joint_counts += vis.sum(0)
        for name, values in per_metric.items():
            masked = np.where(vis, values, 0.0)
            self._sample_sums[name] += float((masked.sum(1)[keep] / n[keep]).sum())
            self._joint_sums[name] += masked.sum(0)

    def compute(self) -> dict[str, float]:
        """``mpjpe`` (mm), ``pck3``, ``pck5`` (%) and ``samples`` (samples with a visible joint)."""
        out = {k: (v / self._samples if self._samples else float("nan")) for k, v in self._sample_sums.items()}
        out["samples"] = self._samples
        return out

    def compute_per_joint(self) -> dict[str, np.ndarray]:
        """Per-joint arrays (K,) of ``mpjpe``, ``pck3``, ``pck5``; NaN where a joint was never visible."""
        if self._joint_counts is None:
            return {k: np.zeros(0) for k in self._sample_sums}
        with np.errstate(invalid="ignore", divide="ignore"):
            return {k: v / self._joint_counts for k, v in self._joint_sums.items()}

    def report(self) -> dict[str, Any]:
        """``compute()`` plus a ``per_joint`` mapping name (or index) → {mpjpe, pck3, pck5}."""
        joints = self.compute_per_joint()
        names = self.joint_names or tuple(str(i) for i in range(len(joints["mpjpe"])))
        if len(names) != len(joints["mpjpe"]):
            raise ValueError(f"{len(names)} joint names for {len(joints['mpjpe'])} joints")
        out: dict[str, Any] = dict(self.compute())
        out["per_joint"] = {name: {k: float(v[i]) for k, v in joints.items()} for i, name in enumerate(names)}
        return out
