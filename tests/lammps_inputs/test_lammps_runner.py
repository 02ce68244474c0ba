"""The LAMMPS engine: `granval run --engine lammps` on the bounce scene and on a tiny channel-like scene (periodic
y, side and glass planes, hopper plates as prism regions, a rough wall of frozen beads, the drag zone, gravity),
read back by `granval stats` and the trajectory reader; the same scene in the Numba "lammps" variant, per frame;
a run resumed from a LAMMPS restart file; a missing `lmp` refused in one line."""
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from granval import cli
from granval.lammps_inputs import render, runner
from granval.lammps_inputs.render import LammpsError, render_scene
from granval.physics import time_step
from granval.scene import load_scene, parse_scene, scene_hash
from granval.scenes import scene_path
from granval.trajectory import read_trajectory

CHANNEL = """
[material]
density = 2600.0
restitution = 0.9
friction = 0.3
[contact]
normal_stiffness = 2.0e3
tangential = "static"
variant = "lammps"
[time]
steps_per_collision = 20
duration = 0.13333333333333333
output_interval = 0.011111111111111111
[gravity]
acceleration = [0.0, -9.81, 0.0]
[box]
lo = [-0.01, -0.01, 0.0]
hi = [0.01, 0.05, 0.0066]
periodic = [false, true, false]
[[walls.plane]]
point = [-0.01, 0.0, 0.0]
normal = [1.0, 0.0, 0.0]
[[walls.plane]]
point = [0.01, 0.0, 0.0]
normal = [-1.0, 0.0, 0.0]
[[walls.plane]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[[walls.plane]]
point = [0.0, 0.0, 0.0066]
normal = [0.0, 0.0, -1.0]
[hopper]
half_width = 0.01
slit = 0.006
angle = 45.0
y = 0.0
z_range = [0.0, 0.0066]
[[rough_wall]]
point = [-0.01, 0.006, 0.0]
normal = [1.0, 0.0, 0.0]
u = [0.0, 1.0, 0.0]
v = [0.0, 0.0, 1.0]
u_range = [0.0, 0.04]
v_range = [0.0015, 0.0051]
diameter = 0.003
[sample]
count = 24
mean_diameter = 0.003
std_fraction = 0.02
cutoff_sigma = 2.0
region_lo = [-0.0065, 0.012, 0.0]
region_hi = [0.0095, 0.045, 0.0066]
placement = "lattice"
seed = 41
[drag]
lo = [-0.01, 0.03, 0.0]
hi = [0.01, 0.045, 0.0066]
terminal_velocity = 0.3
[statistics]
y_window = [0.005, 0.03]
slit_y = 0.0
start = 0.0
"""


@pytest.fixture(autouse=True)
def lmp():
    """LAMMPS is installed by the project (pyproject's dependencies): a missing `lmp` fails, loudly."""
    return runner.find_lmp()


def granval(*words) -> int:
    return cli.main([str(w) for w in words])


def test_bounce_through_the_command_line(tmp_path):
    out = tmp_path / "bounce.lammps.h5"
    assert granval("run", scene_path("bounce.toml"), "--engine", "lammps", "--out", out, "--quiet") == 0
    traj = read_trajectory(out)
    scene = load_scene(scene_path("bounce.toml"))
    assert traj.attrs["engine"] == "lammps" and traj.attrs["engine_version"].startswith("22 Jul 2025")
    assert len(traj.step) == time_step(scene).frames + 1
    assert traj.velocity[0, 0, 1] < 0.0 < traj.velocity[-1, 0, 1]        # it came down and went up again
    assert "gran/hooke/history" in traj.attrs["lammps_pair_style"]
    assert not (tmp_path / "bounce.lammps.h5.lammps").exists()          # no restart folder without a cadence


