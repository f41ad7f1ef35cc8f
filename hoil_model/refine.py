"""CTRefine (paper Sec. 3.6): contact-based temporal refinement of per-frame keypoints over a sequence.

A window of T frames of predicted keypoints K (T, N_k, 3) and keypoint contact probabilities C (T, N_k)
is refined as the paper describes: a self-attention Transformer over time models the keypoint coordinates
alone; a cross-attention Transformer takes its tokens as queries and, as keys and values, tokens of the
keypoints ⊕ contact; a linear head gives offsets added to K (the residual), so an untrained refiner
returns its input. Tokens are one keypoint in one frame and attention runs along time, per keypoint track
(weights shared by all keypoints; learned keypoint and frame-position embeddings tell tokens apart): a
first design with one token per frame (all keypoints in one vector) made held-out sequences worse after
the same training (57 vs 48 mm on the noisy-sequence test). Coordinates are taken relative to the
window's mean keypoint (translation does not matter). Training minimises the visible keypoints' L1 error of windows of predictions
against the ground truth (:func:`train_refiner`); :func:`refine_sequence` slides windows over a whole
sequence (a half-window stride, overlapping outputs averaged; a sequence shorter than a window is padded
with its edge frames).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn


@dataclass(frozen=True)
class CTRefineConfig:
    """Window length (frames), token width, attention heads and layers of each Transformer, dropout."""

    window: int = 16
    dim: int = 64
    heads: int = 4
    layers: int = 1
    dropout: float = 0.0


@dataclass(frozen=True)
class RefineTrainConfig:
    """How CTRefine is trained: steps, learning rate, windows per batch, seed, torch threads (0: default), and
    how often (steps) the held-out score that picks the kept weights is taken (0: keep the last)."""

    steps: int = 600
    lr: float = 1e-3
    batch_size: int = 32
    seed: int = 0
    threads: int = 1
    check_every: int = 50


class CTRefine(nn.Module):
    """Refine (B, T, K, 3) keypoints with (B, T, K) contact probabilities; returns refined (B, T, K, 3)."""

    def __init__(self, num_keypoints: int, config: CTRefineConfig = CTRefineConfig()):
        super().__init__()
        c, k = config, num_keypoints
        self.config = config
        self.embed_k = nn.Linear(3, c.dim)
        self.embed_kc = nn.Linear(4, c.dim)
        self.position = nn.Parameter(torch.zeros(c.window, 1, c.dim))
        self.joint = nn.Parameter(torch.zeros(k, c.dim))
        nn.init.normal_(self.position, std=0.02)
        nn.init.normal_(self.joint, std=0.02)
        self.temporal = nn.TransformerEncoder(
            nn.TransformerEncoderLayer(c.dim, c.heads, 4 * c.dim, c.dropout, batch_first=True, norm_first=True), c.layers,
            enable_nested_tensor=False)
        self.cross = nn.TransformerDecoder(
            nn.TransformerDecoderLayer(c.dim, c.heads, 4 * c.dim, c.dropout, batch_first=True, norm_first=True), c.layers)
        self.out = nn.Linear(c.dim, 3)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, keypoints: Tensor, contact: Tensor) -> Tensor:
        b, t, k, _ = keypoints.shape
        centre = keypoints.mean(dim=(1, 2), keepdim=True)
        local = keypoints - centre
        tag = self.position[:t] + self.joint  # (T, K, D)

        def tracks(x: Tensor) -> Tensor:  # (B, T, K, D) -> (B*K, T, D): one sequence per keypoint track
            return (x + tag).permute(0, 2, 1, 3).reshape(b * k, t, -1)

        query = self.temporal(tracks(self.embed_k(local)))
        memory = tracks(self.embed_kc(torch.cat([local, contact[..., None]], dim=-1)))
        offset = self.out(self.cross(query, memory)).reshape(b, k, t, 3).permute(0, 2, 1, 3)
        return keypoints + offset


def windows(length: int, window: int) -> list[int]:
    """Start frames of the sliding windows covering ``length`` frames (half-window stride, last one flush)."""
    if length <= window:
        return [0]
    stride = max(window // 2, 1)
    starts = list(range(0, length - window + 1, stride))
    if starts[-1] != length - window:
        starts.append(length - window)
    return starts


def _padded(x: np.ndarray, window: int) -> np.ndarray:
    if len(x) >= window:
        return x
    return np.concatenate([x, np.repeat(x[-1:], window - len(x), axis=0)])


def refine_sequence(model: CTRefine, keypoints: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Refined keypoints (T, K, 3) of one sequence (keypoints (T, K, 3), contact probabilities (T, K))."""
    t, w = len(keypoints), model.config.window
    kp, ct = _padded(np.asarray(keypoints, np.float32), w), _padded(np.asarray(contact, np.float32), w)
    starts = windows(len(kp), w)
    with torch.no_grad():
        out = model(torch.from_numpy(np.stack([kp[s:s + w] for s in starts])),
                    torch.from_numpy(np.stack([ct[s:s + w] for s in starts]))).numpy()
    total = np.zeros(kp.shape, np.float64)
    count = np.zeros(len(kp))
    for i, s in enumerate(starts):
        total[s:s + w] += out[i]
        count[s:s + w] += 1
    return (total / count[:, None, None])[:t]


