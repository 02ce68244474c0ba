"""A pair of free particles of one block is tested and evaluated once, at the earlier row, for both particles
(`kernels.contacts_for`, `neighbours.twin_entries`, `kernels.compute_forces`). The pair's law is bitwise
antisymmetric, so the springs (both copies) and their rates are the very bits of evaluating every entry from its
own side (blocks of one particle), and the forces, torques and energy shares differ only by the order of their
sums; for both tangential laws, the paper's levers (R) and LIGGGHTS' (R - overlap/2), polydisperse beads, fixed
partners and periodic images."""
import numpy as np
import pytest

from granval.scene import parse_scene
from granval.solver.data import Springs
from granval.solver.engine import advance, build_model, contacts_of, initial_state
from granval.solver.neighbours import list_gaps, twin_entries
from scene_text import scene_toml

R = 0.0015


def cloud(variant, integrator, periodic, tangential="history", n=343, seed=5):
    """A dense polydisperse cloud (every seventh bead fixed), random velocities and spins."""
    rng = np.random.default_rng(seed)
    side = round(n ** (1 / 3))
    spacing = 2.05 * R
    lattice = np.array([(a, b, c) for a in range(side) for b in range(side) for c in range(side)])
    pos = (lattice + 0.5) * spacing + rng.uniform(-0.08, 0.08, (n, 3)) * R
    rad = rng.uniform(0.9, 1.1, n) * R
    particles = [dict(position=p, velocity=rng.normal(0, 0.2, 3), angular_velocity=rng.normal(0, 80, 3), radius=r,
                      fixed=(q % 7 == 3)) for q, (p, r) in enumerate(zip(pos, rad))]
    box = ((0.0, 0.0, 0.0), (side * spacing,) * 3, (True, True, True)) if periodic else None
    return scene_toml(particles=particles, variant=variant, tangential=tangential, integrator=integrator,
                      restitution=0.9, friction=0.3, box=box, duration=3e-3, output_interval=3e-4)


def loaded(variant, integrator, periodic, tangential="history"):
    """The cloud after 40 steps: its springs loaded, some contacts sliding."""
    m = build_model(parse_scene(cloud(variant, integrator, periodic, tangential)))
    s = initial_state(m)
    advance(m, s, 40)
    return m, s


def evaluate(m, s, block):
    """One evaluation with springs advancing by dt, in blocks of `block` particles: what it writes."""
    n, (start, index, shear) = len(s.x), s.nbr
    out, slip = shear.copy(), np.zeros_like(shear) if m.effects.integrator == 1 else np.zeros((0, 3))
    force, torque, energy = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    springs = Springs(shear, out, slip, s.wall_shear, s.wall_shear.copy(), np.zeros((0, 0, 3)),
                      np.zeros(0, np.uint8))
    gap = list_gaps(s.x_built, m.radius, m.box_len, start, index)
    contacts = m.kernels.contacts_for(start, index, m.bodies.fixed, gap, block)
    m.kernels.compute_forces(s.x, s.v, s.w, s.v, s.w, m.bodies, contacts, m.walls(s.x), springs, m.law, m.field,
                             m.timestep.dt, force, torque, energy)
    m.kernels.mirror_springs(contacts, out)  # Verlet's kernels leave the later copies to `advance`
    return dict(force=force, torque=torque, energy=energy, springs=out, slip=slip), contacts


def owners(start):
    return np.repeat(np.arange(len(start) - 1), np.diff(start))


def uniform(n, block):
    """The bounds of blocks of `block` particles (the last one shorter)."""
    return np.append(np.arange(0, n, block), n).astype(np.int64)


def brute_twins(start, index, fixed, block):
    """twin_entries as its docstring states it, by a search over all entries."""
    entry = {(int(i), int(j)): k for k, (i, j) in enumerate(zip(owners(start), index))}
    return np.array([entry[(j, i)] if (i // block == j // block and i != j and not fixed[i] and not fixed[j]
                                       and (j, i) in entry) else -1
                     for i, j in zip(owners(start).tolist(), index.tolist())], np.int64)


@pytest.mark.parametrize("block", [1, 8, 100, 343])
def test_twins_pair_the_two_entries_of_a_pair_of_one_block(block):
    m = build_model(parse_scene(cloud("paper", "verlet", periodic=True)))
    start, index, _ = initial_state(m).nbr
    twin = twin_entries(start, index, m.fixed, uniform(len(start) - 1, block))
    np.testing.assert_array_equal(twin, brute_twins(start, index, m.fixed, block))
    paired = twin >= 0
    assert np.array_equal(twin[twin[paired]], np.flatnonzero(paired))  # each the other's twin
    assert np.array_equal(index[twin[paired]], owners(start)[paired])  # the entry found lists the particle back
    assert (paired.sum() > 0) == (block > 1)
    assert not paired[m.fixed[index]].any()  # a fixed partner lists nothing: evaluated from the free side alone


