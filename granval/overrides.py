"""Every Scene -> Scene edit, in one place: the command line's overrides, the scene as it settles, the studies' cases.

The command line's overrides (Appendix A: the friction-model and parameter comparisons), three kinds, applied at
two moments of the settle-then-open protocol (`granval.protocol`):
- replica (`with_replica`): another random packing of the same scene, an independent replica; applied BEFORE
  settling, like geometry.
- geometry (`with_angle`, `with_depth`): the hopper angle alpha moves the plates, a periodic depth (in mean
  diameters) changes the box and the number of beads, so the bed must settle again. They are applied BEFORE
  settling, so such a run gets its own bed (keyed by the scene as it settles: `protocol.state_key`).
- model (`with_model`): tangential model, law variant, mu, e, k_n, N, the integrator (`with_time`) and the run's
  duration. Settling uses the scene's own values (and [settle]'s), so every model shares the bed; they are applied
  AFTER opening. A k_n or N override recomputes dt = tau/N (Eq. 17) for the new contact (an explicit [time] dt is
  dropped); the integrator keeps dt = tau/N and is held to its own stability limit (`physics.time_step`).
Each override is noted in `scene.overrides` ((name, value) pairs); a run stores them as one structured attribute,
attrs['overrides'] (JSON, `run_attributes`), beside the scene text as written (attrs['scene']), so a run says what
it was run with. Runs written before that carry them as `# overrides: ...` comment lines in their scene text, which
`overrides_of` still reads.

The scene as it settles (`settling_scene`, Section 2.4), and the cases of the studies (`granval bench`: a closed
bed, a shallower or deeper one, other contacts, drag everywhere, no walls, a fixed floor, one timed frame;
`granval accuracy`: `with_case`). The studies record their case themselves, so these edits note nothing.
"""
from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np

from granval.generators import GeneratorError, hopper_segments
from granval.limits import lattice_capacity
from granval.scene import (DragZone, Material, Particles, Plane, Scene, SceneError, Sections, Segment, build,
                           parse_scene, parse_sections)
from granval.schema import INTEGRATORS, VARIANTS
from granval.schema import TANGENTIAL_MODELS as TANGENTIAL


def note(scene: Scene, **items) -> Scene:
    """The scene with `items` noted among its overrides (None values left out; a later value of a name wins)."""
    done = dict(scene.overrides)
    done.update((key, str(value)) for key, value in items.items() if value is not None)
    return dataclasses.replace(scene, overrides=tuple(done.items()))


def run_attributes(scene: Scene) -> dict:
    """What a run stores of its overrides: attrs['overrides'], a JSON object of name -> value (strings)."""
    return dict(overrides=json.dumps(dict(scene.overrides), sort_keys=True))


def with_replica(scene: Scene, replica: int | None) -> Scene:
    """Independent replica `replica` (1, 2, ...) of the scene: the [sample] drawn with seed + replica - 1, so the
    bed settles from another random packing (replica 1 is the scene as written). Applied before settling
    (so each replica has its own bed: another packing is another key) and noted in the text."""
    if replica is None or replica == 1:
        return scene
    if not isinstance(replica, int) or replica < 1:
        raise SceneError(f"--replica {replica!r}: a replica is numbered 1, 2, ...")
    if "[sample]" not in scene.text:
        raise SceneError("--replica: the scene has no [sample] generator whose seed could change")
    from granval.scene import parse_scene
    again = parse_scene(scene.text, scene.source or "<scene>", scene.preset or None, seed_offset=replica - 1)
    again = dataclasses.replace(again, source=scene.source, overrides=scene.overrides)
    return note(again, replica=replica)


def with_angle(scene: Scene, angle: float | None) -> Scene:
    """The hopper plates rebuilt at alpha = `angle` degrees over the hopper's own z_range (the plates are the
    scene's last two segments, granval.scene.build). Where steeper plates rise into the [sample] region (its beads
    were placed above the scene's own plates), the beads are placed again, none behind or in the new plates
    (`_regenerated`); otherwise they stay as they are."""
    if angle is None:
        return scene
    if scene.hopper is None:
        raise SceneError("--angle: the scene has no [hopper] whose angle could change")
    if not 0.0 < angle < 90.0:
        raise SceneError(f"--angle {angle!r}: alpha must lie in (0, 90) degrees")
    h = scene.hopper
    if angle > h.angle and "[sample]" in scene.text:
        return note(_regenerated(scene, float(angle)), angle=f"{angle:g}")
    plates = tuple(Segment(corner=c, edge1=e1, edge2=e2)
                   for c, e1, e2 in hopper_segments(h.half_width, h.slit, angle, h.y, *h.z_range))
    opened = dataclasses.replace(scene, segments=scene.segments[:-2] + plates,
                                 hopper=dataclasses.replace(h, angle=float(angle)))
    return note(opened, angle=f"{angle:g}")


