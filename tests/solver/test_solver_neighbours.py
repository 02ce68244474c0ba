"""The linked-cell Verlet list (solver/neighbours.py) against brute force: every free particle lists exactly the
partners within R_i + R_j + skin (minimum image on the periodic axes), in boxes periodic along none, some or all
axes, with grids of one, two and many cells per axis (the cases where neighbouring cells wrap or coincide)."""
import numpy as np
import pytest

from granval.solver.geometry import minimum_image
from granval.solver.neighbours import build_neighbours


def brute_force(x, radius, fixed, box_len, skin):
    rows = []
    for i in range(len(x)):
        row = set()
        if not fixed[i]:
            for j in range(len(x)):
                if j == i:
                    continue
                d = [minimum_image(x[i, a] - x[j, a], box_len[a]) for a in range(3)]
                if d[0] ** 2 + d[1] ** 2 + d[2] ** 2 < (radius[i] + radius[j] + skin) ** 2:
                    row.add(j)
        rows.append(row)
    return rows


# box lengths (0: not periodic) in units of the cell size 2 R_max + skin: 1 and 2 cells wrap onto themselves,
# 3 and more are the usual grid; the particles fill [0, L) on periodic axes and a cube of 4 cells otherwise
@pytest.mark.parametrize("cells", [(0, 0, 0), (5, 0, 0), (0, 7, 0), (0, 0, 4), (3, 4, 5), (1, 0, 2), (2, 2, 2),
                                   (0, 6, 1), (4, 0, 3)])
def test_the_list_is_every_pair_within_the_cutoff(cells):
    rng = np.random.default_rng(sum(c * 10 ** k for k, c in enumerate(cells)))
    n = 300
    radius = rng.uniform(0.8e-3, 1.0e-3, n)
    skin = 0.3 * 2 * radius.max()
    cell = 2 * radius.max() + skin
    box_len = np.array([c * cell for c in cells], float)
    extent = np.where(box_len > 0, box_len, 4 * cell)
    x = rng.uniform(0, 1, (n, 3)) * extent
    fixed = rng.uniform(size=n) < 0.1
    start, index, _ = build_neighbours(x, radius, fixed, np.zeros(3), box_len, skin, False,
                                       np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)))
    expected = brute_force(x, radius, fixed, box_len, skin)
    got = [index[start[i]:start[i + 1]] for i in range(n)]
    for i in range(n):
        assert len(set(got[i])) == len(got[i]), f"particle {i} lists a partner twice"
        assert set(got[i]) == expected[i], f"particle {i}: {sorted(set(got[i]) ^ expected[i])}"
    assert sum(len(r) for r in expected) > n  # dense enough that the test has pairs to find


def test_rows_longer_than_their_room_are_listed_whole():
    """The list is scanned once into rows of fixed room (the longest old row + ROW_ROOM); a packing that got
    denser than the old list allowed is scanned again with more room, not cut short."""
    from granval.solver.neighbours import ROW_ROOM
    rng = np.random.default_rng(7)
    n = 400
    radius = np.full(n, 1.0e-3)
    skin = 0.6e-3
    box_len = np.zeros(3)
    sparse = rng.uniform(0, 1, (n, 3)) * 0.2  # about one partner each
    empty = (np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)))
    old = build_neighbours(sparse, radius, np.zeros(n, bool), np.zeros(3), box_len, skin, False, *empty)
    dense = rng.uniform(0, 1, (n, 3)) * 0.012  # tens of partners each
    for before in (empty, old):
        start, index, _ = build_neighbours(dense, radius, np.zeros(n, bool), np.zeros(3), box_len, skin, False,
                                           *before)
        expected = brute_force(dense, radius, np.zeros(n, bool), box_len, skin)
        assert max(len(r) for r in expected) > np.diff(before[0]).max(initial=0) + ROW_ROOM
        for i in range(n):
            assert sorted(index[start[i]:start[i + 1]]) == sorted(expected[i]), f"particle {i}"


@pytest.mark.parametrize("far", [1.2e15, 1e30, 1e150])
def test_a_bead_absurdly_far_away_still_gets_a_bounded_grid_and_the_whole_list(far):
    """One bead placed `far` metres away along a non-periodic axis (a typo in a scene): the cells per axis, as
    integers, overflowed and their product went negative (a fuzzed scene found it: "negative dimensions" from
    the overlap guard). The grid is now capped as a float, and the list of the others is still brute force's."""
    rng = np.random.default_rng(3)
    n, radius, skin = 40, np.full(40, 5e-4), 0.0
    x = rng.uniform(0, 0.01, (n, 3))
    x[0, 2] = far
    box_len = np.array([0.01, 0.0, 0.0])
    empty = (np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)))
    start, index, _ = build_neighbours(x, radius, np.zeros(n, bool), np.zeros(3), box_len, skin, False, *empty)
    expected = brute_force(x, radius, np.zeros(n, bool), box_len, skin)
    assert any(expected) and not expected[0]
    for i in range(n):
        assert sorted(index[start[i]:start[i + 1]]) == sorted(expected[i]), f"particle {i}"


def test_a_first_build_compiles_each_function_once(tmp_path):
    """Start-up: a cold compile of the list builder types each of its functions for one signature. A literal
    (`capacity = ROW_ROOM` is Literal[int](16)) or the parallel loop's uint64 index compiled `_scan` three times
    over (2.7 s of a new user's first run); run in a fresh process with an empty cache, so nothing is loaded."""
    import os
    import subprocess
    import sys
    probe = """
from collections import Counter
import numpy as np
from numba.core import event
compiled = Counter()
class Count(event.Listener):
    def on_start(self, e):
        f = e.data["dispatcher"].py_func
        if f.__module__ == "granval.solver.neighbours":
            compiled[f.__name__] += 1
    def on_end(self, e):
        pass
event.register("numba:compile", Count())
from granval.solver.neighbours import build_neighbours
x = np.random.default_rng(1).uniform(0, 0.01, (200, 3))
build_neighbours(x, np.full(200, 5e-4), np.zeros(200, bool), np.zeros(3), np.array([0.01, 0.0, 0.0]), 2e-4,
                 True, np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)))
print(dict(compiled))
"""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    compiled = eval(out.stdout.strip().splitlines()[-1])
    assert compiled.get("build_neighbours") == 1 and compiled.get("_scan") == 1, compiled
    assert all(times == 1 for times in compiled.values()), compiled
