"""The verdicts' calibration on pairs with no real difference: two independent replicas of one case, judged with
the pooled estimator the verdicts use (agreement.compare_replicas).

Per case: the false-alarm rate, the share of replica rows `different` (beyond the margin), with its Clopper-Pearson
90 % interval against its nominal bound (the familywise FAMILY_ALPHA), and the coverage of zero, the share of the
replica rows' bins whose 90 % interval covers 0, against its nominal 90 %. A case fails when its false-alarm rate
exceeds the bound or its coverage's Clopper-Pearson interval lies wholly below 90 %: its verdicts are then
provisional wherever they appear.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from granval.comparison.equivalence import FAMILY_ALPHA, LEVEL

CALIBRATION_LEVEL = 0.90     # the Clopper-Pearson intervals' confidence


def clopper_pearson(k: int, n: int, level: float = CALIBRATION_LEVEL) -> tuple[float, float]:
    """The exact binomial interval of a rate k / n (Clopper & Pearson 1934)."""
    if n == 0:
        return float("nan"), float("nan")
    a = 1 - level
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


COLUMNS = ["case", "rows", "different", "rate", "rate_low", "rate_high", "bound", "nonzero", "bins", "covered",
           "coverage", "coverage_low", "coverage_high", "met"]


def calibration(table: pd.DataFrame) -> pd.DataFrame:
    """One row per case with replica pairs in agreement.csv (kind `replica`), the columns of COLUMNS."""
    rows = []
    replica = table[table["kind"] == "replica"]
    for case, group in replica.groupby("case", sort=False):
        n, k = len(group), int((group["verdict"] == "different").sum())
        lo, hi = clopper_pearson(k, n)
        bins = group["bins"].astype(float) if "bins" in group else pd.Series(1.0, group.index)
        share = group["zero_coverage"].astype(float) if "zero_coverage" in group else pd.Series(np.nan, group.index)
        ok = np.isfinite(share) & (bins > 0)
        total, covered = int(bins[ok].sum()), int(np.round((share[ok] * bins[ok]).sum()))
        c_lo, c_hi = clopper_pearson(covered, total)
        nz = group["nonzero"].astype(str).str.lower().eq("true") if "nonzero" in group else pd.Series(False, group.index)
        rate = k / n
        met = bool(rate <= FAMILY_ALPHA and not (total and c_hi < LEVEL))
        rows.append(dict(case=case, rows=n, different=k, rate=rate, rate_low=lo, rate_high=hi, bound=FAMILY_ALPHA,
                         nonzero=int(nz.sum()), bins=total, covered=covered,
                         coverage=covered / total if total else np.nan, coverage_low=c_lo, coverage_high=c_hi,
                         met=met))
    return pd.DataFrame(rows, columns=COLUMNS)


def failing_cases(table: pd.DataFrame) -> set[str]:
    """The cases whose calibration fails: their verdicts are provisional."""
    cal = calibration(table)
    return set(cal.loc[~cal["met"].astype(bool), "case"])


def overall(table: pd.DataFrame) -> dict:
    """All replica rows together: different count, rows, rate and its Clopper-Pearson interval."""
    rows = table[table["kind"] == "replica"]
    n, k = len(rows), int((rows["verdict"] == "different").sum())
    lo, hi = clopper_pearson(k, n)
    return dict(different=k, rows=n, rate=k / n if n else float("nan"), rate_low=lo, rate_high=hi)
