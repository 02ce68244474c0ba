"""CI check of Appendix A's friction-model question on the ci preset: static vs history, and our solver vs LIGGGHTS.

The thresholds are those of reports/appendix_a.py (PAIRS), the ones the report prints. They were calibrated on
measured ci runs (values below, from the runs of this commit's solver); a pair failing here means the two runs
differ by more than the ci preset's own noise allows, which is a regression in one engine or in the statistics.
"""
import math

import pytest

from appendix_ci import appendix_ci, stats_names  # noqa: F401  (the session fixture)
from granval.comparison.runstats import agreement_of, read_statistics
from granval.reports.appendix_a import PAIRS

CASES = ("channel_smooth", "channel_rough")


def agreement(folder, case, pair):
    a = read_statistics(folder / f"{case}.{pair.a}.stats.json")
    b = read_statistics(folder / f"{case}.{pair.b}.stats.json")
    return agreement_of(a, b, pair.thresholds)


def check(ag, pair):
    lines = "\n".join(ag.summary())
    assert ag.all_passed, f"{pair.question}: the runs disagree beyond the ci thresholds\n{lines}"
    ratio, err = ag.flow_ratio
    assert math.isfinite(ratio) and err > 0, "no flow through the slit: the ci bed did not drain"


@pytest.mark.parametrize("case", CASES)
def test_static_and_history_friction_models_agree(appendix_ci, case):
    folder = appendix_ci(*stats_names(case, ("numba-static", "numba-history")))
    check(agreement(folder, case, PAIRS[0]), PAIRS[0])


@pytest.mark.parametrize("pair", PAIRS[1:], ids=lambda p: f"{p.a}-vs-{p.b}")
@pytest.mark.parametrize("case", CASES)
def test_our_solver_agrees_with_liggghts(request, appendix_ci, case, pair):
    request.getfixturevalue("liggghts")
    folder = appendix_ci(*stats_names(case))   # the whole matrix at once: make -j2 runs both LIGGGHTS models together
    check(agreement(folder, case, pair), pair)


def test_statistics_record_the_overrides_and_the_shared_bed(appendix_ci):
    folder = appendix_ci(*stats_names("channel_smooth", ("numba-static", "numba-history")))
    static = read_statistics(folder / "channel_smooth.numba-static.stats.json")["info"]
    history = read_statistics(folder / "channel_smooth.numba-history.stats.json")["info"]
    assert static["tangential"] == "static" and history["tangential"] == "history"
    assert history["overrides"]["settled"] == static["overrides"]["settled"]
    assert history["overrides"]["settled"].endswith("channel_smooth.settled.h5")
