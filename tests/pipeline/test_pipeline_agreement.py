"""CI check of Appendix A's verdicts on the ci preset (`make appendix-a PRESET=ci`): agreement.csv has its fixed
columns and `nonzero`, the paper's own pair is there (and, in the smooth channel, the two references' pair and the
paper's against LAMMPS), every `different` row's interval lies beyond its margin and every `equivalent` one inside
it, the check can fail (mu = 0 against mu = 0.092 is `different` on <v>), replica
pairs judged with the pooled estimator stay within the false-alarm bound in every case, nor does one law in two
codes cry wolf, claims.csv has its fixed columns, and the report shows the claims, intervals, margins and verdicts.
The ci preset's verdicts test the machinery, not the paper: its beds are small and short."""
import pandas as pd
import pytest
from scipy import stats

from appendix_ci import appendix_ci  # noqa: F401  (the session fixture)
from granval.comparison.calibration import calibration, overall
from granval.comparison.claims import COLUMNS as CLAIM_COLUMNS
from granval.comparison.equivalence import FAMILY_ALPHA, VERDICTS
from granval.comparison.noise import QUANTITIES

COLUMNS = ["case", "pair", "kind", "quantity", "difference", "ci_low", "ci_high", "margin", "verdict", "x_over_W",
           "bins", "dof", "more_data", "replicas_a", "replicas_b", "run_seconds_a", "run_seconds_b",
           "compile_seconds_a", "compile_seconds_b", "plateau", "question"]
KINDS = {"same-law", "model", "reference", "variant", "replica", "sweep"}


@pytest.fixture
def agreement(liggghts, appendix_ci):                # the matrix has LIGGGHTS runs; make builds it once
    folder = appendix_ci("agreement.csv", "claims.csv")
    return pd.read_csv(folder / "agreement.csv"), folder


def test_agreement_csv_has_the_fixed_interface(agreement):
    table, _ = agreement
    assert list(table.columns[: len(COLUMNS)]) == COLUMNS        # the interface, then what was added
    assert "nonzero" in table.columns and set(table["nonzero"].astype(str).str.lower()) <= {"true", "false"}
    assert set(table["kind"]) == KINDS
    for case in ("channel_smooth", "channel_rough"):              # the paper's own pair in each channel
        pair = table[(table["case"] == case) & (table["pair"] == "numba-static vs liggghts-history")]
        assert set(pair["kind"]) == {"model"} and set(pair["quantity"]) == set(QUANTITIES)
    # the two references, and the paper's pair against LAMMPS, where ci runs LAMMPS (the smooth channel)
    for name, kind in (("liggghts-history vs lammps-history", "reference"),
                       ("numba-static vs lammps-history", "model")):
        pair = table[table["pair"] == name]
        assert set(pair["kind"]) == {kind} and set(pair["case"]) == {"channel_smooth"}
        assert set(pair["quantity"]) == set(QUANTITIES)
    assert set(table["quantity"]) == set(QUANTITIES)
    assert set(table["verdict"]) <= set(VERDICTS)
    assert {"mu0 vs base", "mu0.05 vs base", "mu0.15 vs base", "e0.9 vs base", "e0.95 vs base", "e1 vs base"} <= \
        set(table.loc[table["kind"] == "sweep", "pair"])
    rows = table[table["kind"] != "replica"]
    assert (rows["ci_low"] <= rows["difference"]).all() and (rows["difference"] <= rows["ci_high"]).all()
    assert (rows["margin"] >= 0).all()
    # a margin the sweep cannot tell from zero (<u> in a symmetric channel) never makes a row `equivalent`,
    # and the quantity is named as one the budget cannot resolve
    unset = rows[rows["margin"] == 0]
    assert (unset["verdict"] != "equivalent").all() and not unset["resolvable"].astype(bool).any()
    assert (rows["run_seconds_a"] > 0).all() and (rows["run_seconds_b"] > 0).all()   # warm times, compile apart
    assert {"channel_smooth", "channel_rough", "channel_rough-a49.4"} == set(table["case"])


def test_verdict_words_mean_what_they_say(agreement):
    """`different`: the printed (deciding) interval wholly beyond the margin; `equivalent`: wholly inside;
    `nonzero`: the interval excludes 0."""
    table, _ = agreement
    different = table[table["verdict"] == "different"]
    beyond = (different["ci_low"] > different["margin"]) | (different["ci_high"] < -different["margin"])
    assert beyond.all(), different[~beyond].to_string()
    equivalent = table[table["verdict"] == "equivalent"]
    inside = (equivalent["ci_low"] >= -equivalent["margin"]) & (equivalent["ci_high"] <= equivalent["margin"])
    assert inside.all(), equivalent[~inside].to_string()
    nonzero = table["nonzero"].astype(str).str.lower() == "true"
    assert (nonzero == ((table["ci_low"] > 0) | (table["ci_high"] < 0))).all()


