"""The scene file (TOML): the single source of truth that both engines run.

`load_scene(path)` reads and validates a file and returns a `Scene` of plain dataclasses in SI units. Two stages:
parsing (`parse_sections`: the TOML, the `[presets.NAME]` table merged in, every table read against its schema in
granval/schema.py, which declares each key once: type, range, default, unit, meaning; a dataclass per table whose
fields are its keys) and generation (`build`: the `[sample]` and `[[rough_wall]]` particles and the `[hopper]`
plates expanded by `granval.generators`, then the rules between tables). Every bad value raises `SceneError`
naming the key, the value and the allowed range.
"""
from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granval.generators import (GeneratorError, above_plates, hcp_layer, hcp_layer_count, hopper_segments,
                                lattice_positions, random_positions, truncated_gaussian_diameters)
from granval.limits import (MemoryLimitError, bytes_per_particle, check_memory, lattice_capacity,
                            random_capacity)
from granval.physics import rest_frames
from granval.schema import (INTEGRATORS, SECTIONS, TANGENTIAL_MODELS, VARIANTS, SceneError, check_keys, fail,
                            list_of_tables, read)

__all__ = ["INTEGRATORS", "SECTIONS", "TANGENTIAL_MODELS", "VARIANTS", "SceneError"]   # (re-exported)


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
class Sink:
    """Free beads whose centre falls below y = below_y leave the run (the Numba engine: solver/sink.py)."""
    below_y: float


@dataclass(frozen=True)
class Hopper:
    """Two plates at angle alpha (degrees from horizontal) closing a channel of half-width W to a slit at height y,
    spanning the depth z_range."""
    half_width: float
    slit: float
    angle: float
    y: float
    z_range: tuple[float, float]


@dataclass(frozen=True)
class Sample:
    """[sample]: `count` free particles of truncated-Gaussian diameters placed without overlap in a region."""
    count: int
    mean_diameter: float
    std_fraction: float
    cutoff_sigma: float
    region_lo: np.ndarray
    region_hi: np.ndarray
    placement: str
    seed: int
    velocity: np.ndarray


@dataclass(frozen=True)
class RoughWall:
    """[[rough_wall]]: a hexagonal close-packed layer of fixed beads on a wall (Section 3.1, Fig. 1)."""
    point: np.ndarray
    normal: np.ndarray
    u: np.ndarray
    v: np.ndarray
    u_range: tuple[float, float]
    v_range: tuple[float, float]
    diameter: float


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
    # a bed cut from another scene's settled bed (granval.protocol.cut): that scene file, its preset, the cut height
    cut_from: str | None = None
    cut_preset: str | None = None
    cut_below_y: float | None = None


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
    sink: Sink | None = None
    preset: str = ""
    text: str = field(default="", compare=False)  # the file as written, stored with every run
    source: str = field(default="<string>", compare=False)
    # the command line's overrides applied to it, (name, value) in order (granval.overrides; a run stores them)
    overrides: tuple[tuple[str, str], ...] = field(default=(), compare=False)


# --- parsing: the file's tables, each read against its schema (granval/schema.py) ------------------

@dataclass(frozen=True)
class Sections:
    """A scene file parsed and validated, before anything is generated: one dataclass (or tuple of them, for an
    array of tables) per table of the file, None where the file has none."""
    material: Material
    contact: Contact
    time: Time
    gravity: np.ndarray
    skin: float
    planes: tuple[Plane, ...]
    segments: tuple[Segment, ...]
    box: Box | None
    drag: DragZone | None
    particles: tuple[dict, ...]          # the [[particles]] rows (key -> value)
    sample: Sample | None
    rough_walls: tuple[RoughWall, ...]
    hopper: Hopper | None
    settle: Settle | None
    statistics: Statistics | None
    sink: Sink | None = None


# each table's dataclass: its fields are the table's keys (tests/granval/test_scene_schema.py checks they agree)
DATACLASSES = {"material": Material, "contact": Contact, "time": Time, "walls.plane": Plane,
               "walls.segment": Segment, "box": Box, "drag": DragZone, "sink": Sink, "sample": Sample,
               "rough_wall": RoughWall, "hopper": Hopper, "settle": Settle, "statistics": Statistics}
