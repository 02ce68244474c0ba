"""`granval plan`: the particle-steps a run takes (as a real run takes them) and its time from the bench's rates."""
from pathlib import Path

import pytest

from granval import cli
from granval.studies.bench import write_csv
from granval.studies.cost import estimate, read_bench, stages
from granval.overrides import settling_scene
from granval.scene import load_scene
from granval.physics import time_step
from granval.trajectory import read_trajectory
from tiny_preset import TINY

ROOT = Path(__file__).parents[2]

# the make pipeline test's bed with 100 beads, stopped after 0.05 s of settling (still falling: the settling runs to
# its cap) and run for 0.03 s: a short real ci-like run whose every step is counted
SHORT = (TINY.format(x_hi=0.025).replace("[presets.tiny]", "[presets.short]")
         .replace("sample.count = 300", "sample.count = 100").replace("time.duration = 0.25", "time.duration = 0.03")
         .replace("settle.duration = 0.5 ", "settle.duration = 0.05 "))


@pytest.fixture
def short_scene(tmp_path):
    path = tmp_path / "channel_smooth.toml"
    path.write_text((ROOT / "scenes/channel_smooth.toml").read_text() + SHORT)
    return path


def test_the_planned_particle_steps_are_the_ones_a_run_takes(short_scene, tmp_path, capsys):
    scene = load_scene(short_scene, "short")
    settle, run = stages(scene, "numba", threads=1)
    out = tmp_path / "run.h5"
    assert cli.main(["run", str(short_scene), "--preset", "short", "--out", str(out), "--quiet",
                     "--states", str(tmp_path / "states"), "--allow-moving-bed"]) == 0
    traj = read_trajectory(out)
    # the run: its particles and the step of its last frame (the steps it took), as recorded
    assert run.particles == traj.position.shape[1] == 100
    assert run.steps == int(traj.step[-1]) == traj.attrs["steps"]
    assert run.particle_steps == 100 * int(traj.step[-1])
    # the settling ran to its cap (the bed still falling): its time over its dt is the planned step count
    assert not traj.attrs["settled_at_rest"]
    dt_settle = time_step(settling_scene(scene)).dt
    assert settle.steps == round(traj.attrs["settled_time"] / dt_settle) and settle.particles == 100
    assert dt_settle != traj.attrs["dt"]   # settling has its own e, so its own tau and dt: not the run's steps
    # LIGGGHTS steps the same dt and frames; the settling stays in the Numba engine
    lig_settle, lig_run = stages(scene, "liggghts", threads=1, ranks=4)
    assert (lig_settle.engine, lig_settle.workers, lig_settle.steps) == ("numba", 1, settle.steps)
    assert (lig_run.engine, lig_run.workers, lig_run.steps) == ("liggghts", 4, run.steps)
    capsys.readouterr()
    assert cli.main(["plan", str(short_scene), "--preset", "short", "--bench", str(tmp_path / "none.csv")]) == 2
    assert cli.main(["plan", str(short_scene), "--preset", "short", "--threads", "1"]) == 0
    text = capsys.readouterr().out
    assert f"100 particles x {run.steps} steps = {run.particle_steps:.3e} particle-steps" in text
    assert f"at most 100 particles x {settle.steps} steps" in text


# as granval bench writes them (write_csv), with rows the plan must not use; slow rates, so the short scene's
# times are seconds, not fractions of one
ROWS = [
    dict(scene="bed-static", engine="numba", workers=1, particle_steps_per_s=6.0e4),
    dict(scene="bed-history", engine="numba", workers=1, particle_steps_per_s=4.0e4),
    dict(scene="channel-static", engine="numba", workers=1, particle_steps_per_s=5.0e4),
    dict(scene="channel-static", engine="numba", workers=2, particle_steps_per_s=9.0e4),
    dict(scene="channel-static", engine="liggghts", workers=1, particle_steps_per_s=3.0e4),
    dict(scene="channel-static", engine="liggghts", workers=2, particle_steps_per_s=5.5e4),
    dict(scene="bed-static-drag", engine="numba", workers=1, particle_steps_per_s=1.0e3),
    dict(scene="size-100k", engine="numba", workers=1, particle_steps_per_s=1.0e3),
    dict(scene="profile:bed-static:pair_pass", engine="numba", workers=1, particle_steps_per_s=1.0e3),
    dict(scene="compile-cold", engine="numba", workers=2, particle_steps_per_s=1.0e3),
]


