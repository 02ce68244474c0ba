"""The scene file's schema: one table per section, each key with its type, range, default, unit and meaning.

The tables are the one place a key is declared. They drive the validation (`read`: a bad value is one SceneError
naming the table, the key, the value and what is allowed), the defaults, the dataclasses of granval/scene.py (whose
fields are a table's keys; tests/granval/test_scene_schema.py checks they agree) and the key tables of scenes/README.md
(`python -m granval.schema` writes them between its markers; `--check` says whether they are current). A rule
between keys that no single range can state (edges not parallel, a count the region can hold) is checked where the
scene is built (granval/scene.py) and written here as the key's `rule`, so the README shows it. docs/scene-schema.md
describes the kinds and how to add a key.
"""
from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granval.scenes import scene_path

# kinds of value
NUMBER = "number"     # a finite number (booleans refused), returned as float
WHOLE = "whole"       # a finite whole number, returned as int
CHOICE = "choice"     # one of `choices`
VECTOR = "vector"     # [x, y, z], three finite numbers, returned as a float array
BOOL = "bool"
PAIR = "pair"         # [lo, hi], two finite numbers with hi > lo, returned as a tuple of floats
FLAGS = "flags"       # three booleans, returned as a tuple
TEXT = "text"         # a non-empty string (a file name, a preset's name)


class SceneError(ValueError):
    """A scene file that cannot be run; the message names the key and the allowed values."""


class _Marker:
    def __init__(self, name: str):
        self.name = name

    def __repr__(self) -> str:
        return self.name


REQUIRED = _Marker("REQUIRED")   # a key the file must give
OPTIONAL = _Marker("OPTIONAL")   # absent means None (the dataclass field's "not given")


@dataclass(frozen=True)
class Ref:
    """A bound or default that is another key of the same table (read before this one), times `factor`."""
    key: str
    factor: float = 1.0
    text: str = ""       # how the README writes it ("2/7 k_n", "2W")

    def __str__(self) -> str:
        return self.text or (self.key if self.factor == 1.0 else f"{self.factor:g} {self.key}")


@dataclass(frozen=True)
class Key:
    name: str
    kind: str
    meaning: str
    unit: str = ""
    default: object = REQUIRED      # REQUIRED, OPTIONAL, a value or a Ref
    lo: float | Ref | None = None   # numbers: the allowed range, closed unless lo_open / hi_open
    hi: float | Ref | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    nonzero: bool = False           # vectors: of non-zero length
    above: str = ""                 # vectors: every component larger than this key's (and a finite extent)
    rule: str = ""                  # a rule between keys, checked where the scene is built (shown in the README)
    shown_default: str = ""         # the README's text for a default that is not a plain value


@dataclass(frozen=True)
class Table:
    name: str                       # as the file spells it: "material", "walls.plane"
    keys: tuple[Key, ...]
    array: bool = False             # [[name]]: an array of tables

    @property
    def where(self) -> str:
        return f"[[{self.name}]]" if self.array else f"[{self.name}]"

    def names(self) -> tuple[str, ...]:
        return tuple(k.name for k in self.keys)


TANGENTIAL_MODELS = ("none", "static", "history", "staticcap")
VARIANTS = ("paper", "liggghts", "lammps")
INTEGRATORS = ("verlet", "rk2")
PLACEMENTS = ("lattice", "random")
ZERO = (0.0, 0.0, 0.0)