# the tables of one key that is a field of the Scene itself (table -> (key, Scene field))
SCENE_FIELDS = {"gravity": ("acceleration", "gravity"), "neighbours": ("skin", "skin")}


def parse_scene(text: str, source: str = "<string>", preset: str | None = None, seed_offset: int = 0) -> Scene:
    """Validate TOML text (with `preset` merged in) and build a Scene; SceneError names the key and allowed range.

    seed_offset shifts the [sample] seed (an independent replica of the same scene: another random packing)."""
    try:
        sections = parse_sections(text, preset, seed_offset)
        return build(sections, text, source, preset or "")
    except (SceneError, GeneratorError) as err:
        raise SceneError(f"{source}: {err}") from None


def parse_sections(text: str, preset: str | None = None, seed_offset: int = 0) -> Sections:
    """The file's tables validated (the preset merged in first, the [sample] seed shifted by seed_offset);
    nothing generated yet."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"not valid TOML: {err}") from None
    data = _apply_preset(data, preset)
    if seed_offset and isinstance(data.get("sample"), dict):
        seed = data["sample"].get("seed", 12345)
        if isinstance(seed, int) and not isinstance(seed, bool):
            data["sample"] = dict(data["sample"], seed=seed + int(seed_offset))
    check_keys(data, SECTIONS, "scene")
    for required in ("material", "contact", "time"):
        if required not in data:
            raise SceneError(f"missing section [{required}]")
    if "particles" not in data and "sample" not in data:
        raise SceneError("the scene has no particles; add [[particles]] tables or a [sample] generator")
    # in the file's order of reading (the first bad key is the one named)
    material, contact, time = _one("material", data), _one("contact", data), _one("time", data)
    gravity, skin = _scene_field("gravity", data), _scene_field("neighbours", data)
    walls = data.get("walls", {})
    check_keys(walls, {"plane", "segment"}, "[walls]")
    planes = tuple(Plane(point=p["point"], normal=p["normal"] / np.linalg.norm(p["normal"]))
                   for p in _rows("walls.plane", walls.get("plane", [])))
    segments = tuple(_segment(row, f"[[walls.segment]] #{k + 1}")
                     for k, row in enumerate(_rows("walls.segment", walls.get("segment", []))))
    box, hopper = _one("box", data), _one("hopper", data)
    particles = ()
    if "particles" in data:
        particles = tuple(_rows("particles", data["particles"]))
        if not particles:
            raise SceneError("[[particles]]: the scene has no particles; add at least one [[particles]] table")
    sample = _one("sample", data)
    rough_walls = tuple(_rough_wall(row, f"[[rough_wall]] #{k + 1}")
                        for k, row in enumerate(list_of_tables(data.get("rough_wall", []), "[[rough_wall]]")))
    return Sections(material=material, contact=contact, time=time, gravity=gravity, skin=skin, planes=planes,
                    segments=segments, box=box, drag=_one("drag", data), particles=particles, sample=sample,
                    rough_walls=rough_walls, hopper=hopper, settle=_one("settle", data),
                    statistics=_one("statistics", data), sink=_one("sink", data))


def _one(name: str, data: dict):
    """Table `name` of the file as its dataclass (None if the file has none)."""
    if name not in data:
        return None
    values = read(name, data[name])
    if name == "sample":
        _check_sample(values)
    return DATACLASSES[name](**values)


def _scene_field(name: str, data: dict):
    key, _ = SCENE_FIELDS[name]
    return read(name, data.get(name, {}))[key]


def _rows(name: str, rows) -> list[dict]:
    """An array of tables, each row read against its schema."""
    where = f"[[{name}]]"
    return [read(name, row, f"{where} #{k + 1}") for k, row in enumerate(list_of_tables(rows, where))]


def _segment(t: dict, where: str) -> Segment:
    e1, e2 = t["edge1"], t["edge2"]
    if np.linalg.norm(np.cross(e1, e2)) <= 1e-12 * np.linalg.norm(e1) * np.linalg.norm(e2):
        fail(where, "edge2", e2.tolist(), "an edge not parallel to edge1 (the parallelogram has zero area)")
    return Segment(**t)


def _rough_wall(row: dict, where: str) -> RoughWall:
    t = read("rough_wall", row, where)
    normal, u, v = t["normal"], t["u"], t["v"]
    for name, axis in (("u", u), ("v", v)):
        if abs(axis @ normal) > 1e-9 * np.linalg.norm(axis) * np.linalg.norm(normal):
            fail(where, name, row[name], "a direction in the wall plane (perpendicular to normal)")
    if abs(u @ v) > 1e-9 * np.linalg.norm(u) * np.linalg.norm(v):
        fail(where, "v", row["v"], "a direction perpendicular to u")
    return RoughWall(**t)


def _check_sample(t: dict):
    """[sample]'s rule between keys: the truncated Gaussian keeps every diameter positive."""
    if t["std_fraction"] > 0 and t["cutoff_sigma"] * t["std_fraction"] >= 1.0:
        fail("[sample]", "cutoff_sigma", t["cutoff_sigma"], f"a number below 1 / std_fraction = "
             f"{1 / t['std_fraction']:g} (diameters must stay positive)")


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


