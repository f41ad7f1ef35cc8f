"""Held-out evaluation: pose metrics beside the mean-pose floors, segmentation and contact scores.

The floor is what a model that ignores the points would score. ``MeanPose`` holds the training
set's mean keypoints in the human box's frame (subtract the box centre, rotate by −yaw: box =
``frames/box`` in the sensor frame) and, for the weaker floor, centred only (no yaw). Each input's
floor prediction places the mean back by that input's box. The mean is ratio-weighted over the
training mixture, each keypoint averaged over the frames where it is visible (the object keypoint
where the object is). It is computed when training starts and stored in the checkpoint, so
evaluation needs only the checkpoint and the data.

Pose figures (``mpjpe_mm``, ``pck3``, ``pck5`` and their floors) are over the 15 body joints (a fine-tuned
model's: the body joints of its keypoint set, :func:`measured`); the
object centroid is reported apart (``object_mm``, and in ``per_joint_mm``). ``seg_miou`` (%) is
the mean IoU over the classes present in the ground truth, ``contact_f1`` (%) over points with a
defined contact label, ``keypoint_contact_f1`` (%) over all 16 keypoints (logit > 0 is contact).
NaN figures (nothing to measure) are written as ``null`` in JSON.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader

from hoil_model.checkpoint import load_checkpoint
from hoil_model.data import DataConfig, ShardDataset, collate, resolve_shards
from hoil_model.metrics import PoseMetrics
from hoil_model.finetune_model import build_network
from hoil_model.plots import plot_skeletons
from hoil_model.recipe import parse_recipe
from hoilgen.errors import UserError
from hoilgen.output_file import check_writable
from hoilgen.shards import CONTACT_UNDEFINED, KEYPOINT_JOINTS, KEYPOINTS, OBJECT_KEYPOINT, open_shard

N_CLASSES = 26
BODY = tuple(range(OBJECT_KEYPOINT))
WRISTS = tuple(KEYPOINT_JOINTS.index(j) for j in (20, 21))
ANKLES = tuple(KEYPOINT_JOINTS.index(j) for j in (7, 8))

Predictor = Callable[[dict[str, torch.Tensor]], dict[str, Any]]


def _rot_z(yaw: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations about z by ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros(np.shape(yaw) + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1], out[..., 2, 2] = c, -s, s, c, 1.0
    return out


@dataclass(frozen=True)
class MeanPose:
    """Mean training keypoints (16, 3): ``box`` in the human box frame, ``centre`` centred without yaw."""

    box: np.ndarray
    centre: np.ndarray

    @classmethod
    def from_arrays(cls, keypoints: np.ndarray, visible: np.ndarray, box: np.ndarray,
                    weight: np.ndarray | None = None) -> MeanPose:
        """From keypoints (F, 16, 3), visibility (F, 16), boxes (F, 7) in one frame, frame weights (F,)."""
        keypoints, box = np.asarray(keypoints, np.float64), np.asarray(box, np.float64)
        centred = keypoints - box[:, None, :3]
        local = np.einsum("fij,fkj->fki", _rot_z(-box[:, 6]), centred)
        w = np.asarray(visible, np.float64) * (1.0 if weight is None else np.asarray(weight, np.float64)[:, None])
        total = np.maximum(w.sum(0), 1e-12)[:, None]
        mean = lambda x: ((x * w[..., None]).sum(0) / total).astype(np.float32)  # noqa: E731
        return cls(mean(local), mean(centred))

    @classmethod
    def from_shards(cls, entries: Sequence[str], ratios: Sequence[float]) -> MeanPose:
        """Ratio-weighted mean over the frames of the training mixture's shards."""
        kps, vis, boxes, weights = [], [], [], []
        for entry, ratio in zip(entries, ratios):
            for path in resolve_shards(entry):
                shard = open_shard(path)
                block = shard.frames(0, shard.n_frames, keys=("keypoints", "keypoint_visible", "box"))
                kps.append(block["keypoints"])
                vis.append(block["keypoint_visible"])
                boxes.append(block["box"])
                weights.append(np.full(shard.n_frames, float(ratio)))
        return cls.from_arrays(np.concatenate(kps), np.concatenate(vis), np.concatenate(boxes), np.concatenate(weights))

    def predict(self, box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Floor keypoints (B, 16, 3) of inputs with boxes (B, 7), in the frame the boxes are given in
        (a batch's ``box``: each sample's own frame, centred and, with ``data.align``, turned).

        Returns (with yaw, centre only)."""
        box = np.asarray(box, np.float64)
        offset = box[:, None, :3]
        with_yaw = np.einsum("bij,kj->bki", _rot_z(box[:, 6]), self.box) + offset
        return with_yaw, self.centre[None] + offset

    def to_state(self) -> dict[str, torch.Tensor]:
        return {"box": torch.from_numpy(self.box.copy()), "centre": torch.from_numpy(self.centre.copy())}

    @classmethod
    def from_state(cls, state: dict[str, torch.Tensor]) -> MeanPose:
        return cls(state["box"].numpy().astype(np.float32), state["centre"].numpy().astype(np.float32))


def _f1(tp: int, fp: int, fn: int) -> float:
    return 100.0 * 2 * tp / (2 * tp + fp + fn) if tp + fp + fn else float("nan")


class Evaluation:
    """Accumulates every figure over batches; :meth:`result` gives the report dict."""

    def __init__(self, mean_pose: MeanPose, keep: Sequence[int] | None = None) -> None:
        self.mean_pose = mean_pose
        self.keep = np.zeros(len(KEYPOINTS), bool)  # the keypoints measured (a fine-tuning set: its slots)
        self.keep[list(range(len(KEYPOINTS))) if keep is None else list(keep)] = True
        self.joints = PoseMetrics(joint_names=KEYPOINTS)  # all 16 keypoints, for the per-joint figures
        self.model, self.floor, self.centre = PoseMetrics(), PoseMetrics(), PoseMetrics()  # body joints only
        self.confusion = np.zeros((N_CLASSES, N_CLASSES), np.int64)
        self.contact = np.zeros(3, np.int64)  # tp, fp, fn
        self.keypoint_contact = np.zeros(3, np.int64)
        self.groups = {"wrists_mm": [WRISTS, 0.0, 0], "ankles_mm": [ANKLES, 0.0, 0]}  # joints, error sum, count
        self.frames = 0

    def update(self, outputs: dict[str, Any], batch: dict[str, torch.Tensor]) -> None:
        gt = batch["keypoints"].numpy()
        vis = batch["keypoint_visible"].numpy() & self.keep
        pred = outputs["keypoints"].detach().float().cpu().numpy()
        with_yaw, centre = self.mean_pose.predict(batch["box"].numpy())
        body = list(BODY)
        self.joints.update(pred, gt, vis)
        self.model.update(pred[:, body], gt[:, body], vis[:, body])
        self.floor.update(with_yaw[:, body], gt[:, body], vis[:, body])
        self.centre.update(centre[:, body], gt[:, body], vis[:, body])
        self.frames += len(gt)
        err = 1000.0 * np.linalg.norm(pred - gt, axis=-1)
        for group in self.groups.values():
            idx = list(group[0])
            group[1] += float(err[:, idx][vis[:, idx]].sum())
            group[2] += int(vis[:, idx].sum())
        if "seg_logits" in outputs:
            seg = outputs["seg_logits"].detach().argmax(1).cpu().numpy()
            part = batch["part"].numpy()
            labelled = part < N_CLASSES  # imported real points are unlabelled (255)
            self.confusion += np.bincount(part[labelled] * N_CLASSES + seg[labelled],
                                          minlength=N_CLASSES**2).reshape(N_CLASSES, N_CLASSES)
        if "contact_logits" in outputs:
            label = batch["contact"].numpy()
            keep = label != CONTACT_UNDEFINED
            self.contact += _counts(outputs["contact_logits"].detach().cpu().numpy()[keep] > 0, label[keep] == 1)
        if "keypoint_contact_logits" in outputs:
            logits = outputs["keypoint_contact_logits"].detach().float().cpu().numpy()[:, self.keep]
            self.keypoint_contact += _counts(logits > 0, batch["keypoint_contact"].numpy()[:, self.keep] > 0.5)

    def result(self) -> dict[str, Any]:
        body, floor, centre = self.model.compute(), self.floor.compute(), self.centre.compute()
        joints = self.joints.compute_per_joint()["mpjpe"]
        tp = np.diag(self.confusion)
        union = self.confusion.sum(0) + self.confusion.sum(1) - tp
        present = self.confusion.sum(1) > 0
        miou = float(100.0 * (tp[present] / union[present]).mean()) if present.any() else float("nan")
        out = {
            "frames": self.frames,
            "mpjpe_mm": body["mpjpe"], "pck3": body["pck3"], "pck5": body["pck5"],
            "per_joint_mm": {name: float(joints[i]) if len(joints) else float("nan") for i, name in enumerate(KEYPOINTS)},
            **{name: total / n if n else float("nan") for name, (_, total, n) in self.groups.items()},
            "object_mm": float(joints[OBJECT_KEYPOINT]) if len(joints) else float("nan"),
            "baseline_mpjpe_mm": floor["mpjpe"], "baseline_pck3": floor["pck3"], "baseline_pck5": floor["pck5"],
            "baseline_centre_mpjpe_mm": centre["mpjpe"],
            "seg_miou": miou,
            "contact_f1": _f1(*self.contact), "keypoint_contact_f1": _f1(*self.keypoint_contact),
        }
        out["ratio_to_floor"] = out["mpjpe_mm"] / out["baseline_mpjpe_mm"] if out["baseline_mpjpe_mm"] else float("nan")
        return out


def _counts(pred: np.ndarray, label: np.ndarray) -> np.ndarray:
    return np.array([(pred & label).sum(), (pred & ~label).sum(), (~pred & label).sum()], np.int64)


def evaluate(predict: Predictor, dataset: ShardDataset, mean_pose: MeanPose, batch_size: int,
             device: torch.device | str = "cpu", workers: int = 0, keep: Sequence[int] | None = None) -> dict[str, Any]:
    """Every figure of the module docstring for ``predict`` (outputs as ``HOIL``'s) over ``dataset``'s frames;
    ``keep``: the keypoint slots measured (default all; a fine-tuned model's: its set's, see :func:`measured`)."""
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=workers, collate_fn=collate,
                        generator=torch.Generator())
    acc = Evaluation(mean_pose, keep)
    with torch.no_grad():
        for batch in loader:
            moved = {k: v.to(device) for k, v in batch.items()}
            acc.update(predict(moved), batch)
    return acc.result()


def measured(recipe) -> list[int] | None:
    """The keypoint slots a recipe's model predicts: its fine-tuning set's, or all (None)."""
    return recipe.finetune.slots if recipe.finetune is not None else None


def eval_dataset(entries: Sequence[str], data: DataConfig) -> ShardDataset:
    """The evaluation view (no augmentation) of shards / folders / globs ``entries``."""
    return ShardDataset.from_entries(list(entries), data, train=False)


def clean_json(value: Any) -> Any:
    """``value`` with NaN / inf floats replaced by ``None`` (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: clean_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean_json(v) for v in value]
    return value


def model_from_checkpoint(state: dict[str, Any], device: torch.device | str = "cpu") -> tuple[Any, Any]:
    """(model in eval mode, recipe) of a loaded checkpoint."""
    try:
        recipe = parse_recipe(state["recipe"])
        model = build_network(recipe)
        model.load_state_dict(state["model"])
    except (UserError, RuntimeError, KeyError, TypeError) as exc:
        raise UserError(f"checkpoint does not fit its own recipe: {str(exc).splitlines()[0][:160]}") from None
    return model.to(device).eval(), recipe


def evaluate_checkpoint(path: str | Path, entries: Sequence[str], batch_size: int | None = None,
                        device: str = "auto") -> dict[str, Any]:
    """Evaluate a checkpoint on shards / folders / globs ``entries`` (the floor from the checkpoint's mean pose)."""
    dev = torch.device("cuda" if device == "auto" and torch.cuda.is_available() else ("cpu" if device == "auto" else device))
    state = load_checkpoint(path)
    model, recipe = model_from_checkpoint(state, dev)
    dataset = eval_dataset(entries, recipe.data)
    result = evaluate(model, dataset, MeanPose.from_state(state["mean_pose"]), batch_size or recipe.data.batch_size,
                      dev, keep=measured(recipe))
    result["checkpoint_step"] = int(state["step"])
    return result


def show_frame(path: str | Path, shard: str | Path, frame: int, png: str | Path) -> dict[str, float]:
    """Draw frame ``frame`` of ``shard``: points, true and predicted skeleton (:func:`plots.plot_skeletons`)."""
    check_writable(png)
    state = load_checkpoint(path)
    model, recipe = model_from_checkpoint(state)
    dataset = eval_dataset([str(shard)], recipe.data)
    if not 0 <= frame < len(dataset):
        raise UserError(f"--frame {frame}: {shard} has frames 0..{len(dataset) - 1}")
    sample = dataset[frame]
    batch = collate([sample])
    with torch.no_grad():
        pred = model(batch)["keypoints"][0].numpy()
    true, vis = sample["keypoints"], sample["keypoint_visible"].copy()
    slots = measured(recipe)
    if slots is not None:
        vis[[k for k in range(len(vis)) if k not in slots]] = False
    body = list(BODY)
    err = 1000.0 * np.linalg.norm(pred - true, axis=-1)
    mpjpe_mm = float(err[body][vis[body]].mean()) if vis[body].any() else float("nan")
    floor, _ = MeanPose.from_state(state["mean_pose"]).predict(batch["box"].numpy())
    floor_mm = float(1000.0 * np.linalg.norm(floor[0] - true, axis=-1)[body][vis[body]].mean())
    title = (f"{Path(shard).name} frame {frame} — MPJPE {mpjpe_mm:.0f} mm (mean-pose floor {floor_mm:.0f} mm), "
             f"checkpoint step {int(state['step'])}")
    plot_skeletons(Path(png), sample["coord"], sample["part"], true, pred, vis, float(sample["box"][6]), title)
    return {"mpjpe_mm": mpjpe_mm, "baseline_mpjpe_mm": floor_mm}
