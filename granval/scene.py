"""The scene file (TOML): the single source of truth that both engines run.

`load_scene(path)` reads and validates a file and returns a `Scene` of plain dataclasses in SI units.
Every bad value raises `SceneError` naming the key, the value and the allowed range; the schema is in
scenes/README.md. A `[presets.NAME]` table is merged in first when a preset is asked for; generated packings
(`[sample]`, `[[rough_wall]]`) and the `[hopper]` plates are expanded by `granval.generators`.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granval.generators import (GeneratorError, hcp_layer, hcp_layer_count, hopper_segments, lattice_positions,
                                random_positions, truncated_gaussian_diameters)
from granval.limits import (MemoryLimitError, bytes_per_particle, check_memory, lattice_capacity,
                            random_capacity)

TANGENTIAL_MODELS = ("none", "static", "history")
VARIANTS = ("paper", "liggghts")
INTEGRATORS = ("verlet", "rk2")


class SceneError(ValueError):
    """A scene file that cannot be run; the message names the key and the allowed values."""


@dataclass(frozen=True)
class Material:
    density: float
    restitution: float
    friction: float


@dataclass(frozen=True)
class Contact:
    normal_stiffness: float
    tangential: str
    tangential_stiffness: float
    tangential_damping: float
    variant: str


@dataclass(frozen=True)
class Time:
    steps_per_collision: float
    integrator: str
    duration: float
    output_interval: float
    dt: float | None = None    # explicit time step; refused above the stability limit (default: tau/N)


@dataclass(frozen=True)
class Plane:
    """Infinite wall; particles live on the side `normal` points to."""
    point: np.ndarray
    normal: np.ndarray  # unit length


@dataclass(frozen=True)
class Segment:
    """Finite plane wall: the parallelogram corner + a*edge1 + b*edge2, 0 <= a, b <= 1 (two-sided)."""
    corner: np.ndarray
    edge1: np.ndarray
    edge2: np.ndarray


@dataclass(frozen=True)
class Box:
    lo: np.ndarray
    hi: np.ndarray
    periodic: tuple[bool, bool, bool]


@dataclass(frozen=True)
class DragZone:
    """Eq. 18: F = -c |v| v for particles whose centre is inside [lo, hi]; c = m |g| / v_terminal^2."""
    lo: np.ndarray
    hi: np.ndarray
    terminal_velocity: float


@dataclass(frozen=True)
class Hopper:
    """Two plates at angle alpha (degrees from horizontal) closing a channel of half-width W to a slit at height y."""
    half_width: float
    slit: float
    angle: float
    y: float


@dataclass(frozen=True)
class Settle:
    """Section 2.4: settle with the slit closed by a temporary floor at `floor_y`, optionally with larger e and mu
    and another tangential model, until the bed is at rest (`protocol.settle`), at most `duration` (the cap)."""
    duration: float
    rest_speed: float
    floor_y: float
    restitution: float | None
    friction: float | None
    tangential: str | None = None


@dataclass(frozen=True)
class Statistics:
    """Where the paper's statistics are taken (Section 3.3): a y window for channel profiles, the slit plane for
    the mass flow rate, and the time averaging starts from."""
    y_window: tuple[float, float] | None
    slit_y: float | None
    start: float


@dataclass(frozen=True)
class Particles:
    """Struct of arrays, one row per particle."""
    position: np.ndarray          # (n, 3)
    velocity: np.ndarray          # (n, 3)
    angular_velocity: np.ndarray  # (n, 3)
    radius: np.ndarray            # (n,)
    fixed: np.ndarray             # (n,) bool

    @property
    def count(self) -> int:
        return len(self.radius)


@dataclass(frozen=True)
class Scene:
    material: Material
    contact: Contact
    time: Time
    gravity: np.ndarray
    planes: tuple[Plane, ...]
    segments: tuple[Segment, ...]
    box: Box | None
    drag: DragZone | None
    particles: Particles
    skin: float                   # neighbour-list skin as a fraction of the largest diameter
    hopper: Hopper | None = None
    settle: Settle | None = None
    statistics: Statistics | None = None
    preset: str = ""
    text: str = field(default="", compare=False)  # the file as written, stored with every run
    source: str = field(default="<string>", compare=False)


# --- validation helpers ------------------------------------------------------------------------

def _fail(where: str, key: str, value, allowed: str):
    raise SceneError(f"{where}: {key} = {value!r} is not allowed; expected {allowed}")


def _check_keys(table: dict, allowed: set[str], where: str):
    if not isinstance(table, dict):
        raise SceneError(f"{where}: expected a table, got {table!r}")
    for key in table:
        if key not in allowed:
            raise SceneError(f"{where}: unknown key {key!r}; allowed keys are {', '.join(sorted(allowed))}")


def _number(table: dict, key: str, where: str, *, default=None, lo=None, hi=None,
            lo_open=False, hi_open=False) -> float:
    if key not in table:
        if default is None:
            raise SceneError(f"{where}: missing key {key!r}")
        return float(default)
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(where, key, value, "a finite number" + _range_text(lo, hi, lo_open, hi_open))
    bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
    bad_hi = hi is not None and (value >= hi if hi_open else value > hi)
    if bad_lo or bad_hi:
        _fail(where, key, value, "a number" + _range_text(lo, hi, lo_open, hi_open))
    return float(value)


def _range_text(lo, hi, lo_open, hi_open) -> str:
    if lo is None and hi is None:
        return ""
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    return f" in {left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"


def _choice(table: dict, key: str, where: str, choices: tuple[str, ...], default: str) -> str:
    value = table.get(key, default)
    if value not in choices:
        _fail(where, key, value, "one of " + ", ".join(f'"{c}"' for c in choices))
    return value


def _vector(table: dict, key: str, where: str, *, default=None, nonzero=False) -> np.ndarray:
    if key not in table:
        if default is None:
            raise SceneError(f"{where}: missing key {key!r}")
        return np.array(default, dtype=float)
    value = table[key]
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in value))
    if not ok:
        _fail(where, key, value, "a list of three finite numbers [x, y, z] in m (or m/s, rad/s)")
    vec = np.array(value, dtype=float)
    if nonzero and not np.linalg.norm(vec) > 0.0:
        _fail(where, key, value, "a vector of non-zero length")
    return vec


def _bool(table: dict, key: str, where: str, default: bool) -> bool:
    value = table.get(key, default)
    if not isinstance(value, bool):
        _fail(where, key, value, "true or false")
    return value


def _pair(table: dict, key: str, where: str, meaning: str) -> tuple[float, float]:
    """[lo, hi]: two finite numbers with hi > lo (booleans, strings, nested lists, NaN and inf refused)."""
    value = table.get(key)
    ok = (isinstance(value, list) and len(value) == 2
          and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in value)
          and value[1] > value[0])
    if not ok:
        _fail(where, key, value, f"[lo, hi], two finite numbers in m with hi > lo ({meaning})")
    return float(value[0]), float(value[1])


# --- sections ------------------------------------------------------------------------------------

def _material(t: dict) -> Material:
    w = "[material]"
    _check_keys(t, {"density", "restitution", "friction"}, w)
    return Material(density=_number(t, "density", w, lo=0.0, lo_open=True),
                    restitution=_number(t, "restitution", w, lo=0.0, hi=1.0, lo_open=True),
                    friction=_number(t, "friction", w, default=0.0, lo=0.0))


def _contact(t: dict) -> Contact:
    w = "[contact]"
    _check_keys(t, {"normal_stiffness", "tangential", "tangential_stiffness", "tangential_damping", "variant"}, w)
    k_n = _number(t, "normal_stiffness", w, lo=0.0, lo_open=True)
    tangential = _choice(t, "tangential", w, TANGENTIAL_MODELS, "history")
    return Contact(normal_stiffness=k_n, tangential=tangential,
                   tangential_stiffness=_number(t, "tangential_stiffness", w, default=2.0 / 7.0 * k_n,
                                                lo=0.0, lo_open=True),
                   tangential_damping=_number(t, "tangential_damping", w, default=0.0, lo=0.0),
                   variant=_choice(t, "variant", w, VARIANTS, "paper"))


def _time(t: dict) -> Time:
    w = "[time]"
    _check_keys(t, {"steps_per_collision", "integrator", "duration", "output_interval", "dt"}, w)
    duration = _number(t, "duration", w, lo=0.0, lo_open=True)
    interval = _number(t, "output_interval", w, lo=0.0, lo_open=True)
    if interval > duration:
        _fail(w, "output_interval", interval, f"a number in (0, duration = {duration}]")
    return Time(steps_per_collision=_number(t, "steps_per_collision", w, default=50, lo=4.0),
                integrator=_choice(t, "integrator", w, INTEGRATORS, "verlet"),
                duration=duration, output_interval=interval,
                dt=_number(t, "dt", w, lo=0.0, lo_open=True) if "dt" in t else None)


def _walls(t: dict) -> tuple[tuple[Plane, ...], tuple[Segment, ...]]:
    _check_keys(t, {"plane", "segment"}, "[walls]")
    planes, segments = [], []
    for k, p in enumerate(_list_of_tables(t.get("plane", []), "[[walls.plane]]")):
        w = f"[[walls.plane]] #{k + 1}"
        _check_keys(p, {"point", "normal"}, w)
        normal = _vector(p, "normal", w, nonzero=True)
        planes.append(Plane(point=_vector(p, "point", w), normal=normal / np.linalg.norm(normal)))
    for k, s in enumerate(_list_of_tables(t.get("segment", []), "[[walls.segment]]")):
        w = f"[[walls.segment]] #{k + 1}"
        _check_keys(s, {"corner", "edge1", "edge2"}, w)
        e1, e2 = _vector(s, "edge1", w, nonzero=True), _vector(s, "edge2", w, nonzero=True)
        if np.linalg.norm(np.cross(e1, e2)) <= 1e-12 * np.linalg.norm(e1) * np.linalg.norm(e2):
            _fail(w, "edge2", s["edge2"], "an edge not parallel to edge1 (the parallelogram has zero area)")
        segments.append(Segment(corner=_vector(s, "corner", w), edge1=e1, edge2=e2))
    return tuple(planes), tuple(segments)


def _list_of_tables(value, where: str) -> list:
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise SceneError(f"{where}: expected an array of tables, got {value!r}")
    return value


def _box(t: dict) -> Box:
    w = "[box]"
    _check_keys(t, {"lo", "hi", "periodic"}, w)
    lo, hi = _vector(t, "lo", w), _vector(t, "hi", w)
    if not np.all(hi > lo):
        _fail(w, "hi", t["hi"], f"every component larger than lo = {t['lo']}")
    periodic = t.get("periodic", [False, False, False])
    if not (isinstance(periodic, list) and len(periodic) == 3 and all(isinstance(p, bool) for p in periodic)):
        _fail(w, "periodic", periodic, "a list of three booleans, e.g. [false, true, false]")
    return Box(lo=lo, hi=hi, periodic=tuple(periodic))


def _drag(t: dict) -> DragZone:
    w = "[drag]"
    _check_keys(t, {"lo", "hi", "terminal_velocity"}, w)
    lo, hi = _vector(t, "lo", w), _vector(t, "hi", w)
    if not np.all(hi > lo):
        _fail(w, "hi", t["hi"], f"every component larger than lo = {t['lo']}")
    return DragZone(lo=lo, hi=hi, terminal_velocity=_number(t, "terminal_velocity", w, lo=0.0, lo_open=True))


def _particles(rows: list) -> Particles:
    rows = _list_of_tables(rows, "[[particles]]")
    if not rows:
        raise SceneError("[[particles]]: the scene has no particles; add at least one [[particles]] table")
    pos, vel, ang, rad, fix = [], [], [], [], []
    for k, p in enumerate(rows):
        w = f"[[particles]] #{k + 1}"
        _check_keys(p, {"position", "velocity", "angular_velocity", "radius", "fixed"}, w)
        pos.append(_vector(p, "position", w))
        vel.append(_vector(p, "velocity", w, default=[0.0, 0.0, 0.0]))
        ang.append(_vector(p, "angular_velocity", w, default=[0.0, 0.0, 0.0]))
        rad.append(_number(p, "radius", w, lo=0.0, lo_open=True))
        fix.append(_bool(p, "fixed", w, False))
    return Particles(position=np.array(pos), velocity=np.array(vel), angular_velocity=np.array(ang),
                     radius=np.array(rad), fixed=np.array(fix, dtype=bool))


SECTIONS = {"material", "contact", "time", "gravity", "walls", "box", "drag", "particles", "neighbours",
            "sample", "rough_wall", "hopper", "settle", "statistics", "presets"}


def parse_scene(text: str, source: str = "<string>", preset: str | None = None, seed_offset: int = 0) -> Scene:
    """Validate TOML text (with `preset` merged in) and build a Scene; SceneError names the key and allowed range.

    seed_offset shifts the [sample] seed (an independent replica of the same scene: another random packing)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"{source}: not valid TOML: {err}") from None
    try:
        data = _apply_preset(data, preset)
        if seed_offset and isinstance(data.get("sample"), dict):
            seed = data["sample"].get("seed", 12345)
            if isinstance(seed, int) and not isinstance(seed, bool):
                data["sample"] = dict(data["sample"], seed=seed + int(seed_offset))
        return _build(data, text, source, preset or "")
    except (SceneError, GeneratorError) as err:
        raise SceneError(f"{source}: {err}") from None


