"""LIGGGHTS on several ranks: the deck's processors grid balances the beads, the MPI launcher is configurable.

The grid rule (liggghts_inputs/render.processor_grid, docs/liggghts.md): of the grids Px Py Pz = ranks, those whose
busiest rank holds within 5 % of the best grid's busiest rank, counted from the initial positions, and of them the
one with the least cut area. The launcher tests need no MPI: a fake launcher records how it was called.
"""
import os
import shutil
import stat

import numpy as np
import pytest

from granval import cli
from granval.liggghts_inputs.render import processor_grid, rank_counts, render_scene
from granval.liggghts_inputs.runner import run_liggghts
from granval.overrides import lowest
from granval.scene import load_scene, parse_scene
from granval.trajectory import read_trajectory
from like_for_like import assert_like_for_like
from test_liggghts_runner import BASE, FLOOR

# the busiest rank holds at most this many times the particles of the least busy one (the rendered channel bed)
BALANCE_FACTOR = 1.15


def deck_box_and_grid(folder):
    """The box from particles.data and the processors grid from params.in, read back as LIGGGHTS reads them."""
    lo, hi = np.zeros(3), np.zeros(3)
    for line in (folder / "particles.data").read_text().splitlines():
        words = line.split()
        if len(words) == 4 and words[2].endswith("lo") and words[3].endswith("hi"):
            a = "xyz".index(words[2][0])
            lo[a], hi[a] = float(words[0]), float(words[1])
    params = dict(line.split()[1::2] for line in (folder / "params.in").read_text().splitlines()
                  if line.startswith("variable "))
    return lo, hi, tuple(params[f"procs_{a}"] for a in "xyz")


def test_a_tall_channel_bed_is_split_across_x_and_balanced(tmp_path):
    """The ci channel's bed sits at the bottom of a box periodic and tall in y: LIGGGHTS' default grid (1 2 1)
    would give one rank every bead; the deck's grid cuts across x and gives each rank about half."""
    channel = load_scene("scenes/channel_smooth.toml", "ci")
    bed = lowest(channel, 300)        # the lowest 300 beads: a bed in the hopper, the lower half of the box
    render_scene(bed, tmp_path / "two", ranks=2)
    lo, hi, grid = deck_box_and_grid(tmp_path / "two")
    assert grid == ("2", "1", "1")
    assert "processors      ${procs_x} ${procs_y} ${procs_z}" in (tmp_path / "two" / "explicit.in").read_text()
    # counted here from the positions and the deck's box, not through the renderer's counting
    x = bed.particles.position
    halves = np.bincount((x[:, 0] >= 0.5 * (lo[0] + hi[0])).astype(int), minlength=2)
    assert halves.max() <= BALANCE_FACTOR * halves.min(), halves
    cut_y = np.bincount((x[:, 1] >= 0.5 * (lo[1] + hi[1])).astype(int), minlength=2)
    assert cut_y.min() == 0 and cut_y.max() == 300     # what the y split does to this bed
    np.testing.assert_array_equal(np.sort(rank_counts(x, lo, hi, (2, 1, 1))), np.sort(halves))
    # one rank: the deck leaves the grid to LIGGGHTS (1 1 1 on one process), as before
    render_scene(bed, tmp_path / "one", ranks=1)
    assert deck_box_and_grid(tmp_path / "one")[2] == ("*", "*", "*")


def test_the_grid_follows_the_particles():
    """A long, evenly filled slab is cut across its longest axis; beads crowded into one end of a long box are not
    (that cut would leave a rank empty), a shorter axis balances them."""
    rng = np.random.default_rng(3)
    slab = rng.random((4000, 3)) * [1.0, 1.0, 4.0]
    assert processor_grid(slab, [0, 0, 0], [1, 1, 4], 2) == (1, 1, 2)
    assert processor_grid(slab, [0, 0, 0], [1, 1, 4], 4) == (1, 1, 4)
    crowded = rng.random((4000, 3)) * [0.5, 1.0, 1.0]      # all in x < 0.5 of a box 4 long in x
    grid = processor_grid(crowded, [0, 0, 0], [4, 1, 1], 2)
    counts = rank_counts(crowded, [0, 0, 0], [4, 1, 1], grid)
    assert grid != (2, 1, 1) and counts.max() <= 1.1 * counts.min()
    assert rank_counts(crowded, [0, 0, 0], [4, 1, 1], (2, 1, 1)).min() == 0


def _script(path, body):
    path.write_text("#!/bin/sh\n" + body)
    path.chmod(path.stat().st_mode | stat.S_IEXEC)
    return path


