"""The Numba engine: a scene in, an H5MD trajectory out.

`prepare(scene)` lowers the scene into a `State` of plain arrays plus the `Model` (compiled kernels and constant
arrays); `run_scene(scene, out)` advances it frame by frame and streams frames to the trajectory writer.
"""
from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass

import numpy as np

from granval import __version__
from granval.scene import Scene
from granval.trajectory import TrajectoryWriter

from .effects import Effects, effects_of
from .geometry import plane_rows, segment_rows
from .parameters import INERTIA_FACTOR, TimeStep, contact_parameters, particle_masses, time_step
from .specialise import PARALLEL_FROM, kernels_for


class SimulationError(RuntimeError):
    """The run became unphysical (NaN, runaway energy); the message says where and when."""


@dataclass
class State:
    """Struct of arrays; rotation arrays are (0, 3) when the scene has no friction, springs (0, 3) without history."""
    step: int
    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    image: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    nbr: tuple             # (start, index, shear) of the full neighbour list
    x_built: np.ndarray
    wall_shear: np.ndarray
    rebuilds: int = 0


@dataclass
class Model:
    scene: Scene
    effects: Effects
    timestep: TimeStep
    radius: np.ndarray
    mass: np.ndarray
    inv_mass: np.ndarray
    inv_inertia: np.ndarray
    fixed: np.ndarray
    planes: np.ndarray
    segments: np.ndarray
    box_lo: np.ndarray
    box_len: np.ndarray     # 0 on non-periodic axes
    gravity: np.ndarray
    drag_box: np.ndarray
    drag_coefficient: float
    params: np.ndarray
    skin: float             # absolute, m
    advance: object
    compute_forces: object


def build_model(scene: Scene) -> Model:
    effects = effects_of(scene)
    p = scene.particles
    mass = particle_masses(scene)
    fixed = p.fixed.copy()
    inv_mass = np.where(fixed, 0.0, 1.0 / mass)
    inv_inertia = np.where(fixed, 0.0, 1.0 / (INERTIA_FACTOR * mass * p.radius ** 2))
    box_lo, box_len = np.zeros(3), np.zeros(3)
    if scene.box is not None:
        box_lo = scene.box.lo.copy()
        box_len = np.where(scene.box.periodic, scene.box.hi - scene.box.lo, 0.0)
    drag_box, drag_coefficient = np.zeros(6), 0.0
    if scene.drag is not None:
        drag_box = np.concatenate([scene.drag.lo, scene.drag.hi])
        drag_coefficient = float(np.linalg.norm(scene.gravity)) / scene.drag.terminal_velocity ** 2
    kernels = kernels_for(effects, parallel=p.count >= PARALLEL_FROM)
    return Model(scene=scene, effects=effects, timestep=time_step(scene), radius=p.radius.copy(), mass=mass,
                 inv_mass=inv_mass, inv_inertia=inv_inertia, fixed=fixed,
                 planes=plane_rows(scene.planes), segments=segment_rows(scene.segments),
                 box_lo=box_lo, box_len=box_len, gravity=scene.gravity.copy(), drag_box=drag_box,
                 drag_coefficient=drag_coefficient, params=contact_parameters(scene).as_array(),
                 skin=scene.skin * 2.0 * float(p.radius.max()), advance=kernels.advance,
                 compute_forces=kernels.compute_forces)


def initial_state(model: Model) -> State:
    """The scene's particles at step 0, with the list built and the forces evaluated (springs untouched)."""
    from .neighbours import build_neighbours
    p = model.scene.particles
    n = p.count
    rot = model.effects.rotation
    x = p.position.copy()
    image = np.zeros((n, 3), np.int32)
    w = p.angular_velocity.copy() if rot else np.zeros((0, 3))
    if rot:
        w[model.fixed] = 0.0
    v = p.velocity.copy()
    v[model.fixed] = 0.0
    n_walls = len(model.planes) + len(model.segments)
    wall_shear = np.zeros((n, n_walls, 3) if model.effects.history else (0, 0, 3))
    nbr = build_neighbours(x, model.radius, model.fixed, model.box_lo, model.box_len, model.skin,
                           model.effects.history, np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)))
    state = State(step=0, x=x, v=v, w=w, image=image, force=np.zeros((n, 3)),
                  torque=np.zeros((n, 3)) if rot else np.zeros((0, 3)), nbr=nbr, x_built=x.copy(),
                  wall_shear=wall_shear)
    evaluate_forces(model, state)
    return state


