"""Temporal smoothing baselines of CTRefine (paper Supp. Table S1): Gaussian, Savitzky–Golay, One-Euro.

Each filters one sequence's keypoints (T, K, 3) along time. Parameters are chosen on a validation split
(:func:`tune`: the lowest MPJPE over a grid) and reported with the table.

- Gaussian: ``scipy.ndimage.gaussian_filter1d`` along time, σ in frames, mode ``reflect``.
- Savitzky–Golay: ``scipy.signal.savgol_filter`` (window, polynomial order, mode ``interp``); a sequence
  shorter than the window uses the largest odd window it holds (above the order), else stays as it is.
- One-Euro (Casiez et al., CHI 2012): ``α(f) = 1 / (1 + τ/T_e)``, ``τ = 1/(2π f)``, ``T_e = 1/rate``;
  ``f = min_cutoff + β |dx̂|`` with the derivative low-passed at ``d_cutoff``. Recursive in time, vectorised
  over keypoints and axes.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import savgol_filter

Filter = Callable[[np.ndarray], np.ndarray]


def gaussian(x: np.ndarray, sigma: float) -> np.ndarray:
    return gaussian_filter1d(np.asarray(x, np.float64), sigma, axis=0, mode="reflect")


def savitzky_golay(x: np.ndarray, window: int, order: int) -> np.ndarray:
    x = np.asarray(x, np.float64)
    w = min(window, len(x) if len(x) % 2 else len(x) - 1)
    if w <= order:
        return x.copy()
    return savgol_filter(x, w, order, axis=0, mode="interp")


def _alpha(cutoff: np.ndarray | float, rate: float) -> np.ndarray:
    tau = 1.0 / (2.0 * np.pi * np.asarray(cutoff, np.float64))
    return 1.0 / (1.0 + tau * rate)


def one_euro(x: np.ndarray, rate: float, min_cutoff: float, beta: float, d_cutoff: float = 1.0) -> np.ndarray:
    x = np.asarray(x, np.float64)
    out = np.empty_like(x)
    if len(x) == 0:
        return out
    out[0], dx_hat = x[0], np.zeros_like(x[0])
    a_d = _alpha(d_cutoff, rate)
    for t in range(1, len(x)):  # recursive over frames; every keypoint and axis at once
        dx = (x[t] - out[t - 1]) * rate
        dx_hat = a_d * dx + (1.0 - a_d) * dx_hat
        a = _alpha(min_cutoff + beta * np.abs(dx_hat), rate)
        out[t] = a * x[t] + (1.0 - a) * out[t - 1]
    return out


GRIDS: dict[str, dict[str, Sequence[float]]] = {
    "gaussian": {"sigma": (0.5, 1.0, 1.5, 2.0, 3.0, 4.0)},
    "savitzky-golay": {"window": (5, 7, 9, 11, 15), "order": (1, 2, 3)},
    # up to cutoffs above the Nyquist rate of 10-30 fps data: the causal filter lags, and on fast motion the
    # best setting can be close to no filtering at all
    "one-euro": {"min_cutoff": (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0), "beta": (0.0, 0.01, 0.1, 1.0), "d_cutoff": (1.0,)},
}


def make_filter(method: str, params: dict[str, Any], rate: float) -> Filter:
    """The filter ``method`` with ``params`` (one point of :data:`GRIDS`)."""
    if method == "gaussian":
        return lambda x: gaussian(x, params["sigma"])
    if method == "savitzky-golay":
        return lambda x: savitzky_golay(x, int(params["window"]), int(params["order"]))
    if method == "one-euro":
        return lambda x: one_euro(x, rate, params["min_cutoff"], params["beta"], params["d_cutoff"])
    raise ValueError(f"unknown smoothing method {method!r}")


def grid_points(method: str) -> Iterable[dict[str, Any]]:
    names = list(GRIDS[method])
    for values in itertools.product(*(GRIDS[method][n] for n in names)):
        yield dict(zip(names, values))


def tune(method: str, sequences: Sequence[np.ndarray], score: Callable[[list[np.ndarray]], float],
         rate: float) -> dict[str, Any]:
    """The grid point of ``method`` whose filtered ``sequences`` get the lowest ``score`` (MPJPE on validation)."""
    best, best_score = None, np.inf
    for params in grid_points(method):
        f = make_filter(method, params, rate)
        value = score([f(s) for s in sequences])
        if value < best_score:
            best, best_score = params, value
    return best
