"""Pictures of a run: training curves from ``metrics.jsonl`` and one frame's predicted vs true skeleton.

Matplotlib's Agg backend only (no display needed). Skeleton edges are the SMPL kinematic tree
restricted to the 15 body keypoints (:func:`hoil_model.losses.restrict_tree`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hoil_model.losses import restrict_tree  # noqa: E402
from hoilgen.shards import KEYPOINT_JOINTS, OBJECT_KEYPOINT  # noqa: E402
from hoilgen.output_file import written_whole  # noqa: E402
from hoilgen.skeleton import SMPL_PARENTS  # noqa: E402

BONES = restrict_tree(SMPL_PARENTS, KEYPOINT_JOINTS).numpy()
CLASS_COLOURS = {"body": "#8c8c8c", "object": "#e0a030", "background": "#cfd8e0"}


def read_metrics(path: Path) -> list[dict[str, Any]]:
    rows = []
    for line in Path(path).read_text().splitlines():
        if line.strip():
            rows.append(json.loads(line))
    return rows


def plot_curves(metrics: Path, png: Path) -> None:
    """Training loss per step, and validation MPJPE with its mean-pose floor as a line."""
    rows = read_metrics(metrics)
    train = [r for r in rows if r.get("split") == "train" and r.get("total") is not None]
    val = [r for r in rows if r.get("split") == "val" and r.get("mpjpe_mm") is not None]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ax = axes[0]
    if train:
        steps = [r["step"] for r in train]
        ax.plot(steps, [r["total"] for r in train], label="total", color="black")
        if all(r.get("coord") is not None for r in train):
            ax.plot(steps, [r["coord"] for r in train], label="coord (MSE, m²)", color="tab:red")
        ax.set_yscale("log")
        ax.legend()
    ax.set_xlabel("step")
    ax.set_ylabel("training loss")
    ax.set_title("training loss")
    ax.grid(alpha=0.3)
    ax = axes[1]
    if val:
        steps = [r["step"] for r in val]
        ax.plot(steps, [r["mpjpe_mm"] for r in val], "o-", label="model", color="tab:blue")
        floor = val[-1].get("baseline_mpjpe_mm")
        if floor is not None:
            ax.axhline(floor, color="tab:gray", ls="--", label=f"mean-pose floor ({floor:.0f} mm)")
        centre = val[-1].get("baseline_centre_mpjpe_mm")
        if centre is not None:
            ax.axhline(centre, color="tab:gray", ls=":", label=f"centre-only floor ({centre:.0f} mm)")
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no validation data (data.val)", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("step")
    ax.set_ylabel("MPJPE (mm)")
    ax.set_title("validation MPJPE")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with written_whole(png, overwrite=True) as partial:
        fig.savefig(partial, dpi=100, format="png")
    plt.close(fig)


def plot_skeletons(png: Path, points: np.ndarray, part: np.ndarray, true: np.ndarray, pred: np.ndarray,
                   visible: np.ndarray, yaw: float, title: str) -> None:
    """Points (box-centred frame) with the true (green) and predicted (red) skeletons, three views.

    Everything is turned by −``yaw`` so the person faces +x: front (y–z), side (x–z) and top (x–y).
    """
    c, s = np.cos(-yaw), np.sin(-yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    points, true, pred = points @ rot.T, true @ rot.T, pred @ rot.T
    colours = np.where(part < 24, CLASS_COLOURS["body"], np.where(part == 24, CLASS_COLOURS["object"],
                                                                   CLASS_COLOURS["background"]))
    views = (("front (y–z)", 1, 2), ("side (x–z)", 0, 2), ("top (x–y)", 0, 1))
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.5))
    body = np.concatenate([true[:OBJECT_KEYPOINT], pred[:OBJECT_KEYPOINT], points[part < 25]])
    lo, hi = body.min(0) - 0.25, body.max(0) + 0.25
    for ax, (name, a, b) in zip(axes, views):
        ax.scatter(points[:, a], points[:, b], s=4, c=colours, linewidths=0)
        for joints, colour, label in ((true, "tab:green", "true"), (pred, "tab:red", "predicted")):
            for k, (i, j) in enumerate(BONES):
                ax.plot(joints[[i, j], a], joints[[i, j], b], color=colour, lw=2.2, alpha=0.9,
                        label=label if k == 0 else None)
            ax.scatter(joints[:OBJECT_KEYPOINT, a], joints[:OBJECT_KEYPOINT, b], s=14, color=colour, zorder=3)
            if visible[OBJECT_KEYPOINT] or colour == "tab:red":
                ax.scatter(joints[OBJECT_KEYPOINT, a], joints[OBJECT_KEYPOINT, b], marker="*", s=160,
                           color=colour, edgecolors="black", linewidths=0.5, zorder=4)
        ax.set_xlim(lo[a], hi[a])
        ax.set_ylim(lo[b], hi[b])
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xlabel("xyz"[a] + " (m)")
        ax.set_ylabel("xyz"[b] + " (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    with written_whole(png, overwrite=True) as partial:
        fig.savefig(partial, dpi=110, format="png")
    plt.close(fig)
