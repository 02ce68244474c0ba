"""`granval plan --engine lammps`: a LAMMPS run's particle-steps and its time, from the bench's `lammps` rows (MPI
ranks; the `lammps-omp` rows are threads of one process and not used) where it has them, else the labelled nominal
rate, as for LIGGGHTS."""
import pytest

from granval import cli
from granval.external import NOMINAL_RATE
from granval.scene import load_scene
from granval.scenes import scene_path
from granval.studies.bench import write_csv
from granval.studies.cost import estimate, read_bench, stages

ROWS = [
    dict(scene="channel-static", engine="numba", workers=1, particle_steps_per_s=5.0e5),
    dict(scene="channel-history", engine="liggghts", workers=1, particle_steps_per_s=3.0e5),
    dict(scene="bed-history", engine="lammps", workers=1, particle_steps_per_s=9.0e5),
    dict(scene="channel-history", engine="lammps", workers=1, particle_steps_per_s=8.0e5),
    dict(scene="channel-history", engine="lammps-omp", workers=2, particle_steps_per_s=4.0e7),
]


@pytest.fixture(scope="module")
def scene():
    return load_scene(scene_path("channel_smooth.toml"), "ci")


def bench(tmp_path, rows):
    path = tmp_path / "bench.csv"
    write_csv([dict(r, particles=1500, steps=1000, wall_s=1.0, repeats=3, note="") for r in rows], path)
    return path


def test_a_lammps_run_takes_the_bench_lammps_rate_on_its_ranks(scene, tmp_path):
    rows = read_bench(bench(tmp_path, ROWS))
    settle, run = stages(scene, "lammps", threads=1, ranks=2)
    assert (settle.engine, run.engine, run.workers) == ("numba", "lammps", 2)     # the bed settles in Numba
    assert run.steps == stages(scene, "numba", threads=1)[-1].steps               # the same dt and frames
    est = estimate(run, rows, "bench.csv")
    # the channel row of the same tangential model, on 1 rank, scaled to 2 (ideal: a lower bound); not lammps-omp
    assert est.rate == pytest.approx(2 * 8.0e5)
    assert "bench row channel-history, lammps, 1 rank of bench.csv, scaled to 2" in est.source


def test_without_lammps_rows_the_rate_is_the_labelled_nominal_one(scene, tmp_path, capsys):
    path = bench(tmp_path, [r for r in ROWS if not r["engine"].startswith("lammps")])
    run = stages(scene, "lammps", threads=1, ranks=3)[-1]
    est = estimate(run, read_bench(path), str(path))
    assert est.rate == 3 * NOMINAL_RATE and f"NOMINAL {NOMINAL_RATE / 1e6:g} M per worker" in est.source
    assert "no lammps rows" in est.source
    assert cli.main(["plan", str(scene_path("channel_smooth.toml")), "--preset", "ci", "--engine", "lammps", "--ranks",
                     "3", "--threads", "1", "--bench", str(path), "--cost-only"]) == 0
    out = capsys.readouterr().out
    assert "(lammps, 1 thread, 3 ranks):" in out and "run (lammps, 3 ranks):" in out
    assert f"{run.particles} particles x {run.steps} steps" in out and "NOMINAL" in out
    assert cli.main(["plan", str(scene_path("channel_smooth.toml")), "--preset", "ci", "--engine", "lammps",
                     "--threads", "1", "--bench", str(bench(tmp_path, ROWS)), "--cost-only"]) == 0
    assert "bench row channel-history, lammps, 1 rank" in capsys.readouterr().out
