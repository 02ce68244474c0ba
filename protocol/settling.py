"""Settling to rest (Section 2.4): the bed runs in the Numba engine with the slit closed by a temporary floor (the
scene as `settling_scene` makes it) until its fastest bead stays slower than [settle] rest_speed for as long as a
bead takes to fall one diameter, at most [settle] duration; a bed still moving at the cap is refused."""
from __future__ import annotations

import numpy as np

from granval.overrides import settling_scene, with_bed
from granval.physics import rest_frames
from granval.scene import Scene, SceneError


# A bed whose fastest bead has stayed slower than this many rest_speeds for the rest test's frames is quenched: no
# bead is falling or sliding into place any more (one that slides from rest gains g dt ~ 0.1 m/s in a frame), and
# what is left is a rattler rocking in its cage (rolling, or on its undamped tangential springs) for ever.
QUENCH_BELOW = 3.0


class MovingBed(SceneError):
    """The settled bed is not at rest by the [settle] cap (and moving beds were not allowed)."""


def settle(scene: Scene, *, progress: bool = False, start: dict | None = None) -> dict:
    """Run the settling stage with the Numba engine until the bed is at rest, at most [settle] duration (the cap).
    `start`: a bed (a cut one, `protocol.cut`) to settle from instead of the scene's own particles.

    At rest: the fastest free particle slower than rest_speed in `rest_frames` consecutive frames. After as many
    frames below QUENCH_BELOW rest_speeds, the last of them above rest_speed, every free bead's velocity and spin is
    set to zero, and the watch starts again: a bed that stays still from rest is at rest, whatever mode (a bead rolling in a pocket, a sticking
    spring without damping) would otherwise keep one bead moving for ever. The springs keep their stretch.
    """
    from granval.solver.engine import advance, build_model, check_finite, initial_state
    stage = settling_scene(scene) if start is None else with_bed(settling_scene(scene), start)
    model = build_model(stage)
    state = initial_state(model)
    ts = model.timestep
    free = ~model.fixed
    needed, quiet, calm, quenches = rest_frames(stage), 0, 0, 0
    max_speed = float("inf")
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=ts.frames, unit="frame", desc="settling", leave=False, disable=None)
    for _ in range(ts.frames):
        advance(model, state, ts.steps_per_frame)
        check_finite(model, state)
        if bar is not None:
            bar.update(1)
        max_speed = float(np.sqrt((state.v[free] ** 2).sum(axis=1)).max())
        quiet = quiet + 1 if max_speed < scene.settle.rest_speed else 0
        calm = calm + 1 if max_speed < QUENCH_BELOW * scene.settle.rest_speed else 0
        if quiet >= needed:
            break
        if quiet == 0 and calm >= needed:
            state.v[free] = 0.0
            if model.effects.rotation:
                state.w[free] = 0.0
            quenches += 1
            calm = 0
    if bar is not None:
        bar.close()
    w = state.w if model.effects.rotation else np.zeros_like(state.v)
    return dict(position=state.x.copy(), velocity=state.v.copy(), angular_velocity=w.copy(),
                radius=model.radius.copy(), fixed=model.fixed.copy(), time=state.step * ts.dt,
                max_speed=max_speed, rested=bool(quiet >= needed), quenches=quenches)


def check_at_rest(scene: Scene, state: dict, *, allow_moving: bool = False, where: str = ""):
    """Refuse a bed that did not come to rest (MovingBed, one line naming its fastest speed and the cap)."""
    if state["rested"] or allow_moving:
        return
    name = where or (scene.source or "the scene")
    preset = f" (preset {scene.preset})" if scene.preset else ""
    raise MovingBed(f"{name}{preset}: the bed is not at rest after {float(state['time']):.3g} s of settling "
                    f"(the cap, [settle] duration = {scene.settle.duration:g} s): its fastest particle moves at "
                    f"{float(state['max_speed']):.3g} m/s, at rest means below [settle] rest_speed = "
                    f"{scene.settle.rest_speed:g} m/s for {rest_frames(scene)} frames; raise settle.duration, or "
                    "run with --allow-moving-bed to accept it")
