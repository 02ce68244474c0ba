"""Two references in the comparison (issue 41, item 3): the run matrix's LAMMPS runs and rows. flow, quick and paper
run lammps-static, lammps-history and Numba with LAMMPS' laws in every channel case, each LAMMPS run made from
LAMMPS' code; ci runs only the history pair in one case (its [appendix_a.restricted.ci]); the pairs of kind
`reference` (two codes claiming one model), the same-law and the paper's pair against LAMMPS reach agreement.csv's
rows, judged like every other (a planted difference between the references is `different`), and the report lists
them. Synthetic statistics: nothing is simulated."""
import numpy as np
import pytest

from granval import matrix

LAMMPS_TAGS = ("lammps-static", "lammps-history", "numba-static-lammpslaw", "numba-history-lammpslaw")
CHANNELS = ("channel_smooth", "channel_rough")
ROWS = {("liggghts-history vs lammps-history", "reference"), ("numba-static vs lammps-history", "model"),
        ("numba-history-lammpslaw vs lammps-history", "same-law"),
        ("numba-static-lammpslaw vs lammps-static", "same-law"), ("lammps-static vs lammps-history", "model")}


def test_reference_is_a_kind_and_its_pair_is_in_the_matrix():
    m = matrix.load()
    assert "reference" in matrix.KINDS and "lammps" in matrix.ENGINES
    assert {(p.name, p.kind) for p in m.pairs} >= ROWS
    assert [p.name for p in m.pairs if p.kind == "reference"] == ["liggghts-history vs lammps-history"]
    assert all(t in m.labels for t in LAMMPS_TAGS)
    tag = matrix.parse_tag("numba-history-lammpslaw")
    assert (tag.engine, tag.tangential, tag.options) == ("numba", "history", ("--variant", "lammps"))


@pytest.mark.parametrize("preset", ["flow", "quick", "paper"])
def test_the_published_presets_run_every_lammps_model_in_every_channel(preset):
    m = matrix.load()
    x = m.expand(preset)
    for case in CHANNELS:
        have = {p.split("/", 1)[1] for p in x.runs if p.split("/", 1)[1].startswith(case + ".r")}
        assert {f"{case}.r{k}.{t}" for k in m.replicas for t in LAMMPS_TAGS} <= have
        assert {(p.name, p.kind) for p in x.pairs(case, m.tags)} >= ROWS
        assert all(f"{preset}/{case}.r{k}.{t}.stats.json" in x.stats for k in m.replicas for t in LAMMPS_TAGS)
    rules = matrix.make_rules(x)
    for path, run in x.runs.items():
        head = next(line for line in rules.splitlines() if line.startswith(f"$(RUNS)/{path}.h5:"))
        code = {"lammps": "$(LAMMPS_CODE)", "liggghts": "$(LIGGGHTS_CODE)", "numba": "$(SOLVER_CODE)"}[run.tag.engine]
        assert head.endswith(" " + code), head
    lammps = [line for line in rules.splitlines() if "--engine lammps" in line]
    assert len(lammps) == len(CHANNELS) * len(m.replicas) * 2 and all("$(LAMMPS_RANKS)" in line for line in lammps)
    assert not [line for line in rules.splitlines() if "$(LAMMPS_RANKS)" in line and "--engine lammps" not in line]


def test_ci_runs_lammps_history_in_one_case_only():
    """CI's budget: ci tests the LAMMPS machinery (its rule, its statistics, the reference row, the paper's pair
    against LAMMPS, its replica pairs) in the smooth channel."""
    m = matrix.load()
    x = m.expand("ci")
    lammps = {p.split("/", 1)[1] for p, r in x.runs.items() if "lammps" in r.tag.text}
    assert lammps == {f"channel_smooth.r{k}.lammps-history" for k in m.replicas}
    smooth = {p.split("/", 1)[1].split(".", 2)[2] for p in x.runs if p.startswith("ci/channel_smooth.r")}
    kinds = {(p.name, p.kind) for p in x.pairs("channel_smooth", smooth) if "lammps" in p.name}
    assert kinds == {("liggghts-history vs lammps-history", "reference"), ("numba-static vs lammps-history", "model")}
    assert m.runs_in("ci", "channel_rough", "lammps-history", 1) is False
    assert m.runs_in("flow", "channel_rough", "lammps-history", 1) is True
    assert m.runs_in("ci", "channel_rough", "numba-static", 1) is True    # tags it names not: everywhere


def test_restricted_replicas_and_cases_narrow_a_preset(tmp_path):
    text = matrix.MATRIX_FILE.read_text()
    old = '"lammps-history" = { cases = ["channel_smooth"] }'
    assert old in text
    path = tmp_path / "matrix.toml"
    path.write_text(text.replace(old, '"lammps-history" = { cases = ["channel_smooth", "channel_rough"], '
                                      'replicas = [2] }'))
    x = matrix.load(path).expand("ci")
    assert {p for p, r in x.runs.items() if r.tag.text == "lammps-history"} == \
        {"ci/channel_smooth.r2.lammps-history", "ci/channel_rough.r2.lammps-history"}
    # REPLICAS="1 3" (the make variable) and replicas = [2]: none
    assert not [p for p, r in matrix.load(path).expand("ci", replicas=(1, 3)).runs.items()
                if r.tag.text == "lammps-history"]