def evaluate_forces(model: Model, state: State):
    """Forces at the current state without advancing the springs (as LIGGGHTS does when a run starts)."""
    m = model
    m.compute_forces(state.x, state.v, state.w, state.v, state.w, m.radius, m.mass, m.fixed, state.nbr[0],
                     state.nbr[1], state.nbr[2], state.nbr[2].copy(), np.zeros((0, 3)), m.planes, m.segments, state.wall_shear,
                     state.wall_shear.copy(), np.zeros((0, 0, 3)), m.box_len, m.gravity, m.drag_box,
                     m.drag_coefficient, m.params, 0.0, state.force, state.torque)


def advance(model: Model, state: State, n_steps: int):
    m = model
    scratch = (np.empty_like(state.v), np.empty_like(state.w))
    nbr, rebuilds = m.advance(n_steps, m.timestep.dt, state.x, state.v, state.w, state.image, state.force,
                              state.torque, m.radius, m.mass, m.inv_mass, m.inv_inertia, m.fixed, state.nbr,
                              state.x_built, state.wall_shear, m.planes, m.segments, m.box_lo, m.box_len,
                              m.gravity, m.drag_box, m.drag_coefficient, m.params, m.skin, scratch)
    state.nbr = nbr
    state.rebuilds += rebuilds
    state.step += n_steps


def kinetic_energy(model: Model, state: State) -> float:
    """Translational + rotational kinetic energy of the free particles (J)."""
    free = ~model.fixed
    e = 0.5 * float(np.sum(model.mass[free] * np.sum(state.v[free] ** 2, axis=1)))
    if model.effects.rotation:
        inertia = INERTIA_FACTOR * model.mass[free] * model.radius[free] ** 2
        e += 0.5 * float(np.sum(inertia * np.sum(state.w[free] ** 2, axis=1)))
    else:
        w0 = model.scene.particles.angular_velocity[free]
        e += 0.5 * float(np.sum(INERTIA_FACTOR * model.mass[free] * model.radius[free] ** 2 * np.sum(w0 ** 2, 1)))
    return e


def angular_velocity(model: Model, state: State) -> np.ndarray:
    """Without friction nothing changes a spin: the scene's initial values hold for the whole run."""
    if model.effects.rotation:
        return state.w
    w = model.scene.particles.angular_velocity.copy()
    w[model.fixed] = 0.0
    return w


def check_finite(model: Model, state: State):
    bad = ~np.isfinite(state.x).all(axis=1) | ~np.isfinite(state.v).all(axis=1)
    if bad.any():
        ids = np.flatnonzero(bad)[:10].tolist()
        raise SimulationError(f"non-finite position or velocity at step {state.step} for particle ids {ids}")


def run_scene(scene: Scene, out, *, progress: bool = True, scene_path: str = "") -> dict:
    """Run a scene with the Numba engine and write an H5MD trajectory to `out`; returns run metadata."""
    t0 = wallclock.perf_counter()
    model = build_model(scene)
    state = initial_state(model)
    compile_s = wallclock.perf_counter() - t0
    ts = model.timestep
    box_lo = scene.box.lo if scene.box is not None else np.zeros(3)
    box_hi = scene.box.hi if scene.box is not None else np.zeros(3)
    periodic = scene.box.periodic if scene.box is not None else (False, False, False)
    attrs = dict(scene=scene.text, scene_path=scene_path, engine="numba", engine_version=__version__,
                 variant=scene.contact.variant, tangential=scene.contact.tangential,
                 integrator=scene.time.integrator, dt=ts.dt, collision_time=ts.collision_time,
                 steps_per_collision=scene.time.steps_per_collision, effects="; ".join(model.effects.describe()))
    writer = TrajectoryWriter(out, radius=model.radius, mass=model.mass, fixed=model.fixed, box_lo=box_lo,
                              box_hi=box_hi, periodic=periodic, attrs=attrs)
    try:
        frames = range(ts.frames)
        bar = None
        if progress and ts.total_steps * scene.particles.count > 2e7:
            from tqdm import tqdm
            bar = tqdm(total=ts.total_steps, unit="step", desc="numba", leave=False)

        def store():
            writer.append(state.step, state.step * ts.dt, position=state.x, image=state.image, velocity=state.v,
                          angular_velocity=angular_velocity(model, state),
                          kinetic_energy=kinetic_energy(model, state))
        store()
        t1 = wallclock.perf_counter()
        for _ in frames:
            advance(model, state, ts.steps_per_frame)
            check_finite(model, state)
            store()
            if bar is not None:
                bar.update(ts.steps_per_frame)
        if bar is not None:
            bar.close()
        run_s = wallclock.perf_counter() - t1
        meta = dict(wall_s=run_s, setup_s=compile_s, steps=ts.total_steps, rebuilds=state.rebuilds,
                    particle_steps_per_s=ts.total_steps * scene.particles.count / max(run_s, 1e-12))
        writer.set_attrs(**meta)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    return meta