def _apply_preset(data: dict, preset: str | None) -> dict:
    """Merge [presets.NAME] into the scene: tables merge key by key, other values replace."""
    presets = data.pop("presets", {})
    if not isinstance(presets, dict) or not all(isinstance(p, dict) for p in presets.values()):
        raise SceneError("[presets]: expected tables [presets.NAME]")
    if preset is None:
        return data
    if preset not in presets:
        available = ", ".join(sorted(presets)) or "none"
        raise SceneError(f"--preset {preset!r} is not defined in this scene; its presets are: {available}")

    def merge(base: dict, over: dict) -> dict:
        out = dict(base)
        for key, value in over.items():
            out[key] = merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
        return out
    return merge(data, presets[preset])


def _build(data: dict, text: str, source: str, preset: str) -> Scene:
    _check_keys(data, SECTIONS, "scene")
    for required in ("material", "contact", "time"):
        if required not in data:
            raise SceneError(f"missing section [{required}]")
    if "particles" not in data and "sample" not in data:
        raise SceneError("the scene has no particles; add [[particles]] tables or a [sample] generator")
    material, contact, time = _material(data["material"]), _contact(data["contact"]), _time(data["time"])
    gravity = data.get("gravity", {})
    _check_keys(gravity, {"acceleration"}, "[gravity]")
    neighbours = data.get("neighbours", {})
    _check_keys(neighbours, {"skin"}, "[neighbours]")
    skin = _number(neighbours, "skin", "[neighbours]", default=0.3, lo=0.0, hi=2.0, lo_open=True)
    planes, segments = _walls(data.get("walls", {}))
    box = _box(data["box"]) if "box" in data else None
    hopper = None
    if "hopper" in data:
        hopper, plates = _hopper(data["hopper"], box)
        segments = segments + plates
    reserve = _Reserve(material, contact, time, len(planes) + len(segments), skin)
    groups = []
    if "particles" in data:
        groups.append(_particles(data["particles"]))
        reserve(groups[-1].count, "[[particles]]")
    if "sample" in data:
        groups.append(_sample(data["sample"], reserve))
    for k, wall in enumerate(_list_of_tables(data.get("rough_wall", []), "[[rough_wall]]")):
        groups.append(_rough_wall(wall, f"[[rough_wall]] #{k + 1}", reserve))
    scene = Scene(material=material, contact=contact, time=time,
                  gravity=_vector(gravity, "acceleration", "[gravity]", default=[0.0, 0.0, 0.0]),
                  planes=planes, segments=segments, box=box,
                  drag=_drag(data["drag"]) if "drag" in data else None,
                  particles=_concatenate(groups), skin=skin,
                  hopper=hopper, settle=_settle(data["settle"]) if "settle" in data else None,
                  statistics=_statistics(data["statistics"]) if "statistics" in data else None,
                  preset=preset, text=text, source=source)
    _check_consistency(scene)
    return scene


