"""A pair of free particles of one block is evaluated once, and the partner's entry reads the result mirrored
(`neighbours.mirror_entries`, `kernels.compute_forces`). That may change no bit: forces, torques, energy shares,
springs and their rates must be those of evaluating every entry from its own side, for any block size, with the
paper's levers (R) and LIGGGHTS' (R - overlap/2), polydisperse beads, fixed partners and periodic images."""
import numpy as np
import pytest

from granval.scene import parse_scene
from granval.solver.data import Contacts, Springs
from granval.solver.engine import advance, build_model, initial_state
from granval.solver.neighbours import mirror_entries
from scene_text import scene_toml

R = 0.0015


def cloud(variant, integrator, periodic, n=343, seed=5):
    """A dense polydisperse cloud (every seventh bead fixed), random velocities and spins, the history law."""
    rng = np.random.default_rng(seed)
    side = round(n ** (1 / 3))
    spacing = 2.05 * R
    lattice = np.array([(a, b, c) for a in range(side) for b in range(side) for c in range(side)])
    pos = (lattice + 0.5) * spacing + rng.uniform(-0.08, 0.08, (n, 3)) * R
    rad = rng.uniform(0.9, 1.1, n) * R
    particles = [dict(position=p, velocity=rng.normal(0, 0.2, 3), angular_velocity=rng.normal(0, 80, 3), radius=r,
                      fixed=(q % 7 == 3)) for q, (p, r) in enumerate(zip(pos, rad))]
    box = ((0.0, 0.0, 0.0), (side * spacing,) * 3, (True, True, True)) if periodic else None
    return scene_toml(particles=particles, variant=variant, tangential="history", integrator=integrator,
                      restitution=0.9, friction=0.3, box=box, duration=3e-3, output_interval=3e-4)


def loaded(variant, integrator, periodic):
    """The cloud after 40 steps: its springs loaded, some contacts sliding."""
    m = build_model(parse_scene(cloud(variant, integrator, periodic)))
    s = initial_state(m)
    advance(m, s, 40)
    return m, s


def evaluate(m, s, contacts, block):
    """One evaluation with springs advancing by dt; the bytes of everything it writes."""
    n, shear = len(s.x), s.nbr[2]
    out, slip = shear.copy(), np.zeros_like(shear) if m.effects.integrator == 1 else np.zeros((0, 3))
    force, torque, energy = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    springs = Springs(shear, out, slip, s.wall_shear, s.wall_shear.copy(), np.zeros((0, 0, 3)),
                      np.zeros(0, np.uint8))
    m.kernels.compute_forces(s.x, s.v, s.w, s.v, s.w, m.bodies, contacts, m.walls(s.x), springs, m.law, m.field,
                             m.timestep.dt, force, torque, energy, m.kernels.ALL, block)
    return {name: a.tobytes() for name, a in dict(force=force, torque=torque, energy=energy, springs=out,
                                                   slip=slip).items()}, out


def brute_mirror(start, index, block):
    """mirror_entries as its docstring states it, by a search over all entries."""
    owner = np.repeat(np.arange(len(start) - 1), np.diff(start))
    entry = {(int(i), int(j)): k for k, (i, j) in enumerate(zip(owner, index))}
    return np.array([entry[(j, i)] if i - i % block <= j < i and (j, i) in entry else -1
                     for i, j in zip(owner.tolist(), index.tolist())], np.int64)


@pytest.mark.parametrize("block", [1, 8, 100, 343])
def test_mirror_pairs_each_entry_with_the_partners_entry_in_its_block(block):
    m = build_model(parse_scene(cloud("paper", "verlet", periodic=True)))
    start, index, _ = initial_state(m).nbr
    mirror = mirror_entries(start, index, block)
    np.testing.assert_array_equal(mirror, brute_mirror(start, index, block))
    owner = np.repeat(np.arange(len(start) - 1), np.diff(start))
    paired = mirror >= 0
    assert np.array_equal(index[mirror[paired]], owner[paired])  # the entry found lists the particle back
    assert (paired.sum() > 0) == (block > 1)
    assert not paired[m.fixed[index]].any()  # a fixed partner lists nothing: evaluated from the free side alone


@pytest.mark.parametrize("variant, integrator, periodic", [("paper", "verlet", False), ("paper", "verlet", True),
                                                            ("liggghts", "verlet", True), ("paper", "rk2", True)])
def test_a_pair_evaluated_once_gives_the_bits_of_both_sides(variant, integrator, periodic):
    m, s = loaded(variant, integrator, periodic)
    start, index, _ = s.nbr
    n = len(s.x)
    reference, springs = evaluate(m, s, Contacts(start, index, np.zeros(0, np.int64)), block=0)
    assert np.count_nonzero(np.abs(springs).sum(axis=1)) > n  # loaded springs: the history is exercised
    assert np.count_nonzero(np.frombuffer(reference["torque"])) > n
    for block in (1, 7, 64, n, 0):
        size = block if block > 0 else m.kernels.block_size(n)
        mirror = mirror_entries(start, index, size)
        if block == 0:  # as Verlet's and Heun's steps have it
            np.testing.assert_array_equal(m.kernels.contacts_for(start, index).mirror, mirror)
        if size >= 64:
            assert (mirror >= 0).sum() > 0.3 * len(index)  # most pairs are evaluated once
        got, _ = evaluate(m, s, Contacts(start, index, mirror), block)
        for name in reference:
            assert got[name] == reference[name], f"{name} differs with blocks of {block}"


def test_the_static_law_keeps_no_mirror():
    """MIRROR is the history law's alone: the static law's evaluation is too cheap to pay for the search."""
    m = build_model(parse_scene(cloud("paper", "verlet", periodic=False).replace('tangential = "history"',
                                                                                 'tangential = "static"')))
    start, index, _ = initial_state(m).nbr
    assert not m.kernels.MIRROR and m.kernels.contacts_for(start, index).mirror.size == 0
