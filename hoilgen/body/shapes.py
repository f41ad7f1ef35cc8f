"""Realistic adult shapes for the open default body: sampled betas and body heights.

The open body (``data/open_body.npz``) stores, besides its SMPL-format arrays, the mean and
covariance of the betas of the adult anny bodies it was built from, one pair per sex. Sampling
draws from that Gaussian and keeps bodies whose standing height (the T-pose extent along y,
exact: the rest mesh is linear in the betas) lies in ``HEIGHT_RANGE_M``. Pure numpy; anny is
not needed.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from hoilgen.errors import UserError

SEXES = ("male", "female")
HEIGHT_RANGE_M = (1.50, 1.95)  # adult standing heights the sampler keeps
UP_AXIS = 1  # SMPL's rest frame is y up


def open_body_path() -> Path:
    """The open body file shipped with hoilgen."""
    return Path(__file__).resolve().parent / "data" / "open_body.npz"


@dataclasses.dataclass(frozen=True)
class ShapeStatistics:
    """Per-sex beta Gaussians and what the T-pose height of a beta vector needs."""

    mean: np.ndarray  # (2, K) per sex, in SEXES order
    chol: np.ndarray  # (2, K, K) lower Cholesky factors of the covariances
    rest_up: np.ndarray  # (V,) the template's up coordinate
    shape_up: np.ndarray  # (V, K) the shape directions' up coordinate

    @property
    def num_betas(self) -> int:
        return self.mean.shape[1]


def load_shape_statistics(path: Path | str | None = None) -> ShapeStatistics:
    """Read the beta statistics of an open body file (default: the shipped one)."""
    path = Path(path) if path is not None else open_body_path()
    try:
        with np.load(path, allow_pickle=False) as data:
            names = [str(s) for s in data["sex_names"]]
            mean, cov = data["beta_mean"].astype(np.float64), data["beta_cov"].astype(np.float64)
            rest_up = data["v_template"][:, UP_AXIS].astype(np.float64)
            shape_up = data["shapedirs"][:, UP_AXIS, :].astype(np.float64)
    except (OSError, KeyError, ValueError) as exc:
        raise UserError(f"cannot read body shape statistics from {path}: {exc}") from None
    if names != list(SEXES) or mean.shape[1] != shape_up.shape[1]:
        raise UserError(f"{path}: unexpected shape statistics (sexes {names}, {mean.shape[1]} betas)")
    return ShapeStatistics(mean=mean, chol=np.linalg.cholesky(cov), rest_up=rest_up, shape_up=shape_up)


def body_height(vertices: np.ndarray, up_axis: int = UP_AXIS) -> np.ndarray:
    """Extent of bodies (..., V, 3) along ``up_axis``: the standing height of T-posed bodies."""
    vertices = np.asarray(vertices)
    up = vertices[..., up_axis]
    return up.max(-1) - up.min(-1)


def rest_heights(betas: np.ndarray, stats: ShapeStatistics | None = None) -> np.ndarray:
    """Standing heights (n,) of the open body in its T-pose for betas (n, K)."""
    stats = stats or load_shape_statistics()
    betas = np.atleast_2d(np.asarray(betas, dtype=np.float64))
    up = stats.rest_up + betas @ stats.shape_up.T
    return up.max(-1) - up.min(-1)


def _sex_index(sex: str) -> int:
    if sex not in SEXES:
        raise UserError(f"unknown sex {sex!r}; choose one of {', '.join(SEXES)} (or none for both)")
    return SEXES.index(sex)


def _sample_one_sex(rng: np.random.Generator, n: int, sex: int, stats: ShapeStatistics) -> np.ndarray:
    low, high = HEIGHT_RANGE_M
    kept: list[np.ndarray] = []
    count = 0
    for _ in range(1000):  # a few percent are rejected; this bound only stops a broken file
        if count >= n:
            break
        draw = stats.mean[sex] + rng.standard_normal((n - count + 16, stats.num_betas)) @ stats.chol[sex].T
        heights = rest_heights(draw, stats)
        draw = draw[(heights >= low) & (heights <= high)][: n - count]
        kept.append(draw)
        count += len(draw)
    if count < n:
        raise RuntimeError(f"{SEXES[sex]} beta statistics give no bodies between {low} and {high} m")
    return np.concatenate(kept) if kept else np.zeros((0, stats.num_betas))


def sample_shapes(rng: np.random.Generator, n: int, sex: str | None = None,
                  stats: ShapeStatistics | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Betas (n, K) of realistic adults and their sexes (n,) as indices into ``SEXES``.

    ``sex`` None draws each body's sex with probability 1/2. Same generator state, same result.
    """
    if n < 0:
        raise UserError(f"cannot sample {n} bodies")
    stats = stats or load_shape_statistics()
    if sex is None:
        sexes = (rng.random(n) < 0.5).astype(np.int64)
    else:
        sexes = np.full(n, _sex_index(sex), dtype=np.int64)
    betas = np.zeros((n, stats.num_betas))
    for index in range(len(SEXES)):
        chosen = sexes == index
        if chosen.any():
            betas[chosen] = _sample_one_sex(rng, int(chosen.sum()), index, stats)
    return betas, sexes


def sample_betas(rng: np.random.Generator, n: int, sex: str | None = None,
                 stats: ShapeStatistics | None = None) -> np.ndarray:
    """Betas (n, K) of realistic adults of one sex (``"male"``, ``"female"``) or both (None)."""
    return sample_shapes(rng, n, sex, stats)[0]