def _regenerated(scene: Scene, angle: float) -> Scene:
    """The scene built again from its text at alpha = `angle`, with its replica's seed and its periodic depth
    (`scene.overrides`): the lattice leaves out the sites behind or in the plates (granval.generators
    `above_plates`), so the beads keep the count, and those the old plates left room for keep their places. A
    region whose sites inside the hopper cannot hold the count is refused in one line naming --angle."""
    done = dict(scene.overrides)
    source = scene.source or "<scene>"
    try:
        sections = parse_sections(scene.text, scene.preset or None, int(done.get("replica", 1)) - 1)
        if done.get("depth_diameters") is not None:
            sections = periodic_depth(sections, float(done["depth_diameters"]))
        sections = dataclasses.replace(sections, hopper=dataclasses.replace(sections.hopper, angle=angle))
        built = build(sections, scene.text, source, scene.preset or "")
    except (SceneError, GeneratorError) as err:
        raise SceneError(f"--angle {angle:g}: {source}: {err}") from None
    return dataclasses.replace(built, overrides=scene.overrides)


def with_depth(scene: Scene, diameters: float | None) -> Scene:
    """The scene with its periodic depth set to `diameters` mean diameters (Fig. 9 uses 3 D, the curtain 10 D):
    box, plates, sample region and count, drag zone scale with it (`periodic_depth`). Applied before settling (its
    own bed), after `with_replica` (whose seed it keeps)."""
    if diameters is None:
        return scene
    replica = int(dict(scene.overrides).get("replica", 1))
    deep = _deepened(scene.text, scene.source or "<scene>", scene.preset, diameters, replica - 1)
    return note(dataclasses.replace(deep, overrides=scene.overrides), depth_diameters=f"{diameters:g}")


def _deepened(text: str, source: str, preset: str, diameters: float, seed_offset: int = 0) -> Scene:
    try:
        sections = periodic_depth(parse_sections(text, preset or None, seed_offset), diameters)
        return build(sections, text, source, preset or "")
    except (SceneError, GeneratorError) as err:
        raise SceneError(f"{source}: {err}") from None


def periodic_depth(sections: Sections, diameters: float) -> Sections:
    """The parsed scene with its periodic depth (z) set to `diameters` mean [sample] diameters. Everything spanning
    the depth scales with it: the box, the plates' z_range, the sample region and the drag zone; the sample count
    scales too, so the bed keeps its height, capped at what the region's lattice holds (a narrower depth loses
    whole lattice layers: the bed is then lower, and the run records its count)."""
    where = "--depth-diameters"
    if not (isinstance(diameters, (int, float)) and math.isfinite(diameters) and diameters > 0):
        raise SceneError(f"{where} {diameters!r}: the depth must be a finite number of diameters > 0")
    box, sample = sections.box, sections.sample
    if box is None or not box.periodic[2]:
        raise SceneError(f"{where}: the scene's [box] is not periodic along z, so it has no periodic depth to set")
    if sample is None or sections.particles or sections.rough_walls:
        raise SceneError(f"{where}: only a scene whose particles all come from one [sample] can change its depth")
    if sections.segments or any(abs(p.normal[2]) > 0 for p in sections.planes):
        raise SceneError(f"{where}: the scene has walls across z; only a wall-free periodic depth can change")
    z0 = float(box.lo[2])
    factor = diameters * sample.mean_diameter / (float(box.hi[2]) - z0)

    def along(z):
        return z0 + (float(z) - z0) * factor

    def scaled(vector):
        return np.array([vector[0], vector[1], along(vector[2])], float)

    largest = sample.mean_diameter * (1.0 + sample.cutoff_sigma * sample.std_fraction)
    lo, hi = scaled(sample.region_lo), scaled(sample.region_hi)
    count = max(1, int(round(sample.count * factor)))
    if sample.placement == "lattice":
        count = min(count, int(lattice_capacity(lo + 0.51 * largest, hi - 0.51 * largest, 1.03 * largest)))
    changed = dict(box=dataclasses.replace(box, hi=scaled(box.hi)),
                   sample=dataclasses.replace(sample, region_lo=lo, region_hi=hi, count=count))
    if sections.hopper is not None:
        changed["hopper"] = dataclasses.replace(sections.hopper,
                                                z_range=tuple(along(z) for z in sections.hopper.z_range))
    if sections.drag is not None:
        changed["drag"] = dataclasses.replace(sections.drag, lo=scaled(sections.drag.lo), hi=scaled(sections.drag.hi))
    return dataclasses.replace(sections, **changed)


