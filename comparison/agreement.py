"""Agreement between two cases of the Appendix A matrix, each run as independent replicas (Figs. 12-14).

A case is one scene, engine and model; its replicas start from beds settled from different sample seeds, so their
noise is independent (two runs from one bed share their start and are correlated: their difference looks smaller
than it is). Per run, `noise.channel_estimates` gives each quantity with its Flyvbjerg-Petersen error; here the
replicas of a case are pooled (`equivalence.pooled`) and two cases judged quantity by quantity
(`equivalence.judge`): a difference, the interval that decided, the margin (comparison/margins.py) and a verdict.
Two replicas of one case (`compare_replicas`) are judged with the noise the pooled estimator gives one replica.
"""
from __future__ import annotations

import numpy as np

from granval.comparison.equivalence import Estimate, Judgement, judge, pooled, replica_estimate
from granval.comparison.noise import QUANTITIES


def _arrays(runs: list[dict], quantity: str):
    found = [r["estimates"][quantity] for r in runs if quantity in r.get("estimates", {})]
    if not found:
        return None
    return [[np.asarray(f[key], float) for f in found] for key in ("value", "se", "dof")]


def case_estimate(runs: list[dict], quantity: str, bins=None, replica: int | None = None) -> Estimate | None:
    """The pooled estimate of `quantity` over the replica runs (their statistics dicts); None if they lack it.
    `bins`: a mask of the profile's bins to keep; `replica`: that replica alone, with the noise the pooled
    estimator gives one replica (`equivalence.replica_estimate`)."""
    arrays = _arrays(runs, quantity)
    if arrays is None or (replica is not None and len(arrays[0]) < len(runs)):
        return None
    if bins is not None:
        arrays = [[a[bins] for a in group] for group in arrays]
    return pooled(*arrays) if replica is None else replica_estimate(*arrays, replica)


def bins_of(runs: list[dict]) -> np.ndarray:
    """x/W of the bins every replica shares: the same geometry gives the same bins, up to the 1.5 D width whose D
    is each packing's own mean diameter (replicas differ in it by a fraction of a percent)."""
    bins = [np.asarray(r["estimates"]["x_over_W"], float) for r in runs]
    for other in bins[1:]:
        if other.shape != bins[0].shape or not np.allclose(other, bins[0], atol=0.02):
            raise ValueError("the runs use different bins across x: bin them alike to compare")
    return bins[0]


def compare_cases(a: list[dict], b: list[dict], quantities=QUANTITIES, margins=None, where=None,
                  replicas: tuple[int, int] | None = None) -> list[Judgement]:
    """One Judgement per quantity between case a (its replicas' statistics) and the reference case b, against
    `margins` (quantity -> Margin; the fallback equivalence.MARGINS by default). `where(x_over_W)`: a mask of the
    profile bins to judge (e.g. the walls); `replicas` (i, k): replica i of a against replica k of b, a and b then
    being one case's replicas (the calibration's replica pairs)."""
    x = bins_of(a + b)
    mask = None if where is None else np.asarray(where(x), bool)
    ia, ib = (None, None) if replicas is None else replicas
    plug = case_estimate(b, "v_mean", replica=ib)  # the reference's <v>: its plug speed scales the <u> margin too
    out = []
    for quantity in quantities:
        profile = quantity != "mass_flow_rate"
        if mask is not None and not profile:
            continue
        ea = case_estimate(a, quantity, mask if profile else None, ia)
        eb = case_estimate(b, quantity, mask if profile else None, ib)
        if ea is None or eb is None:
            continue
        out.append(judge(quantity, ea, eb, (x if mask is None else x[mask]) if profile else None, v_mean=plug,
                         margins=margins))
    return out


def compare_replicas(runs: list[dict], i: int, k: int, margins=None) -> list[Judgement]:
    """Replica i against replica k (0-based) of one case: no real difference, the calibration of the verdicts."""
    return compare_cases(runs, runs, margins=margins, replicas=(i, k))


def wall_bins(x_over_w, populated=None) -> np.ndarray:
    """The outermost bin on each side (among the `populated` ones, a mask, where given): the profile 'at the
    walls'."""
    x = np.asarray(x_over_w, float)
    keep = np.ones(x.shape, bool) if populated is None else np.asarray(populated, bool)
    if not keep.any():
        return np.zeros(x.shape, bool)
    return keep & ((x == np.nanmin(x[keep])) | (x == np.nanmax(x[keep])))


def populated_bins(runs: list[dict], quantity: str) -> np.ndarray:
    """The bins where every run has a finite value of `quantity`."""
    return np.all([np.isfinite(np.asarray(r["estimates"][quantity]["value"], float)) for r in runs], axis=0)


def plateau_fraction(runs: list[dict], quantity: str) -> float:
    """Share of the (run, bin) errors whose blocking reached the Flyvbjerg-Petersen plateau."""
    flags = [np.asarray(r["estimates"][quantity]["plateau"], bool) for r in runs if quantity in r.get("estimates", {})]
    flags = np.concatenate(flags) if flags else np.zeros(0, bool)
    return float(flags.mean()) if flags.size else float("nan")


PROFILE_COLUMNS = {"u_mean": "u_mean", "v_mean": "v_mean", "u_fluct": "u_std", "v_fluct": "v_std", "beta": "beta"}


def pooled_profile(runs: list[dict]):
    """A profile table (the columns profile figures read: x_over_W, u_mean, u_mean_err, ...) of the replica means,
    each error the pooled standard error of `case_estimate`."""
    import pandas as pd
    table = pd.DataFrame({"x_over_W": bins_of(runs)})
    for quantity, column in PROFILE_COLUMNS.items():
        e = case_estimate(runs, quantity)
        table[column] = np.asarray(e.value, float)
        table[f"{column}_err"] = np.asarray(e.se, float)
    table.attrs["replicas"] = len(runs)
    return table