class _Reserve:
    """Counts the particles of each group before it is generated and refuses a total whose run would not fit
    the memory available (`granval.limits`), so nothing large is allocated for a scene that cannot run."""

    def __init__(self, material: Material, contact: Contact, time: Time, walls: int, skin: float):
        rotation = material.friction > 0.0 and contact.tangential != "none"
        self.per_particle = bytes_per_particle(rotation=rotation, history=rotation and contact.tangential == "history",
                                               walls=walls, skin=skin, rk2=time.integrator == "rk2")
        self.count = 0

    def __call__(self, count: float, where: str):
        self.count += count
        try:
            check_memory(self.count * self.per_particle,
                         f"{where}: {count:.0f} particles ({self.count:.0f} in the scene); a run of them")
        except MemoryLimitError as err:
            raise SceneError(str(err)) from None


def _concatenate(groups: list[Particles]) -> Particles:
    if len(groups) == 1:
        return groups[0]
    return Particles(*(np.concatenate([getattr(g, name) for g in groups])
                       for name in ("position", "velocity", "angular_velocity", "radius", "fixed")))


def _sample(t: dict, reserve) -> Particles:
    """[sample]: `count` free particles, truncated-Gaussian diameters, placed without overlap in a region.

    The count is checked against what the region can hold and against the memory before anything is drawn."""
    w = "[sample]"
    _check_keys(t, {"count", "mean_diameter", "std_fraction", "cutoff_sigma", "region_lo", "region_hi",
                    "placement", "seed", "velocity"}, w)
    count = _number(t, "count", w, lo=1)
    if count != int(count):
        _fail(w, "count", t["count"], "a whole number >= 1")
    mean = _number(t, "mean_diameter", w, lo=0.0, lo_open=True)
    std_fraction = _number(t, "std_fraction", w, default=0.0, lo=0.0, hi=0.2)
    std = std_fraction * mean
    cutoff = _number(t, "cutoff_sigma", w, default=2.0, lo=0.0, lo_open=True)
    if std_fraction > 0 and cutoff * std_fraction >= 1.0:
        _fail(w, "cutoff_sigma", cutoff, f"a number below 1 / std_fraction = {1 / std_fraction:g} "
              "(diameters must stay positive)")
    lo, hi = _vector(t, "region_lo", w), _vector(t, "region_hi", w)
    if not (np.all(hi > lo) and np.all(np.isfinite(hi - lo))):
        _fail(w, "region_hi", t["region_hi"], f"every component larger than region_lo = {t['region_lo']} "
              "(and a finite extent)")
    placement = _choice(t, "placement", w, ("lattice", "random"), "lattice")
    seed = int(_number(t, "seed", w, default=12345, lo=0))
    velocity = _vector(t, "velocity", w, default=[0.0, 0.0, 0.0])
    largest = mean + cutoff * std
    if placement == "lattice":
        spacing, inset = 1.03 * largest, 0.51 * largest
        capacity = lattice_capacity(lo + inset, hi - inset, spacing)
        how = f"a lattice of spacing {spacing:g} m"
    else:
        capacity = random_capacity(lo, hi, mean - cutoff * std)
        how = "random placement (it jams near 38 % solid)"
    if count > capacity:
        _fail(w, "count", t["count"], f"at most {capacity:.0f}: the region {lo.tolist()} .. {hi.tolist()} holds no "
              f"more with {how}; enlarge the region or lower the count")
    reserve(count, w)
    count = int(count)
    rng = np.random.default_rng(seed)
    diameter = truncated_gaussian_diameters(count, mean, std, cutoff, rng) if std > 0 else np.full(count, mean)
    radius = 0.5 * diameter
    if placement == "lattice":
        position = lattice_positions(count, lo + inset, hi - inset, spacing, 0.01 * largest, rng)
    else:
        position = random_positions(radius, lo, hi, rng)
    return Particles(position=position, velocity=np.tile(velocity, (count, 1)), angular_velocity=np.zeros((count, 3)),
                     radius=radius, fixed=np.zeros(count, bool))