@pytest.mark.parametrize("tangential", ["history", "static"])
@pytest.mark.parametrize("block", [1, 8, 100])
def test_each_row_tests_its_entries_but_the_pairs_an_earlier_row_of_its_block_tests(tangential, block):
    m = build_model(parse_scene(cloud("paper", "verlet", periodic=True, tangential=tangential)))
    start, index, _ = initial_state(m).nbr
    c = m.kernels.contacts_for(start, index, m.fixed, np.zeros(len(index)), block)
    owner = owners(start)
    earlier = (index // block == owner // block) & (index < owner) & ~m.fixed[index]
    np.testing.assert_array_equal(c.tested, np.flatnonzero(~earlier))  # in list order
    np.testing.assert_array_equal(c.tested_start, np.searchsorted(c.tested, start))
    assert c.bounds.tolist() == uniform(len(start) - 1, block).tolist() and (earlier.sum() > 0) == (block > 1)
    pairs = {frozenset((int(owner[k]), int(index[k]))) for k in c.tested}
    assert pairs == {frozenset((int(i), int(j))) for i, j in zip(owner, index)}  # every pair still tested
    if tangential == "static":
        assert c.mirror.size == 0  # no springs, no second copy to write: no search
    else:
        np.testing.assert_array_equal(c.mirror, twin_entries(start, index, m.fixed, c.bounds))


@pytest.mark.parametrize("tangential, variant, integrator, periodic", [
    ("history", "paper", "verlet", False), ("history", "paper", "verlet", True),
    ("history", "liggghts", "verlet", True), ("history", "paper", "rk2", True), ("static", "paper", "verlet", True),
    ("static", "liggghts", "verlet", False)])
def test_a_pair_evaluated_once_gives_what_both_sides_give(tangential, variant, integrator, periodic):
    m, s = loaded(variant, integrator, periodic, tangential)
    n = len(s.x)
    reference, _ = evaluate(m, s, block=1)  # no two free particles share a block: every entry from its own side
    assert np.count_nonzero(np.frombuffer(reference["torque"])) > n
    if tangential == "history":
        assert np.count_nonzero(np.abs(reference["springs"]).sum(axis=1)) > n  # loaded springs
    for block in (7, 64, n, 0):  # 0: the blocks of equal work the steps take
        got, c = evaluate(m, s, block)
        if np.diff(c.bounds).min() >= 64:
            assert len(c.tested) < 0.75 * len(s.nbr[1])  # most pairs of free beads tested once
        for name in ("springs", "slip"):  # one evaluation per pair, its copies negated: the same bits
            assert got[name].tobytes() == reference[name].tobytes(), f"{name} differs with blocks of {block}"
        for name in ("force", "torque", "energy"):  # the same terms, summed in another order
            scale = np.abs(reference[name]).max()
            np.testing.assert_allclose(got[name], reference[name], rtol=0, atol=1e-13 * scale,
                                       err_msg=f"{name} with blocks of {block}")
        assert not np.array_equal(got["force"], np.zeros_like(got["force"]))


@pytest.mark.parametrize("variant", ["paper", "liggghts"])
def test_verlet_writes_the_later_copies_once_per_call_and_rebuild_and_changes_nothing(variant):
    """Verlet's steps write only the earlier row's spring of a pair of one block (`kernels.mirror_springs` writes
    the later one before each rebuild and when `advance` returns): one call of many steps, through rebuilds, gives
    the very bits of one call per step (whose copies are written after every step), springs included."""
    m = build_model(parse_scene(cloud(variant, "verlet", periodic=True)))
    one_call, per_step = initial_state(m), initial_state(m)
    steps = 400
    advance(m, one_call, steps)
    for _ in range(steps):
        advance(m, per_step, 1)
    assert one_call.rebuilds >= 2 and one_call.rebuilds == per_step.rebuilds
    for name in ("x", "v", "w", "wall_shear"):
        assert getattr(one_call, name).tobytes() == getattr(per_step, name).tobytes(), name
    for a, b in zip(one_call.nbr, per_step.nbr):
        assert a.tobytes() == b.tobytes()
    start, index, shear = one_call.nbr
    twin = contacts_of(m, one_call).mirror
    earlier = np.flatnonzero(twin > np.arange(len(twin)))
    assert np.count_nonzero(np.abs(shear[earlier]).sum(axis=1)) > 50  # loaded springs with a later copy
    assert (-shear[earlier] + 0.0).tobytes() == (shear[twin[earlier]] + 0.0).tobytes()
