"""The Numba engine: a scene in, an H5MD trajectory out.

`build_model(scene)` lowers the scene into the `Model` (compiled kernels and constant arrays, grouped as the
kernels take them: `data`), `initial_state(model)` into a `State` of plain arrays; `run_scene(scene, out)` advances
it frame by frame, guarded against instabilities (`guards.EnergyGuard`), logging frames crash-safely and
checkpointing the State (`checkpoint`), and finally writes the H5MD trajectory atomically. A scene's [sink] removes
the free beads below it at each rebuild of the neighbour list (`sink`).
"""
from __future__ import annotations

import math
import signal
import threading
import time as wallclock
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from granval import __version__
from granval.claim import claimed
from granval.effects import Effects, effects_of
from granval.integrity import DamagedFile, DamagedFileWarning, check_room, remove_with_partials, set_aside
from granval.physics import INERTIA_FACTOR, TimeStep, particle_masses, time_step
from granval.scene import Scene
from granval.trajectory import OBSERVABLES, TrajectoryWriter

from . import checkpoint as ckpt
from . import sink
from . import startup
from .data import Bodies, Field, Springs
from .guards import ContactWarning, EnergyGuard, check_initial_overlaps, impact_warnings
from .geometry import plane_rows, segment_rows
from .neighbours import list_gaps
from .parameters import contact_parameters
from .parallel import threads_for
from .specialise import kernels_for


class SimulationError(RuntimeError):
    """The run became unphysical (NaN, runaway energy); the message says where and when."""


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) or SIGTERM: the run wrote a checkpoint and stopped; the message says how to resume."""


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
    nbr: tuple             # (start, index, shear) of the full neighbour list (solver/neighbours.py)
    x_built: np.ndarray
    wall_shear: np.ndarray
    budget: np.ndarray     # (3,): dissipated energy so far, dissipation rate and elastic energy at the last forces
    removed: np.ndarray    # (n,) bool: the beads the [sink] took (solver/sink.py); all false without one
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
    fixed: np.ndarray       # the scene's fixed beads and, with a [sink], those it removed (`sink.match`)
    planes: np.ndarray
    segments: np.ndarray
    box_lo: np.ndarray
    box_len: np.ndarray     # 0 on non-periodic axes
    gravity: np.ndarray
    drag_box: np.ndarray
    drag_coefficient: float
    law: tuple              # data.Law: the contact parameters
    skin: float             # absolute, m
    kernels: object         # the kernels module specialised on `effects` (specialise.kernels_for)

    @property
    def bodies(self):
        return Bodies(self.radius, self.mass, self.inv_mass, self.inv_inertia, self.fixed)

    @property
    def field(self):
        return Field(self.box_lo, self.box_len, self.gravity, self.drag_box, self.drag_coefficient)

    def walls(self, x_built):
        """The walls with each particle's candidates for the list built at x_built (kernels.walls_for)."""
        return self.kernels.walls_for(x_built, self.bodies, self.planes, self.segments, self.skin)


def build_model(scene: Scene) -> Model:
    effects = effects_of(scene)
    p = scene.particles
    mass = particle_masses(scene)
    fixed = p.fixed.copy()
    inv_mass, inv_inertia = sink.inverse_masses(mass, p.radius, fixed)
    box_lo, box_len = np.zeros(3), np.zeros(3)
    if scene.box is not None:
        box_lo = scene.box.lo.copy()
        box_len = np.where(scene.box.periodic, scene.box.hi - scene.box.lo, 0.0)
    drag_box, drag_coefficient = np.zeros(6), 0.0
    if scene.drag is not None:
        drag_box = np.concatenate([scene.drag.lo, scene.drag.hi])
        drag_coefficient = float(np.linalg.norm(scene.gravity)) / scene.drag.terminal_velocity ** 2
    kernels = kernels_for(effects)
    return Model(scene=scene, effects=effects, timestep=time_step(scene), radius=p.radius.copy(), mass=mass,
                 inv_mass=inv_mass, inv_inertia=inv_inertia, fixed=fixed,
                 planes=plane_rows(scene.planes), segments=segment_rows(scene.segments),
                 box_lo=box_lo, box_len=box_len, gravity=scene.gravity.copy(), drag_box=drag_box,
                 drag_coefficient=drag_coefficient, law=contact_parameters(scene).as_law(),
                 skin=scene.skin * 2.0 * float(p.radius.max()), kernels=kernels)


