"""The bench's peers (studies/bench.py): LAMMPS on one process and of 2 OpenMP threads beside LIGGGHTS, measured in
the same interleaved rounds, and the ratios read against the faster peer. Tiny scenes only (no timing asserted)."""
import numpy as np

from granval.overrides import timed
from granval.studies import bench
from granval.trajectory import read_trajectory


def tiny(count=40, steps=60):
    return timed(bench.lattice_scene(count, steps_per_frame=steps, frames=1), steps)


def test_lammps_is_measured_in_the_same_rounds_as_the_others(liggghts):
    rates = bench.interleaved_rates(tiny(), 60, [1], [1], 2, [("lammps", 1)])
    assert set(rates) == {("numba", 1), ("liggghts", 1), ("lammps", 1)}
    for wall, rate, _ in rates.values():
        assert wall > 0 and rate == 40 * 60 / wall


def test_the_omp_styles_run_the_same_law_on_two_threads(tmp_path):
    assert bench.lammps_omp_available()      # this wheel has OPENMP (gran/hooke/history/omp in lmp -h)
    scene = tiny()
    serial_s, _ = bench.lammps_run(scene, tmp_path / "serial.h5")
    omp_s, info = bench.lammps_run(scene, tmp_path / "omp.h5", omp_threads=2)
    assert serial_s > 0 and omp_s > 0 and info["omp_threads"] == 2
    a, b = read_trajectory(tmp_path / "serial.h5"), read_trajectory(tmp_path / "omp.h5")
    assert a.velocity[-1, :, 1].max() != a.velocity[0, :, 1].max()        # the beads moved
    assert np.abs(a.position - b.position).max() <= 1e-12 * np.abs(a.position).max()


def test_the_ratios_read_against_the_faster_peer():
    rows = [dict(scene="s", engine=e, workers=w, particles=10, particle_steps_per_s=r)
            for e, w, r in (("numba", 1, 4e6), ("numba", 2, 6e6), ("liggghts", 1, 2e6), ("liggghts", 2, 3.5e6),
                            ("lammps", 1, 5e6), ("lammps-omp", 2, 3e6))]
    rate = {(r["scene"], r["engine"], r["workers"]): r["particle_steps_per_s"] for r in rows}
    assert bench.best_peer(rate, "s", 1) == (5e6, "M")       # LAMMPS on one process beats LIGGGHTS
    assert bench.best_peer(rate, "s", 2) == (3.5e6, "L")     # LIGGGHTS' 2 ranks beat LAMMPS' 2 threads
    assert bench.best_peer(rate, "t", 1) == (None, "")
    line = [ln for ln in bench.format_tables(rows).splitlines() if ln.startswith("s ")][0].split()
    assert line[2:] == ["4.00", "6.00", "2.00", "3.50", "5.00", "3.00", "0.80M", "1.71L", "1.50"]


def test_a_scene_lammps_cannot_express_is_left_out_with_its_reason():
    from granval.scene import parse_scene
    scene = tiny()
    assert bench.lammps_refuses(scene) == ""
    # a plate with no edge along an axis or in a plane through one: LAMMPS' prism cannot be it
    plate = "[[walls.segment]]\ncorner = [0.0, 0.05, 0.0]\nedge1 = [0.01, 0.01, 0.003]\nedge2 = [0.0, 0.003, 0.01]\n"
    why = bench.lammps_refuses(parse_scene(scene.text + plate, "oblique-plate.toml"))
    assert why.startswith("segment at [0.0, 0.05, 0.0]"), why


def test_a_floor_across_a_periodic_axis_runs(tmp_path):
    """A closed bed's floor lies across the periodic axis: the deck has it as a plane region with
    fix wall/gran/region (fix wall/gran refuses a wall in a periodic dimension), so the probe finds nothing."""
    from granval.scene import parse_scene
    box = "[box]\nlo = [-0.01, -0.02, -0.01]\nhi = [0.03, 0.03, 0.03]\nperiodic = [false, true, false]\n"
    text = tiny(8).text.replace("[[walls.plane]]", box + "[[walls.plane]]", 1)
    assert bench.lammps_refuses(parse_scene(text, "periodic-floor.toml")) == ""


def test_a_scene_lammps_stops_at_its_start_is_left_out_with_its_error_line(monkeypatch):
    """The probe's reason is LAMMPS' ERROR line out of the runner's message (a run that stops at its start)."""
    from granval.lammps_inputs import runner
    from granval.lammps_inputs.render import LammpsError

    def stops(*args, **kwargs):
        raise LammpsError("LAMMPS failed (exit 1) in /tmp/x:\nLAMMPS (22 Jul 2025 - Update 4)\n"
                          "ERROR: Cannot use wall in periodic dimension (src/src/GRANULAR/fix_wall_gran.cpp:227)\n"
                          "Last command: fix plane_1 free wall/gran hooke ...")
    monkeypatch.setattr(runner, "run_lammps", stops)
    assert bench.lammps_refuses(tiny(8)) == \
        "ERROR: Cannot use wall in periodic dimension (src/src/GRANULAR/fix_wall_gran.cpp:227)"