# --- generation: particles, plates, and the rules between tables --------------------------------

def build(sections: Sections, text: str = "", source: str = "<string>", preset: str = "") -> Scene:
    """The Scene of parsed sections: generated particles (checked against their region and the memory before
    anything is drawn), the hopper's plates after the walls, the rules between tables checked."""
    s = sections
    segments = s.segments
    if s.hopper is not None:
        h = s.hopper
        segments = segments + tuple(Segment(corner=c, edge1=e1, edge2=e2) for c, e1, e2 in
                                    hopper_segments(h.half_width, h.slit, h.angle, h.y, *h.z_range))
    reserve = _Reserve(s.material, s.contact, s.time, len(s.planes) + len(segments), s.skin)
    groups = []
    if s.particles:
        rows = s.particles
        groups.append(Particles(**{name: np.array([row[name] for row in rows], dtype=bool if name == "fixed"
                                                  else float) for name in rows[0]}))
        reserve(groups[-1].count, "[[particles]]")
    if s.sample is not None:
        groups.append(_sample(s.sample, reserve, s.hopper))
    for k, wall in enumerate(s.rough_walls):
        groups.append(_layer(wall, f"[[rough_wall]] #{k + 1}", reserve))
    scene = Scene(material=s.material, contact=s.contact, time=s.time, gravity=s.gravity, planes=s.planes,
                  segments=segments, box=s.box, drag=s.drag, particles=_concatenate(groups), skin=s.skin,
                  hopper=s.hopper, settle=s.settle, statistics=s.statistics, sink=s.sink, preset=preset,
                  text=text, source=source)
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


def _sample(t: Sample, reserve, hopper: Hopper | None = None) -> Particles:
    """[sample]: `count` free particles, truncated-Gaussian diameters, placed without overlap in a region; on a
    lattice, none behind or in the `hopper`'s plates (a region reaching below their top: steeper plates, --angle).

    The count is checked against what the region can hold and against the memory before anything is drawn."""
    w = "[sample]"
    count, mean, lo, hi = t.count, t.mean_diameter, t.region_lo, t.region_hi
    std, cutoff = t.std_fraction * mean, t.cutoff_sigma
    largest = mean + cutoff * std
    if t.placement == "lattice":
        spacing, inset = 1.03 * largest, 0.51 * largest
        capacity = lattice_capacity(lo + inset, hi - inset, spacing)
        how = f"a lattice of spacing {spacing:g} m"
    else:
        capacity = random_capacity(lo, hi, mean - cutoff * std)
        how = "random placement (it jams near 38 % solid)"
    if count > capacity:
        fail(w, "count", count, f"at most {capacity:.0f}: the region {lo.tolist()} .. {hi.tolist()} holds no "
             f"more with {how}; enlarge the region or lower the count")
    reserve(count, w)
    rng = np.random.default_rng(t.seed)
    diameter = truncated_gaussian_diameters(count, mean, std, cutoff, rng) if std > 0 else np.full(count, mean)
    radius = 0.5 * diameter
    if t.placement == "lattice":
        # a bead's centre at least 0.52 largest from a plate: its radius and the jitter (0.01 largest per axis)
        inside = None if hopper is None else above_plates(hopper.half_width, hopper.slit, hopper.angle, hopper.y,
                                                          0.52 * largest)
        position = lattice_positions(count, lo + inset, hi - inset, spacing, 0.01 * largest, rng, admissible=inside)
    else:
        position = random_positions(radius, lo, hi, rng)
    return Particles(position=position, velocity=np.tile(t.velocity, (count, 1)), angular_velocity=np.zeros((count, 3)),
                     radius=radius, fixed=np.zeros(count, bool))