def test_the_time_is_particle_steps_over_the_closest_bench_rate(short_scene, tmp_path, capsys):
    csv_path = tmp_path / "bench.csv"
    write_csv([dict(r, particles=10000, steps=2000, wall_s=1.0, repeats=3, note="") for r in ROWS], csv_path)
    rows = read_bench(csv_path)
    scene = load_scene(short_scene, "short")        # settles with history, runs with static friction
    settle, run = stages(scene, "numba", threads=1)
    assert (settle.kind, run.kind) == ("bed-history", "channel-static")
    e = estimate(settle, rows, str(csv_path))
    assert e.rate == 4.0e4 and "bed-history" in e.source
    # particle-steps at the rate, and the fixed costs of its steps (no cost rows here: the defaults); no frames
    assert settle.frames == 0
    assert e.seconds(settle) == pytest.approx(settle.particle_steps / 4.0e4 + settle.steps * e.step_s)
    assert estimate(run, rows, "").rate == 5.0e4
    assert estimate(stages(scene, "numba", threads=2)[1], rows, "").rate == 9.0e4
    lig = stages(scene, "liggghts", threads=1, ranks=2)[1]
    e = estimate(lig, rows, "")
    assert e.seconds(lig) == pytest.approx(lig.particle_steps / 5.5e4 + lig.steps * e.step_s + e.run_s
                                           + lig.frames * (e.frame_s[0] + e.frame_s[1] * lig.particles))
    many = stages(scene, "liggghts", threads=1, ranks=8)[1]     # not measured: 2 ranks scaled, said so
    e = estimate(many, rows, "")
    assert e.rate == pytest.approx(4 * 5.5e4) and "ideal scaling" in e.source
    # the command prints the rows it used and the total
    assert cli.main(["plan", str(short_scene), "--preset", "short", "--engine", "liggghts", "--ranks", "2",
                     "--threads", "1", "--bench", str(csv_path)]) == 0
    text = capsys.readouterr().out
    assert "bench row bed-history, numba, 1 thread" in text and "bench row channel-static, liggghts, 2 ranks" in text
    total = estimate(settle, rows, "").seconds(settle) + estimate(lig, rows, "").seconds(lig)
    assert total > settle.particle_steps / 4.0e4 + lig.particle_steps / 5.5e4
    assert total > 5 and f"~{total:.0f} s on this machine" in text


def test_without_a_bench_the_rate_is_nominal_and_said_so(short_scene, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)                     # no reports/build/bench.csv here
    assert cli.main(["plan", str(short_scene), "--preset", "short", "--threads", "1"]) == 0
    text = capsys.readouterr().out
    assert "NOMINAL 5 M per worker, not measured: no bench CSV at reports/build/bench.csv" in text


@pytest.mark.parametrize("args, named", [
    (["--bench", "missing.csv"], "--bench missing.csv: cannot be read"),
    (["--bench", "accuracy.csv"], "not a bench CSV of granval bench: it has no column 'scene'"),
    (["--bench", "broken.csv"], "line 2: workers 'two'"),
    (["--threads", "0"], "--threads"),
    (["--ranks", "1.5"], "--ranks"),
    (["--engine", "mercury"], "--engine"),          # no such engine (numba, liggghts and lammps are)
])
def test_plan_errors_are_one_line(short_scene, tmp_path, monkeypatch, capsys, args, named):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "accuracy.csv").write_text("case,n,error\nx,50,0.1\n")
    (tmp_path / "broken.csv").write_text("scene,engine,workers,particle_steps_per_s\nbed-static,numba,two,1e6\n")
    try:
        code = cli.main(["plan", str(short_scene), "--preset", "short", *args])
    except SystemExit as exit_:            # argparse's own one-line error
        code = exit_.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and named in lines[0], err


