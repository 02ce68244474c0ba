"""The threaded force kernel (prange) writes the tangential springs: a dense cloud of 1,331 beads with history,
against a floor plane, has springs of pairs and walls after some steps, not zero, and bitwise the same on one
thread and on two. (Written through a namedtuple inside the prange loop, the springs once stayed zero in threaded
runs only: every history run of 1,000 beads or more then had no tangential spring at all, while every serial test
passed.) Every scene runs these kernels; below PARALLEL_FROM particles on one thread."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = """
import sys
import numba
import numpy as np
sys.path.insert(0, sys.argv[1])
from clusters import cluster
import granval.solver.engine as engine
from granval.scene import parse_scene
from granval.solver.parallel import PARALLEL_FROM, threads_for
text = cluster(sys.argv[2], "history", n=1331, spacing=2.0)
text += "\\n[[walls.plane]]\\npoint = [0.0, 0.0005, 0.0]\\nnormal = [0.0, 1.0, 0.0]\\n"
runs = []
for threads in (2, 1):
    numba.set_num_threads(threads)
    model = engine.build_model(parse_scene(text))
    state = engine.initial_state(model)
    engine.advance(model, state, 40)
    runs.append(state)
pair, wall = runs[0].nbr[2], runs[0].wall_shear
numba.set_num_threads(2)
with threads_for(PARALLEL_FROM - 1):
    small = numba.get_num_threads()
with threads_for(PARALLEL_FROM):
    large = numba.get_num_threads()
print(small, large, numba.get_num_threads(), np.count_nonzero(np.abs(pair).sum(axis=1)), np.count_nonzero(np.abs(wall).sum(axis=2)),
      int(np.array_equal(pair, runs[1].nbr[2]) and np.array_equal(wall, runs[1].wall_shear)
          and np.array_equal(runs[0].x, runs[1].x)))
"""


@pytest.mark.parametrize("variant", ["paper", "liggghts"])
def test_threaded_springs_are_written_and_the_same_on_one_and_two_threads(variant):
    env = dict(os.environ, NUMBA_NUM_THREADS="2")   # make exports 1: a fresh process gets a pool of two
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(Path(__file__).parents[1]), variant], env=env,
                          capture_output=True, text=True, check=True)
    small, large, after, pairs, walls, same = map(int, done.stdout.split()[-6:])
    assert pairs > 100 and walls > 10, (pairs, walls)
    assert same == 1
    assert (small, large, after) == (1, 2, 2)   # a scene below PARALLEL_FROM steps on one thread, then gives it back
