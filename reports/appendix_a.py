"""Appendix A of Goetsch & Regele (2015): what is compared with what, and what kind of question each pair asks.

Runs are files `<case>.r<K>.<tag>.h5` under runs/<preset>/: the case is a scene, with `-a<alpha>` where the hopper
angle was changed; K numbers the independent replica (its own bed, settled from another sample seed); the tag is
`<engine>-<tangential>[-liggghtslaw][-mu<MU>|-e<E>]`. The Makefile lists the runs; this module gives the tags their
meaning and lists the pairs. Every pair is judged by the same margins (comparison/margins.py), fixed
by a rule written before the runs; what differs between pairs is only the kind of question:
  same-law  one contact law in two codes (Numba with LIGGGHTS' laws against LIGGGHTS): no real difference
            (`different` only as a false alarm)
  model     static (Eq. 16) against history (Eqs. 12-15): within one code, and the paper's own pair (Numba static
            against LIGGGHTS history, `PAPER_PAIR`)
  variant   the paper's laws against LIGGGHTS' laws in one code (Numba): what the documented law differences do
  replica   one case, two independent replicas: must not be different (beyond the false-alarm rate)
  sweep     Fig. 12: a friction or restitution value against the base case
"""
from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from pathlib import Path

LABELS = {
    "numba-static": "Numba, static (Eq. 16)",
    "numba-history": "Numba, history (Eqs. 12-15)",
    "numba-static-liggghtslaw": "Numba, LIGGGHTS' no_history law",
    "numba-history-liggghtslaw": "Numba, LIGGGHTS' history law",
    "liggghts-history": "LIGGGHTS, tangential history",
    "liggghts-static": "LIGGGHTS, no_history as static",
}

CASES = {
    "channel_smooth": "smooth-walled channel (Fig. 13)",
    "channel_rough": "rough-walled channel (Fig. 14)",
    "channel_rough-a49.4": "rough-walled channel at the smooth-wall alpha = 49.4 deg (Fig. 12)",
}

KINDS = ("same-law", "model", "variant", "replica", "sweep")
SWEEP_BASE = "numba-static"


@dataclass(frozen=True)
class Pair:
    a: str
    b: str          # the reference: its values scale the margins
    kind: str
    question: str

    @property
    def name(self) -> str:
        return f"{self.a} vs {self.b}"


PAIRS = (
    Pair("numba-static", "liggghts-history", "model", "the paper's own comparison (Appendix A): the paper's code with "
         "the static model (Eq. 16) against LIGGGHTS with the full linear model"),
    Pair("numba-static", "numba-history", "model", "the paper's question: static (Eq. 16) vs history (Eqs. 12-15), "
         "the paper's laws"),
    Pair("liggghts-static", "liggghts-history", "model", "static vs history in LIGGGHTS (no_history vs history)"),
    Pair("numba-history-liggghtslaw", "liggghts-history", "same-law", "one history law, two codes"),
    Pair("numba-static-liggghtslaw", "liggghts-static", "same-law", "one no_history law, two codes"),
    Pair("numba-static", "numba-static-liggghtslaw", "variant", "static: the paper's law vs LIGGGHTS' no_history"),
    Pair("numba-history", "numba-history-liggghtslaw", "variant", "history: the paper's law vs LIGGGHTS' law"),
)

PAPER_PAIR = "numba-static vs liggghts-history"
WITHIN_ENGINE = ("numba-static vs numba-history", "liggghts-static vs liggghts-history")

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


def parse_name(path: str | Path) -> tuple[str, int, str]:
    """(case, replica, tag) of runs/<preset>/<case>.r<K>.<tag>[.stats.json|.h5] (replica 1 where none is named)."""
    name = Path(path).name
    for suffix in (".stats.json", ".h5"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    match = re.match(r"^(.*?)(?:\.r(\d+))?\.((?:numba|liggghts)-.*)$", name)   # the case may hold a dot (49.4)
    if not match:
        return name, 1, ""
    return match.group(1), int(match.group(2) or 1), match.group(3)


def sweep_pairs(tags) -> list[Pair]:
    """Fig. 12's pairs among `tags`: each `numba-static-mu<MU>` / `-e<E>` against the base, named `mu<MU> vs base`."""
    out = []
    for tag in sorted(tags):
        last = tag.split("-")[-1]
        if tag.startswith(SWEEP_BASE + "-") and re.fullmatch(r"(mu|e)[0-9.]+", last):
            out.append(Pair(tag, SWEEP_BASE, "sweep", f"Fig. 12: {sweep_label(tag, {})} against the base"))
    return out


def pair_name(pair: Pair) -> str:
    """The `pair` column of agreement.csv: sweeps as `mu<MU> vs base` / `e<E> vs base`, others `a vs b`."""
    return f"{pair.a.split('-')[-1]} vs base" if pair.kind == "sweep" else pair.name


def replica_pairs(replicas) -> list[tuple[int, int]]:
    """Every pair of distinct replica numbers: independent draws of one case."""
    return list(itertools.combinations(sorted(replicas), 2))


def sweep_label(tag: str, info: dict) -> str:
    """Legend label of a sweep run: the parameter it varies, with the base run's value where it varies none."""
    last = tag.split("-")[-1]
    if last.startswith("mu"):
        return f"mu = {float(last[2:]):g}"
    if last.startswith("e") and re.fullmatch(r"e[0-9.]+", last):
        return f"e = {float(last[1:]):g}"
    return f"mu = {info['friction']:g}, e = {info['restitution']:g} (base)"