def _layer(t: RoughWall, w: str, reserve) -> Particles:
    """[[rough_wall]]: a hexagonal close-packed layer of fixed particles on a wall (Section 3.1, Fig. 1)."""
    reserve(hcp_layer_count(t.u_range, t.v_range, t.diameter), w)
    centres = hcp_layer(t.point, t.normal, t.u, t.v, t.u_range, t.v_range, t.diameter)
    n = len(centres)
    return Particles(position=centres, velocity=np.zeros((n, 3)), angular_velocity=np.zeros((n, 3)),
                     radius=np.full(n, 0.5 * t.diameter), fixed=np.ones(n, bool))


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
    if scene.sink is not None:
        _check_sink(scene)
    if scene.settle is not None:
        _check_cut(scene)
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


def sink_floor(scene: Scene) -> float:
    """The lowest [sink] below_y the scene allows (m): skin + 3 R_max above its box's lo y. A removed bead is parked
    with its centre at lo y + R_j, and at a rebuild every free bead i stands at or above below_y, so their centres
    are more than R_i + R_j + skin apart (the neighbour list's cut-off): no list names a removed bead."""
    largest = float(scene.particles.radius.max())
    return float(scene.box.lo[1]) + scene.skin * 2.0 * largest + 3.0 * largest


def _check_sink(scene: Scene):
    """[sink]'s rules: a box to park in, not periodic along y; below_y above the parking room, below the box's top
    and the hopper's slit."""
    y, box = scene.sink.below_y, scene.box
    if box is None:
        fail("[sink]", "below_y", y, "a scene with a [box] (removed beads are parked at its bottom)")
    if box.periodic[1]:
        fail("[sink]", "below_y", y, "no [sink] in a [box] periodic along y (its beads recycle through the bottom)")
    lowest = sink_floor(scene)
    highest, what = float(box.hi[1]), "[box] hi y"
    if scene.hopper is not None and scene.hopper.y < highest:
        highest, what = scene.hopper.y, "[hopper] y, the slit"
    if not lowest < y < highest:
        fail("[sink]", "below_y", y, f"a height in ({lowest:.6g}, {highest:.6g}) m: more than skin + 3 R_max = "
             f"{lowest - box.lo[1]:.4g} m above [box] lo y = {box.lo[1]:g} (room to park the removed beads out of "
             f"every free bead's reach) and below {what}")


def cut_source(scene: Scene) -> Path:
    """The scene file a [settle] cut_from names: beside the scene's own file (as written, if that is absolute)."""
    name = Path(scene.settle.cut_from)
    folder = Path(scene.source).parent if scene.source and not scene.source.startswith("<") else Path(".")
    return name if name.is_absolute() else folder / name


def _check_cut(scene: Scene):
    """[settle]'s rule between its cut keys: cut_below_y and cut_preset come with cut_from (whose file the protocol
    opens: granval.protocol.cut)."""
    s = scene.settle
    if s.cut_from is None:
        for key in ("cut_preset", "cut_below_y"):
            if getattr(s, key) is not None:
                fail("[settle]", key, getattr(s, key), "no value without cut_from (the scene whose bed is cut)")
        return
    if s.cut_below_y is None:
        raise SceneError("[settle]: missing key 'cut_below_y' (the height below which cut_from's bed is kept)")


def load_scene(path: str | Path, preset: str | None = None) -> Scene:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"{path}: cannot read the scene file ({err})") from None
    return parse_scene(text, str(path), preset)


def scene_hash(scene) -> str:
    """SHA-256 of what the run depends on: the scene text, its preset and the particles it starts from (a
    settled bed loaded by granval.protocol changes the particles, not the text)."""
    h = hashlib.sha256(scene.text.encode())
    h.update(getattr(scene, "preset", "").encode())
    if scene.overrides:    # (a run without overrides keeps the hash it always had)
        h.update(repr(scene.overrides).encode())
    p = scene.particles
    for a in (p.position, p.velocity, p.angular_velocity, p.radius, p.fixed):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()