def initial_state(model: Model) -> State:
    """The scene's particles at step 0, with the list built and the forces evaluated (springs untouched); with a
    [sink], the beads below it removed before the list is built."""
    from .neighbours import build_neighbours
    p = model.scene.particles
    n = p.count
    rot = model.effects.rotation
    x = p.position.copy()
    image = np.zeros((n, 3), np.int32)
    w = p.angular_velocity.copy() if rot else np.zeros((0, 3))
    if rot:
        w[p.fixed] = 0.0
    v = p.velocity.copy()
    v[p.fixed] = 0.0
    n_walls = len(model.planes) + len(model.segments)
    wall_shear = np.zeros((n, n_walls, 3) if model.effects.history else (0, 0, 3))
    state = State(step=0, x=x, v=v, w=w, image=image, force=np.zeros((n, 3)),
                  torque=np.zeros((n, 3)) if rot else np.zeros((0, 3)), nbr=startup.empty_list(n), x_built=x.copy(),
                  wall_shear=wall_shear, budget=np.zeros(3), removed=np.zeros(n, bool))
    if model.effects.sink:
        sink.match(model, state)
        sink.remove_below(model, state)
    first_list = (x, model.radius, model.fixed, model.box_lo, model.box_len, model.skin, model.effects.history,
                  *startup.empty_list(0))  # no old list to carry springs from
    if getattr(model.kernels, "NEW_HERE", False) and not model.kernels.compute_forces.overloads:
        # a kernel set new to this machine: a helper and this process share the compile of the kernels the first
        # evaluation and the steps call (`startup`)
        force_call = (model.kernels.compute_forces,
                      force_arguments(model, state, startup.empty_contacts(n), startup.empty_walls(model, n)))
        startup.finish(startup.compile_shared(startup.step_jobs(model, state, (build_neighbours, first_list),
                                                                force_call)))
    state.nbr = build_neighbours(*first_list)
    energy = evaluate_forces(model, state)
    # the dissipation rate at t = 0 (Verlet's first trapezoid; kernels.advance) and the elastic energy
    state.budget[1] = energy[:, 1].sum() + energy[:, 2].sum() / model.timestep.dt
    state.budget[2] = energy[:, 0].sum()
    return state


NEAR_BOX = 0.25  # of a periodic length: how far outside the box a coordinate may lie (check_near_box)


def check_near_box(model: Model, x: np.ndarray):
    """ValueError unless every coordinate along a periodic axis lies within NEAR_BOX lengths of the box.

    The pair loop takes the minimum image by two selects (`geometry.near_image`), exact while two coordinates
    differ by less than 1.5 lengths. A scene's particles start inside the box (the scene's validation), every
    step wraps the free ones back into it and fixed ones do not move, so a run keeps to it; this catches a state
    built or moved by hand."""
    periodic = np.flatnonzero(model.box_len > 0.0)
    if periodic.size == 0:
        return
    lo, length = model.box_lo[periodic], model.box_len[periodic]
    rel = (x[:, periodic] - lo) / length
    bad = np.argwhere((rel < -NEAR_BOX) | (rel >= 1.0 + NEAR_BOX))  # not NaN: that is the guards' to report
    if bad.size:
        i, a = bad[0]
        axis = int(periodic[a])
        kind = "fixed particle" if model.fixed[i] else "particle"
        raise ValueError(f"{kind} {i}: position[{axis}] = {x[i, axis]:.6g} m lies outside the periodic box along "
                         f"{'xyz'[axis]} by more than {NEAR_BOX:g} of its length: allowed "
                         f"[{lo[a] - NEAR_BOX * length[a]:.6g}, {lo[a] + (1 + NEAR_BOX) * length[a]:.6g}) m "
                         f"(box [{lo[a]:.6g}, {lo[a] + length[a]:.6g}]); {len(bad)} coordinate(s) in all")


