"""`granval matrix left`: what a preset's pipeline has done and what is left (granval.studies.left). A tiny run
matrix at the flow preset and a runs folder made up in tmp_path: a complete trajectory, a truncated one, an
unfinished one beside its Numba checkpoint, another run's checkpoint, LIGGGHTS and LAMMPS restart folders, a bed
whole and a bed damaged. Nothing is simulated: the statuses, the steps read from the files and the totals are
checked against the scenes' own step counts."""
import csv
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from granval import cli
from granval.matrix import load
from granval.overrides import settling_scene, with_angle, with_depth, with_model, with_replica
from granval.physics import time_step
from granval.protocol.bed import save_state
from granval.scene import SceneError, load_scene
from granval.scenes import scene_path
from granval.solver.checkpoint import save_checkpoint
from granval.studies import left as L
from granval.studies.cost import estimate, read_bench, stages
from synthetic import write_motion

# one Appendix A case on two replicas and four models; Fig. 2's at one angle; the curtain run, whose scene has no
# flow preset
MATRIX = """
[labels]
"numba-static" = "Numba, static"

[appendix_a]
replicas = [1, 2]
tags = ["numba-static", "numba-history", "liggghts-history", "lammps-static"]
pairs = []

[[appendix_a.cases]]
scene = "channel_smooth"
label = "smooth-walled channel"

[rose_tanaka]
scene = "channel_smooth"
angles = [45]
tag = "numba-static"

[curtain]
scene = "curtain"
tag = "numba-static"

[kn_study]
scene = "curtain"
depth = 3
presets = {}

[soft]
scene = "channel_smooth"
presets = {}
"""


def bed_of(replica: int, angle=None):
    """The bed's scene built here as `granval settle` builds it (not through studies/left.py)."""
    return with_angle(with_replica(load_scene(scene_path("channel_smooth.toml"), "flow"), replica), angle)


def scene_of(replica: int, tag: str, angle=None):
    """The run's scene built here as `granval run` builds it."""
    return with_model(bed_of(replica, angle), tangential=tag.split("-")[1])


def checkpoint_at(path: Path, step: int, *, scene, frames: int, dt=None):
    """A Numba checkpoint (solver/checkpoint.py's writer) at `step`, of `scene`'s dt unless `dt` is given."""
    ts = time_step(scene)
    a = np.zeros((2, 3))
    state = SimpleNamespace(x=a, v=a, w=a, image=np.zeros((2, 3), np.int32), force=a, torque=a, x_built=a,
                            wall_shear=np.zeros((2, 1, 3)), budget=np.zeros(3), removed=np.zeros(2, bool), step=step,
                            rebuilds=0,
                            nbr=(np.zeros(3, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))))
    meta = dict(scene_sha256="x", solver="x", particles=scene.particles.count, dt=dt or ts.dt,
                steps_per_frame=ts.steps_per_frame, frames=frames, frames_crc32=0, guard=[0.0, 0.0])
    save_checkpoint(path, meta, state)


def restart_folder(out: Path, engine: str, steps: list[int], *, scene, with_resume=True):
    """An external engine's RUN.h5.ENGINE/ (granval/external.py): its resume file and restart.<step> files."""
    folder = out.with_name(out.name + "." + engine)
    folder.mkdir()
    ts = time_step(scene)
    if with_resume:
        (folder / "granval-resume.json").write_text(json.dumps(dict(scene_sha256="x", ranks=1, segment_frames=5,
                                                                    dt=ts.dt, steps=ts.total_steps)))
    for step in steps:
        (folder / f"restart.{step}").write_bytes(b"LIGGGHTS restart")
    (folder / "frames.0.dump").write_text("ITEM: TIMESTEP\n0\n")


def trajectory(out: Path, *, complete=True):
    """A small H5MD run through the trajectory writer (tests/synthetic.py); `complete=False`: left unfinished."""
    t = np.arange(3) / 30.0
    x = np.zeros((3, 2, 3)) + np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    if complete:
        return write_motion(out, t, x, radius=[1e-3, 1e-3])
    from granval.trajectory import TrajectoryWriter
    w = TrajectoryWriter(out, radius=[1e-3, 1e-3], mass=[1e-5, 1e-5], fixed=[False, False], box_lo=np.zeros(3),
                         box_hi=np.zeros(3), periodic=(False, False, False), attrs={})
    w.append(0, 0.0, position=x[0], image=np.zeros((2, 3), int), velocity=x[0], angular_velocity=x[0],
             kinetic_energy=0.0)
    w.close_incomplete(out, "stopped")
    return out