# --- agreement.csv and the report, from synthetic statistics with a known answer -----------------------------------

BINS = 12
X = np.linspace(-0.95, 0.95, BINS)


def fake_stats(rng, plug: float, *, noise: float = 0.0005):
    """One run's statistics (the estimates agreement.csv reads): a plug of speed `plug` (m/s), flat fluctuations and
    volume fraction, each bin with Flyvbjerg-Petersen-like errors `noise`."""
    truth = {"v_mean": -plug * (1.0 - 0.1 * X ** 2), "u_mean": np.zeros(BINS), "v_fluct": np.full(BINS, 0.006),
             "u_fluct": np.full(BINS, 0.003), "beta": np.full(BINS, 0.6)}
    est = {"x_over_W": list(X)}
    for q, value in truth.items():
        se = np.full(BINS, noise if q in ("v_mean", "u_mean", "beta") else noise / 10)
        est[q] = dict(value=list(value + se * rng.normal(size=BINS)), se=list(se), dof=[30] * BINS,
                      plateau=[True] * BINS)
    est["mass_flow_rate"] = dict(value=[5.0 * plug + 0.002 * rng.normal()], se=[0.002], dof=[30], plateau=[True])
    return {"estimates": est, "info": dict(friction=0.092, restitution=0.97, run_seconds=10.0, compile_seconds=1.0)}


def agreement_of(lammps_plug: float):
    from granval.reports.pipeline import agreement_table
    rng = np.random.default_rng(41)
    plugs = {"numba-static": 0.094, "numba-history-lammpslaw": lammps_plug, "liggghts-history": 0.094,
             "lammps-history": lammps_plug}
    runs = [(("channel_smooth", k, tag), fake_stats(rng, plug)) for k in (1, 2, 3) for tag, plug in plugs.items()]
    return agreement_table(runs)


def test_agreement_carries_the_reference_rows_judged_like_the_others():
    from granval.comparison.noise import QUANTITIES
    table = agreement_of(0.094)
    rows = {(p, k) for p, k in zip(table["pair"], table["kind"])}
    assert {("liggghts-history vs lammps-history", "reference"), ("numba-static vs lammps-history", "model"),
            ("numba-history-lammpslaw vs lammps-history", "same-law")} <= rows
    reference = table[table["kind"] == "reference"]
    assert set(reference["quantity"]) == set(QUANTITIES)
    assert (reference["replicas_a"] == 3).all() and (reference["replicas_b"] == 3).all()
    assert not (reference["verdict"] == "different").any(), reference.to_string()
    # LAMMPS' flow 30 mm/s faster (its walls nearly frictionless, say): the references differ on <v>, the same law
    # in Numba and LAMMPS still does not
    faster = agreement_of(0.124)
    v = faster[(faster["kind"] == "reference") & (faster["quantity"] == "v_mean")].iloc[0]
    assert v["verdict"] == "different" and v["difference"] > 0, v.to_dict()   # a - b: LIGGGHTS slower, less negative
    same = faster[(faster["kind"] == "same-law") & (faster["quantity"] == "v_mean")].iloc[0]
    assert same["verdict"] != "different", same.to_dict()


def test_the_report_lists_the_reference_rows():
    from granval.reports.html import KIND_TITLES, _agreement, short_pair
    table = agreement_of(0.124)
    html = _agreement(table)
    assert f"<h3>{KIND_TITLES['reference']}</h3>" in html
    assert short_pair("liggghts-history vs lammps-history") == "L full vs LM full" and "L full vs LM full" in html
    assert html.count("<h3>") == len(set(table["kind"]) - {"replica"})     # every kind's rows, none left out


def test_a_lammps_run_depends_on_the_lammps_code_and_the_external_runner():
    """The Makefile's LAMMPS_CODE, which every LAMMPS run's rule names: the deck and its renderer and runner, the
    shared external-engine runner and the scene as data (make -pn: the database printed, nothing run)."""
    import shutil
    import subprocess
    from pathlib import Path
    if shutil.which("make") is None:
        pytest.fail("make is not installed: the pipeline needs it")
    root = Path(__file__).parents[2]
    out = subprocess.run(["make", "-pn", "clean"], cwd=root, capture_output=True, text=True, check=True).stdout
    lists = {line.split(" := ", 1)[0]: set(line.split(" := ", 1)[1].split()) for line in out.splitlines()
             if line.startswith(("LAMMPS_CODE := ", "SCENE_CODE := "))}
    lammps = {f"lammps_inputs/{p.name}" for p in (root / "lammps_inputs").iterdir() if p.suffix in (".py", ".in")}
    assert {"lammps_inputs/explicit.in", "lammps_inputs/runner.py", "lammps_inputs/render.py"} <= lammps
    assert lammps | {"granval/external.py"} | lists["SCENE_CODE"] <= lists["LAMMPS_CODE"], lists["LAMMPS_CODE"]