def _rough_wall(t: dict, w: str, reserve) -> Particles:
    """[[rough_wall]]: a hexagonal close-packed layer of fixed particles on a wall (Section 3.1, Fig. 1)."""
    _check_keys(t, {"point", "normal", "u", "v", "u_range", "v_range", "diameter"}, w)
    normal = _vector(t, "normal", w, nonzero=True)
    u, v = _vector(t, "u", w, nonzero=True), _vector(t, "v", w, nonzero=True)
    for name, axis in (("u", u), ("v", v)):
        if abs(axis @ normal) > 1e-9 * np.linalg.norm(axis) * np.linalg.norm(normal):
            _fail(w, name, t[name], "a direction in the wall plane (perpendicular to normal)")
    if abs(u @ v) > 1e-9 * np.linalg.norm(u) * np.linalg.norm(v):
        _fail(w, "v", t["v"], "a direction perpendicular to u")
    u_range = _pair(t, "u_range", w, "the layer's extent along u")
    v_range = _pair(t, "v_range", w, "the layer's extent along v")
    diameter = _number(t, "diameter", w, lo=0.0, lo_open=True)
    reserve(hcp_layer_count(u_range, v_range, diameter), w)
    centres = hcp_layer(_vector(t, "point", w), normal, u, v, u_range, v_range, diameter)
    n = len(centres)
    return Particles(position=centres, velocity=np.zeros((n, 3)), angular_velocity=np.zeros((n, 3)),
                     radius=np.full(n, 0.5 * diameter), fixed=np.ones(n, bool))