TABLES = (
    Table("material", (
        Key("density", NUMBER, "of the particles' material", "kg/m^3", lo=0.0, lo_open=True),
        Key("restitution", NUMBER, "e, particle-particle and particle-wall (Eq. 10)", lo=0.0, hi=1.0, lo_open=True),
        Key("friction", NUMBER, "mu; 0 switches the tangential force off entirely", default=0.0, lo=0.0),
    )),
    Table("contact", (
        Key("normal_stiffness", NUMBER, "k_n, the normal spring (Eq. 5)", "N/m", lo=0.0, lo_open=True),
        Key("tangential", CHOICE, "Eq. 16, Eqs. 12-15, or `\"staticcap\"`: Eq. 16 capped at what stops a quarter of the "
            "slip within a step (not the paper's discrete model; Numba only: docs/verification-benchmarks.md)",
            default="history",
            choices=TANGENTIAL_MODELS),
        Key("tangential_stiffness", NUMBER, "k_t (history only)", "N/m", default=Ref("normal_stiffness", 2.0 / 7.0,
                                                                                   "2/7 k_n"),
            lo=0.0, lo_open=True),
        Key("tangential_damping", NUMBER, "eta_t (history only)", "N s/m", default=0.0, lo=0.0),
        Key("variant", CHOICE, "force laws: the paper's, LIGGGHTS hooke/stiffness or LAMMPS gran/hooke",
            default="paper",
            choices=VARIANTS),
    )),
    Table("time", (
        Key("steps_per_collision", NUMBER, "N: dt = tau/N, tau from Eq. 17 for the smallest pair", default=50, lo=4.0),
        Key("integrator", CHOICE, "velocity Verlet or the paper's RK2 (Heun)", default="verlet", choices=INTEGRATORS),
        Key("duration", NUMBER, "simulated time (after opening, with [settle])", "s", lo=0.0, lo_open=True),
        Key("output_interval", NUMBER, "between stored frames; dt is lowered to divide it", "s", lo=0.0,
            hi=Ref("duration"), lo_open=True),
        Key("dt", NUMBER, "explicit time step (still lowered to divide output_interval); refused above the limit "
            "`granval plan` prints (Verlet: 0.5 x 2/w (sqrt(1+zeta^2) - zeta) for the stiffest normal or sticking "
            "tangential mode of the smallest pair; RK2: w dt <= 0.396)", "s", default=OPTIONAL, lo=0.0, lo_open=True,
            rule="at most the stability limit", shown_default="tau/N"),
    )),
    Table("gravity", (
        Key("acceleration", VECTOR, "g", "m/s^2", default=ZERO),
    )),
    Table("neighbours", (
        Key("skin", NUMBER, "Verlet skin as a fraction of the largest diameter", default=0.3, lo=0.0, hi=2.0,
            lo_open=True),
    )),
    Table("walls.plane", (
        Key("point", VECTOR, "a point of the infinite one-sided wall", "m"),
        Key("normal", VECTOR, "the side the particles are on (normalised on load)", nonzero=True),
    ), array=True),
    Table("walls.segment", (
        Key("corner", VECTOR, "two-sided parallelogram corner + a edge1 + b edge2, 0 <= a, b <= 1", "m"),
        Key("edge1", VECTOR, "first edge", "m", nonzero=True),
        Key("edge2", VECTOR, "second edge", "m", nonzero=True, rule="not parallel to edge1"),
    ), array=True),
    Table("box", (
        Key("lo", VECTOR, "lower corner of the periodic box", "m"),
        Key("hi", VECTOR, "upper corner", "m", above="lo"),
        Key("periodic", FLAGS, "periodic axes; a periodic length must be at least two neighbour cut-offs",
            default=(False, False, False), shown_default="all false"),
    )),
    Table("drag", (
        Key("lo", VECTOR, "the drag zone of Eq. 18, F = -c abs(v) v for centres inside", "m"),
        Key("hi", VECTOR, "upper corner of the zone", "m", above="lo"),
        Key("terminal_velocity", NUMBER, "v_t; c = m abs(g) / v_t^2 per particle", "m/s", lo=0.0, lo_open=True),
    )),
    Table("sink", (
        Key("below_y", NUMBER, "free beads whose centre falls below this height leave the run at the next "
            "neighbour-list rebuild: fixed, at rest, parked at the box's bottom (Numba engine only; "
            "docs/scene-schema.md)", "m",
            rule="a [box] not periodic along y; more than skin + 3 R_max above its lo y; below its hi y and the "
            "hopper's slit"),
    )),
    Table("particles", (
        Key("position", VECTOR, "centre", "m"),
        Key("velocity", VECTOR, "initial velocity", "m/s", default=ZERO),
        Key("angular_velocity", VECTOR, "initial spin", "rad/s", default=ZERO),
        Key("radius", NUMBER, "R", "m", lo=0.0, lo_open=True),
        Key("fixed", BOOL, "a fixed particle (rough walls): infinite mass, never moves", default=False),
    ), array=True),
    # generated particles, geometry and protocol (the paper's scenes)
    Table("sample", (
        Key("count", WHOLE, "free particles to generate (refused, before anything is drawn, when the region cannot "
            "hold them or their run would not fit the memory)", lo=1, rule="at most the region's capacity"),
        Key("mean_diameter", NUMBER, "D, the mean diameter", "m", lo=0.0, lo_open=True),
        Key("std_fraction", NUMBER, "standard deviation / D (2.13 % channel, 4.11 % curtain)", default=0.0, lo=0.0,
            hi=0.2),
        Key("cutoff_sigma", NUMBER, "the Gaussian is truncated at mean +- cutoff_sigma std (Section 3.1)",
            default=2.0, lo=0.0, lo_open=True, rule="below 1 / std_fraction"),
        Key("region_lo", VECTOR, "where the particles are placed: lower corner", "m"),
        Key("region_hi", VECTOR, "upper corner", "m", above="region_lo"),
        Key("placement", CHOICE, "jittered cubic lattice filled from the bottom (none of its sites behind or in "
            "the [hopper] plates), or random sequential addition",
            default="lattice", choices=PLACEMENTS),
        Key("seed", WHOLE, "the same seed always gives the same particles", default=12345, lo=0),
        Key("velocity", VECTOR, "initial velocity of every generated particle", "m/s", default=ZERO),
    )),
    Table("rough_wall", (
        Key("point", VECTOR, "a point of the wall plane the layer touches", "m"),
        Key("normal", VECTOR, "points into the flow", nonzero=True),
        Key("u", VECTOR, "row direction", nonzero=True, rule="in the plane"),
        Key("v", VECTOR, "across-rows direction", nonzero=True, rule="in the plane, perpendicular to u"),
        Key("u_range", PAIR, "extent of the layer along u from `point`", "m"),
        Key("v_range", PAIR, "extent of the layer along v from `point`", "m"),
        Key("diameter", NUMBER, "hexagonal close-packed fixed beads of this diameter", "m", lo=0.0, lo_open=True),
    ), array=True),
    Table("hopper", (
        Key("half_width", NUMBER, "W, the channel's half-width", "m", lo=0.0, lo_open=True),
        Key("slit", NUMBER, "slit width", "m", lo=0.0, lo_open=True, hi=Ref("half_width", 2.0, "2W"), hi_open=True),
        Key("angle", NUMBER, "alpha, from horizontal", "degrees", lo=0.0, hi=90.0, lo_open=True, hi_open=True),
        Key("y", NUMBER, "height of the slit", "m", default=0.0),
        Key("z_range", PAIR, "depth the plates span (the whole box depth when z is periodic)", "m"),
    )),
    Table("settle", (
        Key("duration", NUMBER, "the cap: settling stops as soon as the bed is at rest; a bed not at rest by then "
            "stops the run (see below)", "s", lo=0.0, lo_open=True, rule="at least the rest test's frames"),
        Key("rest_speed", NUMBER, "at rest when the fastest free particle stays slower (see below)", "m/s",
            default=0.01, lo=0.0, lo_open=True),
        Key("floor_y", NUMBER, "the temporary floor closing the slit while settling", "m"),
        Key("restitution", NUMBER, "e while settling (Section 2.4: larger damping)", default=OPTIONAL, lo=0.0,
            hi=1.0, lo_open=True, shown_default="the material's"),
        Key("friction", NUMBER, "mu while settling", default=OPTIONAL, lo=0.0, shown_default="the material's"),
        Key("tangential", CHOICE, "the tangential model while settling (the paper's scenes: `\"history\"`, see "
            "below)", default=OPTIONAL, choices=TANGENTIAL_MODELS, shown_default="the scene's"),
        Key("cut_from", TEXT, "the bed is this scene file's settled bed cut at `cut_below_y` (a path from this "
            "file's folder; docs/scene-schema.md), then settled here until at rest", default=OPTIONAL,
            rule="a scene with a [settle] stage of its own"),
        Key("cut_preset", TEXT, "the preset of `cut_from`'s scene", default=OPTIONAL, shown_default="its base",
            rule="with cut_from"),
        Key("cut_below_y", NUMBER, "the free beads of that bed whose centre lies below this height are kept", "m",
            default=OPTIONAL, lo=Ref("floor_y"), lo_open=True,
            rule="given with cut_from; below that bed's surface"),
    )),
    Table("statistics", (
        Key("y_window", PAIR, "y range of the channel profiles", "m", default=OPTIONAL),
        Key("slit_y", NUMBER, "plane of the mass flow rate", "m", default=OPTIONAL),
        Key("start", NUMBER, "averaging starts here after opening", "s", default=0.0, lo=0.0),
    )),
)
TABLE = {t.name: t for t in TABLES}
# the file's top-level names: each table's first word ([walls] holds [[walls.plane]] and [[walls.segment]])
SECTIONS = tuple(dict.fromkeys(t.name.split(".")[0] for t in TABLES)) + ("presets",)