def with_model(scene: Scene, *, tangential: str | None = None, friction: float | None = None,
               restitution: float | None = None, variant: str | None = None, settled: str | None = None,
               stiffness: float | None = None, steps_per_collision: float | None = None,
               duration: float | None = None, integrator: str | None = None) -> Scene:
    """The scene with another tangential model, mu, e, law variant, normal stiffness k_n, steps per collision N,
    integrator (velocity Verlet or RK2, `with_time`) or run duration (and the settled bed it started from noted)."""
    if integrator is not None and integrator not in INTEGRATORS:
        raise SceneError(f"--integrator {integrator!r}: use one of {', '.join(INTEGRATORS)}")
    if tangential is not None and tangential not in TANGENTIAL:
        raise SceneError(f"--tangential {tangential!r}: use one of {', '.join(TANGENTIAL)}")
    if variant is not None and variant not in VARIANTS:
        raise SceneError(f"--variant {variant!r}: use one of {', '.join(VARIANTS)}")
    if friction is not None and not friction >= 0.0:
        raise SceneError(f"--friction {friction!r}: mu must be >= 0")
    if restitution is not None and not 0.0 < restitution <= 1.0:
        raise SceneError(f"--restitution {restitution!r}: e must lie in (0, 1]")
    if stiffness is not None and not (math.isfinite(stiffness) and stiffness > 0.0):
        raise SceneError(f"--stiffness {stiffness!r}: k_n must be a finite number > 0 (N/m)")
    if steps_per_collision is not None and not (math.isfinite(steps_per_collision) and steps_per_collision >= 4.0):
        raise SceneError(f"--steps-per-collision {steps_per_collision!r}: N must be a finite number >= 4")
    if duration is not None and not (math.isfinite(duration) and duration >= scene.time.output_interval):
        raise SceneError(f"--duration {duration!r}: the run must last at least one output interval "
                         f"({scene.time.output_interval:g} s)")
    material = dataclasses.replace(
        scene.material,
        friction=scene.material.friction if friction is None else float(friction),
        restitution=scene.material.restitution if restitution is None else float(restitution))
    contact = dataclasses.replace(scene.contact, tangential=tangential or scene.contact.tangential,
                                  variant=variant or scene.contact.variant)
    if stiffness is not None:
        contact = with_normal_stiffness(dataclasses.replace(scene, contact=contact), float(stiffness)).contact
    time = scene.time
    if stiffness is not None or steps_per_collision is not None:
        time = dataclasses.replace(time, dt=None, steps_per_collision=time.steps_per_collision
                                   if steps_per_collision is None else float(steps_per_collision))
    if duration is not None:
        time = dataclasses.replace(time, duration=float(duration))
    changed = dataclasses.replace(scene, material=material, contact=contact, time=time)
    if integrator is not None:
        changed = with_time(changed, integrator=integrator)
    return note(changed, tangential=tangential, integrator=integrator, variant=variant, friction=None if friction is None else f"{friction:g}",
                restitution=None if restitution is None else f"{restitution:g}",
                stiffness=None if stiffness is None else f"{stiffness:g}",
                steps_per_collision=None if steps_per_collision is None else f"{steps_per_collision:g}",
                duration=None if duration is None else f"{duration:g}", settled=settled)


def overrides_of(attrs: dict) -> dict:
    """The overrides a run was made with, name -> value: its attrs['overrides'] (JSON), or, in a run written
    before overrides were an attribute, the `# overrides: key=value ...` lines of its scene text, merged."""
    if "overrides" in attrs:
        return dict(json.loads(attrs["overrides"]))
    found = {}
    for line in re.findall(r"^# overrides: (.*)$", attrs.get("scene") or "", flags=re.M):
        found.update(word.split("=", 1) for word in line.split() if "=" in word)
    return found