def _hopper(t: dict, box: Box | None):
    w = "[hopper]"
    _check_keys(t, {"half_width", "slit", "angle", "y", "z_range"}, w)
    half_width = _number(t, "half_width", w, lo=0.0, lo_open=True)
    slit = _number(t, "slit", w, lo=0.0, lo_open=True, hi=2 * half_width, hi_open=True)
    angle = _number(t, "angle", w, lo=0.0, hi=90.0, lo_open=True, hi_open=True)
    y = _number(t, "y", w, default=0.0)
    # Across a periodic depth the plates span exactly the box: wrapped centres always project onto the face.
    z_lo, z_hi = _pair(t, "z_range", w, "the depth the plates span")
    plates = tuple(Segment(corner=c, edge1=e1, edge2=e2)
                   for c, e1, e2 in hopper_segments(half_width, slit, angle, y, z_lo, z_hi))
    return Hopper(half_width=half_width, slit=slit, angle=angle, y=y), plates


def _settle(t: dict) -> Settle:
    w = "[settle]"
    _check_keys(t, {"duration", "rest_speed", "floor_y", "restitution", "friction", "tangential"}, w)
    return Settle(duration=_number(t, "duration", w, lo=0.0, lo_open=True),
                  rest_speed=_number(t, "rest_speed", w, default=0.01, lo=0.0, lo_open=True),
                  floor_y=_number(t, "floor_y", w),
                  restitution=_number(t, "restitution", w, lo=0.0, hi=1.0, lo_open=True) if "restitution" in t
                  else None,
                  friction=_number(t, "friction", w, lo=0.0) if "friction" in t else None,
                  tangential=_choice(t, "tangential", w, TANGENTIAL_MODELS, "") if "tangential" in t else None)