# --- validation ----------------------------------------------------------------------------------

def fail(where: str, key: str, value, allowed: str):
    raise SceneError(f"{where}: {key} = {value!r} is not allowed; expected {allowed}")


def check_keys(table, allowed, where: str):
    """`table` must be a TOML table whose keys are among `allowed`."""
    if not isinstance(table, dict):
        raise SceneError(f"{where}: expected a table, got {table!r}")
    for key in table:
        if key not in allowed:
            raise SceneError(f"{where}: unknown key {key!r}; allowed keys are {', '.join(sorted(allowed))}")


def list_of_tables(value, where: str) -> list:
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise SceneError(f"{where}: expected an array of tables, got {value!r}")
    return value


def read(name: str, table, where: str = "") -> dict:
    """One table of the file (one row of an array of tables) validated against TABLE[name]: key -> value, in the
    table's order, defaults filled in (None for an absent OPTIONAL key). SceneError at the first bad key."""
    spec = TABLE[name]
    where = where or spec.where
    check_keys(table, spec.names(), where)
    values = {}
    for key in spec.keys:
        if key.name in table:
            values[key.name] = _value(key, table[key.name], values, where)
        elif key.default is REQUIRED:
            raise SceneError(f"{where}: missing key {key.name!r}")
        elif key.default is OPTIONAL:
            values[key.name] = None
        else:
            values[key.name] = _converted(key, _bound(key.default, values))
    return values


