"""The scene file (TOML): the single source of truth that both engines run.

`load_scene(path)` reads and validates a file and returns a `Scene` of plain dataclasses in SI units.
Every bad value raises `SceneError` naming the key, the value and the allowed range; the schema is in
scenes/README.md. Generated packings (issue "The paper's scenes") are expanded in `granval.generators`.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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


SECTIONS = {"material", "contact", "time", "gravity", "walls", "box", "drag", "particles", "neighbours"}


def parse_scene(text: str, source: str = "<string>") -> Scene:
    """Validate TOML text and build a Scene; raises SceneError with the key and allowed range."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"{source}: not valid TOML: {err}") from None
    try:
        return _build(data, text, source)
    except SceneError as err:
        raise SceneError(f"{source}: {err}") from None


def _build(data: dict, text: str, source: str) -> Scene:
    _check_keys(data, SECTIONS, "scene")
    for required in ("material", "contact", "time", "particles"):
        if required not in data:
            raise SceneError(f"missing section [{required}]")
    gravity = data.get("gravity", {})
    _check_keys(gravity, {"acceleration"}, "[gravity]")
    neighbours = data.get("neighbours", {})
    _check_keys(neighbours, {"skin"}, "[neighbours]")
    planes, segments = _walls(data.get("walls", {}))
    scene = Scene(material=_material(data["material"]), contact=_contact(data["contact"]), time=_time(data["time"]),
                  gravity=_vector(gravity, "acceleration", "[gravity]", default=[0.0, 0.0, 0.0]),
                  planes=planes, segments=segments,
                  box=_box(data["box"]) if "box" in data else None,
                  drag=_drag(data["drag"]) if "drag" in data else None,
                  particles=_particles(data["particles"]),
                  skin=_number(neighbours, "skin", "[neighbours]", default=0.3, lo=0.0, hi=2.0, lo_open=True),
                  text=text, source=source)
    _check_consistency(scene)
    return scene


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
    for k, plane in enumerate(scene.planes):
        side = (p.position - plane.point) @ plane.normal
        if np.any(side < 0.0):
            i = int(np.argmin(side))
            raise SceneError(f"[[particles]] #{i + 1}: position {p.position[i].tolist()} lies behind "
                             f"[[walls.plane]] #{k + 1} (particles must be on the side the normal points to)")


def load_scene(path: str | Path) -> Scene:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"{path}: cannot read the scene file ({err})") from None
    return parse_scene(text, str(path))
