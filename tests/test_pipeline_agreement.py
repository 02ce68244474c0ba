"""CI check of Appendix A's verdicts on the ci preset (`make appendix-a PRESET=ci`): agreement.csv has its fixed
columns, the check can fail (mu = 0 against mu = 0.092 is `different` on <v>), replica pairs of one case do not
cry wolf beyond the false-alarm rate the verdict rules allow, nor does one law in two codes, and the
report shows intervals, margins and verdicts."""
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from appendix_ci import appendix_ci  # noqa: F401  (the session fixture)
from granval.comparison.equivalence import FAMILY_ALPHA, VERDICTS
from granval.comparison.noise import QUANTITIES

COLUMNS = ["case", "pair", "kind", "quantity", "difference", "ci_low", "ci_high", "margin", "verdict"]
KINDS = {"same-law", "model", "variant", "replica", "sweep"}


@pytest.fixture
def agreement(liggghts, appendix_ci):                # the matrix has LIGGGHTS runs; make builds it once
    folder = appendix_ci("agreement.csv")
    return pd.read_csv(folder / "agreement.csv"), folder


def test_agreement_csv_has_the_fixed_interface(agreement):
    table, _ = agreement
    assert list(table.columns[: len(COLUMNS)]) == COLUMNS
    assert set(table["kind"]) == KINDS
    assert set(table["quantity"]) == set(QUANTITIES)
    assert set(table["verdict"]) <= set(VERDICTS)
    assert {"mu0 vs base", "mu0.05 vs base", "mu0.15 vs base", "e0.9 vs base", "e0.95 vs base", "e1 vs base"} <= \
        set(table.loc[table["kind"] == "sweep", "pair"])
    rows = table[table["kind"] != "replica"]
    assert (rows["ci_low"] <= rows["difference"]).all() and (rows["difference"] <= rows["ci_high"]).all()
    assert (rows["margin"] > 0).all()
    assert (rows["run_seconds_a"] > 0).all() and (rows["run_seconds_b"] > 0).all()   # warm times, compile apart
    assert {"channel_smooth", "channel_rough", "channel_rough-a49.4"} == set(table["case"])


def test_no_friction_is_different_on_the_mean_velocity(agreement):
    table, _ = agreement
    row = table[(table["pair"] == "mu0 vs base") & (table["quantity"] == "v_mean")].iloc[0]
    assert row["verdict"] == "different", row.to_dict()
    assert row["difference"] < 0            # less friction: faster downward flow, <v> more negative


def test_replica_pairs_do_not_cry_wolf(agreement):
    table, _ = agreement
    rows = table[table["kind"] == "replica"]
    assert len(rows) >= 30
    wrong = int((rows["verdict"] == "different").sum())
    # at most FAMILY_ALPHA of the rows may be false alarms; allow the binomial scatter of that many rows (99 %)
    bound = stats.binom.ppf(0.99, len(rows), FAMILY_ALPHA)
    assert wrong <= bound, f"{wrong} of {len(rows)} replica rows are 'different' (bound {bound:.0f})\n" \
        + rows[rows["verdict"] == "different"].to_string()


def test_one_law_in_two_codes_is_no_more_different_than_two_replicas(agreement):
    """Numba with LIGGGHTS' laws against LIGGGHTS: the same law, so no real difference; like replica pairs, a
    `different` row may only be one of the false alarms the rules allow (a scalar's 90 % interval misses 0 one
    time in ten by chance)."""
    table, _ = agreement
    rows = table[table["kind"] == "same-law"]
    assert len(rows) == 2 * 2 * len(QUANTITIES)           # two laws x two channels
    wrong = int((rows["verdict"] == "different").sum())
    assert wrong <= stats.binom.ppf(0.99, len(rows), FAMILY_ALPHA), rows[rows["verdict"] == "different"].to_string()


def test_the_report_shows_intervals_margins_and_verdicts(agreement, tmp_path):
    from granval.reports.pipeline import main
    table, folder = agreement
    stats_files = sorted(str(p) for p in folder.glob("*.stats.json"))
    html = tmp_path / "appendix-a-ci.html"
    assert main(["report", "--preset", "ci", "--stats", *stats_files, "--agreement", str(folder / "agreement.csv"),
                 "--out", str(html)]) == 0
    text = html.read_text()
    assert "Does the static friction model change channel-flow statistics?" in text
    assert "90 % interval" in text and "margin" in text and "FP plateau" in text
    for verdict in set(table["verdict"]):
        assert f">{verdict}</span>" in text
    assert "replica-pair rows" in text and "Is this the paper's flow?" in text
    row = table[(table["pair"] == "mu0 vs base") & (table["quantity"] == "v_mean")].iloc[0]
    assert f"{row['difference']:+.3g}" in text
