"""Uncertainty of time averages by block averaging (Flyvbjerg & Petersen 1989).

Successive frames of a granular flow are correlated, so the naive sigma/sqrt(N) underestimates the error of a time
average. The averaging window is cut into B contiguous blocks; when each block is long compared with the correlation
time, the block means are nearly independent and the standard error of the mean is std(block means)/sqrt(B).

Choice: B = 10 blocks by default. That keeps blocks long (a tenth of the window; at 30 frames/s and a few seconds of
steady flow, tens of frames per block against a correlation time of a few frames) while still giving an error
estimate good to about 1/sqrt(2(B-1)) = 24 %. Use fewer blocks for short runs whose blocks would be only a few
correlation times long, more for long runs.
"""
from __future__ import annotations

import numpy as np

DEFAULT_BLOCKS = 10


def blocks_for(pairs: int) -> int:
    """Ten blocks as a rule; short runs (the ci preset) get fewer, so each block spans a few 30 fps frame pairs."""
    return max(2, min(DEFAULT_BLOCKS, pairs // 3))


def block_index(count: int, n_blocks: int = DEFAULT_BLOCKS) -> np.ndarray:
    """Block number 0..n_blocks-1 of each of `count` consecutive samples (contiguous, near-equal blocks)."""
    if n_blocks < 2:
        raise ValueError(f"n_blocks = {n_blocks}: block averaging needs at least 2 blocks")
    if count < n_blocks:
        raise ValueError(f"{count} time samples cannot be cut into {n_blocks} blocks; use fewer blocks")
    return (np.arange(count) * n_blocks) // count


def standard_error_of_blocks(block_values: np.ndarray, axis: int = 0) -> np.ndarray:
    """std(block values)/sqrt(number of blocks), ignoring NaN blocks; NaN where fewer than 2 blocks have a value."""
    values = np.asarray(block_values, float)
    valid = np.sum(np.isfinite(values), axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.nansum(values, axis=axis) / valid
        spread = np.nansum((values - np.expand_dims(mean, axis)) ** 2, axis=axis) / (valid - 1)
        err = np.sqrt(spread / valid)
    return np.where(valid >= 2, err, np.nan)


def block_average(series: np.ndarray, n_blocks: int = DEFAULT_BLOCKS):
    """Time average of a series (samples along axis 0) and its block-averaging standard error (scalars or arrays)."""
    series = np.asarray(series, float)
    blocks = block_index(len(series), n_blocks)
    means = np.array([series[blocks == b].mean(axis=0) for b in range(n_blocks)])
    return series.mean(axis=0), standard_error_of_blocks(means)