def evaluate_forces(model: Model, state: State, force=None, torque=None) -> np.ndarray:
    """Forces at the current state without advancing the springs (as LIGGGHTS does when a run starts), into the
    State's force and torque or the arrays given; returns the per-particle energy terms (kernels.compute_forces)."""
    m = model
    check_near_box(m, state.x)
    arguments = force_arguments(m, state, contacts_of(m, state), m.walls(state.x), force, torque)
    with threads_for(len(state.x)):
        m.kernels.compute_forces(*arguments)
    return arguments[-1]


def contacts_of(model: Model, state: State):
    """The state's neighbour list as the force kernel takes it (`kernels.contacts_for`), in the blocks `advance`
    takes it in: those of the gaps where the list was built (`neighbours.list_gaps`)."""
    start, index, _ = state.nbr
    gap = list_gaps(state.x_built, model.radius, model.box_len, start, index)
    return model.kernels.contacts_for(start, index, model.bodies.fixed, gap)


def force_arguments(model: Model, state: State, contacts, walls, force=None, torque=None) -> tuple:
    """What `evaluate_forces` passes to `kernels.compute_forces`: the state's springs read into copies (left as
    they are), no rates, dt_shear 0, the forces into the State's arrays or those given, the energy terms into a
    new array (the last)."""
    shear = state.nbr[2]
    springs = Springs(shear, shear.copy(), np.zeros((0, 3)), state.wall_shear, state.wall_shear.copy(),
                      np.zeros((0, 0, 3)), np.zeros(0, np.uint8))
    return (state.x, state.v, state.w, state.v, state.w, model.bodies, contacts, walls, springs, model.law,
            model.field, 0.0, state.force if force is None else force, state.torque if torque is None else torque,
            np.zeros((len(state.x), 3)))


def advance(model: Model, state: State, n_steps: int):
    """n_steps steps of the scene (`kernels.advance`), the list rebuilt between calls of the kernel wherever a
    step finds it due (`rebuild`)."""
    m = model
    if m.effects.sink:
        sink.match(m, state)    # the Model's fixed beads are this State's (a copy may have removed others)
    check_near_box(m, state.x)
    scratch = (np.empty_like(state.v), np.empty_like(state.w))
    done, drifted = 0, False
    with threads_for(len(state.x)):
        while True:
            steps, due = m.kernels.advance(n_steps - done, m.timestep.dt, state.x, state.v, state.w, state.image,
                                           state.force, state.torque, m.bodies, state.nbr, state.x_built,
                                           state.wall_shear, m.planes, m.segments, m.field, m.law, m.skin, scratch,
                                           state.budget, drifted)
            done += steps
            if not due:
                break
            rebuild(m, state)
            state.rebuilds += 1
            # Verlet's step goes on from its forces, Heun's begins, and so does Verlet's under LIGGGHTS' rebuild
            drifted = m.effects.integrator == 0 and not m.kernels.LATE
    state.step += n_steps


def rebuild(model: Model, state: State):
    """The neighbour list built anew at the state's positions (its springs carried over), x_built set to them;
    with a [sink], the free beads below it removed first (`sink.remove_below`)."""
    from .neighbours import build_neighbours
    if model.effects.sink:
        sink.remove_below(model, state)
    state.nbr = build_neighbours(state.x, model.radius, model.fixed, model.box_lo, model.box_len, model.skin,
                                 model.effects.history, *state.nbr)
    state.x_built[:] = state.x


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


def gravitational_energy(model: Model, state: State) -> float:
    """-sum m g.x over the free particles, x unwrapped (periodic recycling keeps falling: no jump)."""
    free = ~model.fixed
    x = state.x[free] + state.image[free] * model.box_len
    return -float(np.sum(model.mass[free] * (x @ model.gravity)))


