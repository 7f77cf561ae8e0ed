"""Across-seed statistics: median, interquartile mean and bootstrap confidence intervals."""

from __future__ import annotations

import numpy as np


def iqm(x, axis=0) -> np.ndarray:
    """Interquartile mean along ``axis``: the mean of the middle 50 % (rliable's IQM)."""
    x = np.sort(np.asarray(x, np.float64), axis=axis)
    n = x.shape[axis]
    lo, hi = int(np.floor(0.25 * n)), int(np.ceil(0.75 * n))
    if hi <= lo:
        return np.mean(x, axis=axis)
    return np.mean(np.take(x, np.arange(lo, hi), axis=axis), axis=axis)


def bootstrap_ci(x, stat=np.mean, n_boot: int = 2000, level: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of ``stat`` over the seeds in ``x`` (1-D)."""
    x = np.asarray(x, np.float64)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(n_boot, len(x)))
    boots = np.array([stat(x[i]) for i in idx])
    a = (1 - level) / 2
    return float(np.quantile(boots, a)), float(np.quantile(boots, 1 - a))


def trials_to_stabilize(stabilized, n_joints: int = 5) -> np.ndarray:
    """First trial (1-based) with all joint motions within ±5°, per seed; NaN if never.

    ``stabilized``: (S, T) counts of joint motions stabilized per seed and trial.
    """
    s = np.asarray(stabilized) >= n_joints
    first = np.argmax(s, axis=1).astype(np.float64) + 1
    first[~s.any(axis=1)] = np.nan
    return first