def _statistics(t: dict) -> Statistics:
    w = "[statistics]"
    _check_keys(t, {"y_window", "slit_y", "start"}, w)
    return Statistics(y_window=_pair(t, "y_window", w, "the channel profiles' y range") if "y_window" in t else None,
                      slit_y=_number(t, "slit_y", w) if "slit_y" in t else None,
                      start=_number(t, "start", w, default=0.0, lo=0.0))


def _check_consistency(scene: Scene):
    p = scene.particles
    if p.fixed.all():
        raise SceneError("[[particles]]: every particle is fixed; at least one must be free to move")
    box = scene.box
    if box is not None and any(box.periodic):
        reach = 2.0 * (2.0 * p.radius.max()) * (1.0 + scene.skin)
        for axis in range(3):
            if box.periodic[axis] and box.hi[axis] - box.lo[axis] < reach:
                raise SceneError(f"[box]: periodic length along axis {'xyz'[axis]} is "
                                 f"{box.hi[axis] - box.lo[axis]:g} m; it must be >= {reach:g} m "
                                 "(two neighbour cut-offs) so a particle meets each neighbour once")
            if box.periodic[axis]:
                outside = (p.position[:, axis] < box.lo[axis]) | (p.position[:, axis] >= box.hi[axis])
                if outside.any():
                    k = int(np.argmax(outside))
                    raise SceneError(f"[[particles]] #{k + 1}: position[{axis}] = {p.position[k, axis]!r} is "
                                     f"outside the periodic box [{box.lo[axis]}, {box.hi[axis]})")
    if scene.settle is not None:
        from granval.protocol import rest_frames   # (protocol imports this module)
        frames = rest_frames(scene)
        shortest = frames * scene.time.output_interval
        if scene.settle.duration < shortest * (1.0 - 1e-9):
            raise SceneError(f"[settle]: duration = {scene.settle.duration!r} is not allowed; expected a cap of at "
                             f"least {shortest:.3g} s: a bed is at rest only after {frames} frames below rest_speed "
                             "(spanning sqrt(2 D / g), scenes/README.md)")
    for k, plane in enumerate(scene.planes):
        side = (p.position - plane.point) @ plane.normal
        if np.any(side < 0.0):
            i = int(np.argmin(side))
            raise SceneError(f"[[particles]] #{i + 1}: position {p.position[i].tolist()} lies behind "
                             f"[[walls.plane]] #{k + 1} (particles must be on the side the normal points to)")


def load_scene(path: str | Path, preset: str | None = None) -> Scene:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"{path}: cannot read the scene file ({err})") from None
    return parse_scene(text, str(path), preset)