def elastic_energy(model: Model, state: State) -> float:
    """1/2 k_n d^2 + 1/2 k_t |s|^2 over the contacts of pairs and walls, at the State's positions and springs.

    Verlet's last force evaluation was at these positions (it is in the budget); RK2's last stage was at the
    predictor, so the frame is evaluated here (on scratch arrays) with the springs as stored: the elastic energy
    after the cap plus what the cap would remove (the next step counts that as dissipated).
    """
    if not model.effects.integrator:
        return float(state.budget[2])
    scratch = copy_state(state)
    energy = evaluate_forces(model, scratch)
    return float(energy[:, 0].sum() + energy[:, 2].sum())


def rotational_energy(model: Model, state: State) -> float:
    free = ~model.fixed
    w = angular_velocity(model, state)[free]
    return 0.5 * float(np.sum(INERTIA_FACTOR * model.mass[free] * model.radius[free] ** 2 * np.sum(w ** 2, 1)))


def energies(model: Model, state: State) -> dict:
    """The frame's energy observables (trajectory.OBSERVABLES): the budget E_kin + E_grav + E_el + E_diss is constant.
    The sums are over the free beads: those a [sink] removed leave them, and the budget drops by what they carried."""
    return dict(kinetic_energy=kinetic_energy(model, state), rotational_energy=rotational_energy(model, state),
                gravitational_energy=gravitational_energy(model, state),
                elastic_energy=elastic_energy(model, state), dissipated_energy=float(state.budget[0]))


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


def copy_state(state: State) -> State:
    """A deep copy (the kernels work in place)."""
    return replace(state, x=state.x.copy(), v=state.v.copy(), w=state.w.copy(), image=state.image.copy(),
                   force=state.force.copy(), torque=state.torque.copy(), nbr=tuple(a.copy() for a in state.nbr),
                   x_built=state.x_built.copy(), wall_shear=state.wall_shear.copy(), budget=state.budget.copy(),
                   removed=state.removed.copy())


def warm_up(model: Model, state: State):
    """One step on a copy of `state`: compiles (or loads from the cache) every kernel the run calls and starts the
    thread pool, so that a timed run measures the physics, not the JIT (docs/performance.md). `state` itself is
    untouched, and so are the model's masses (the step may remove beads into a [sink])."""
    masses = replace(model, fixed=model.fixed.copy(), inv_mass=model.inv_mass.copy(),
                     inv_inertia=model.inv_inertia.copy())
    advance(masses, copy_state(state), 1)


def _first_bad_step(model: Model, guard: EnergyGuard, good: State, n_steps: int) -> tuple[int, str]:
    """Replay a frame from its last good State one step at a time: (first bad step, what went wrong).

    The kernels are deterministic, so the replay meets the same trouble at the same step.
    """
    state = copy_state(good)
    for _ in range(n_steps):
        advance(model, state, 1)
        problem = guard.problem(model, state, kinetic_energy(model, state))
        if problem is not None:
            return state.step, problem
    return good.step + n_steps, "the frame went bad but its replay did not (non-deterministic kernels?)"


class _StopFlag:
    """SIGINT/SIGTERM set a flag the frame loop reads, so a checkpoint is written between frames, never mid-step.

    A second signal raises KeyboardInterrupt at once (the last checkpoint on disk stays valid: it is atomic).
    Installed only in the main thread (Python allows signal handlers nowhere else).
    """
    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.raised = None
        self.previous = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self.previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.raised is not None:
            raise KeyboardInterrupt
        self.raised = signal.Signals(signum).name

    def __exit__(self, *exc):
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return False