def _bound(bound, values: dict):
    """A bound or default as a number: a Ref is looked up among the values read so far (None if that is None)."""
    if isinstance(bound, Ref):
        base = values[bound.key]
        return None if base is None else bound.factor * base
    return bound


def _converted(key: Key, value):
    if key.kind == NUMBER:
        return float(value)
    if key.kind == WHOLE:
        return int(value)
    if key.kind == VECTOR:
        return np.array(value, dtype=float)
    if key.kind in (PAIR, FLAGS):
        return tuple(value)
    return value


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def range_text(key: Key, values: dict) -> str:
    """' in (0.0, 1.0]' as the messages write a range (a Ref with its value: '(0.0, duration = 0.002]')."""
    if key.lo is None and key.hi is None:
        return ""

    def end(bound, infinite):
        if bound is None:
            return infinite
        if isinstance(bound, Ref):
            return f"{bound} = {_bound(bound, values)}"
        return f"{bound}"
    left, right = "(" if key.lo_open else "[", ")" if key.hi_open else "]"
    return f" in {left}{end(key.lo, '-inf')}, {end(key.hi, 'inf')}{right}"


def _value(key: Key, value, values: dict, where: str):
    name = key.name
    if key.kind in (NUMBER, WHOLE):
        what = "a finite number" if key.kind == NUMBER else "a whole number"
        if not _finite(value) or (key.kind == WHOLE and value != int(value)):
            fail(where, name, value, what + range_text(key, values))
        lo, hi = _bound(key.lo, values), _bound(key.hi, values)
        if ((lo is not None and (value <= lo if key.lo_open else value < lo))
                or (hi is not None and (value >= hi if key.hi_open else value > hi))):
            fail(where, name, value, ("a number" if key.kind == NUMBER else what) + range_text(key, values))
        return _converted(key, value)
    if key.kind == CHOICE:
        if not isinstance(value, str) or value not in key.choices:
            fail(where, name, value, "one of " + ", ".join(f'"{c}"' for c in key.choices))
        return value
    if key.kind == VECTOR:
        if not (isinstance(value, list) and len(value) == 3 and all(_finite(c) for c in value)):
            fail(where, name, value, "a list of three finite numbers [x, y, z]" + (f" in {key.unit}" if key.unit
                                                                                  else ""))
        vector = np.array(value, dtype=float)
        if key.nonzero and not np.linalg.norm(vector) > 0.0:
            fail(where, name, value, "a vector of non-zero length")
        if key.above:
            lo = values[key.above]
            if not (np.all(vector > lo) and np.all(np.isfinite(vector - lo))):
                fail(where, name, value, f"every component larger than {key.above} = {lo.tolist()} "
                     "(and a finite extent)")
        return vector
    if key.kind == TEXT:
        if not (isinstance(value, str) and value.strip()):
            fail(where, name, value, "a non-empty string")
        return value
    if key.kind == BOOL:
        if not isinstance(value, bool):
            fail(where, name, value, "true or false")
        return value
    if key.kind == PAIR:
        if not (isinstance(value, list) and len(value) == 2 and all(_finite(c) for c in value)
                and value[1] > value[0]):
            fail(where, name, value, f"[lo, hi], two finite numbers{' in ' + key.unit if key.unit else ''} with "
                 f"hi > lo ({key.meaning})")
        return float(value[0]), float(value[1])
    if key.kind == FLAGS:
        if not (isinstance(value, list) and len(value) == 3 and all(isinstance(p, bool) for p in value)):
            fail(where, name, value, "a list of three booleans, e.g. [false, true, false]")
        return tuple(value)
    raise AssertionError(f"unknown kind {key.kind!r} of {where} {name}")


