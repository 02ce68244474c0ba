"""Appendix A of Goetsch & Regele (2015): what is compared with what, and by which thresholds.

Runs are files `<case>.<tag>.h5` under runs/<preset>/: the case is a scene, with `-a<alpha>` where the hopper angle
was changed (own settled bed); the tag is `<engine>-<tangential>[-mu<MU>|-e<E>]`. The Makefile lists the runs; this
module gives the tags their meaning, the pairs that are compared, and the thresholds they are judged by.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from granval.comparison.agreement import Thresholds

LABELS = {
    "numba-static": "Numba, static (Eq. 16)",
    "numba-history": "Numba, history (Eqs. 12-15)",
    "liggghts-history": "LIGGGHTS, tangential history",
    "liggghts-static": "LIGGGHTS, no_history as static",
}

CASES = {
    "channel_smooth": "smooth-walled channel (Fig. 13)",
    "channel_rough": "rough-walled channel (Fig. 14)",
    "channel_rough-a49.4": "rough-walled channel at the smooth-wall alpha = 49.4 deg (Fig. 12)",
}


@dataclass(frozen=True)
class Pair:
    a: str
    b: str
    question: str
    thresholds: Thresholds


# Thresholds for the ci preset, calibrated on measured runs. A ci run averages only 0.45 s of flow (13 pairs of
# 30 fps frames in 4 blocks), so the block errors are themselves uncertain by about 40 % and the RMS z of two
# statistically equal runs scatters well above 1. Measured (solver of this commit, both channels): over the
# same-model pairs, the near-equal pairs of the e sweep and the cross-model pairs of the two engines (about 15
# pairs that should agree within noise), RMS z reached 1.4 for the means, 2.9 for the fluctuations (u', rough
# channel, Numba static vs LIGGGHTS no_history), 1.7 for beta; the flow-rate z reached 3.3 for a same-model pair
# (smooth, history, Numba vs LIGGGHTS: ratio 1.066 +- 0.020) and 3.7 across models. The limits sit above those with
# margin, and below what a real change gives: mu = 0 against mu = 0.092 gives RMS z 7.1 (v'), 4.3 (u'), 3.9 (beta)
# and flow z 7.5.
# - solver vs reference: the same contact law in two codes; they must agree within the ci preset's noise.
# - static vs history: the paper finds the two friction models "roughly equivalent"; the profiles agree within
#   noise (RMS z <= 1.6 measured), but the smooth channel drains 6 % faster with the static model (ratio
#   0.940 +- 0.013, z 4.6), a real difference, so that pair's flow limit is wider.
CI_SAME_MODEL = Thresholds(mean_z_rms=4.0, fluctuation_z_rms=4.5, beta_z_rms=4.0, flow_ratio_z=5.0)
CI_FRICTION_MODEL = Thresholds(mean_z_rms=4.0, fluctuation_z_rms=4.5, beta_z_rms=4.0, flow_ratio_z=6.5)

PAIRS = (
    Pair("numba-static", "numba-history", "friction model: static (Eq. 16) vs history (Eqs. 12-15)",
         CI_FRICTION_MODEL),
    Pair("numba-history", "liggghts-history", "solver vs reference: history model", CI_SAME_MODEL),
    Pair("numba-static", "liggghts-static", "solver vs reference: static vs no_history", CI_SAME_MODEL),
)

# What the paper reports (Section 3.3 and Appendix A), quoted where the report compares.
PAPER_FINDINGS = (
    "Mean velocity profiles are roughly equivalent with the simplified (Eq. 16) and the full linear (Eq. 12) "
    "friction models; the full model costs additional computation and memory.",
    "Smooth-walled channel (Fig. 13): v' is closer to the experiment with the full linear model, though "
    "under-predicted by both.",
    "Rough-walled channel (Fig. 14): <v> at the wall agrees slightly better with the full linear model.",
    "Friction sweep (Fig. 12, mu 0-0.15, rough channel at alpha = 49.4 deg): decreasing mu increases <v> and u' at "
    "the walls; no mu gives better overall agreement with the experiment.",
    "Restitution sweep (e 0.9-1.0): a negligible effect on the velocity profiles.",
)


def parse_name(path: str | Path) -> tuple[str, str]:
    """(case, tag) of runs/<preset>/<case>.<tag>[.stats.json|.h5]."""
    name = Path(path).name
    for suffix in (".stats.json", ".h5"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    match = re.match(r"^(.*?)\.((?:numba|liggghts)-.*)$", name)   # the case may hold a dot (alpha = 49.4)
    return (match.group(1), match.group(2)) if match else (name, "")


def sweep_label(tag: str, info: dict) -> str:
    """Legend label of a sweep run: the parameter it varies, with the base run's value where it varies none."""
    last = tag.split("-")[-1]
    if last.startswith("mu"):
        return f"mu = {float(last[2:]):g}"
    if last.startswith("e"):
        return f"e = {float(last[1:]):g}"
    return f"mu = {info['friction']:g}, e = {info['restitution']:g} (base)"