def test_channel_like_scene_runs_reads_back_and_equals_the_variant(tmp_path):
    path = tmp_path / "channel.toml"
    path.write_text(CHANNEL)
    ran = {}
    for engine in ("lammps", "numba"):
        ran[engine] = tmp_path / f"channel.{engine}.h5"
        assert granval("run", path, "--engine", engine, "--out", ran[engine], "--quiet") == 0
    lammps, numba = read_trajectory(ran["lammps"]), read_trajectory(ran["numba"])
    scene = parse_scene(CHANNEL)
    fixed = scene.particles.fixed
    assert fixed.sum() > 0 and len(scene.segments) == 2 and scene.drag is not None
    y = lammps.position[:, :, 1]
    assert (y >= scene.box.lo[1]).all() and (y < scene.box.hi[1]).all()   # wrapped into the periodic box
    assert np.array_equal(lammps.position[-1, fixed], lammps.position[0, fixed])   # frozen beads stay
    moved = np.abs(lammps.velocity[-1, ~fixed]).max()
    assert moved > 0.3                                                    # they fell and met the plates
    # per frame to 1e-8 through the first contacts (beads on the plates, the frozen wall and each other by 0.05 s);
    # later the pile's round-off grows about 1e3-fold per frame (chaos: 5e-11 m/s at 0.056 s, 1e-4 two frames on)
    early = lammps.time <= 0.056
    assert early.sum() == 6 and np.abs(lammps.angular_velocity[early][-1]).max() > 1.0   # contacts spun them
    for name in ("position", "velocity", "angular_velocity"):
        x, ref = getattr(numba, name)[early], getattr(lammps, name)[early]
        diff = np.abs(x - ref).max() / np.abs(ref).max()
        assert diff <= 1e-8, f"{name}: {diff:.3e}"
    csv = tmp_path / "profiles.csv"
    assert granval("stats", ran["lammps"], "--out", csv) == 0
    assert csv.is_file() and len(csv.read_text().splitlines()) > 2


