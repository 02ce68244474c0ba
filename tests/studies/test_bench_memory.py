"""Memory per particle in the bench (studies/bench.py): the slope of one engine process's peak resident memory
between two bed sizes, that process's own peak (os.wait4 on it, not RUSAGE_CHILDREN), and a real measurement of
LIGGGHTS and LAMMPS on a tiny dense bed: the history model's springs cost more than the static model."""
import csv
import subprocess
import sys

import pytest

from granval.scene import parse_scene
from granval.studies import bench

RADIUS = 0.0015


def packed_bed(nx: int, ny: int, nz: int, spacing: float = 0.00297):
    """nx * ny * nz beads of 3 mm at rest on a cubic lattice `spacing` apart (1 % overlap: six contacts each)
    between walls in x and z, the static model; `closed` adds the floor, `deeper` copies it along z."""
    lx, lz = nx * spacing, nz * spacing
    lines = ["[material]", "density = 2600.0", "restitution = 0.97", "friction = 0.092", "[contact]",
             "normal_stiffness = 1.0e5", 'tangential = "static"', "[time]", "dt = 1.0e-6",
             "output_interval = 1.0e-5", "duration = 1.0e-5", "[gravity]", "acceleration = [0.0, -9.81, 0.0]"]
    for point, normal in (((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)), ((lx, 0.0, 0.0), (-1.0, 0.0, 0.0)),
                          ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), ((0.0, 0.0, lz), (0.0, 0.0, -1.0))):
        lines += ["[[walls.plane]]", f"point = [{point[0]!r}, {point[1]!r}, {point[2]!r}]",
                  f"normal = [{normal[0]!r}, {normal[1]!r}, {normal[2]!r}]"]
    for j in range(ny):
        for k in range(nz):
            for i in range(nx):
                lines += ["[[particles]]", f"position = [{RADIUS + i * spacing!r}, {RADIUS + j * spacing!r}, "
                                           f"{RADIUS + k * spacing!r}]", f"radius = {RADIUS!r}"]
    return parse_scene("\n".join(lines) + "\n", "packed.toml")


def test_the_slope_drops_the_fixed_cost():
    fixed, per = 35e6, 850.0
    assert bench.memory_slope((1000, fixed + 1000 * per), (8000, fixed + 8000 * per)) == pytest.approx(per)
    assert bench.memory_slope((8000, fixed + 8000 * per), (1000, fixed + 1000 * per)) == pytest.approx(per)
    assert bench.memory_slope((1000, 40e6), (11000, 39e6)) == pytest.approx(-100.0)   # noise is not hidden
    with pytest.raises(ValueError, match="two sizes"):
        bench.memory_slope((1000, 40e6), (1000, 41e6))


def test_the_peak_is_that_one_processs_own(tmp_path):
    """A child that touches 200 MB, then one that touches nothing: the second's peak is its own (a few MB above
    the wrapper's floor), where RUSAGE_CHILDREN would give the largest child reaped so far (>= 200 MB)."""
    from granval.liggghts_inputs.runner import ENGINE
    floor = bench.wrapper_floor(tmp_path)
    assert 1e6 < floor < 30e6
    peaks = []
    for size in (200 * 2**20, 0):
        engine, report = bench.measured_engine(ENGINE, tmp_path, sys.executable)
        subprocess.run([engine.find_binary(), "-c", f"b = b'x' * {size}"], check=True)
        peaks.append(bench._peak_of(report))
    assert peaks[0] > 200 * 2**20
    assert floor <= peaks[1] < floor + 30e6
    assert not list(tmp_path.glob("*.peak")) and not list(tmp_path.glob("*.py"))     # the wrapper's files removed


def test_a_big_parent_does_not_raise_the_childs_peak(tmp_path):
    """Linux carries the high-water mark of what a process was before exec into its ru_maxrss: a Python child
    started straight from a parent holding 300 MB reports 300 MB as its own peak (RUSAGE_SELF), the same child
    under the wrapper (the Numba engine's memory runs, the peers' binaries) its own few MB."""
    held = b"x" * (300 * 2**20)
    own = "import resource; print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)"
    direct = int(subprocess.run([sys.executable, "-c", own], capture_output=True, text=True, check=True).stdout)
    script, report = bench.peak_wrapper(tmp_path, sys.executable)
    wrapped = int(subprocess.run([str(script), "-c", own], capture_output=True, text=True, check=True).stdout)
    assert direct > 300 * 2**20 > 10 * bench._peak_of(report)
    assert wrapped < 100 * 2**20 and len(held) == 300 * 2**20


def test_a_failing_engine_keeps_its_exit_status(tmp_path):
    from granval.liggghts_inputs.runner import ENGINE
    engine, report = bench.measured_engine(ENGINE, tmp_path, sys.executable)
    assert subprocess.run([engine.find_binary(), "-c", "raise SystemExit(3)"]).returncode == 3
    assert bench._peak_of(report) > 0


def test_liggghts_and_lammps_springs_cost_memory(tmp_path, liggghts):
    """The real thing on 8,000 beads at rest and their lowest 1,600 (20 steps each): each peer's bytes per particle,
    static and history, lie in a plausible range and the history model's exceed the static model's."""
    rows = bench.memory_rows(packed_bed(10, 10, 10), tmp_path, copies=8, steps=20, engines=("liggghts", "lammps"))
    per = {(r["engine"], r["scene"]): r for r in rows}
    assert set(per) == {(e, f"memory-{m}") for e in ("liggghts", "lammps") for m in ("static", "history")}
    for engine in ("liggghts", "lammps"):
        static, history = per[engine, "memory-static"], per[engine, "memory-history"]
        for row in (static, history):
            assert 200.0 < row["bytes_per_particle"] < 100e3, row
            assert row["particles"] == 8000 and row["workers"] == 1 and row["steps"] == 20
            assert "at 1600 and" in row["note"] and "at 8000 particles" in row["note"]
        assert history["bytes_per_particle"] > static["bytes_per_particle"], (engine, static, history)


def test_the_csv_and_the_tables_carry_bytes_per_particle(tmp_path):
    rows = [dict(scene="bed-static", engine="numba", workers=1, particles=10, steps=1, wall_s=1.0,
                 particle_steps_per_s=10.0, repeats=1, note="")]
    rows += [dict(scene=f"memory-{m}", engine=e, workers=1, particles=100000, steps=50, wall_s=1.0,
                  particle_steps_per_s=5e6, repeats=1, note="peaks", bytes_per_particle=b)
             for e, m, b in (("numba", "static", 1000.0), ("numba", "history", 1900.0),
                             ("liggghts", "static", 900.0), ("liggghts", "history", 1250.0))]
    bench.write_csv(rows, tmp_path / "bench.csv")
    with open(tmp_path / "bench.csv") as f:
        read = list(csv.DictReader(f))
    assert list(read[0])[:9] == ["scene", "engine", "workers", "particles", "steps", "wall_s",
                                 "particle_steps_per_s", "repeats", "note"]       # every column kept, in its place
    assert read[0]["bytes_per_particle"] == "" and float(read[4]["bytes_per_particle"]) == 1250.0
    text = bench.format_tables(rows)
    assert not any(line.startswith("memory-") for line in text.splitlines())      # not among the rates
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("liggghts"))
    assert line.split()[1:] == ["static", "900", "history", "1250", "history/static", "1.39"]