def _try_resume(scene, model, out, digest, say):
    """(state, frames logged, guard budget, the log's CRC-32, the sink's free particle-steps so far) from a valid
    checkpoint next to `out`, else None (said why); the model's fixed beads are then the state's (its sink's)."""
    path = ckpt.checkpoint_path(out)
    try:
        loaded = ckpt.load_checkpoint(path)
    except DamagedFile as err:
        set_aside(path, str(err), "the run starts over")
        return None
    if loaded is None:
        return None
    meta, arrays = loaded
    ts = model.timestep
    expected = dict(format=ckpt.FORMAT, scene_sha256=ckpt.scene_hash(scene), solver=digest,
                    particles=scene.particles.count, dt=ts.dt, steps_per_frame=ts.steps_per_frame)
    changed = [key for key, value in expected.items() if meta.get(key) != value]
    if changed:
        what = "the scene text changed" if "scene_sha256" in changed else f"{', '.join(changed)} differ"
        say(f"checkpoint {path} does not match this run ({what}); starting over")
        return None
    state = initial_state(model)
    try:
        ckpt.restore_state(state, arrays, meta)
        if model.effects.sink:
            sink.match(model, state)
        return state, int(meta["frames"]), meta["guard"], meta.get("frames_crc32"), int(meta.get("free_steps", 0))
    except (KeyError, TypeError, ValueError) as err:   # a checkpoint of another layout
        set_aside(path, f"{type(err).__name__}: {err}", "the run starts over")
        return None


def run_scene(scene: Scene, out, *, progress: bool = True, scene_path: str = "", checkpoint_frames: int | None = None,
              checkpoint_seconds: float | None = None, resume: bool = False, check_overlaps: bool = False,
              say=print, attrs: dict | None = None) -> dict:
    """Run a scene with the Numba engine and write an H5MD trajectory to `out`; returns run metadata.

    Checkpoints (`out`.checkpoint) are written every `checkpoint_frames` frames and/or `checkpoint_seconds` of wall
    time, and on SIGINT/SIGTERM (then RunInterrupted is raised); with neither given the run keeps none. With
    `resume`, a checkpoint of the same scene text and solver is continued: the trajectory is bitwise the one an
    uninterrupted run writes. A SimulationError (non-finite or runaway state) names the step and the particles;
    the frames up to the last good one are kept in RUN.failed.h5 and an earlier RUN.h5 is left untouched.
    `check_overlaps` refuses deep initial overlaps (`guards.check_initial_overlaps`; the CLI always does, for both
    engines; library callers such as tests may start from deliberate overlaps). `attrs` are stored with the run's
    own attributes (the settled bed's facts, `protocol.bed_attrs`).
    The returned and stored `run_seconds` time the frame loop only: the kernels are compiled (or loaded from the
    cache) and warmed on a copy of the state first, and that is `compile_seconds` (`warm_up`).
    The run claims `out` first (`granval.claim`): a second writer of it, and of its frame log and checkpoint, is
    refused with ClaimError before anything is touched.
    """
    out = Path(out)
    with claimed(out):
        return _run_claimed(scene, out, progress=progress, scene_path=scene_path,
                            checkpoint_frames=checkpoint_frames, checkpoint_seconds=checkpoint_seconds,
                            resume=resume, check_overlaps=check_overlaps, say=say, attrs=attrs)


