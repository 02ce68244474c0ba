"""The sink ([sink] below_y): free beads that fall below y = below_y leave the run.

At every rebuild of the neighbour list (`engine.rebuild`, and before the first list: `engine.initial_state`), each
free bead whose centre lies below below_y becomes a removed bead: fixed (zero inverse mass and inertia), at rest,
its wall springs zeroed, parked at the bottom of the box (y = [box] lo y + R, x and z kept). Between rebuilds no
bead moves further than half the skin, so no free bead is ever further than that below below_y. The scene's rule
(below_y more than skin + 3 R_max above the box's bottom, `granval.scene.sink_floor`) keeps every free bead
further than R_i + R_j + skin from every parked one at a rebuild: no list names a removed bead, a removed bead's
own row is empty (fixed particles list nothing) and it has no candidate walls, and the integrators leave a bead of
zero inverse mass and zero velocity where it is (kernels.kick_drift and half_kick add h F / m = 0; heun_step skips
fixed beads), whether or not the kernels were compiled with the fixed-particle switch. So the kernels need no
switch of their own, and a removed bead costs a few loop checks a step.

The removed beads are the State's (`State.removed`, checkpointed with it); the Model's fixed, inv_mass and
inv_inertia are the scene's with them fixed (`match`), set again wherever a State meets the Model
(`engine.advance`), so a copy of a State (the warm-up step, the replay of a bad frame) never leaves the Model
out of step with the State it runs.
"""
from __future__ import annotations

import numpy as np

from granval.physics import INERTIA_FACTOR


def inverse_masses(mass: np.ndarray, radius: np.ndarray, fixed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(1/m, 1/I) per bead, zero for fixed ones: a fixed bead has infinite mass (I = INERTIA_FACTOR m R^2)."""
    return (np.where(fixed, 0.0, 1.0 / mass),
            np.where(fixed, 0.0, 1.0 / (INERTIA_FACTOR * mass * radius ** 2)))


def match(model, state):
    """The Model's fixed, inv_mass and inv_inertia: the scene's, with the State's removed beads fixed."""
    fixed = model.scene.particles.fixed | state.removed
    inv_mass, inv_inertia = inverse_masses(model.mass, model.radius, fixed)
    model.fixed[:] = fixed
    model.inv_mass[:] = inv_mass
    model.inv_inertia[:] = inv_inertia


def remove_below(model, state) -> int:
    """Every free bead with y < below_y removed: parked at y = box lo y + R with v = w = 0, forces and wall springs
    zeroed, fixed from now on (`match`). Returns how many were removed now."""
    below = ~model.fixed & (state.x[:, 1] < model.scene.sink.below_y)
    count = int(below.sum())
    if count == 0:
        return 0
    state.removed |= below
    state.x[below, 1] = model.box_lo[1] + model.radius[below]
    state.v[below] = 0.0
    state.force[below] = 0.0
    if len(state.w):
        state.w[below] = 0.0
        state.torque[below] = 0.0
    if state.wall_shear.size:
        state.wall_shear[below] = 0.0
    match(model, state)
    return count