def test_make_paper_prints_the_cost_first(tmp_path):
    """`make paper` starts with `make paper-plan`: each case's cost in every engine, days at the bench's rates
    (LAMMPS, with no row in this bench, at the labelled nominal rate, on LAMMPS_NP ranks)."""
    import subprocess
    import sys
    csv_path = tmp_path / "bench.csv"
    write_csv([dict(r, particles=10000, steps=2000, wall_s=1.0, repeats=3, note="") for r in ROWS], csv_path)
    done = subprocess.run(["make", "-s", "-C", str(ROOT), "paper-plan", f"BENCH={csv_path}", "LIGGGHTS_NP=2",
                           "LAMMPS_NP=3", "NUMBA_NUM_THREADS=1", f"GRANVAL={sys.executable} -m granval.cli"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out = done.stdout
    for case in ("channel_smooth", "channel_rough"):
        assert f"cost of scenes/{case}.toml at preset paper (numba, 1 thread)" in out
    assert out.count("(liggghts, 1 thread, 2 ranks)") == 2 and "bench row channel-static, liggghts, 2 ranks" in out
    assert out.count("(lammps, 1 thread, 3 ranks)") == 2 and "NOMINAL 5 M per worker, not measured: no lammps rows" in out
    assert out.count(" days on this machine") == 6          # at these slow rates (the settling's): days, each
    assert "make paper settles 3 x 3 beds" in out


# --- the plan's time against measured runs: particle-steps at the bench's rate, a cost per step and per frame ---

def _measured_bench(tmp_path, lattice_count: int):
    """A bench CSV measured here and now by granval bench's own functions: the step-cost and frame-cost rows
    (`cost_rows`) and the particle-step rate of a `lattice_count`-bead lattice at rest (`interleaved_rates`, as the
    bench measures its bed-* rows; the bench bed itself takes minutes to settle)."""
    import numba

    from granval.overrides import timed
    from granval.studies.bench import cost_rows, interleaved_rates, lattice_scene
    threads = numba.get_num_threads()
    rows = cost_rows(steps=10000, frames=200, counts=(4, 1000), repeats=3)
    lattice = lattice_scene(lattice_count, steps_per_frame=200, frames=1)
    wall, rate, _ = interleaved_rates(timed(lattice, 200), 200, [threads], [], 3)["numba", threads]
    for kind in ("bed-history", "channel-history"):
        rows.append(dict(scene=kind, engine="numba", workers=threads, particles=lattice_count, steps=100,
                         wall_s=wall, particle_steps_per_s=rate, repeats=1, note="the test's lattice"))
    path = tmp_path / "bench.csv"
    write_csv(rows, path)
    return path, threads


def _plan_and_run(scene, bench, threads, tmp_path):
    import time

    from granval.solver.engine import run_scene
    from granval.studies.cost import run_seconds
    planned = run_seconds(scene, engine="numba", threads=threads, bench=bench)
    walls = []
    for _ in range(3):                    # the median of three: the machine's two cores are shared
        t0 = time.perf_counter()
        meta = run_scene(scene, tmp_path / "measured.h5", progress=False, say=lambda *a: None)
        walls.append(time.perf_counter() - t0 - meta["compile_seconds"])
    return planned, sorted(walls)[1]


def test_the_plan_is_within_2x_of_a_run_of_4_beads_and_of_10000(tmp_path, capsys):
    """A 4-bead run (20,000 steps, 11 frames: the step's fixed cost is its time; particle-steps alone would put it
    at a few ms) and a 10,000-bead run (400 steps, 11 frames: particle-steps are its time): the plan's time is
    within 2x of the measured one (the frame loop and the H5MD written at the end; not the compile)."""
    import numba

    from granval.studies.cost import estimate as estimate_of
    keep = numba.get_num_threads()
    numba.set_num_threads(1)              # one thread, bench and runs alike: two would share two busy cores
    try:
        bench, threads = _measured_bench(tmp_path, 10000)
        ratios = _compare(bench, threads, tmp_path, estimate_of)
    finally:
        numba.set_num_threads(keep)
    with capsys.disabled():
        print(f"\nplan / measured: {ratios}")


def _compare(bench, threads, tmp_path, estimate_of):
    from granval.studies.bench import lattice_scene
    ratios = {}
    for name, scene in (("4 beads", lattice_scene(4, steps_per_frame=2000, frames=10)),
                        ("10000 beads", lattice_scene(10000, steps_per_frame=40, frames=10))):
        planned, measured = _plan_and_run(scene, bench, threads, tmp_path)
        ratios[name] = planned / measured
        run = stages(scene, "numba", threads)[-1]
        e = estimate_of(run, read_bench(bench), str(bench))
        print(f"{name}: planned {planned:.3f} s, measured {measured:.3f} s, ratio {planned / measured:.2f}; "
              f"particle-steps alone {run.particle_steps / e.rate:.3f} s")
        assert 0.5 <= planned / measured <= 2.0, (name, planned, measured)
        if name == "4 beads":          # the old plan (particle-steps alone) was far short: this one is not
            assert run.particle_steps / e.rate < 0.25 * measured
    return ratios


def test_without_cost_rows_the_defaults_are_used_and_said_so(short_scene, tmp_path, capsys):
    from granval.studies.cost import DEFAULT_FRAME_S, DEFAULT_RUN_S, DEFAULT_STEP_S
    csv_path = tmp_path / "bench.csv"
    write_csv([dict(r, particles=10000, steps=2000, wall_s=1.0, repeats=3, note="") for r in ROWS], csv_path)
    scene = load_scene(short_scene, "short")
    run = stages(scene, "numba", threads=1)[-1]
    e = estimate(run, read_bench(csv_path), str(csv_path))
    assert (e.step_s, e.frame_s) == (DEFAULT_STEP_S, DEFAULT_FRAME_S) and "DEFAULT costs" in e.costs
    assert run.frames == time_step(scene).frames + 1
    assert e.seconds(run) == pytest.approx(run.particle_steps / 5.0e4 + run.steps * DEFAULT_STEP_S + DEFAULT_RUN_S
                                           + run.frames * (DEFAULT_FRAME_S[0] + DEFAULT_FRAME_S[1] * 100))
    rows = [dict(r, particles=10000, steps=2000, wall_s=1.0, repeats=3, note="") for r in ROWS] + [
        dict(scene="step-cost", engine="numba", workers=1, particles=4, steps=1000, wall_s=0.05,
             particle_steps_per_s=8e4, repeats=1, note=""),
        dict(scene="run-cost", engine="numba", workers=1, particles=4, steps=1, wall_s=0.25,
             particle_steps_per_s=8e4, repeats=1, note=""),
        dict(scene="frame-cost", engine="numba", workers=1, particles=4, steps=100, wall_s=0.5,
             particle_steps_per_s=1.0, repeats=1, note=""),
        dict(scene="frame-cost", engine="numba", workers=1, particles=1004, steps=100, wall_s=1.5,
             particle_steps_per_s=1.0, repeats=1, note="")]
    write_csv(rows, csv_path)
    e = estimate(run, read_bench(csv_path), str(csv_path))
    assert e.step_s == pytest.approx(5e-5) and e.frame_s == pytest.approx((0.005 - 4e-5, 1e-5))
    assert e.run_s == 0.25 and "run-cost" in e.costs
    assert cli.main(["plan", str(short_scene), "--preset", "short", "--threads", "1", "--bench", str(csv_path)]) == 0
    assert "us a step" in capsys.readouterr().out


def test_a_run_off_its_plan_says_so_after_its_first_minute():
    """watch_rate on a clock it is given: a run 5x slower than planned is said in one line, one on plan is not."""

    from granval.studies.cost import watch_rate
    for speed, expect in ((0.2, "5x slower than planned"), (1.0, None), (4.0, "0.25x faster")):
        now = [0.0]

        def sleep(seconds):
            now[0] += seconds

        def progress(speed=speed):
            return int(now[0] * speed)       # frames done: the plan is 1 frame a second
        said = []
        t = watch_rate(progress, planned_s=1000.0, total=1000, after=60.0, say=said.append, clock=lambda: now[0],
                       sleep=sleep)
        t.join(timeout=60)
        assert not t.is_alive()
        if expect is None:
            assert said == [] and t.said is None
        else:
            assert len(said) == 1 and expect in said[0] and "\n" not in said[0], said
            assert now[0] >= 60.0                  # said after the first minute, not before


def test_granval_run_says_when_it_runs_far_off_its_plan(tmp_path):
    """A run planned from a bench 1000x faster than this machine (reports/build/bench.csv where it runs): after its
    first "minute" (GRANVAL_RATE_CHECK_AFTER shortens it) it says in one line that it is slower than planned,
    and ends as it would have."""
    import os
    import subprocess
    import sys
    from test_robust_claim import four_beads
    scene = four_beads(tmp_path, duration=0.1)
    fast = [dict(scene="channel-history", engine="numba", workers=w, particles=4, steps=1, wall_s=1e-9,
                 particle_steps_per_s=1e12, repeats=1, note="") for w in (1, 2)] + [
        dict(scene="step-cost", engine="numba", workers=1, particles=4, steps=1000, wall_s=1e-8,
             particle_steps_per_s=1e12, repeats=1, note=""),
        dict(scene="run-cost", engine="numba", workers=1, particles=4, steps=1, wall_s=1e-6,
             particle_steps_per_s=1e12, repeats=1, note=""),
        dict(scene="frame-cost", engine="numba", workers=1, particles=4, steps=100, wall_s=1e-6,
             particle_steps_per_s=1e12, repeats=1, note="")]
    write_csv(fast, tmp_path / "reports/build/bench.csv")
    done = subprocess.run([sys.executable, "-m", "granval.cli", "run", str(scene), "--out", "R.h5", "--quiet"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300,
                          env=dict(os.environ, GRANVAL_RATE_CHECK_AFTER="0.3"))
    assert done.returncode == 0, done.stderr
    notes = [line for line in done.stderr.splitlines() if "than planned" in line]
    assert len(notes) == 1 and notes[0].startswith("granval: note: the run is ") and "x slower than planned" in \
        notes[0], done.stderr
    assert done.stdout.startswith("wrote R.h5")
