"""Agreement between two runs' profiles (e.g. our engine and LIGGGHTS, Appendix A, Figs. 13-14).

Per bin, each statistic's difference is measured in units of the combined standard error,
    z = (a - b) / sqrt(ea^2 + eb^2),
so |z| of order 1 is agreement within the statistical noise of the two runs. Per quantity the verdict uses the RMS of
z over the bins both runs populated; the mass flow rates are compared as a ratio with its propagated error.
Every pass/fail threshold lives in `Thresholds`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from granval.comparison.flow import FlowRate

MEANS = ("u_mean", "v_mean")
FLUCTUATIONS = ("u_std", "v_std")
VOLUME_FRACTION = ("beta",)
BIN_KEYS = ["ix", "iy"]


@dataclass(frozen=True)
class Thresholds:
    """The one place pass/fail thresholds are kept.

    mean_z_rms         RMS z of <u>, <v> over the common bins. 3: with independent Gaussian errors the RMS of
                       z is about 1, so 3 flags a systematic difference, not noise.
    fluctuation_z_rms  the same for u', v'.
    beta_z_rms         the same for the volume fraction.
    flow_ratio_z       |ratio - 1| / err of the mass flow rates.
    min_common_bins    fewer bins with data in both runs than this: no verdict on that quantity (fails).
    """
    mean_z_rms: float = 3.0
    fluctuation_z_rms: float = 3.0
    beta_z_rms: float = 3.0
    flow_ratio_z: float = 3.0
    min_common_bins: int = 3

    def limit(self, quantity: str) -> float:
        if quantity in MEANS:
            return self.mean_z_rms
        if quantity in FLUCTUATIONS:
            return self.fluctuation_z_rms
        return self.beta_z_rms


@dataclass
class Agreement:
    """Per-bin z scores, per-quantity RMS z and verdicts, and the flow-rate ratio when both rates were given."""
    z: pd.DataFrame
    z_rms: dict
    passed: dict
    flow_ratio: tuple[float, float] | None = None
    thresholds: Thresholds = field(default_factory=Thresholds)

    @property
    def all_passed(self) -> bool:
        return all(self.passed.values())

    def summary(self) -> list[str]:
        lines = [f"{q}: RMS z = {self.z_rms[q]:.2f} (limit {self.thresholds.limit(q):g}) "
                 f"{'pass' if self.passed[q] else 'FAIL'}" for q in self.z_rms]
        if self.flow_ratio is not None:
            ratio, err = self.flow_ratio
            lines.append(f"mass flow rate ratio = {ratio:.4f} +- {err:.4f} "
                         f"{'pass' if self.passed['mass_flow_rate'] else 'FAIL'}")
        return lines


def z_scores(a: pd.DataFrame, b: pd.DataFrame, quantities=MEANS + FLUCTUATIONS + VOLUME_FRACTION) -> pd.DataFrame:
    """Per bin z = (a - b)/sqrt(ea^2 + eb^2) for each quantity; bins matched on (ix, iy), which must agree in x, y."""
    both = a.merge(b, on=BIN_KEYS, suffixes=("_a", "_b"), how="inner")
    for axis in ("x", "y"):
        if not np.allclose(both[f"{axis}_a"], both[f"{axis}_b"], rtol=1e-9, atol=1e-12):
            raise ValueError(f"the two profiles use different bins along {axis}: bin them alike to compare")
    out = both[BIN_KEYS + ["x_a", "y_a"]].rename(columns={"x_a": "x", "y_a": "y"})
    if "x_over_W_a" in both:
        out["x_over_W"] = both["x_over_W_a"]
    with np.errstate(invalid="ignore", divide="ignore"):
        for q in quantities:
            diff = both[f"{q}_a"] - both[f"{q}_b"]
            err = np.hypot(both[f"{q}_err_a"], both[f"{q}_err_b"])
            # Equal values with zero error (e.g. two empty bins, beta = 0) agree exactly: z = 0, not 0/0.
            out[f"z_{q}"] = np.where((diff == 0) & (err == 0), 0.0, diff / err)
    return out


def flow_rate_ratio(a: FlowRate, b: FlowRate) -> tuple[float, float]:
    """a/b with its first-order propagated standard error."""
    ratio = a.rate / b.rate
    return ratio, abs(ratio) * float(np.hypot(a.err / a.rate, b.err / b.rate))


def compare_profiles(a: pd.DataFrame, b: pd.DataFrame, *, flow_a: FlowRate | None = None,
                     flow_b: FlowRate | None = None, thresholds: Thresholds = Thresholds()) -> Agreement:
    """z scores per bin, RMS z per quantity against `thresholds`, and the flow-rate ratio if both rates are given."""
    quantities = MEANS + FLUCTUATIONS + VOLUME_FRACTION
    z = z_scores(a, b, quantities)
    z_rms, passed = {}, {}
    for q in quantities:
        values = z[f"z_{q}"].to_numpy(float)
        values = values[np.isfinite(values)]
        z_rms[q] = float(np.sqrt(np.mean(values ** 2))) if len(values) else np.nan
        passed[q] = bool(len(values) >= thresholds.min_common_bins and z_rms[q] < thresholds.limit(q))
    ratio = None
    if flow_a is not None and flow_b is not None:
        ratio = flow_rate_ratio(flow_a, flow_b)
        if ratio[1] > 0:
            deviation = abs(ratio[0] - 1.0) / ratio[1]
        else:   # two exact rates (no scatter at all): they agree only if equal
            deviation = 0.0 if ratio[0] == 1.0 else np.inf
        passed["mass_flow_rate"] = bool(deviation < thresholds.flow_ratio_z)
    return Agreement(z=z, z_rms=z_rms, passed=passed, flow_ratio=ratio, thresholds=thresholds)