def scene_of_run(attrs: dict, preset: str | None = None) -> Scene | None:
    """The scene a run was made from: the text and preset stored in it, its geometry overrides (periodic depth,
    alpha) and its k_n, N, integrator and duration applied again, so walls, plates, slit, drag zone, [statistics],
    the contact and the time step are those the engine ran with. None without a scene (synthetic trajectories)."""
    text = attrs.get("scene")
    if not text:
        return None
    done = overrides_of(attrs)
    source, preset = attrs.get("scene_path") or "<run>", preset or attrs.get("preset") or None
    scene = parse_scene(text, source, preset) if done.get("depth_diameters") is None else \
        _deepened(text, source, preset, float(done["depth_diameters"]))
    if done.get("angle") is not None:
        scene = with_angle(scene, float(done["angle"]))
    ran = {key: float(done[name]) for key, name in (("stiffness", "stiffness"),
                                                   ("steps_per_collision", "steps_per_collision"),
                                                   ("duration", "duration")) if name in done}
    if done.get("integrator") is not None:
        ran["integrator"] = str(done["integrator"])
    return with_model(scene, **ran) if ran else scene


# --- the scene as it settles (Section 2.4) ----------------------------------------------------------------------

def settling_scene(scene: Scene) -> Scene:
    """The scene as it settles: a temporary floor closes the slit, e, mu and the tangential model as [settle] asks,
    no drag zone, no [sink] (the slit is closed: nothing falls; so the bed's key does not depend on it), at most
    [settle] duration."""
    s = scene.settle
    floor = Plane(point=np.array([0.0, s.floor_y, 0.0]), normal=np.array([0.0, 1.0, 0.0]))
    material = Material(density=scene.material.density,
                        restitution=s.restitution if s.restitution is not None else scene.material.restitution,
                        friction=s.friction if s.friction is not None else scene.material.friction)
    contact = dataclasses.replace(scene.contact, tangential=s.tangential or scene.contact.tangential)
    frames = max(1, round(s.duration / scene.time.output_interval))
    time = dataclasses.replace(scene.time, duration=frames * scene.time.output_interval)
    return dataclasses.replace(scene, material=material, contact=contact, time=time, planes=scene.planes + (floor,),
                               drag=None, sink=None, settle=None)


# --- the studies' cases (granval bench, granval accuracy) -----------------------------------------------------

def with_normal_stiffness(scene: Scene, k_n: float) -> Scene:
    """The scene at another normal stiffness k_n, its tangential spring k_t scaled with it: the ratio k_t/k_n is the
    scene's (2/7 unless [contact] sets k_t, Eq. 14), as a softened or stiffened contact keeps its shape. (A scene's
    k_t is a number once read, so changing k_n alone would keep the old k_t: at k_n = 1e5 from a 2e3 scene, a
    tangential spring 50 times too soft; the other way, one the time step cannot hold.)"""
    c = scene.contact
    ratio = c.tangential_stiffness / c.normal_stiffness
    return with_contact(scene, normal_stiffness=float(k_n), tangential_stiffness=ratio * float(k_n))


def with_contact(scene: Scene, **changes) -> Scene:
    """The scene with `changes` to its [contact] (as given: dt is not recomputed unless the scene derives it)."""
    return dataclasses.replace(scene, contact=dataclasses.replace(scene.contact, **changes))


def with_time(scene: Scene, **changes) -> Scene:
    """The scene with `changes` to its [time] (steps_per_collision, dt, duration, output_interval, integrator)."""
    return dataclasses.replace(scene, time=dataclasses.replace(scene.time, **changes))


def with_settle(scene: Scene, **changes) -> Scene:
    """The scene with `changes` to its [settle] stage."""
    return dataclasses.replace(scene, settle=dataclasses.replace(scene.settle, **changes))


