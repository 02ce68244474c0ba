"""The soft-particle ladders' pure parts (comparison/soft.py, studies/accuracy.py): errors against each friction
model's resolved reference with intervals from replicas, the cheapest setting within 5 %, plan's line, and the
run matrix's ladders (granval/matrix.toml [soft], [softening]) as names and commands."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from granval import matrix
from granval.comparison.noise import EXIT_QUANTITIES, QUANTITIES
from granval.comparison.soft import (SOFTENING_COLUMNS, cheapest_within, ladder_rows, percent_errors,
                                     relative_error, softening_rows)
from granval.comparison.equivalence import Estimate

X = [-0.75, -0.25, 0.25, 0.75]
BASE = dict(mass_flow_rate=0.1, v_mean=-0.2, u_mean=0.01, v_fluct=0.03, u_fluct=0.02, beta=0.55)


def channel_run(tag, replica, scale=1.0, *, k_n=1e5, n=50, se=0.002, case="channel_smooth", shift=0.0,
                run_seconds=100.0, dt=1e-6, steps=1_000_000, engine="numba"):
    """A stats.json of a channel run: every quantity `scale` times BASE (times 1 + shift: a bed's offset), the
    relative error `se` in every bin; <u> antisymmetric across x."""
    est = {"x_over_W": X}
    for q, v in BASE.items():
        value = v * scale * (1 + shift)
        if q == "mass_flow_rate":
            est[q] = dict(value=[value], se=[abs(value) * se], dof=[20])
        else:
            sign = np.sign(X) if q == "u_mean" else np.ones(len(X))
            est[q] = dict(value=list(value * sign), se=[abs(value) * se] * len(X), dof=[20] * len(X))
    info = dict(normal_stiffness=k_n, steps_per_collision=n, free_particles=9000, steps=steps, dt=dt,
                duration=steps * dt, run_seconds=run_seconds, engine=engine, integrator="verlet", ranks=1)
    return dict(run=f"runs/flow/{case}.r{replica}.{tag}.stats.json", info=info, estimates=est)


def exit_run(tag, replica, scale=1.0, *, k_n=1e5, n=50, se=0.01):
    info = dict(normal_stiffness=k_n, steps_per_collision=n, free_particles=18000, steps=100, dt=1e-5, duration=1e-3,
                run_seconds=10.0, angle=60.0, engine=tag.split("-")[0], bed_height=0.37, bed_low=0.36 + 0.001 * replica,
                bed_measure="surface")
    ex = {q: dict(value=v * scale, se=abs(v * scale) * se, dof=30, plateau=True)
          for q, v in dict(mass_flow_rate=0.2, v_mean=-0.5, beta=0.5).items()}
    return dict(run=f"runs/tall/channel_smooth-a60.r{replica}.{tag}.exit.json", info=info, exit=ex)


def ladder():
    runs = [channel_run("numba-static-kn1e5-N50", k, k_n=1e5, n=50, run_seconds=1000.0, dt=1e-6) for k in (1, 2)]
    runs += [channel_run("numba-history-kn1e5-N50", k, 2.0, run_seconds=1000.0) for k in (1, 2)]
    runs += [channel_run("numba-static", k, 1.10, k_n=2e3, n=20, run_seconds=10.0, dt=2e-5) for k in (1, 2)]
    runs += [channel_run("numba-history", k, 2.0 * 1.01, k_n=2e3, n=20, run_seconds=10.0, dt=2e-5) for k in (1, 2)]
    runs += [channel_run("numba-static-kn1e4-N30", k, 1.02, k_n=1e4, n=30, run_seconds=50.0, dt=5e-6) for k in (1, 2)]
    return runs


def test_each_tag_is_judged_against_its_own_friction_models_reference_with_an_interval():
    rows = softening_rows(ladder(), {"numba-static": "flow", "numba-history": "flow"})
    by = {(r["tag"], r["quantity"]): r for r in rows}
    assert {r["quantity"] for r in rows} == set(QUANTITIES)
    for q in ("mass_flow_rate", "v_mean", "beta", "v_fluct", "u_fluct"):
        s = by[("numba-static", q)]
        assert s["error_percent"] == pytest.approx(10.0, abs=1e-9) and s["ci_low"] < 10.0 < s["ci_high"]
        assert s["reference"] == "numba-static-kn1e5-N50" and s["preset"] == "flow" and s["role"] == "preset"
        # the history runs are twice the static ones: against the static reference they would be +102 %
        h = by[("numba-history", q)]
        assert h["reference"] == "numba-history-kn1e5-N50" and h["error_percent"] == pytest.approx(1.0, abs=1e-9)
    # <u>: antisymmetric, its error a share of the reference's plug speed |<v>|
    u = by[("numba-static", "u_mean")]
    assert u["error_percent"] == pytest.approx(100 * 0.1 * 0.01 / 0.2, rel=1e-9)
    ref = by[("numba-static-kn1e5-N50", "beta")]
    assert ref["role"] == "reference" and ref["error_percent"] == 0.0 and ref["ci_low"] < 0 < ref["ci_high"]
    assert by[("numba-static-kn1e4-N30", "beta")]["role"] == "ladder" and by[("numba-static-kn1e4-N30", "beta")]["preset"] == ""
    assert all(r["replicas"] == 2 and r["level"] == 0.90 for r in rows)
    # the fixed columns come first, in order
    assert SOFTENING_COLUMNS[:8] == ("preset", "tangential", "normal_stiffness", "steps_per_collision", "quantity",
                                     "error_percent", "ci_low", "ci_high")
    # the cost: particle-steps per simulated second are particles / dt, the wall clock per simulated second
    assert by[("numba-static", "beta")]["particle_steps_per_simulated_s"] == pytest.approx(9000 / 2e-5)
    assert by[("numba-static", "beta")]["wall_s_per_simulated_s"] == pytest.approx(10.0 / 20.0)


def test_replicas_that_scatter_beyond_their_errors_widen_the_interval():
    agree = ladder()
    scatter = [channel_run("numba-static", k, 1.10, k_n=2e3, n=20, shift=(-0.03, 0.03)[k - 1])
               if ".numba-static.stats" in r["run"] else r for k, r in ((1 + (".r2." in r["run"]), r) for r in agree)]
    assert len(scatter) == len(agree) and sum(".numba-static.stats" in r["run"] for r in scatter) == 2
    width = {}
    for name, runs in (("agree", agree), ("scatter", scatter)):
        row = next(r for r in softening_rows(runs) if r["tag"] == "numba-static" and r["quantity"] == "beta")
        width[name] = row["ci_high"] - row["ci_low"]
        assert row["error_percent"] == pytest.approx(10.0, abs=1e-6)
    assert width["scatter"] > 3 * width["agree"]


def test_a_tag_without_a_resolved_reference_is_refused_naming_it():
    runs = [r for r in ladder() if "kn1e5-N50" not in r["run"]]
    with pytest.raises(ValueError, match="numba-static"):
        softening_rows(runs)


def test_relative_error_propagates_both_sides_and_uses_t_quantiles():
    a = Estimate(np.array(1.1), np.array(0.011), np.array(10.0))
    b = Estimate(np.array(1.0), np.array(0.01), np.array(10.0))
    e, se, lo, hi = relative_error(a, b)
    assert e == pytest.approx(10.0) and se == pytest.approx(110 * math.hypot(0.01, 0.01))
    from scipy import stats
    dof = (2e-4) ** 2 / (2 * (1e-4) ** 2 / 10)
    assert hi - e == pytest.approx(stats.t.ppf(0.95, dof) * se)


def test_fig10_ladder_rows_with_one_replica_keep_the_old_errors():
    ref, runs = exit_run("numba-static-kn2e3-N50-t0.4", 1), [exit_run("numba-static-kn500-N15-t0.4", 1, 1.2, k_n=500, n=15)]
    rows = ladder_rows(ref, runs)
    assert rows[0]["reference"] and not rows[1]["reference"] and rows[1]["k_n"] == 500
    old = percent_errors(runs[0], ref)
    for q in EXIT_QUANTITIES:
        assert rows[1][f"{q}_error"] == pytest.approx(old[q][0]) and rows[1][f"{q}_error_se"] == pytest.approx(old[q][1])
        assert rows[0][f"{q}_error"] == 0.0 and rows[0][f"{q}_error_se"] == pytest.approx(1.0)   # its own 1 %
        assert rows[1][f"{q}_error_lo"] < rows[1][f"{q}_error"] < rows[1][f"{q}_error_hi"]


def test_fig10_ladder_rows_pool_replicas_and_judge_history_against_history():
    ref = exit_run("numba-static-kn1e5-N50", 1)
    runs = [exit_run("numba-static-kn1e5-N50", 2), exit_run("numba-history-kn1e5-N50", 1, 3.0),
            exit_run("numba-history-kn1e5-N50", 2, 3.0)]
    runs += [exit_run("numba-history-kn2e3-N15", k, 3.3, k_n=2e3, n=15) for k in (1, 2)]
    runs += [exit_run("liggghts-history-kn2e3-N15", k, 3.6, k_n=2e3, n=15) for k in (1, 2)]
    rows = {r["tag"]: r for r in ladder_rows(ref, runs)}
    assert rows["numba-static-kn1e5-N50"]["reference"] and rows["numba-static-kn1e5-N50"]["replicas"] == 2
    h = rows["numba-history-kn1e5-N50"]
    assert not h["reference"] and h["model_reference"] and h["beta_error"] == 0.0
    assert rows["numba-history-kn2e3-N15"]["beta_error"] == pytest.approx(10.0)
    assert rows["liggghts-history-kn2e3-N15"]["judged_against"] == "numba-history-kn1e5-N50"
    assert rows["liggghts-history-kn2e3-N15"]["beta_error"] == pytest.approx(20.0)


def synthetic_table():
    """Rows as softening_rows gives them: (tangential, k_n, N, cost h/s, worst interval)."""
    rows = []
    for tangential, k_n, n, cost, half, err in [
            ("static", 1e5, 50, 10.0, 0.5, 0.0),      # the reference
            ("static", 2e3, 20, 0.3, 1.0, 8.0),       # cheap, 8 % off
            ("static", 1e4, 30, 1.0, 1.0, 3.0),       # within: 3 +- 1
            ("static", 3e4, 20, 2.0, 1.0, 1.0),       # within, dearer
            ("static", 1e4, 15, 0.6, 3.0, 3.0),       # its interval reaches 6 %: not within
            ("history", 1e5, 50, 12.0, 0.5, 0.0),
            ("history", 2e3, 20, 0.3, 1.0, 6.0)]:     # history: nothing but the reference
        role = "reference" if (k_n, n) == (1e5, 50) else "ladder"
        for q in QUANTITIES:
            e = err if q == "beta" else 0.5 * err
            rows.append(dict(case="channel_smooth", tangential=tangential, engine="numba", integrator="verlet",
                             normal_stiffness=k_n, steps_per_collision=n, role=role, tag=f"{tangential}-{k_n}-{n}",
                             quantity=q, error_percent=e, ci_low=e - half, ci_high=e + half,
                             cost_h_per_simulated_s=cost, wall_s_per_simulated_s=2 * 3600 * cost, particles=9000,
                             particle_steps_per_simulated_s=1e9))
    return rows


def test_the_cheapest_setting_within_5_percent_is_named_per_friction_model():
    answer = {r["tangential"]: r for r in cheapest_within(synthetic_table())}
    s = answer["static"]
    assert (s["normal_stiffness"], s["steps_per_collision"], s["within"]) == (1e4, 30, "yes")
    assert s["worst_quantity"] == "beta" and s["worst_ci_high"] == 4.0 and s["qualifying"] == 2
    h = answer["history"]
    assert (h["normal_stiffness"], h["steps_per_collision"], h["within"]) == (1e5, 50, "reference only")
    # a looser limit admits the cheaper settings
    assert cheapest_within(synthetic_table(), limit=9.5)[0]["normal_stiffness"] == 2e3


def test_plan_prints_the_cheapest_setting_for_the_scene_it_plans(tmp_path):
    from granval.scene import load_scene
    from granval.scenes import scene_path
    from granval.studies.accuracy import CHEAPEST_COLUMNS, accuracy_plan_lines, cheapest_table
    path = tmp_path / "cheapest-within-5.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CHEAPEST_COLUMNS)
        w.writeheader()
        for r in cheapest_table(synthetic_table()):
            w.writerow({k: r.get(k, "") for k in CHEAPEST_COLUMNS})
    scene = load_scene(scene_path("channel_smooth.toml"), "ci")
    bench = tmp_path / "bench.csv"
    bench.write_text("scene,engine,workers,particles,steps,wall_s,particle_steps_per_s\n"
                     "channel-static,numba,1,1000,100,1,2e6\nchannel-history,numba,1,1000,100,1,1e6\n")
    lines = accuracy_plan_lines(scene, path, engine="numba", threads=1, ranks=1, bench=bench)
    static = next(line for line in lines if line.strip().startswith("static"))
    assert "k_n >= 10000, N >= 30: within 5 % at" in static and "h per simulated second on this machine" in static
    # the hours: this scene's run at k_n = 1e4, N = 30 (its particles x steps over the bench's 2e6 per second, and
    # the step and frame costs granval plan adds) per simulated second
    from granval.overrides import with_case
    from granval.physics import time_step
    from granval.studies.cost import estimate, read_bench, stages
    s = with_case(scene, dict(k_n=1e4, N=30, integrator="verlet", tangential="static"))
    run = stages(s, "numba", 1, 1)[-1]
    assert run.particle_steps == scene.particles.count * time_step(s).total_steps
    hours = estimate(run, read_bench(bench), str(bench)).seconds(run) / s.time.duration / 3600
    assert f"at {hours:.3g} h" in static and hours >= run.particle_steps / 2e6 / s.time.duration / 3600
    assert "no cheaper setting measured within 5 % (the reference)" in next(l for l in lines if "history" in l)
    other = load_scene(scene_path("curtain.toml"), "ci")
    assert "no measured setting for curtain" in accuracy_plan_lines(other, path, engine="numba", threads=1, ranks=1)[0]


def test_the_fig10_ladder_runs_both_models_on_the_tall_bed_with_replicas_and_liggghts_at_the_softest():
    m = matrix.load()
    x = m.expand("quick")
    assert x.soft_preset == "tall"
    assert x.soft_reference == "tall/channel_smooth-a60.r1.numba-static-kn1e5-N50.exit.json"
    names = {e.removesuffix(".exit.json") for e in [x.soft_reference, *x.soft_exits]}
    for k in (1, 2):
        for model in ("static", "history"):
            assert f"tall/channel_smooth-a60.r{k}.numba-{model}-kn1e5-N50" in names
            for kn in ("1e5", "3e4", "1e4", "5e3", "2e3"):
                assert f"tall/channel_smooth-a60.r{k}.numba-{model}-kn{kn}-N15" in names
        assert f"tall/channel_smooth-a60.r{k}.liggghts-history-kn2e3-N15" in names
        # the paper's integrator (RK2) for the static model at the reference's k_n and at the softest
        for kn in ("1e5", "2e3"):
            assert f"tall/channel_smooth-a60.r{k}.numba-static-kn{kn}-N15-rk2" in names
    assert len(names) == 2 * 16
    rk2 = x.runs["tall/channel_smooth-a60.r1.numba-static-kn2e3-N15-rk2"].command()
    assert rk2[rk2.index("--integrator") + 1] == "rk2" and rk2[rk2.index("--engine") + 1] == "numba"
    assert "--integrator" not in x.runs["tall/channel_smooth-a60.r1.numba-static-kn2e3-N15"].command()
    run = x.runs["tall/channel_smooth-a60.r2.liggghts-history-kn2e3-N15"]
    cmd = run.command()
    assert cmd[:4] == ["granval", "run", "scenes/channel_smooth.toml", "--preset"] and cmd[4] == "tall"
    for flag, value in (("--angle", "60"), ("--replica", "2"), ("--engine", "liggghts"), ("--tangential", "history"),
                        ("--stiffness", "2e3"), ("--steps-per-collision", "15")):
        assert cmd[cmd.index(flag) + 1] == value, flag
    assert cmd[cmd.index("--settled") + 1] == "runs/tall/channel_smooth-a60.r2.settled.h5"
    law = x.runs["tall/channel_smooth-a60.r1.numba-history-liggghtslaw-kn2e3-N15"].command()
    assert law[law.index("--variant") + 1] == "liggghts" and law[law.index("--engine") + 1] == "numba"
    # the tall bed holds the beads the ladder asks for and is twice quick's
    from granval.scene import load_scene
    from granval.scenes import scene_path
    assert load_scene(scene_path("channel_smooth.toml"), "tall").particles.count == 18000


def test_the_softened_presets_are_priced_in_flows_window_and_made_into_the_table():
    x = matrix.load().expand("flow")
    assert x.softening_prices == {"numba-static": "flow", "numba-history": "flow",
                                  "numba-static-kn1e4-N30": "quick", "numba-history-kn1e4-N30": "quick"}
    stats = set(x.softening_stats)
    for scene in ("channel_smooth", "channel_rough"):
        for k in (1, 2):
            for tag in ("numba-static-kn1e5-N50", "numba-history-kn1e5-N50", "numba-static", "numba-history",
                        "numba-static-kn1e4-N30", "numba-history-kn1e5-N15", "numba-static-rk2"):
                assert f"flow/{scene}.r{k}.{tag}.stats.json" in stats
    assert len(stats) == 2 * 2 * 15
    rk2 = x.runs["flow/channel_rough.r1.numba-static-rk2"].command()     # flow's own (k_n, N), the paper's integrator
    assert rk2[rk2.index("--integrator") + 1] == "rk2" and "--stiffness" not in rk2
    assert "numba-static-rk2" not in x.softening_prices                   # a ladder point, no published preset
    ref = x.runs["flow/channel_rough.r2.numba-history-kn1e5-N50"].command()
    for flag, value in (("--preset", "flow"), ("--tangential", "history"), ("--stiffness", "1e5"),
                        ("--steps-per-collision", "50"), ("--engine", "numba")):
        assert ref[ref.index(flag) + 1] == value, flag
    assert "--angle" not in ref            # Appendix A's case at the scene's own angle, its bed the same file
    assert x.runs["flow/channel_smooth.r1.numba-static"].bed.name == "channel_smooth.r1.settled.h5"
    rules = matrix.make_rules(x)
    assert "SOFTENING_TABLE := $(RUNS)/flow/softening-errors.csv" in rules
    assert "--price numba-static-kn1e4-N30=quick" in rules and "$(PIPELINE) cheapest-within $< --out $@" in rules
    assert "$(RUNS)/flow/figures/accuracy-cost-channel_rough.png:" in rules
    # ci and quick price nothing
    assert matrix.load().expand("ci").softening_stats == []


def test_the_pipeline_step_writes_the_softening_csv_and_the_cheapest_table(tmp_path, capsys):
    from granval.reports.pipeline import main
    paths = []
    for r in ladder():
        p = tmp_path / r["run"].split("/")[-1]
        p.write_text(json.dumps(r))
        paths.append(str(p))
    out = tmp_path / "softening-errors.csv"
    assert main(["softening-errors", *paths, "--price", "numba-static=flow", "--price", "numba-history=flow",
                 "--out", str(out)]) == 0
    with open(out, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert tuple(reader.fieldnames[:8]) == SOFTENING_COLUMNS[:8]
    flow = [r for r in rows if r["preset"] == "flow" and r["tangential"] == "static"]
    assert sorted(r["quantity"] for r in flow) == sorted(QUANTITIES)
    beta = next(r for r in flow if r["quantity"] == "beta")
    assert float(beta["error_percent"]) == pytest.approx(10.0) and float(beta["ci_low"]) < 10 < float(beta["ci_high"])
    assert "NOMINAL" in beta["cost_source"]           # no bench CSV: the nominal rate, labelled
    cheapest = tmp_path / "cheapest-within-5.csv"
    assert main(["cheapest-within", str(out), "--out", str(cheapest)]) == 0
    answer = {r["tangential"]: r for r in csv.DictReader(open(cheapest))}
    assert float(answer["static"]["normal_stiffness"]) == 1e4 and answer["static"]["within"] == "yes"
    assert float(answer["history"]["normal_stiffness"]) == 2e3 and answer["history"]["within"] == "yes"
    figure = tmp_path / "figures" / "accuracy-cost-channel_smooth.png"
    assert main(["accuracy-cost-figure", str(out), "--case", "channel_smooth", "--out", str(figure)]) == 0
    assert figure.stat().st_size > 10_000
    assert main(["accuracy-cost-figure", str(out), "--case", "curtain", "--out", str(figure)]) == 2
    assert "no rows of case 'curtain'" in capsys.readouterr().err
    assert main(["softening-errors", *paths, "--price", "bad", "--out", str(out)]) == 2
    assert "TAG=PRESET" in capsys.readouterr().err


def test_the_bed_height_is_the_surface_granval_drain_measures_h_c_on_not_the_bead_tops():
    """Fig. 10's bed beside H_c: the half-fraction surface of the channel (surface.py, the drain's measure), on a
    bed whose surface is 0.39-0.41 m, under a few beads in flight and a dense drag zone from 0.45 m."""
    from types import SimpleNamespace

    from granval.comparison.soft import bed_height
    rng = np.random.default_rng(3)
    d, width, depth = 0.003, 0.05, 0.02
    n_bed = int(0.55 * width * depth * 0.41 / (np.pi / 6 * d ** 3))
    frames, speeds = [], []
    for surface in (0.40, 0.39, 0.41):
        y = np.concatenate([rng.uniform(0.0, surface, n_bed), rng.uniform(surface, 0.45, 60),   # bed, flight
                            rng.uniform(0.45, 0.47, 2000)])                                      # the drag zone
        frames.append(np.column_stack([rng.uniform(0, width, len(y)), y, rng.uniform(0, depth, len(y))]))
        speeds.append(np.column_stack([np.zeros(len(y)), np.full(len(y), -0.1), np.zeros(len(y))]))
    n = len(frames[0])
    traj = SimpleNamespace(time=np.array([0.0, 1.0, 2.0]), position=np.array(frames), velocity=np.array(speeds),
                           radius=np.full(n, d / 2), fixed=np.zeros(n, bool), box_lo=np.array([0.0, -0.1, 0.0]),
                           box_hi=np.array([width, 0.88, depth]))
    scene = SimpleNamespace(drag=SimpleNamespace(lo=np.array([0.0, 0.45, 0.0])))
    bed = bed_height(traj, scene, 0.0, 0.5, (0.1, 0.3), depth)       # the frames from t = 0.5 s: 0.39, 0.41 m
    assert bed["bed_measure"] == "surface"
    assert bed["bed_low"] == pytest.approx(0.39, abs=d) and bed["bed_height"] == pytest.approx(0.40, abs=d)
    assert np.isnan(bed_height(traj, scene, 0.0, 0.5, None, depth)["bed_low"])      # no window, no bulk
