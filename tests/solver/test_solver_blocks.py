"""The force kernel's blocks of particles (`neighbours.balanced_blocks`, `kernels.block_count`): consecutive, none
empty, an even count, and of equal work within one particle's weight, where blocks of equal particle counts are
not (a bed's surface, a dilute region). Each thread takes an equal count of blocks, so this is its share."""
import numpy as np
import pytest

from granval.scene import parse_scene
from granval.solver.engine import advance, build_model, contacts_of, initial_state
from granval.solver.neighbours import CONTACT_COST, ROW_COST, balanced_blocks
from test_solver_mirror import cloud


def weights(start, gap, fixed):
    """Each particle's weight as `balanced_blocks` states it."""
    owner = np.repeat(np.arange(len(start) - 1), np.diff(start))
    touching = np.bincount(owner, weights=gap < 0, minlength=len(start) - 1)
    return np.where(fixed, 1, ROW_COST + np.diff(start) + CONTACT_COST * touching)


def layered(n, dense):
    """A list of n rows: the first `dense` rows have 12 entries, 6 touching; the rest 4, none touching."""
    rows = np.where(np.arange(n) < dense, 12, 4)
    start = np.concatenate([[0], np.cumsum(rows)]).astype(np.int64)
    gap = np.concatenate([np.r_[-np.ones(6), np.ones(6)] if i < dense else np.ones(4) for i in range(n)])
    return start, gap


@pytest.mark.parametrize("count", [1, 2, 6, 10])
def test_blocks_of_equal_work_within_one_particle(count):
    n = 1000
    start, gap = layered(n, 600)
    fixed = np.zeros(n, bool)
    fixed[::97] = True
    bounds = balanced_blocks(start, gap, fixed, count)
    assert bounds[0] == 0 and bounds[-1] == n and len(bounds) == count + 1
    assert (np.diff(bounds) > 0).all()                               # consecutive, none empty
    w = weights(start, gap, fixed)
    work = np.add.reduceat(w, bounds[:-1])
    assert abs(work - w.sum() / count).max() <= w.max()
    if count > 1:  # the check can fail: blocks of equal particle counts are far apart here
        equal_counts = np.add.reduceat(w, np.arange(0, n, n // count)[:count])
        assert abs(equal_counts - w.sum() / count).max() > 3 * w.max()


def test_as_many_blocks_as_particles_leave_none_empty():
    start, gap = layered(5, 5)
    bounds = balanced_blocks(start, gap, np.zeros(5, bool), 5)
    assert bounds.tolist() == [0, 1, 2, 3, 4, 5]


def test_the_block_count_is_even_and_follows_the_particle_count():
    k = build_model(parse_scene(cloud("paper", "verlet", periodic=True))).kernels
    counts = {n: k.block_count(n) for n in (0, 100, 200, 1000, 3000, 10000, 100000)}
    assert counts == {0: 1, 100: 1, 200: 2, 1000: 2, 3000: 4, 10000: 10, 100000: 98}


def test_the_steps_blocks_are_those_of_the_list_and_its_build_positions():
    """A state's blocks depend on its list and x_built alone, not on where the particles are now: a resumed run
    (which holds both) takes the very blocks an uninterrupted one did."""
    m = build_model(parse_scene(cloud("paper", "verlet", periodic=True)))
    s = initial_state(m)
    advance(m, s, 5)
    before = contacts_of(m, s).bounds.copy()
    assert len(before) == m.kernels.block_count(len(s.x)) + 1 and before[-1] == len(s.x)
    s.x[:] = s.x[::-1]  # anything else now
    assert contacts_of(m, s).bounds.tolist() == before.tolist()