def test_no_friction_is_different_on_the_mean_velocity(agreement):
    table, _ = agreement
    row = table[(table["pair"] == "mu0 vs base") & (table["quantity"] == "v_mean")].iloc[0]
    assert row["verdict"] == "different", row.to_dict()
    assert row["difference"] < 0            # less friction: faster downward flow, <v> more negative


def test_replica_pairs_do_not_cry_wolf(agreement):
    """The calibration with the pooled estimator: in every case the replica rows' false-alarm rate is within its
    bound (and overall, with its Clopper-Pearson interval reaching below the bound)."""
    table, _ = agreement
    rows = table[table["kind"] == "replica"]
    assert len(rows) >= 30
    total = overall(table)
    assert total["rate"] <= FAMILY_ALPHA and total["rate_low"] <= FAMILY_ALPHA, total
    cal = calibration(table)
    assert (cal["rate"] <= FAMILY_ALPHA).all(), cal.to_string() + "\n" + \
        rows[rows["verdict"] == "different"].to_string()


def test_one_law_in_two_codes_is_no_more_different_than_two_replicas(agreement):
    """Numba with LIGGGHTS' laws against LIGGGHTS: the same law, so no real difference; like replica pairs, a
    `different` row may only be one of the false alarms the rules allow (a scalar's 90 % interval misses 0 one
    time in ten by chance)."""
    table, _ = agreement
    rows = table[table["kind"] == "same-law"]
    assert len(rows) == 2 * 2 * len(QUANTITIES)           # LIGGGHTS' two laws x two channels (ci runs no LAMMPS pair)
    wrong = int((rows["verdict"] == "different").sum())
    assert wrong <= stats.binom.ppf(0.99, len(rows), FAMILY_ALPHA), rows[rows["verdict"] == "different"].to_string()


def test_claims_csv_judges_c1_to_c6(agreement):
    table, folder = agreement
    claims = pd.read_csv(folder / "claims.csv")
    assert list(claims.columns) == CLAIM_COLUMNS
    assert {"C1", "C2", "C3", "C4", "C5", "C6"} == set(claims["claim"])
    assert set(claims["verdict"]) <= {"supported", "contradicted", "inconclusive"}
    assert set(claims["provisional"].astype(str).str.lower()) <= {"true", "false"}
    assert {"C4", "C5", "C6"} <= set(claims.loc[claims["pair"] == "numba-static vs liggghts-history", "claim"])
    # C1 on mu = 0 stands or falls with the agreement row it reads
    row = table[(table["pair"] == "mu0 vs base") & (table["quantity"] == "v_mean")].iloc[0]
    c1 = claims[(claims["claim"] == "C1") & (claims["pair"] == "mu0 vs base")].iloc[0]
    assert c1["measured"] == pytest.approx(row["difference"], rel=1e-3) and c1["verdict"] != "contradicted"
    failing = set(calibration(table).query("~met")["case"])
    if "channel_rough-a49.4" not in failing:
        assert not c1["provisional"]


def test_the_report_shows_claims_intervals_margins_and_verdicts(agreement, tmp_path):
    from granval.reports.pipeline import main
    table, folder = agreement
    stats_files = sorted(str(p) for p in folder.glob("*.stats.json"))
    html = tmp_path / "appendix-a-ci.html"
    assert main(["report", "--preset", "ci", "--stats", *stats_files, "--agreement", str(folder / "agreement.csv"),
                 "--claims", str(folder / "claims.csv"), "--out", str(html)]) == 0
    text = html.read_text()
    assert "Does the static friction model change channel-flow statistics?" in text
    assert text.index("rule (fixed before the runs)") < text.index("The paper's parameters and these runs'") \
        < text.index("Appendix: every verdict")                  # the claims table first, then the parameters
    assert "deciding interval" in text and "margin" in text and "FP plateau" in text and "typical half-width" in text
    for verdict in set(table["verdict"]):
        assert f">{verdict}</span>" in text
    assert "replica-pair rows" in text and "Is this the paper's flow?" in text
    assert text.count("<th class=l>pair (a vs b)</th>") == len(set(table.loc[table["kind"] != "replica", "kind"]))
    row = table[(table["pair"] == "mu0 vs base") & (table["quantity"] == "v_mean")].iloc[0]
    assert f"{1e3 * row['difference']:+.2f} [" in text and "mm/s" in text
