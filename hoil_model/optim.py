"""The recipe's ``[train]`` section, the AdamW optimiser and the learning-rate schedule.

The schedule is a pure function of the step (``lr_at``), so a resumed run needs only the step to
continue on the same curve; no scheduler object has state of its own.

- ``cosine`` (the paper, Sec. 4): linear warm-up from 0 to ``lr`` over ``warmup`` steps, then
  cosine annealing to ``final_lr`` at the last step.
- ``onecycle`` (DAPT's one-cycle cosine): a cosine ramp from ``lr / 10`` to ``lr`` over ``warmup``
  steps (5 % of the run when ``warmup`` is 0), then cosine annealing to ``final_lr``.
- ``constant``: ``lr`` throughout (after the linear warm-up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn

from hoilgen.errors import UserError

ONECYCLE_DIV = 10.0  # onecycle starts at lr / 10 (DAPT's div_factor)
ONECYCLE_DEFAULT_WARMUP = 0.05  # share of the run onecycle ramps over when warmup is 0


@dataclass(frozen=True)
class TrainConfig:
    """How long and how to optimise: the recipe's ``[train]`` section.

    Exactly one of ``steps`` / ``epochs`` (a mixture epoch: see :mod:`hoil_model.sampling`) sets
    the length. ``checkpoint_every`` / ``eval_every`` / ``log_every`` are in steps; 0 means only at
    the end (checkpoints, evaluation) or never (logging). ``grad_clip`` 0 is off; ``threads`` 0 keeps
    torch's default; ``amp`` applies on CUDA only (fp16 with a gradient scaler).
    """

    steps: int = 0
    epochs: int = 0
    lr: float = 3e-4
    final_lr: float = 0.0
    weight_decay: float = 0.005
    betas: tuple[float, float] = (0.9, 0.999)
    warmup: int = 0
    schedule: Literal["cosine", "onecycle", "constant"] = "cosine"
    grad_clip: float = 0.0
    amp: Literal["off", "bf16", "fp16"] = "off"
    threads: int = 0
    checkpoint_every: int = 0
    eval_every: int = 0
    log_every: int = 10
    seed: int = 0
    device: Literal["auto", "cpu", "cuda"] = "auto"

    def __post_init__(self) -> None:
        if self.steps < 0 or self.epochs < 0:
            raise UserError("train.steps and train.epochs must be ≥ 0")
        if self.steps and self.epochs:
            raise UserError("train.steps and train.epochs are both set: give one of them")
        if not self.lr > 0 or not math.isfinite(self.lr):
            raise UserError(f"train.lr must be > 0, got {self.lr}")
        if not 0 <= self.final_lr <= self.lr:
            raise UserError(f"train.final_lr must be in [0, train.lr], got {self.final_lr}")
        if self.weight_decay < 0 or self.grad_clip < 0:
            raise UserError("train.weight_decay and train.grad_clip must be ≥ 0")
        if not all(0 <= b < 1 for b in self.betas):
            raise UserError(f"train.betas must be in [0, 1), got {list(self.betas)}")
        for name in ("warmup", "threads", "checkpoint_every", "eval_every", "log_every"):
            if getattr(self, name) < 0:
                raise UserError(f"train.{name} must be ≥ 0, got {getattr(self, name)}")


def make_optimizer(model: nn.Module, config: TrainConfig) -> torch.optim.AdamW:
    """AdamW over the trainable parameters; biases, norms and the keypoint queries get no weight decay."""
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        (no_decay if p.ndim <= 1 or "queries" in name else decay).append(p)
    groups = [{"params": decay, "weight_decay": config.weight_decay}, {"params": no_decay, "weight_decay": 0.0}]
    return torch.optim.AdamW(groups, lr=config.lr, betas=config.betas)


def lr_at(step: int, total: int, config: TrainConfig) -> float:
    """Learning rate of step ``step`` (0-based) of a ``total``-step run."""
    lr, final = config.lr, config.final_lr
    if config.schedule == "onecycle":
        warm = config.warmup or max(1, round(ONECYCLE_DEFAULT_WARMUP * total))
        if step < warm:
            start = lr / ONECYCLE_DIV
            return start + (lr - start) * 0.5 * (1.0 - math.cos(math.pi * step / warm))
    else:
        warm = config.warmup
        if step < warm:
            return lr * (step + 1) / warm
        if config.schedule == "constant":
            return lr
    span = max(total - 1 - warm, 1)
    t = min(max(step - warm, 0) / span, 1.0)
    return final + (lr - final) * 0.5 * (1.0 + math.cos(math.pi * t))


def set_lr(optimizer: torch.optim.Optimizer, lr: float) -> None:
    for group in optimizer.param_groups:
        group["lr"] = lr