def bed(path: Path):
    n = 4
    state = dict(position=np.random.default_rng(1).random((n, 3)), velocity=np.zeros((n, 3)),
                 angular_velocity=np.zeros((n, 3)), radius=np.full(n, 1e-3), fixed=np.zeros(n, bool), time=0.5,
                 max_speed=1e-3, rested=True)
    save_state(path, state, dict(scene="x", preset="flow", key="x"))


@pytest.fixture
def fake(tmp_path, monkeypatch):
    """The tiny matrix and its runs folder runs/flow, each file written as the project's writers write it."""
    monkeypatch.chdir(tmp_path)          # no reports/build/bench.csv here: plan's nominal rate
    matrix = tmp_path / "matrix.toml"
    matrix.write_text(MATRIX)
    runs = tmp_path / "runs" / "flow"
    runs.mkdir(parents=True)
    bed(runs / "channel_smooth.r1.settled.h5")
    (runs / "channel_smooth.r2.settled.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)   # damaged
    trajectory(runs / "channel_smooth.r1.numba-static.h5")
    cut = trajectory(runs / "channel_smooth.r1.numba-history.h5")
    data = cut.read_bytes()
    cut.write_bytes(data[: len(data) // 2])                 # truncated: no checkpoint beside it
    trajectory(runs / "channel_smooth.r2.numba-static.h5", complete=False)
    checkpoint_at(runs / "channel_smooth.r2.numba-static.h5.checkpoint", 30000,
                  scene=scene_of(2, "numba-static"), frames=13)
    checkpoint_at(runs / "channel_smooth.r2.numba-history.h5.checkpoint", 5000, scene=scene_of(2, "numba-history"),
                  frames=2, dt=1e-9)                        # another run's: the run starts over
    restart_folder(runs / "channel_smooth.r1.liggghts-history.h5", "liggghts", [1000, 2000],
                   scene=scene_of(1, "liggghts-history"))
    (runs / "channel_smooth.r1.liggghts-history.h5.lock").write_text("pid=1 host=elsewhere since=now\n")
    restart_folder(runs / "channel_smooth.r2.liggghts-history.h5", "liggghts", [],
                   scene=scene_of(2, "liggghts-history"))
    restart_folder(runs / "channel_smooth.r2.lammps-static.h5", "lammps", [700],
                   scene=scene_of(2, "lammps-static"))
    return SimpleNamespace(matrix=matrix, runs=runs, x=load(matrix).expand("flow"))


EXPECTED = {   # run -> (status, steps done: None for all of them)
    "channel_smooth.r1.settled": ("done", None),
    "channel_smooth.r1.numba-static": ("done", None),
    "channel_smooth.r1.numba-history": ("not started", 0),
    "channel_smooth.r1.liggghts-history": ("partial", 2000),
    "channel_smooth.r1.lammps-static": ("not started", 0),
    "channel_smooth.r2.settled": ("not started", 0),
    "channel_smooth.r2.numba-static": ("partial", 30000),
    "channel_smooth.r2.numba-history": ("not started", 0),
    "channel_smooth.r2.liggghts-history": ("not started", 0),
    "channel_smooth.r2.lammps-static": ("partial", 700),
    "channel_smooth-a45.r1.settled": ("not started", 0),
    "channel_smooth-a45.r1.numba-static": ("not started", 0),
    "curtain.r1.settled": ("cannot run", 0),
    "curtain.r1.numba-static": ("cannot run", 0),
}


def test_each_run_and_bed_is_done_partial_or_not_started_with_the_steps_its_files_hold(fake):
    table = L.left(fake.x, fake.runs)
    assert [r.run for r in table] == list(EXPECTED)       # every bed before its first run, in the matrix's order
    rows = {r.run: r for r in table}
    for name, (status, done) in EXPECTED.items():
        r = rows[name]
        assert r.status == status, (name, r)
        if status == "cannot run":
            assert "--preset 'flow'" in r.note and r.steps_total == 0
            continue
        case, rest = name.split(".r", 1)
        replica, tag = int(rest.split(".")[0]), rest.split(".", 1)[1]
        angle = 45.0 if case.endswith("-a45") else None
        if tag == "settled":
            scene = bed_of(replica, angle)
            total, particles = time_step(settling_scene(scene)).total_steps, scene.particles.count
            assert r.bed and r.engine == "numba"
        else:
            scene = scene_of(replica, tag, angle)
            total, particles = time_step(scene).total_steps, scene.particles.count
            assert r.engine == tag.split("-")[0] and not r.bed
        assert r.steps_total == total
        assert r.steps_done == (total if done is None else done)
        assert r.particle_steps_left == particles * (total - r.steps_done)
        assert (r.hours_left == 0.0) == (status == "done")
        assert r.study == ("rose_tanaka" if angle else "appendix_a")
    # what each status says of the files it did not take
    assert "not a run" in rows["channel_smooth.r1.numba-history"].note      # the reader's word on the cut file
    assert "incomplete" in rows["channel_smooth.r2.numba-static"].note      # resumed from its checkpoint
    assert "another run's" in rows["channel_smooth.r2.numba-history"].note
    assert "no restart file" in rows["channel_smooth.r2.liggghts-history"].note
    assert "a process may be running it" in rows["channel_smooth.r1.liggghts-history"].note
    assert "settles again" in rows["channel_smooth.r2.settled"].note
    assert "3 frames" in rows["channel_smooth.r1.numba-static"].note   # the fake run is not the matrix's length
    # without a bench the rate is plan's nominal one, labelled so; a partial run costs its rest only
    assert all("NOMINAL" in r.rate_label for r in table if r.status != "cannot run")
    partial, whole = rows["channel_smooth.r2.numba-static"], rows["channel_smooth.r1.numba-history"]
    assert partial.hours_left < whole.hours_left


def test_the_totals_add_the_rows_per_study_and_overall(fake):
    table = L.left(fake.x, fake.runs)
    totals = dict(L.totals(table, cores=2))
    assert list(totals) == ["appendix_a", "rose_tanaka", "curtain", "all"]
    a = totals["appendix_a"]
    assert a["runs"] == {"done": 1, "partial": 3, "not started": 4, "cannot run": 0}
    assert a["beds"] == {"done": 1, "partial": 0, "not started": 1, "cannot run": 0}
    assert totals["rose_tanaka"]["runs"]["not started"] == totals["rose_tanaka"]["beds"]["not started"] == 1
    assert totals["curtain"]["runs"]["cannot run"] == totals["curtain"]["beds"]["cannot run"] == 1
    assert totals["curtain"]["particle_steps_left"] == 0 and not totals["curtain"]["capped"]
    steps = sum(r.particle_steps_left for r in table)
    core_h = sum(r.seconds_left for r in table) / 3600.0     # one worker each
    assert totals["all"]["particle_steps_left"] == steps > 0
    assert totals["all"]["core_hours_left"] == pytest.approx(core_h)
    assert totals["all"]["wall_hours_left"] == pytest.approx(max(core_h / 2, max(r.hours_left for r in table)))
    assert totals["all"]["capped"]                          # a bed left: its settling cap, an upper bound
    text = L.lines(table, cores=2)
    assert text[-1].startswith("total: runs 1 done, 3 partial, 5 not started, 1 cannot run; beds 1 done, 0 partial, "
                               "2 not started, 1 cannot run;")
    assert f"{steps:.3e} particle-steps" in text[-1] and "on 2 cores at best" in text[-1]


def test_a_run_is_priced_from_its_opened_bed_not_a_settling_at_its_own_model(tmp_path):
    """A run starts from a bed the scene's own model settled: its k_n = 0.5 N/m (ci's Fig. 9 study) is priced at
    its own steps alone, not with a settling at that k_n (which its bed never goes through)."""
    matrix = tmp_path / "matrix.toml"
    matrix.write_text(MATRIX.replace('presets = {}\n\n[soft]', 'presets = { ci = ["numba-static-kn0.5"] }\n\n[soft]'))
    (tmp_path / "ci").mkdir()
    rows = {r.run: r for r in L.left(load(matrix).expand("ci"), tmp_path / "ci")}
    soft = rows["curtain-d3.r1.numba-static-kn0.5"]
    scene = with_model(with_depth(load_scene(scene_path("curtain.toml"), "ci"), 3.0), tangential="static",
                       stiffness=0.5)
    settle = [stage for stage in stages(scene, "numba", 1) if stage.name == "settle"]
    assert settle and settle[0].steps > 0                  # a scene of its own would settle first: not priced here
    assert (soft.study, soft.status) == ("kn_study", "not started")
    assert soft.steps_total == time_step(scene).total_steps
    assert soft.particle_steps_left == scene.particles.count * soft.steps_total
    assert not [r for r in rows.values() if r.status == "cannot run"]


def test_the_wall_hours_are_never_under_the_longest_run_left():
    """Two cores do not halve one long run: the wall time is the longest run where it outlasts the rest spread."""
    long = L.Left("a", "s", "numba", "not started", 0, 10, 100, 10 * 3600.0, 1, "NOMINAL")
    short = L.Left("b", "s", "numba", "partial", 5, 10, 50, 2 * 3600.0, 1, "NOMINAL")
    totals = dict(L.totals([long, short], cores=2))["all"]
    assert totals["core_hours_left"] == pytest.approx(12.0)
    assert totals["wall_hours_left"] == pytest.approx(10.0)             # not 12 / 2
    two = L.Left("c", "s", "liggghts", "not started", 0, 10, 100, 3 * 3600.0, 2, "NOMINAL")   # 2 ranks
    totals = dict(L.totals([two, short, short], cores=2))["all"]
    assert totals["core_hours_left"] == pytest.approx(6.0 + 4.0)
    assert totals["wall_hours_left"] == pytest.approx(5.0)


def test_a_bench_gives_the_measured_rate_of_the_runs_engine(fake, tmp_path):
    bench = tmp_path / "bench.csv"
    bench.write_text("scene,engine,workers,particles,steps,wall_s,particle_steps_per_s,repeats,note\n"
                     "channel-static,numba,1,1000,100,1,2e7,1,\nchannel-history,liggghts,1,1000,100,1,4e6,1,\n")
    table = {r.run: r for r in L.left(fake.x, fake.runs, bench=bench)}
    static = table["channel_smooth.r2.numba-static"]
    assert static.rate_label.startswith("bench row channel-static, numba, 1 thread of")
    assert table["channel_smooth.r1.liggghts-history"].rate_label.startswith("bench row channel-history, liggghts")
    assert "NOMINAL" in table["channel_smooth.r1.lammps-static"].rate_label     # no lammps rows: nominal
    # the rest of the run priced by plan's estimate (studies/cost.py) at the row's rate, not the nominal 5 M
    stage = stages(scene_of(2, "numba-static"), "numba", 1)[-1]
    assert estimate(stage, read_bench(bench), str(bench)).rate == 2e7
    assert static.particle_steps_left == stage.particles * (stage.steps - 30000)
    assert static.particle_steps_left / 2e7 <= static.seconds_left
    nominal = {r.run: r for r in L.left(fake.x, fake.runs)}["channel_smooth.r2.numba-static"]
    assert static.seconds_left < nominal.seconds_left


def test_the_command_prints_the_table_and_writes_its_csv(fake, tmp_path, capsys):
    out = tmp_path / "left.csv"
    assert cli.main(["matrix", "left", "--preset", "flow", "--matrix", str(fake.matrix), "--runs-dir",
                     str(fake.runs), "--csv", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("channel_smooth.r1.settled ") and " done " in printed[0]
    assert any(line.startswith("channel_smooth.r1.liggghts-history ") and " partial " in line
               and "2000/" in line for line in printed)
    assert printed[-2].startswith("total: runs 1 done, 3 partial")
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == L.COLUMNS == ("run", "study", "engine", "status", "steps_done", "steps_total",
                                          "particle_steps_left", "hours_left", "rate_label")
    assert [(r["run"], r["status"]) for r in rows] == [(k, v[0]) for k, v in EXPECTED.items()]
    lammps = next(r for r in rows if r["run"] == "channel_smooth.r2.lammps-static")
    assert (lammps["engine"], lammps["steps_done"]) == ("lammps", "700")
    assert "NOMINAL" in lammps["rate_label"] and float(lammps["hours_left"]) > 0


@pytest.mark.parametrize("argv, field", [
    (["--preset", "nonsense"], "--preset"),
    (["--preset", "flow", "--runs-dir", "no/such/folder"], "--runs-dir"),
    (["--preset", "flow", "--np", "0"], "--np"),
])
def test_a_bad_preset_or_runs_folder_is_one_line_naming_it(fake, tmp_path, capsys, argv, field):
    argv = ["matrix", "left", "--matrix", str(fake.matrix)] + argv
    if "--runs-dir" not in argv:
        argv += ["--runs-dir", str(fake.runs)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("granval: error:") and field in err


def test_the_library_refuses_a_preset_no_scene_has():
    x = load().expand("nonsense")
    with pytest.raises(SceneError, match="--preset 'nonsense'"):
        L.left(x, Path("."))