def training_windows(preds: Sequence[np.ndarray], contacts: Sequence[np.ndarray], truths: Sequence[np.ndarray],
                     visible: Sequence[np.ndarray], window: int) -> tuple[np.ndarray, ...]:
    """Every window (start stride 1) of every sequence: predictions, contact, truth, visibility, stacked."""
    out: list[list[np.ndarray]] = [[], [], [], []]
    for seq in zip(preds, contacts, truths, visible):
        seq = [_padded(np.asarray(a), window) for a in seq]
        for s in range(len(seq[0]) - window + 1):
            for bucket, a in zip(out, seq):
                bucket.append(a[s:s + window])
    return tuple(np.stack(b) for b in out)


@dataclass
class RefinerFit:
    """A trained CTRefine, its training loss per step, and the step whose weights it holds with their held-out
    score (step 0 is the untrained refiner, which returns its input; None without a held-out score)."""

    model: CTRefine
    losses: list[float]
    kept_step: int
    kept_score: float | None


def train_refiner(preds: Sequence[np.ndarray], contacts: Sequence[np.ndarray], truths: Sequence[np.ndarray],
                  visible: Sequence[np.ndarray], config: CTRefineConfig = CTRefineConfig(),
                  train: RefineTrainConfig = RefineTrainConfig(),
                  held_out: Callable[[CTRefine], float] | None = None) -> RefinerFit:
    """A CTRefine trained on sequences of predictions against their ground truth. With ``held_out`` (a score
    of a refiner on other sequences, lower is better: the validation split's MPJPE), the weights kept are
    those of the best-scoring check, every ``train.check_every`` steps from step 0 (the identity): a refiner
    that only learned the training sequences' quirks is not kept over one that helps."""
    if train.threads:
        torch.set_num_threads(train.threads)
    kp, ct, gt, vis = training_windows(preds, contacts, truths, visible, config.window)
    torch.manual_seed(train.seed)
    rng = np.random.default_rng(train.seed)
    model = CTRefine(kp.shape[2], config)
    optimizer = torch.optim.AdamW(model.parameters(), lr=train.lr, weight_decay=0.0)
    tensors = [torch.from_numpy(a.astype(np.float32)) for a in (kp, ct, gt)] + [torch.from_numpy(vis.astype(bool))]
    losses: list[float] = []
    best: tuple[float, int, dict[str, Tensor]] | None = None

    def check(step: int) -> None:
        nonlocal best
        model.eval()
        score = float(held_out(model))
        model.train()
        if best is None or score < best[0]:
            best = (score, step, {k: v.detach().clone() for k, v in model.state_dict().items()})

    model.train()
    for step in range(train.steps):
        if held_out is not None and train.check_every and step % train.check_every == 0:
            check(step)
        for group in optimizer.param_groups:  # cosine to zero
            group["lr"] = train.lr * 0.5 * (1 + np.cos(np.pi * step / train.steps))
        idx = torch.from_numpy(rng.integers(0, len(kp), min(train.batch_size, len(kp))))
        k, c, g, v = (t[idx] for t in tensors)
        err = (model(k, c) - g).abs().sum(-1)
        loss = err[v].mean() if bool(v.any()) else err.sum() * 0.0
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    if held_out is None:
        return RefinerFit(model.eval(), losses, train.steps, None)
    check(train.steps)
    score, step, weights = best
    model.load_state_dict(weights)
    return RefinerFit(model.eval(), losses, step, score)
