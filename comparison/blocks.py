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

from dataclasses import dataclass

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


# --- Flyvbjerg-Petersen blocking: the block length found from the data -----------------------------------------
#
# The fixed ten blocks above are a rule of thumb. Flyvbjerg & Petersen (1989) instead double the block length level
# by level (1, 2, 4, ... samples): the standard error grows with the block length until blocks outlast the
# correlation time, then stays on a plateau. Which level is "on the plateau" is decided with the criterion of Lee,
# Needs & Towler (2011): the smallest block length b (in samples) with
#     b^3 > 2 N (SE_b / SE_1)^4,
# N the number of samples and SE_1 the naive (block length 1) error; (SE_b / SE_1)^2 estimates the statistical
# inefficiency, so the criterion asks for blocks much longer than the correlation time while keeping many of them.
# Levels with fewer than MIN_BLOCKS blocks are not used (their SE is itself too uncertain); when no usable level
# meets the criterion, the largest SE among the usable levels is taken and the result is flagged `plateau=False`.

MIN_BLOCKS = 4


@dataclass(frozen=True)
class Blocking:
    """A time-averaged statistic with its Flyvbjerg-Petersen error (arrays over the statistic's elements, e.g. bins).

    value         the statistic over the whole window
    se            its standard error at the chosen block length
    dof           degrees of freedom of that error: (blocks with a value) - 1
    block_length  samples per block at the chosen level
    n_eff         effective number of independent samples: N (SE_1 / SE)^2
    plateau       whether the chosen level met the Lee et al. criterion (False: the error is a lower bound of sorts
                  and the dof are few; the verdicts built on it say so)
    """
    value: np.ndarray
    se: np.ndarray
    dof: np.ndarray
    block_length: np.ndarray
    n_eff: np.ndarray
    plateau: np.ndarray


def blocking(sums: dict, statistic, min_blocks: int = MIN_BLOCKS) -> Blocking:
    """Flyvbjerg-Petersen analysis of `statistic` over samples given as additive per-sample sums.

    sums: name -> array (N, ...) of per-sample additive quantities (counts, sums of values, sums of squares ...),
    statistic: function of a dict of such sums aggregated over a block (arrays (B, ...)) returning the statistic
    (B, ...), NaN where a block has no value. A ratio statistic (a mean over particles that pass through a bin, a
    standard deviation, a rate = mass / time) is thus evaluated per block from the block's own sums.
    """
    first = next(iter(sums.values()))
    n = len(first)
    if n < 2:
        raise ValueError(f"{n} time sample(s) are too few for block averaging (at least 2)")
    # a series shorter than 2 * min_blocks keeps its single samples as blocks (and can meet no plateau)
    min_blocks = min(min_blocks, n)
    total = statistic({k: np.asarray(v, float).sum(axis=0, keepdims=True) for k, v in sums.items()})[0]
    levels = []     # (block length, SE, valid blocks)
    length = 1
    while n // length >= min_blocks:
        blocks = n // length
        aggregated = {k: np.asarray(v, float)[: blocks * length].reshape(blocks, length, *np.shape(v)[1:]).sum(axis=1)
                      for k, v in sums.items()}
        values = statistic(aggregated)
        valid = np.sum(np.isfinite(values), axis=0)
        levels.append((length, standard_error_of_blocks(values), valid))
        length *= 2
    shape = np.shape(total)
    se = np.full(shape, np.nan)
    dof = np.zeros(shape, np.int64)
    chosen_length = np.zeros(shape, np.int64)
    n_eff = np.full(shape, np.nan)
    plateau = np.zeros(shape, bool)
    for index in np.ndindex(*shape) if shape else [()]:
        usable = [(b, float(s[index]), int(v[index])) for b, s, v in levels
                  if v[index] >= min_blocks and np.isfinite(s[index])]
        if not usable:
            continue
        b1, se1, _ = usable[0]   # the shortest usable blocks stand in for single samples (sparse bins)
        pick = next(((b, s, v) for b, s, v in usable if se1 > 0 and (b / b1) ** 3 > 2 * (n / b1) * (s / se1) ** 4),
                    None)
        plateau[index] = pick is not None
        if pick is None:
            pick = max(usable, key=lambda level: level[1])
        se[index], dof[index], chosen_length[index] = pick[1], pick[2] - 1, pick[0]
        n_eff[index] = n * (se1 / pick[1]) ** 2 if pick[1] > 0 else n
    return Blocking(value=np.asarray(total, float), se=se, dof=dof, block_length=chosen_length, n_eff=n_eff,
                    plateau=plateau)