def with_bed(scene: Scene, state: dict, *, still: bool = False) -> Scene:
    """The scene with its particles replaced by a bed as `protocol.save_state` keeps it (no [settle] stage left);
    `still` starts it at rest (velocities and spins zero)."""
    v, w = state["velocity"], state["angular_velocity"]
    if still:
        v, w = np.zeros_like(v), np.zeros_like(w)
    return dataclasses.replace(scene, settle=None, particles=Particles(
        position=state["position"], velocity=v, angular_velocity=w, radius=state["radius"], fixed=state["fixed"]))


def with_friction(scene: Scene, mu: float) -> Scene:
    return dataclasses.replace(scene, material=dataclasses.replace(scene.material, friction=mu))


def with_case(scene: Scene, c: dict) -> Scene:
    """An accuracy case `c` (granval accuracy): its k_n, tangential model, N and integrator; dt from tau/N."""
    scene = with_contact(with_normal_stiffness(scene, c["k_n"]), tangential=c["tangential"])
    return with_time(scene, steps_per_collision=float(c["N"]), integrator=c["integrator"], dt=None)


def timed(scene: Scene, steps: int) -> Scene:
    """The scene with one frame of exactly `steps` steps of its tau/N (both engines run the same steps)."""
    from granval.physics import time_step
    dt = time_step(scene).dt
    return with_time(scene, dt=dt, output_interval=steps * dt, duration=steps * dt)


def closed(scene: Scene) -> Scene:
    """The bed at rest: the settling floor closes the slit, no drag zone."""
    floor = Plane(point=np.array([0.0, 0.0, 0.0]), normal=np.array([0.0, 1.0, 0.0]))
    return dataclasses.replace(scene, planes=scene.planes + (floor,), drag=None)


def subset(scene: Scene, keep: np.ndarray) -> Scene:
    p = scene.particles
    return dataclasses.replace(scene, particles=Particles(
        position=p.position[keep], velocity=p.velocity[keep], angular_velocity=p.angular_velocity[keep],
        radius=p.radius[keep], fixed=p.fixed[keep]))


def lowest(scene: Scene, count: int) -> Scene:
    """The `count` lowest particles of the bed (a shallower bed of the same packing)."""
    return subset(scene, np.sort(np.argsort(scene.particles.position[:, 1], kind="stable")[:count]))


def deeper(scene: Scene, copies: int) -> Scene:
    """`copies` beds side by side in z (the channel made `copies` times deeper): same packing, more particles."""
    p = scene.particles
    depth = max(pl.point[2] for pl in scene.planes if pl.normal[2] < 0)
    shift = np.arange(copies)[:, None, None] * np.array([0.0, 0.0, depth])
    planes = tuple(dataclasses.replace(pl, point=pl.point * np.array([1, 1, copies])) if pl.normal[2] < 0 else pl
                   for pl in scene.planes)
    segments = tuple(dataclasses.replace(s, edge2=s.edge2 * copies) if abs(s.edge2[2]) > 0 else
                     dataclasses.replace(s, edge1=s.edge1 * copies) for s in scene.segments)
    box = scene.box
    if box is not None:
        hi = box.hi.copy()
        hi[2] = box.lo[2] + copies * (box.hi[2] - box.lo[2])
        box = dataclasses.replace(box, hi=hi)
    rep = lambda a: np.concatenate([a] * copies)
    return dataclasses.replace(scene, planes=planes, segments=segments, box=box, particles=Particles(
        position=(p.position[None] + shift).reshape(-1, 3), velocity=rep(p.velocity),
        angular_velocity=rep(p.angular_velocity), radius=rep(p.radius), fixed=rep(p.fixed)))


def with_fixed_bottom(scene: Scene, fraction: float = 0.05) -> Scene:
    """The lowest `fraction` of the particles fixed (a rough floor made of particles)."""
    p = scene.particles
    fixed = p.fixed.copy()
    fixed[np.argsort(p.position[:, 1], kind="stable")[:int(fraction * p.count)]] = True
    return dataclasses.replace(scene, particles=dataclasses.replace(p, fixed=fixed))


def with_drag_everywhere(scene: Scene, drag: DragZone) -> Scene:
    """The drag zone of Eq. 18 (`drag`'s coefficients) over the whole box: every particle pays for it (LIGGGHTS'
    worst case)."""
    box = scene.box
    return dataclasses.replace(scene, drag=dataclasses.replace(drag, lo=box.lo.copy(), hi=box.hi.copy()))


def without_walls(scene: Scene) -> Scene:
    return dataclasses.replace(scene, planes=(), segments=())