@pytest.fixture
def fake_tools(tmp_path, monkeypatch):
    """A fake `liggghts` and a fake launcher `fake-srun` on PATH; the launcher writes its arguments, one a line,
    to calls.txt and fails the way a launcher does (no MPI is started)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    _script(bin_dir / "liggghts", "exit 0\n")
    calls = tmp_path / "calls.txt"
    _script(bin_dir / "fake-srun", f'printf "%s\\n" "$@" > {calls}\necho "ERROR: fake launcher ran"\nexit 1\n')
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    scene = tmp_path / "floor.toml"
    scene.write_text(BASE + FLOOR)
    return scene, bin_dir, calls


def _one_error_line(err):
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("granval: error:"), err
    return lines[0]


def test_the_configured_launcher_starts_the_ranks(fake_tools, tmp_path, monkeypatch, capsys):
    scene, bin_dir, calls = fake_tools
    # from the environment (a name on PATH) ...
    monkeypatch.setenv("GRANVAL_MPI_LAUNCHER", "fake-srun -n {ranks} --kill-on-bad-exit=1")
    code = cli.main(["run", str(scene), "--engine", "liggghts", "--np", "2", "--out", str(tmp_path / "a.h5"),
                     "--quiet"])
    assert code == 2 and "fake launcher ran" in _one_error_line(capsys.readouterr().err)
    argv = calls.read_text().splitlines()
    assert argv[:3] == ["-n", "2", "--kill-on-bad-exit=1"]
    assert argv[argv.index(str(bin_dir / "liggghts")) + 1:][:2] == ["-in", "explicit.in"]
    # ... and from --launcher (an absolute path), which wins over the environment
    calls.unlink()
    code = cli.main(["run", str(scene), "--engine", "liggghts", "--np", "3", "--launcher",
                     f"{bin_dir / 'fake-srun'} --ntasks={{ranks}}", "--out", str(tmp_path / "b.h5"), "--quiet"])
    assert code == 2
    argv = calls.read_text().splitlines()
    assert argv[0] == "--ntasks=3" and str(bin_dir / "liggghts") in argv
    assert not (tmp_path / "a.h5").exists() and not (tmp_path / "b.h5").exists()


@pytest.mark.parametrize("template, why", [
    ("fake-srun -n 2", "has no {ranks}"),
    ("fake-srun -n {ranks} -N {nodes}", "a field other than {ranks}"),
    ("fake-srun -n {ranks} 'unclosed", "cannot be split into words"),
    ("no-such-launcher -n {ranks}", "'no-such-launcher' is not found on PATH"),
])
def test_a_bad_launcher_is_refused_in_one_line(fake_tools, tmp_path, monkeypatch, capsys, template, why):
    scene, _, calls = fake_tools
    out = tmp_path / "run.h5"
    code = cli.main(["run", str(scene), "--engine", "liggghts", "--np", "2", "--launcher", template,
                     "--out", str(out), "--quiet"])
    line = _one_error_line(capsys.readouterr().err)
    assert code == 2 and line.startswith("granval: error: --launcher = ") and why in line and "srun -n {ranks}" in line
    monkeypatch.setenv("GRANVAL_MPI_LAUNCHER", template)
    code = cli.main(["run", str(scene), "--engine", "liggghts", "--np", "2", "--out", str(out), "--quiet"])
    line = _one_error_line(capsys.readouterr().err)
    assert code == 2 and line.startswith("granval: error: GRANVAL_MPI_LAUNCHER = ") and why in line
    assert not out.exists() and not calls.exists()
    # one rank needs no launcher: the same setting is not looked at
    assert cli.main(["run", str(scene), "--engine", "liggghts", "--out", str(out), "--quiet"]) == 2
    assert "GRANVAL_MPI_LAUNCHER" not in capsys.readouterr().err     # (the fake liggghts fails instead)


TALL_BED = """
[gravity]
acceleration = [0.0, -9.81, 0.0]
[box]
lo = [-0.012, -0.002, -0.006]
hi = [0.012, 0.2, 0.006]
periodic = [false, true, false]
[[walls.plane]]
point = [-0.012, 0.0, 0.0]
normal = [1.0, 0.0, 0.0]
[[walls.plane]]
point = [0.012, 0.0, 0.0]
normal = [-1.0, 0.0, 0.0]
[[walls.plane]]
point = [0.0, 0.0, -0.006]
normal = [0.0, 0.0, 1.0]
[[walls.plane]]
point = [0.0, 0.0, 0.006]
normal = [0.0, 0.0, -1.0]
[[walls.plane]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
"""


def test_two_ranks_of_a_tall_bed_run_on_the_balanced_grid(liggghts, tmp_path):
    """A real 2-rank run (a few seconds): 40 beads at the bottom of a box 0.2 m tall and periodic in y run on the
    2 1 1 grid (LIGGGHTS' log says so) and give the 1-rank trajectory."""
    if shutil.which("mpirun") is None:
        pytest.fail("mpirun is not installed (apt-get install -y openmpi-bin)")
    text = BASE.replace("duration = 2.0e-4", "duration = 4.0e-3").replace("2.0e-5", "4.0e-4") + TALL_BED
    rng = np.random.default_rng(5)
    for i in range(8):
        for j in range(5):
            v = [float(c) for c in rng.normal(0.0, 0.05, 3)]
            text += (f"[[particles]]\nposition = [{-0.0095 + 0.0027 * i}, {0.0013 + 0.0027 * j}, 0.0]\n"
                     f"velocity = {v}\nradius = 0.0012\n")
    scene = parse_scene(text)
    run_liggghts(scene, tmp_path / "one.h5", progress=False)
    meta = run_liggghts(scene, tmp_path / "two.h5", progress=False, ranks=2, keep_folder=tmp_path / "deck")
    assert meta["processors"] == "2 1 1"
    assert "2 by 1 by 1 MPI processor grid" in (tmp_path / "deck" / "log.liggghts").read_text()
    one, two = read_trajectory(tmp_path / "one.h5"), read_trajectory(tmp_path / "two.h5")
    assert two.attrs["ranks"] == 2 and two.attrs["liggghts_processors"] == "2 1 1"
    assert np.abs(two.velocity[-1] - two.velocity[0]).max() > 0.01     # they moved and met
    assert_like_for_like(two, one, tol=1e-10)
