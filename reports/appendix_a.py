"""Appendix A of Goetsch & Regele (2015): what is compared with what, and what kind of question each pair asks.

Runs are files `<case>.r<K>.<tag>.h5` under runs/<preset>/: the case is a scene, with `-a<alpha>` where the hopper
angle was changed; K numbers the independent replica (its own bed, settled from another sample seed); the tag is
`<engine>-<tangential>[-liggghtslaw][-mu<MU>|-e<E>]`. The run matrix (granval/matrix.toml, expanded by
granval/matrix.py) lists the runs, the tags' labels, the cases and the pairs; this module reads them from it for the
report and the pipeline's steps. Every pair is judged by the same margins (comparison/margins.py), fixed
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

from granval.matrix import KINDS, Pair, load, parse_name, replica_pairs

__all__ = ["CASES", "KINDS", "LABELS", "PAIRS", "SWEEP_BASE", "Pair", "pair_name", "parse_name", "replica_pairs",
           "sweep_label", "sweep_pairs"]

MATRIX = load()
LABELS = MATRIX.labels              # tag -> what the report calls it
CASES = MATRIX.case_labels()        # case -> what the report calls it
PAIRS = MATRIX.pairs                # the pairs each case compares where it has both runs
MODEL_CASES = tuple(c.case.name for c in MATRIX.cases if not c.sweeps)   # the cases of the model table
SWEEP_BASE = next((c.tags[0] for c in MATRIX.cases if c.sweeps), None)   # Fig. 12's base run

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


def sweep_pairs(tags) -> list[Pair]:
    """Fig. 12's pairs among `tags`: each swept run of the matrix against its base, named `mu<MU> vs base`."""
    return MATRIX.sweep_pairs(tags)


def pair_name(pair: Pair) -> str:
    """The `pair` column of agreement.csv: sweeps as `mu<MU> vs base` / `e<E> vs base`, others `a vs b`."""
    return f"{pair.a.split('-')[-1]} vs base" if pair.kind == "sweep" else pair.name


def sweep_label(tag: str, info: dict) -> str:
    """Legend label of a sweep run: the parameter it varies, with the base run's value where it varies none."""
    return MATRIX.sweep_label(tag, info)