def test_resumes_from_a_restart_file(tmp_path):
    """A run stopped after its first restart file continues from it (read_restart) to the same bits as a run
    never stopped: the stopped one is made by hand, two segments of the deck, as a kill would leave it."""
    scene = parse_scene(CHANNEL)
    ts = time_step(scene)
    whole = tmp_path / "whole.h5"
    runner.run_lammps(scene, whole, progress=False, checkpoint_frames=3)
    out = tmp_path / "resumed.h5"
    folder = runner.restart_folder(out)
    rendered = render_scene(scene, folder, segment_frames=3)
    held = dict(scene_sha256=scene_hash(scene), ranks=1, segment_frames=3, dt=ts.dt, steps=ts.total_steps)
    (folder / runner.RESUME_FILE).write_text(json.dumps(held))
    stopped = rendered.segment_steps * 2
    done = subprocess.run([runner.find_lmp(), "-in", "explicit.in", "-log", "none", "-var", "dump_file",
                           "frames.0.dump", "-var", "n_segments", "2", "-var", "steps", str(stopped)],
                          cwd=folder, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-2000:]
    assert sorted(p.name for p in folder.glob("restart.*")) == [f"restart.{rendered.segment_steps}"]
    said = []
    runner.run_lammps(scene, out, progress=False, checkpoint_frames=3, resume=True, say=said.append)
    assert any("resuming the LAMMPS run" in line for line in said), said
    a, b = read_trajectory(whole), read_trajectory(out)
    for name in ("position", "velocity", "angular_velocity"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


# the deck's plain forms: the drag's variables over every free bead, one wall/gran fix per plane
PLAIN_DRAG = """  "variable drag_c atom mass*${drag_g_over_vt2}*sqrt(vx*vx+vy*vy+vz*vz)" &
  "variable drag_x atom -v_drag_c*vx" &
  "variable drag_y atom -v_drag_c*vy" &
  "variable drag_z atom -v_drag_c*vz" &
  "fix drag free addforce v_drag_x v_drag_y v_drag_z region drag_zone\""""


def test_the_fast_drag_and_paired_walls_run_the_plain_decks_bits(tmp_path, monkeypatch):
    """The deck's drag acts on a dynamic group of the beads in the zone, and two facing planes share one
    wall/gran fix (both for speed): the tiny channel (drag zone, x and z plane pairs, plates, a frozen wall)
    runs to the same bits, frame for frame, as with the plain forms."""
    scene = parse_scene(CHANNEL)
    fast = render_scene(scene, tmp_path / "fast")
    walls = (fast.folder / "walls.in").read_text()
    assert "xplane -0.01 0.01" in walls and "zplane 0.0 0.0066" in walls and "plane_2" not in walls
    deck = (fast.folder / "explicit.in").read_text()
    assert "dynamic free region drag_zone" in deck
    monkeypatch.setattr(render, "_facing_pairs", lambda scene, periodic: {})
    plain = render_scene(scene, tmp_path / "plain")
    assert "xplane -0.01 NULL" in (plain.folder / "walls.in").read_text()
    start = deck.index('  "group dragged dynamic')
    end = deck.index('addforce v_drag_x v_drag_y v_drag_z region drag_zone"', start)
    end = deck.index("\n", end)
    (plain.folder / "explicit.in").write_text(deck[:start] + PLAIN_DRAG + deck[end:])
    dumps = []
    for rendered in (fast, plain):
        done = subprocess.run([runner.find_lmp(), "-in", "explicit.in", "-log", "none"], cwd=rendered.folder,
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stdout[-2000:]
        dumps.append((rendered.folder / render.DUMP_FILE).read_bytes())
    assert len(dumps[0]) > 0 and dumps[0].count(b"ITEM: TIMESTEP") == time_step(scene).frames + 1
    assert dumps[0] == dumps[1]
    # and the drag acted: without it the beads fall differently
    (plain.folder / "explicit.in").write_text(deck[:start] + '  "print no-drag"' + deck[end:])
    subprocess.run([runner.find_lmp(), "-in", "explicit.in", "-log", "none"], cwd=plain.folder,
                   capture_output=True, text=True, timeout=120, check=True)
    assert (plain.folder / render.DUMP_FILE).read_bytes() != dumps[0]


def test_missing_lmp_is_one_clear_error(monkeypatch, tmp_path):
    monkeypatch.setattr(runner.sys, "executable", str(tmp_path / "python"))
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(LammpsError, match="pip install lammps"):
        runner.find_lmp()


def test_a_plate_no_prism_can_hold_is_refused():
    from granval.lammps_inputs.render import segment_prism
    from granval.scene import Segment
    skew = Segment(corner=np.zeros(3), edge1=np.array([1.0, 1.0, 1.0]), edge2=np.array([1.0, -1.0, 0.5]))
    with pytest.raises(LammpsError, match="prism"):
        segment_prism(skew, np.array([0.0, 0.0, 5.0]), 1e-6)


def test_two_ranks_under_the_default_launcher(tmp_path):
    """--np 2 starts two ranks with MPICH's mpiexec beside lmp; the run equals the one-rank run through the first
    contacts (the ranks sum forces in another order later)."""
    path = tmp_path / "channel.toml"
    path.write_text(CHANNEL)
    one, two = tmp_path / "one.h5", tmp_path / "two.h5"
    assert granval("run", path, "--engine", "lammps", "--out", one, "--quiet") == 0
    assert granval("run", path, "--engine", "lammps", "--np", 2, "--out", two, "--quiet") == 0
    a, b = read_trajectory(one), read_trajectory(two)
    assert b.attrs["ranks"] == 2 and b.attrs["lammps_processors"] != "* * *"
    early = a.time <= 0.056
    for name in ("position", "velocity", "angular_velocity"):
        x, ref = getattr(b, name)[early], getattr(a, name)[early]
        assert np.abs(x - ref).max() <= 1e-8 * np.abs(ref).max(), name


def test_mdanalysis_and_meshio_read_a_lammps_run(tmp_path):
    from MDAnalysis.coordinates.H5MD import H5MDReader
    import meshio

    from granval.readers import METRES_PER_ANGSTROM, teach_mdanalysis_si
    from granval.trajectory import xdmf_path
    out = tmp_path / "bounce.h5"
    runner.run_lammps(load_scene(scene_path("bounce.toml")), out, progress=False)
    traj = read_trajectory(out)
    teach_mdanalysis_si()
    reader = H5MDReader(str(out), convert_units=True)
    assert reader.n_frames == len(traj.time)
    for k, ts in enumerate(reader):
        np.testing.assert_allclose(ts.positions * METRES_PER_ANGSTROM, traj.position[k], rtol=1e-6, atol=1e-12)
    reader.close()
    with meshio.xdmf.TimeSeriesReader(xdmf_path(out)) as series:
        assert series.num_steps == len(traj.time)
        points, _ = series.read_points_cells()
        np.testing.assert_array_equal(points, traj.position[0])
        t, point_data, _ = series.read_data(series.num_steps - 1)
        assert t == traj.time[-1]
        np.testing.assert_array_equal(point_data["velocity"], traj.velocity[-1])


def test_the_bench_closed_bed_runs_in_lammps(tmp_path):
    """The bench's closed beds (bed-*, size-*: the settling floor y = 0 across the periodic y axis) are no longer
    left out: the floor is a plane region (fix wall/gran/region), the side and glass walls stay fix wall/gran, and
    the bench's one-step probe finds nothing to refuse (studies/bench.py: lammps_refuses)."""
    from granval.overrides import closed, lowest, timed, with_contact
    from granval.studies import bench
    scene = timed(closed(lowest(load_scene(bench.BENCH_SCENE), 300)), 5)
    render_scene(scene, tmp_path)
    walls = (tmp_path / "walls.in").read_text()
    assert walls.count("wall/gran/region") == 1 + len(scene.segments)   # the floor and the hopper plates
    assert "region plane_5 plane 0.0 0.0 0.0 0.0 1.0 0.0 side in units box" in walls
    # the side walls and the glass walls: one fix per facing pair (render._facing_pairs)
    assert "yplane" not in walls and walls.count(" xplane ") == 1 and walls.count(" zplane ") == 1
    assert "NULL" not in walls
    for tangential in ("static", "history"):
        assert bench.lammps_refuses(with_contact(scene, tangential=tangential)) == ""