def _run_claimed(scene: Scene, out: Path, *, progress, scene_path, checkpoint_frames, checkpoint_seconds, resume,
                 check_overlaps, say, attrs) -> dict:
    """run_scene's work, under the claim on `out`."""
    checkpointing = bool(checkpoint_frames) or bool(checkpoint_seconds)
    t0 = wallclock.perf_counter()
    model = build_model(scene)
    if check_overlaps:
        check_initial_overlaps(scene)
    for text in impact_warnings(scene):
        warnings.warn(text, ContactWarning, stacklevel=2)
    ts = model.timestep
    digest = ckpt.solver_digest()
    log_path, ckpt_path = ckpt.frames_path(out), ckpt.checkpoint_path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    resumed = _try_resume(scene, model, out, digest, say) if resume else None
    free_steps = 0   # with a [sink]: the free beads' particle-steps, each frame's counted from its start
    if resumed is not None:
        state, logged, (budget0, floor), crc, free_steps = resumed
        guard = EnergyGuard(budget0, floor, scene.particles.position.copy())
        try:
            log = ckpt.FrameLog(log_path, scene.particles.count, keep_frames=logged, crc=crc)
        except (OSError, ValueError) as err:
            warnings.warn(f"the frame log does not match the checkpoint ({err}); the run starts over",
                          DamagedFileWarning, stacklevel=2)
            resumed = None
    if resumed is not None:
        say(f"resuming {out} from checkpoint {ckpt_path}: step {state.step} of {ts.total_steps}, "
            f"frame {logged - 1} of {ts.frames} (t = {state.step * ts.dt:.6g} s)")
    else:
        if not resume and ckpt_path.exists():
            say(f"starting over: removing the checkpoint {ckpt_path}")
        remove_with_partials(ckpt_path)  # and what a killed save left
        state, free_steps = initial_state(model), 0
        guard = EnergyGuard.for_scene(scene, kinetic_energy(model, state))
        log = ckpt.FrameLog(log_path, scene.particles.count)
    resumed_from = state.step
    warm_up(model, state)
    compile_s = wallclock.perf_counter() - t0

    def store():
        frame = energies(model, state)
        log.append(state.step, state.step * ts.dt, frame["kinetic_energy"], state.x, state.image, state.v,
                   angular_velocity(model, state), frame)

    def save():
        log.sync()
        meta = dict(scene_sha256=ckpt.scene_hash(scene), solver=digest, particles=scene.particles.count,
                    dt=ts.dt, steps_per_frame=ts.steps_per_frame, frames=log.frames, frames_crc32=log.crc,
                    guard=[guard.budget0, guard.floor], free_steps=free_steps)
        ckpt.save_checkpoint(ckpt_path, meta, state)

    finished = failed = False
    try:
        if log.frames == 0:
            store()
        bar = None
        if progress and ts.total_steps * scene.particles.count > 2e7:
            from tqdm import tqdm
            bar = tqdm(total=ts.total_steps, initial=state.step, unit="step", desc="numba", leave=False)
        t1 = last_save = wallclock.perf_counter()
        since_save = 0
        with _StopFlag() as stop:
            while log.frames < ts.frames + 1:
                good = copy_state(state)
                if model.effects.sink:
                    free_steps += int(np.count_nonzero(~model.fixed)) * ts.steps_per_frame
                advance(model, state, ts.steps_per_frame)
                if guard.problem(model, state, kinetic_energy(model, state)) is not None:
                    failed = True
                    _fail(scene, model, guard, good, out, log, ts,
                          dict(attrs_of(scene, model, scene_path), **(attrs or {})))
                store()
                since_save += 1
                if bar is not None:
                    bar.update(ts.steps_per_frame)
                now = wallclock.perf_counter()
                due = ((checkpoint_frames and since_save >= checkpoint_frames)
                       or (checkpoint_seconds and now - last_save >= checkpoint_seconds))
                if stop.raised and checkpointing:
                    save()
                    raise RunInterrupted(f"{stop.raised}: stopped at step {state.step} of {ts.total_steps} "
                                         f"(frame {log.frames - 1} of {ts.frames}); checkpoint written to "
                                         f"{ckpt_path}; run the same command again to resume (--fresh starts "
                                         "over)")
                if stop.raised:
                    raise RunInterrupted(f"{stop.raised}: stopped at step {state.step}; no checkpoint kept")
                if due and log.frames < ts.frames + 1:
                    save()
                    last_save, since_save = wallclock.perf_counter(), 0
        if bar is not None:
            bar.close()
        run_s = wallclock.perf_counter() - t1
        steps = ts.total_steps - resumed_from
        # run_seconds: the warm frame loop only; compile_seconds: set-up, JIT compile or cache load, warm-up step.
        # wall_s is the same warm time under the name the bench, the accuracy study and older runs use.
        meta = dict(run_seconds=run_s, compile_seconds=compile_s, wall_s=run_s, setup_s=compile_s,
                    steps=ts.total_steps, rebuilds=state.rebuilds,
                    particle_steps_per_s=steps * scene.particles.count / max(run_s, 1e-12))
        if model.effects.sink:
            # what the sink saved: `granval plan` prices every bead for every step (at most); these beads did not
            # take the steps after their removal
            meta.update(sink_removed=int(state.removed.sum()), sink_free_particle_steps=int(free_steps))
        # (the attributes stay those LIGGGHTS' runner writes too: the two layouts must match)
        _write_trajectory(scene, model, log, out, dict(attrs_of(scene, model, scene_path), **(attrs or {}), **meta))
        meta["resumed_from_step"] = resumed_from
        finished = True
    finally:
        log.close()
        if finished or failed or not checkpointing:
            # a finished run needs neither; a failed one would fail again; without checkpoints nothing resumes
            log_path.unlink(missing_ok=True)
            remove_with_partials(ckpt_path)  # and what a killed save left
    return meta


