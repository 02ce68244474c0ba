"""Counts that cannot fit are refused before anything is allocated: the region's capacity and the memory a run
needs (granval.limits), with the numbers in one line; `granval plan` prints the estimate."""
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granval.limits import bytes_per_particle, lattice_capacity, random_capacity, run_bytes
from granval.scene import SceneError, load_scene, parse_scene

SCENES = Path(__file__).parents[2] / "scenes"


def channel(tmp_path, **replace) -> Path:
    """channel_smooth.toml with some `key = value` lines of its [sample] replaced."""
    text = (SCENES / "channel_smooth.toml").read_text()
    for key, value in replace.items():
        text = re.sub(rf"(?m)^{key} = .*$", f"{key} = {value}", text, count=1)
    path = tmp_path / "channel.toml"
    path.write_text(text)
    return path


def cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "granval.cli", *args], capture_output=True, text=True, env=env)


def test_a_typod_count_is_refused_at_once_with_the_capacity(tmp_path):
    scene = channel(tmp_path, count="2000000000")
    t0 = time.monotonic()
    # the peak memory of this one run: measured by a wrapper process whose only child it is (this test process's
    # own RUSAGE_CHILDREN holds the largest of every child the whole test session has waited for)
    wrapper = ("import resource, subprocess, sys; done = subprocess.run(sys.argv[1:]); "
               "sys.stdout.write(str(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)); "
               "sys.exit(done.returncode)")
    done = subprocess.run([sys.executable, "-c", wrapper, sys.executable, "-m", "granval.cli", "run", str(scene),
                           "--out", str(tmp_path / "r.h5"), "--quiet"], capture_output=True, text=True)
    took = time.monotonic() - t0
    peak = int(done.stdout.strip().splitlines()[-1]) * 1024
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "count = 2000000000" in done.stderr and "at most 36120" in done.stderr, done.stderr
    assert peak < 1e9, f"the refused run still allocated {peak / 1e9:.1f} GB"
    assert took < 60
    assert not list(tmp_path.glob("r.h5*")) and not (tmp_path / "states").exists()


def test_a_count_that_fits_the_region_but_not_the_memory(tmp_path):
    scene = channel(tmp_path, count="1000000000", region_hi="[40.0, 40.0, 40.0]")
    done = cli("plan", str(scene))
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    message = done.stderr.strip()
    assert len(message.splitlines()) == 1
    assert re.search(r"\[sample\]: 1000000000 particles .* needs about [\d.]+ TB of memory, [\d.]+ [kMGT]?B is "
                     r"available \(", message), message


def test_random_placement_capacity(tmp_path):
    with pytest.raises(SceneError, match=r"\[sample\]: count = 5000 .*at most \d+.*random placement"):
        load_scene(channel(tmp_path, count="5000", placement='"random"', region_hi="[0.025, 0.1, 0.0218]"))


def test_a_rough_wall_of_absurd_extent_is_refused_before_it_is_built():
    text = (SCENES / "channel_rough.toml").read_text()
    text = re.sub(r"(?m)^u_range = .*$", "u_range = [0.0, 1e6]", text, count=1)
    t0 = time.monotonic()
    with pytest.raises(SceneError, match=r"\[\[rough_wall\]\] #1: .* needs about .* of memory"):
        parse_scene(text, "rough.toml")
    assert time.monotonic() - t0 < 5


def test_the_run_is_refused_when_the_machine_is_smaller(tmp_path):
    """After the overrides, the run's own estimate: a ci channel (1500 beads) on a pretend 1 MB machine."""
    import os
    env = dict(os.environ, GRANVAL_MEMORY_AVAILABLE="1000000")
    scene = SCENES / "channel_smooth.toml"
    done = cli("run", str(scene), "--preset", "ci", "--out", str(tmp_path / "r.h5"), "--quiet", env=env)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert "needs about" in done.stderr and "1 MB is available (GRANVAL_MEMORY_AVAILABLE)" in done.stderr
    assert not list(tmp_path.glob("r.h5*"))


def test_plan_prints_the_estimate():
    done = cli("plan", str(SCENES / "channel_smooth.toml"), "--preset", "ci")
    assert done.returncode == 0, done.stderr
    assert re.search(r"memory of a numba run: about [\d.]+ MB \(\d+ B per particle\); [\d.]+ [kMGT]?B available",
                     done.stdout), done.stdout


def test_the_estimate_covers_the_solver_arrays():
    """The per-particle figure is at least what a built model and its State hold (bench's solver arrays), and
    not wildly more: within 6 x of the arrays alone (it also counts the State's guard copy, the old and the new
    list at a rebuild, rebuild scratch and frame buffers). The list is that of the densest packing, face-centred
    cubic at contact (12 partners inside, fewer on its faces), which is what the estimate is sized for.
    The State is laid out as engine.initial_state does, without compiling a force kernel."""
    from granval.solver.engine import build_model
    from granval.solver.neighbours import build_neighbours
    text = (SCENES / "channel_smooth.toml").read_text().replace('tangential = "static"', 'tangential = "history"')
    scene = parse_scene(text, "c.toml", "ci")
    model = build_model(scene)
    n, walls = scene.particles.count, len(model.planes) + len(model.segments)
    cells = int(np.ceil((n / 4) ** (1 / 3)))
    corner = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    grid = np.array([[i, j, k] for i in range(cells) for j in range(cells) for k in range(cells)], float)
    x = ((grid[:, None, :] + corner[None]).reshape(-1, 3) * 2 * model.radius.max() * np.sqrt(2.0))[:n]
    nbr = build_neighbours(x, model.radius, model.fixed, model.box_lo, np.zeros(3), model.skin, True,
                           np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)))
    assert len(nbr[1]) > 9 * n  # dense: the packing the estimate is for
    # x, v, w, force, torque, x_built, a scratch velocity; image; wall springs
    state = [np.zeros((n, 3))] * 7 + [np.zeros((n, 3), np.int32), np.zeros((n, walls, 3))]
    arrays = state + list(nbr) + [model.radius, model.mass, model.inv_mass, model.inv_inertia, model.fixed]
    held = sum(a.nbytes for a in arrays)
    assert held <= run_bytes(scene) <= 6 * held, (held, run_bytes(scene))


def test_capacities():
    assert lattice_capacity([0, 0, 0], [1.0, 1.0, 1.0], 0.1) == 1000
    assert lattice_capacity([0, 0, 0], [1e308, 1e308, 1e308], 1e-300) == np.inf
    # random sequential addition jams at 38 %: 0.40 V / v bounds it from above
    assert random_capacity([0, 0, 0], [1.0, 1.0, 1.0], 0.1) == np.floor(0.40 / (np.pi / 6 * 1e-3))
    assert bytes_per_particle(rotation=True, history=True, walls=4, skin=0.3) > \
        bytes_per_particle(rotation=False, history=False, walls=4, skin=0.3)
