"""The overlap guard's pair search (`guards.close_pairs`, a k-d tree) finds the touching pairs the solver's own
cell list finds, and compiles nothing: a first run's list builder then compiles beside the force kernel
(`solver/startup.py`)."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from compile_count import COUNTING
from granval.scene import parse_scene
from granval.solver.guards import close_pairs, initial_overlaps
from granval.solver.neighbours import build_neighbours


def touching(pairs, x, r, box_len):
    """The pairs (i, j) of `pairs` that overlap (minimum image along the periodic axes)."""
    if not pairs:
        return set()
    p = np.array(sorted(pairs))
    d = x[p[:, 0]] - x[p[:, 1]]
    per = box_len > 0.0
    d[:, per] -= box_len[per] * np.rint(d[:, per] / box_len[per])
    keep = r[p[:, 0]] + r[p[:, 1]] - np.linalg.norm(d, axis=1) > 0.0
    return set(map(tuple, p[keep].tolist()))


@pytest.mark.parametrize("seed", range(6))
def test_the_tree_finds_the_touching_pairs_of_the_solvers_list(seed):
    """Random clouds in boxes periodic along some axes, some periodic lengths shorter than two radii sums (a cell
    is then its own neighbour on both sides), a fifth of the beads fixed: the same touching pairs, each once, the
    free bead first beside a fixed one, as the list with zero skin has them."""
    rng = np.random.default_rng(seed)
    for trial in range(40):
        n = int(rng.integers(2, 300))
        periodic = rng.random(3) < 0.5
        length = rng.uniform(0.005, 0.03, 3) if trial % 4 == 0 else rng.uniform(0.02, 0.2, 3)
        lo = rng.uniform(-0.1, 0.1, 3)
        x = lo + rng.random((n, 3)) * length
        r = rng.uniform(0.001, 0.01, n)
        fixed = rng.random(n) < 0.2
        box_len = np.where(periodic, length, 0.0)
        start, index = build_neighbours(x, r, fixed, lo, box_len, 0.0, False, np.zeros(1, np.int64),
                                        np.zeros(0, np.int64), np.zeros((0, 3)))[:2]
        row = np.repeat(np.arange(n), np.diff(start))
        once = (row < index) | fixed[index]
        listed = touching(set(zip(row[once].tolist(), index[once].tolist())), x, r, box_len)
        i, j = close_pairs(x, 2.0 * r.max(), lo, box_len)
        assert np.all(i < j) and len(set(zip(i.tolist(), j.tolist()))) == len(i)
        keep = ~(fixed[i] & fixed[j])
        a, b = np.where(fixed[i[keep]], j[keep], i[keep]), np.where(fixed[i[keep]], i[keep], j[keep])
        assert touching(set(zip(a.tolist(), b.tolist())), x, r, box_len) == listed, (seed, trial)


def test_a_pair_across_the_periodic_boundary_and_far_beads_are_found():
    """Two beads touching through the periodic face, one bead 1e150 m away: the pair is reported with its overlap
    (1 mm of 2 mm radii), the far bead with none."""
    text = """
[material]
density = 2500.0
restitution = 0.9
friction = 0.0
[contact]
normal_stiffness = 1.0e5
[time]
steps_per_collision = 50
duration = 1.0e-3
output_interval = 1.0e-4
[gravity]
acceleration = [0.0, 0.0, 0.0]
[box]
lo = [0.0, 0.0, 0.0]
hi = [0.1, 0.1, 0.1]
periodic = [true, false, false]
[[particles]]
position = [0.0015, 0.05, 0.05]
radius = 0.002
[[particles]]
position = [0.0985, 0.05, 0.05]
radius = 0.002
[[particles]]
position = [0.05, 0.05, 1.0e150]
radius = 0.002
"""
    found = initial_overlaps(parse_scene(text))
    assert [(i, partner) for i, partner, _, _ in found] == [(0, "particle id 1")]
    assert found[0][2] == pytest.approx(0.001, rel=1e-9) and found[0][3] == pytest.approx(0.5, rel=1e-9)


PROBE = COUNTING + """
from granval.scene import load_scene
from granval.scenes import scene_path
from granval.solver.guards import check_initial_overlaps
check_initial_overlaps(load_scene(scene_path(sys.argv[1])))
print(json.dumps(dict(compiled)))
"""


def test_the_guard_compiles_no_list_builder(tmp_path):
    """In a fresh process with an empty Numba cache, the guard on the bench bed (10,000 beads in a walled box)
    compiles only its wall-overlap kernel and the geometry it calls, not the solver's list builder."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    out = subprocess.run([sys.executable, "-c", PROBE, "bench_bed.toml"], env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    compiled = json.loads(out.stdout.strip().splitlines()[-1])
    assert "_wall_overlaps" in compiled, compiled
    assert not {"build_neighbours", "_scan", "_grid"} & set(compiled), compiled