def attrs_of(scene: Scene, model: Model, scene_path: str) -> dict:
    ts = model.timestep
    return dict(scene=scene.text, scene_path=scene_path, preset=scene.preset or "", engine="numba",
                engine_version=__version__,
                variant=scene.contact.variant, tangential=scene.contact.tangential,
                integrator=scene.time.integrator, dt=ts.dt, collision_time=ts.collision_time,
                steps_per_collision=scene.time.steps_per_collision,
                effects="; ".join(model.effects.describe()))


def _writer(scene: Scene, model: Model, out: Path, attrs: dict) -> TrajectoryWriter:
    """The trajectory's fixed beads are the scene's: a bead the [sink] removed is a free bead of the run, written
    at its parking place (every slot is kept: H5MD's fixed N), so the statistics count it as drained."""
    box = scene.box
    return TrajectoryWriter(out, radius=model.radius, mass=model.mass, fixed=scene.particles.fixed,
                            box_lo=box.lo if box is not None else np.zeros(3),
                            box_hi=box.hi if box is not None else np.zeros(3),
                            periodic=box.periodic if box is not None else (False, False, False), attrs=attrs,
                            observables=OBSERVABLES)


def _copy_frames(log, writer: TrajectoryWriter):
    for block in log.blocks():
        for f in block:
            writer.append(int(f["step"]), float(f["time"]), position=f["position"], image=f["image"],
                          velocity=f["velocity"], angular_velocity=f["angular_velocity"],
                          **{name: float(f[name]) for name in OBSERVABLES})


def _write_trajectory(scene, model, log, out: Path, attrs: dict):
    """The log -> `out`.partial -> `out` (atomic rename): `out` is a complete trajectory or the earlier file."""
    check_room(out, 1.1 * log.frames * log.dtype.itemsize + 1e6)   # (Fletcher-32, chunk and xdmf overhead)
    writer = _writer(scene, model, out, attrs)
    try:
        _copy_frames(log, writer)
        writer.close()
    except BaseException:
        writer.abort()
        raise


def _fail(scene, model, guard, good: State, out: Path, log, ts, attrs: dict):
    """Find the first bad step, keep the good frames in RUN.failed.h5 and raise SimulationError."""
    step, problem = _first_bad_step(model, guard, good, ts.steps_per_frame)
    failed = ckpt.failed_path(out)
    last = log.frames - 1
    message = (f"the run became unstable at step {step} (t = {step * ts.dt:.6g} s): {problem}. dt = {ts.dt:.4g} s "
               f"(stability limit {ts.stability_limit:.4g} s). The last good frame is frame {last} "
               f"(step {good.step}, t = {good.step * ts.dt:.6g} s), kept with the frames before it in {failed} "
               f"(marked failed, not complete; open it with h5py)"
               + (f"; {out} from an earlier run is untouched" if out.exists() else ""))
    writer = _writer(scene, model, out, dict(attrs, failed_step=step))
    try:
        _copy_frames(log, writer)
        writer.close_incomplete(failed, message)
    except BaseException:
        writer.abort()
        raise
    raise SimulationError(message)