# --- the README's tables -----------------------------------------------------------------------

# scenes/README.md: the tables between each pair of markers, and the sections each holds
README = scene_path("README.md")
GROUPS = {"base": ("material", "contact", "time", "gravity", "neighbours", "walls.plane", "walls.segment", "box",
                   "drag", "sink", "particles"),
          "generated": ("sample", "rough_wall", "hopper", "settle", "statistics")}
PRESETS_ROW = ("| `[presets.NAME]` | any of the above | | | | merged into the scene by `--preset NAME`; tables "
               "merge key by key, other values replace (dotted keys such as `sample.count = 1500` are fine) |")


def _number_text(x) -> str:
    return f"{x:g}" if isinstance(x, (int, float)) else str(x)


def type_text(key: Key) -> str:
    """The README's "type, range" cell."""
    if key.kind in (NUMBER, WHOLE):
        lo, hi = key.lo, key.hi
        if lo is not None and hi is not None:
            text = (f"{'(' if key.lo_open else '['}{_number_text(lo)}, {_number_text(hi)}"
                    f"{')' if key.hi_open else ']'}")
        elif lo is not None:
            text = f"{'>' if key.lo_open else '>='} {_number_text(lo)}"
        elif hi is not None:
            text = f"{'<' if key.hi_open else '<='} {_number_text(hi)}"
        else:
            text = "number"
        if key.kind == WHOLE:
            text = "whole number" + (f" {text}" if text != "number" else "")
    elif key.kind == CHOICE:
        text = ", ".join(f'`"{c}"`' for c in key.choices)
    elif key.kind == VECTOR:
        text = "3 numbers" + ("; non-zero" if key.nonzero else "") + (f", {key.name} > {key.above}" if key.above
                                                                       else "")
    elif key.kind == BOOL:
        text = "boolean"
    elif key.kind == TEXT:
        text = "string"
    elif key.kind == PAIR:
        text = "[lo, hi], hi > lo"
    else:
        text = "3 booleans"
    return f"{text}; {key.rule}" if key.rule else text


def default_text(key: Key) -> str:
    if key.shown_default:
        return key.shown_default
    d = key.default
    if d is REQUIRED:
        return "required"
    if d is OPTIONAL:
        return "none"
    if isinstance(d, Ref):
        return str(d)
    if isinstance(d, bool):
        return "true" if d else "false"
    if isinstance(d, str):
        return f'`"{d}"`'
    if isinstance(d, tuple):
        return "[" + ", ".join(_number_text(c) for c in d) + "]"
    return _number_text(d)


def markdown(group: str) -> str:
    """The key table of one README group, one row per key."""
    lines = ["| table | key | type, range | default | unit | meaning |", "|---|---|---|---|---|---|"]
    for name in GROUPS[group]:
        spec = TABLE[name]
        for k, key in enumerate(spec.keys):
            lines.append(f"| {f'`{spec.where}`' if k == 0 else ''} | `{key.name}` | {type_text(key)} | "
                         f"{default_text(key)} | {key.unit} | {key.meaning} |")
    if group == "generated":
        lines.append(PRESETS_ROW)
    return "\n".join(lines)


def _markers(group: str) -> tuple[str, str]:
    return (f"<!-- begin schema: {group} (written by python -m granval.schema from granval/schema.py) -->",
            f"<!-- end schema: {group} -->")


def readme_text(text: str) -> str:
    """`text` (scenes/README.md) with the tables between each group's markers written from the schema."""
    for group in GROUPS:
        begin, end = _markers(group)
        pattern = re.compile(re.escape(begin) + r"\n.*?" + re.escape(end), re.S)
        if len(pattern.findall(text)) != 1:
            raise SceneError(f"{README.name}: expected the markers {begin!r} ... {end!r} once")
        text = pattern.sub(lambda _: f"{begin}\n{markdown(group)}\n{end}", text)
    return text


def main(argv=None) -> int:
    """python -m granval.schema [--check] [README]: write scenes/README.md's key tables (or check they are current)."""
    args = list(sys.argv[1:] if argv is None else argv)
    check = "--check" in args
    args = [a for a in args if a != "--check"]
    path = Path(args[0]) if args else README
    text = path.read_text()
    try:
        new = readme_text(text)
    except SceneError as err:
        print(f"granval.schema: {err}", file=sys.stderr)
        return 2
    if check:
        if new != text:
            print(f"granval.schema: {path}'s key tables are not the schema's; run python -m granval.schema",
                  file=sys.stderr)
            return 1
        return 0
    if new != text:
        path.write_text(new)
        print(f"wrote the key tables of {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
