"""The run matrix (granval/matrix.toml) expanded: the runs each pipeline makes, their names and granval commands,
the make rules that run them, and the pairs Appendix A compares.

`load` reads the file against `TABLES` (schema.py's Key and Table: each key typed, one SceneError naming the key);
`Matrix.expand(preset)` gives a preset's beds, runs and the statistics each figure reads; `make_rules` writes them
as the makefile the Makefile includes (`granval matrix make --preset P`). The names are fixed (other tools read
them): runs/<preset>/<case>.r<K>.<tag>.h5, the case `<scene>[-a<angle>][-d<depth>]`, the tag
`<engine>-<tangential>[-liggghtslaw|-lammpslaw][-mu<MU>][-e<E>][-kn<K_N>][-N<N>][-t<DURATION>][-rk2]`
(matrix.toml's header). A preset may run some tags in fewer cases and replicas
(`[appendix_a.restricted.<preset>]`: CI's budget).
"""
from __future__ import annotations

import itertools
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from granval.schema import INTEGRATORS, TANGENTIAL_MODELS, VARIANTS, Key, SceneError, Table, check_keys, fail

MATRIX_FILE = Path(__file__).with_name("matrix.toml")
MATRIX_VARIABLE = "GRANVAL_MATRIX"    # another matrix file, for the pipeline's steps (the Makefile's MATRIX_FILE)
ENGINES = ("numba", "liggghts", "lammps")
EXTERNAL = {"liggghts": "LIGGGHTS", "lammps": "LAMMPS"}   # the external engines: their make variables' prefixes
KINDS = ("same-law", "model", "reference", "variant", "replica", "sweep")
# a tag's option words: prefix -> the run's option (values applied after settling)
OPTIONS = {"mu": "--friction", "e": "--restitution", "kn": "--stiffness", "N": "--steps-per-collision",
           "t": "--duration"}
LAWS = {f"{v}law": v for v in VARIANTS if v != "paper"}   # a tag's word for a law variant: liggghtslaw, ...
SWEPT = {"friction": "mu", "restitution": "e"}     # a sweep's parameter -> its tag word's prefix
# a tag's word for an integrator other than the scene's Verlet: Numba's alone (LIGGGHTS' and LAMMPS' fix nve/sphere
# is Verlet; `granval run` refuses rk2 for them, and so does a tag)
INTEGRATOR_WORDS = {i: i for i in INTEGRATORS if i != "verlet"}   # rk2
SUFFIXES = (".stats.json", ".curtain.json", ".exit.json", ".settled.h5", ".h5")

# kinds of value (beside schema.py's): text, a scene's file name, a tag, lists of these or of numbers
TEXT, SCENE, SCENES, TAG, TAGS, NUMBER, NUMBERS, WHOLES, CHOICE, CASES = ("text", "scene", "scenes", "tag", "tags",
                                                                          "number", "numbers", "wholes", "choice",
                                                                          "case names")
OPTIONAL = None       # an absent key is None
IN_NAMES = ("angle", "depth", "angles", "values")   # numbers a run's name spells (number_text)


def _key(name, kind, meaning, default=..., **kw) -> Key:
    return Key(name, kind, meaning, default=default, **kw)


CASE_KEYS = (
    _key("scene", SCENE, "scenes/<scene>.toml"),
    _key("angle", NUMBER, "hopper angle alpha (deg), the case's name gains -a<angle>", OPTIONAL, lo=0.0, hi=90.0,
         lo_open=True, hi_open=True),
    _key("depth", NUMBER, "periodic depth in diameters, the case's name gains -d<depth>", OPTIONAL, lo=0.0,
         lo_open=True),
)
TABLES = {t.name: t for t in (
    Table("matrix", (
        _key("labels", "labels", "tag -> what the reports call it"),
        _key("appendix_a", "table", "Appendix A's cases, tags, replicas and pairs"),
        _key("moving_beds", "presets", "preset -> cases whose beds may still move at the settling cap", {}),
        _key("rose_tanaka", "table", "Fig. 2's angles"),
        _key("curtain", "table", "Section 4's curtain run"),
        _key("kn_study", "table", "Fig. 9's k_n study"),
        _key("soft", "table", "Figs. 10-11's soft-particle channel"),
        _key("softening", "table", "each softened preset's price: its (k_n, N) against the resolved reference", {}),
    )),
    Table("appendix_a", (
        _key("replicas", WHOLES, "the replicas of every case", lo=1.0),
        _key("tags", TAGS, "the models every case runs unless it names its own"),
        _key("cases", "cases", "the cases"),
        _key("pairs", "pairs", "the pairs every case compares"),
        _key("restricted", "restricted", "preset -> tag -> the only cases and replicas that preset runs it in", {}),
    )),
    Table("appendix_a.restricted", (
        _key("cases", CASES, "the cases (their names, <scene>[-a<angle>][-d<depth>]) it runs in; [] for none"),
        _key("replicas", WHOLES, "the replicas it runs on (default: the case's)", OPTIONAL, lo=1.0),
    )),
    Table("appendix_a.cases", CASE_KEYS + (
        _key("label", TEXT, "what the report calls the case"),
        _key("tags", TAGS, "its models (default: appendix_a.tags)", OPTIONAL),
        _key("figure", TEXT, "its profile figure, figures/<figure>.png", OPTIONAL),
        _key("title", TEXT, "that figure's title", ""),
        _key("sweeps", "sweeps", "Fig. 12's sweeps on this case", []),
    ), array=True),
    Table("appendix_a.cases.sweeps", (
        _key("parameter", CHOICE, "what the sweep varies", choices=tuple(SWEPT)),
        _key("values", NUMBERS, "its values, each a run <base>-<mu|e><value>", lo=0.0),
        _key("base_value", NUMBER, "the scene's own value: where the base run stands in the figure", lo=0.0),
        _key("figure", TEXT, "the sweep's figure, figures/<figure>.png"),
        _key("title", TEXT, "its title"),
    ), array=True),
    Table("appendix_a.pairs", (
        _key("a", TAG, "one side"),
        _key("b", TAG, "the reference: its values scale the margins"),
        _key("kind", CHOICE, "the kind of question", choices=KINDS),
        _key("question", TEXT, "what the pair asks"),
    ), array=True),
    Table("rose_tanaka", (CASE_KEYS[0],
                          _key("angles", NUMBERS, "hopper angles (deg), each its own case and bed", lo=0.0),
                          _key("tag", TAG, "the model"))),
    Table("curtain", CASE_KEYS + (_key("tag", TAG, "the model"),)),
    Table("kn_study", CASE_KEYS + (_key("presets", "presets", "preset -> its runs' tags"),
                                   _key("at_scene_depth", "names", "the presets whose scene is already at the "
                                        "study's depth: their runs share the curtain's case and bed", ()))),
    Table("soft", CASE_KEYS + (_key("presets", "soft_presets", "preset -> its reference and runs"),)),
    Table("soft.presets", (
        _key("runs_in", SCENE, "the preset whose bed and runs folder it uses (default: its own)", OPTIONAL),
        _key("replicas", WHOLES, "the replicas of every run, each its own bed", (1,), lo=1.0),
        _key("reference", TAG, "the resolved reference run"),
        _key("references", TAGS, "the other friction models' resolved references (each run is judged against "
             "the one of its own tangential model)", ()),
        _key("runs", TAGS, "the runs judged against it"),
    )),
    Table("softening", (
        _key("scenes", SCENES, "the scenes (Appendix A's cases, at their own angle) whose softening is priced"),
        _key("presets", "softening_presets", "preset (the runs' folder and beds) -> its references and runs"),
    )),
    Table("softening.presets", (
        _key("replicas", WHOLES, "the replicas of every run, each its own bed", lo=1.0),
        _key("references", TAGS, "the resolved references, one per friction model (k_n = 1e5 N/m, N = 50)"),
        _key("prices", "presets", "published preset -> the tags that run at its (k_n, N)"),
        _key("ladder", TAGS, "further (k_n, N) points of the accuracy-cost figure", ()),
    )),
)}
SAFE_TEXT = re.compile(r'^[^"$`\\\n]*$')       # make and the shell take labels and titles as they are
SAFE_NAME = re.compile(r"^[A-Za-z0-9_]+$")      # '-' and '.' separate a run name's parts
NUMERAL = r"[0-9]+(?:\.[0-9]+)?(?:e[0-9]+)?"


def number_text(x: float) -> str:
    """A value as a run name writes it: 49.4, 60, 0.05, 1."""
    return f"{x:g}"


# --- names ----------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """A scene and its geometry; each case and replica settles its own bed."""
    scene: str
    angle: float | None = None
    depth: float | None = None

    @property
    def name(self) -> str:
        return (self.scene + (f"-a{number_text(self.angle)}" if self.angle is not None else "")
                + (f"-d{number_text(self.depth)}" if self.depth is not None else ""))

    def geometry(self) -> list[str]:
        """The options that give a run this case's geometry."""
        return ((["--angle", number_text(self.angle)] if self.angle is not None else [])
                + (["--depth-diameters", number_text(self.depth)] if self.depth is not None else []))


@dataclass(frozen=True)
class Tag:
    """A run's model: engine, tangential model and the options of its words, in their order."""
    text: str
    engine: str
    tangential: str
    options: tuple[str, ...]


def parse_tag(text, where: str = "tag") -> Tag:
    """`text` read as <engine>-<tangential>[-liggghtslaw][-mu<MU>][-e<E>][-kn<K_N>][-N<N>][-t<DURATION>][-rk2];
    rk2 (`--integrator rk2`) in a Numba tag only."""
    if not isinstance(text, str):
        fail(where, "tag", text, "a string <engine>-<tangential>[-liggghtslaw][-mu<MU>|-e<E>|-kn<K_N>|-N<N>|-t<T>]"
             "[-rk2]")
    words = text.split("-")
    if len(words) < 2 or words[0] not in ENGINES:
        fail(where, "tag", text, "a tag starting with an engine: " + ", ".join(ENGINES))
    if words[1] not in TANGENTIAL_MODELS:
        fail(where, "tag", text, "a tangential model second: " + ", ".join(TANGENTIAL_MODELS))
    if words[1] == "staticcap" and words[0] != "numba":
        fail(where, "tag", text, f"staticcap in a numba tag only ({words[0]} has no such law: Eq. 16 capped at "
             "sticking is not the paper's discrete model)")
    options: list[str] = []
    for word in words[2:]:
        match = re.fullmatch(f"(mu|e|kn|N|t)({NUMERAL})", word)
        if word in LAWS:
            options += ["--variant", LAWS[word]]
        elif word in INTEGRATOR_WORDS:
            if words[0] != "numba":
                fail(where, "tag", text, f"{word} in a numba tag only ({words[0]} steps with fix nve/sphere, "
                     "velocity Verlet)")
            options += ["--integrator", INTEGRATOR_WORDS[word]]
        elif match:
            options += [OPTIONS[match.group(1)], match.group(2)]
        else:
            fail(where, "tag", text, f"words among {', '.join(LAWS)}, {', '.join(INTEGRATOR_WORDS)}, "
                 f"{', '.join(p + '<number>' for p in OPTIONS)} (not {word!r})")
    return Tag(text, words[0], words[1], tuple(options))


def parse_name(path: str | Path) -> tuple[str, int, str]:
    """(case, replica, tag) of runs/<preset>/<case>.r<K>.<tag>[.h5|.stats.json|...] (replica 1 where none is named;
    tag "" where the name has none)."""
    name = Path(path).name
    for suffix in SUFFIXES:
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    # the case may hold a dot (49.4), the tag too (mu0.05): the tag starts at its engine
    match = re.match(rf"^(.*?)(?:\.r(\d+))?\.((?:{'|'.join(ENGINES)})-.*)$", name)
    if not match:
        return name, 1, ""
    return match.group(1), int(match.group(2) or 1), match.group(3)


@dataclass(frozen=True)
class Bed:
    preset: str        # the preset it settles with, its folder runs/<preset>/
    case: Case
    replica: int
    moving: bool = False   # may still move at the settling cap (--allow-moving-bed)

    @property
    def name(self) -> str:
        return f"{self.case.name}.r{self.replica}.settled.h5"

    def args(self, *, scene: str, out: str) -> list[str]:
        """`granval settle`'s arguments."""
        return (["settle", scene, "--preset", self.preset, *self.case.geometry(), "--replica", str(self.replica)]
                + (["--allow-moving-bed"] if self.moving else []) + ["--out", out, "--quiet"])

    def command(self, granval=("granval",), runs="runs", scenes="scenes") -> list[str]:
        """The whole command line that settles this bed, as the pipeline starts it."""
        return [*granval, *self.args(scene=f"{scenes}/{self.case.scene}.toml", out=f"{runs}/{self.preset}/{self.name}")]


@dataclass(frozen=True)
class Run:
    bed: Bed
    tag: Tag

    @property
    def name(self) -> str:
        return f"{self.bed.case.name}.r{self.bed.replica}.{self.tag.text}"

    @property
    def preset(self) -> str:
        return self.bed.preset

    def args(self, *, scene: str, settled: str, out: str, ranks: dict | None = None) -> list[str]:
        """`granval run`'s arguments (`ranks`: engine -> its --np words, for the external engines' runs)."""
        b = self.bed
        return (["run", scene, "--preset", b.preset, *b.case.geometry(), "--replica", str(b.replica),
                 "--engine", self.tag.engine, "--tangential", self.tag.tangential, *self.tag.options,
                 *(ranks or {}).get(self.tag.engine, ())]
                + (["--allow-moving-bed"] if b.moving else []) + ["--settled", settled, "--out", out, "--quiet"])

    def command(self, granval=("granval",), runs="runs", scenes="scenes", ranks: int = 1) -> list[str]:
        """The whole command line of this run, as the pipeline starts it (`ranks`: an external engine's)."""
        folder = f"{runs}/{self.preset}"
        np_words = {e: ["--np", str(ranks)] for e in EXTERNAL} if ranks > 1 else {}
        return [*granval, *self.args(scene=f"{scenes}/{self.bed.case.scene}.toml", settled=f"{folder}/{self.bed.name}",
                                     out=f"{folder}/{self.name}.h5", ranks=np_words)]


# --- the file ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Pair:
    a: str
    b: str          # the reference: its values scale the margins
    kind: str
    question: str

    @property
    def name(self) -> str:
        return f"{self.a} vs {self.b}"


@dataclass(frozen=True)
class Sweep:
    parameter: str
    values: tuple[float, ...]
    base_value: float
    figure: str
    title: str

    def tag(self, base: str, value: float) -> str:
        return f"{base}-{SWEPT[self.parameter]}{number_text(value)}"


@dataclass(frozen=True)
class MatrixCase:
    case: Case
    label: str
    tags: tuple[str, ...]
    figure: str | None = None
    title: str = ""
    sweeps: tuple[Sweep, ...] = ()

    def sweep_tags(self) -> list[tuple[Sweep, float, str]]:
        """(sweep, value, tag) of each swept run, against the case's first tag as the base."""
        return [(s, v, s.tag(self.tags[0], v)) for s in self.sweeps for v in s.values]

    def all_tags(self) -> list[str]:
        return list(dict.fromkeys([*self.tags, *(t for _, _, t in self.sweep_tags())]))


@dataclass(frozen=True)
class Matrix:
    labels: dict[str, str]
    replicas: tuple[int, ...]
    tags: tuple[str, ...]           # the models of every Appendix A case that names none of its own
    cases: tuple[MatrixCase, ...]
    pairs: tuple[Pair, ...]
    moving_beds: dict[str, tuple[str, ...]]
    rose_tanaka: dict
    curtain: dict
    kn_study: dict
    soft: dict
    softening: dict = field(default_factory=dict)
    path: Path = field(default=MATRIX_FILE)
    restricted: dict = field(default_factory=dict)   # preset -> tag -> {cases, replicas}: where alone it runs

    def runs_in(self, preset: str, case: str, tag: str, replica: int) -> bool:
        """Whether `preset` runs `tag` in `case` on `replica`: everywhere, unless [appendix_a.restricted.<preset>]
        names the tag, then only in its cases and replicas."""
        where = self.restricted.get(preset, {}).get(tag)
        return where is None or (case in where["cases"] and (where["replicas"] is None
                                                              or replica in where["replicas"]))

    def case_labels(self) -> dict[str, str]:
        return {c.case.name: c.label for c in self.cases}

    def swept(self) -> dict[str, tuple[Sweep, float, str]]:
        """tag -> (sweep, value, base tag) over every case's sweeps."""
        return {tag: (s, v, c.tags[0]) for c in self.cases for s, v, tag in c.sweep_tags()}

    def sweep_pairs(self, tags) -> list[Pair]:
        """Fig. 12's pairs among `tags`: each swept run against its base."""
        swept = self.swept()
        return [Pair(t, swept[t][2], "sweep", f"Fig. 12: {self.sweep_label(t, {})} against the base")
                for t in sorted(tags) if t in swept]

    def sweep_label(self, tag: str, info: dict) -> str:
        """A sweep run's legend: the value it varies, or the base run's values (from `info`) for the base."""
        if tag in self.swept():
            sweep, value, _ = self.swept()[tag]
            return f"{SWEPT[sweep.parameter]} = {value:g}"
        return f"mu = {info['friction']:g}, e = {info['restitution']:g} (base)"

    def expand(self, preset: str, *, replicas=None, curtain_tag: str | None = None) -> Expansion:
        """Every bed and run `preset` makes (`replicas`, `curtain_tag`: the make variables REPLICAS and
        CURTAIN_TAG, replacing the file's)."""
        return Expansion(self, preset, tuple(replicas or self.replicas), curtain_tag or self.curtain["tag"])


def _scene_case(values: dict, **geometry) -> Case:
    return Case(values["scene"], geometry.get("angle", values.get("angle")), geometry.get("depth", values.get("depth")))


def _read(spec: Table, table, where: str) -> dict:
    """One table of the matrix file read against `spec`: key -> value, defaults filled in."""
    check_keys(table, spec.names(), where)
    out = {}
    for key in spec.keys:
        if key.name not in table:
            if key.default is ...:
                raise SceneError(f"{where}: missing key {key.name!r} ({key.meaning})")
            out[key.name] = key.default
            continue
        out[key.name] = _value(key, table[key.name], f"{where}", spec.name)
    return out


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _number(key: Key, x, where: str) -> float:
    ok = _finite(x) and ((key.lo is None or (x > key.lo if key.lo_open else x >= key.lo))
                         and (key.hi is None or (x < key.hi if key.hi_open else x <= key.hi)))
    if ok and key.name in IN_NAMES and not re.fullmatch(NUMERAL, number_text(x)):
        fail(where, key.name, x, f"a number a run's name can spell (as {number_text(x)!r} it cannot)")
    if not ok:
        left, right = "(" if key.lo_open else "[", ")" if key.hi_open else "]"
        lo = "-inf" if key.lo is None else key.lo
        hi = "inf" if key.hi is None else key.hi
        fail(where, key.name, x, f"a finite number in {left}{lo}, {hi}{right} ({key.meaning})")
    return float(x)


def _value(key: Key, value, where: str, table: str):
    name, kind = key.name, key.kind
    if kind == TEXT:
        if not isinstance(value, str) or not SAFE_TEXT.match(value):
            fail(where, name, value, f'a string without ", $, ` or \\ ({key.meaning})')
        return value
    if kind == SCENE:
        if not isinstance(value, str) or not SAFE_NAME.match(value):
            fail(where, name, value, f"a name of letters, digits and _ ({key.meaning})")
        return value
    if kind == SCENES:
        if not isinstance(value, list) or not value:
            fail(where, name, value, f"a non-empty list of scene names ({key.meaning})")
        return tuple(_value(Key(name, SCENE, key.meaning), v, f"{where} {name}[{i}]", table)
                     for i, v in enumerate(value))
    if kind == CHOICE:
        if value not in key.choices:
            fail(where, name, value, "one of " + ", ".join(f'"{c}"' for c in key.choices))
        return value
    if kind == TAG:
        return parse_tag(value, f"{where} {name}").text
    if kind == TAGS:
        if not isinstance(value, list) or not value:
            fail(where, name, value, f"a non-empty list of tags ({key.meaning})")
        return tuple(parse_tag(v, f"{where} {name}[{i}]").text for i, v in enumerate(value))
    if kind == NUMBER:
        return _number(key, value, where)
    if kind in (NUMBERS, WHOLES):
        if not isinstance(value, list) or not value:
            fail(where, name, value, f"a non-empty list of numbers ({key.meaning})")
        if kind == WHOLES and not all(_finite(v) and v == int(v) for v in value):
            fail(where, name, value, f"a list of whole numbers ({key.meaning})")
        values = tuple(_number(key, v, f"{where} {name}[{i}]") for i, v in enumerate(value))
        return tuple(int(v) for v in values) if kind == WHOLES else values
    if kind == "labels":
        check_keys(value, tuple(value) if isinstance(value, dict) else (), f"[{name}]")
        return {parse_tag(t, f"[{name}]").text: _value(Key(t, TEXT, "its label"), v, f"[{name}]", table)
                for t, v in value.items()}
    if kind == "names":        # a list of preset names
        if not isinstance(value, list) or not all(isinstance(v, str) and SAFE_NAME.match(v) for v in value):
            fail(where, name, value, f"a list of names of letters, digits and _ ({key.meaning})")
        return tuple(value)
    if kind == "presets":      # preset -> a list of tags (kn_study) or of case names (moving_beds)
        check_keys(value, tuple(value) if isinstance(value, dict) else (), f"{where} {name}")
        if name == "moving_beds":
            return {p: tuple(_value(Key(p, TEXT, "case names"), c, f"[{name}]", table) for c in _list(v, name, p))
                    for p, v in value.items()}
        return {p: _value(Key(p, TAGS, "the preset's runs"), v, f"{where} {name}", table) for p, v in value.items()}
    if kind == CASES:          # case names, checked against the matrix's cases once all are read (load)
        if not isinstance(value, list) or not all(isinstance(v, str) and SAFE_TEXT.match(v) for v in value):
            fail(where, name, value, f"a list of case names ({key.meaning})")
        return tuple(value)
    if kind == "restricted":   # preset -> tag -> [appendix_a.restricted] table
        check_keys(value, tuple(value) if isinstance(value, dict) else (), f"{where} {name}")
        out = {}
        for p, tags in value.items():
            if not SAFE_NAME.match(p) or not isinstance(tags, dict):
                fail(where, name, p, "a table [appendix_a.restricted.<preset>] of tag = { cases = [...] }")
            out[p] = {parse_tag(t, f"[appendix_a.restricted.{p}]").text:
                      _read(TABLES["appendix_a.restricted"], v, f"[appendix_a.restricted.{p}] {t}")
                      for t, v in tags.items()}
        return out
    if kind == "soft_presets":
        check_keys(value, tuple(value) if isinstance(value, dict) else (), f"{where} {name}")
        return {p: _read(TABLES["soft.presets"], v, f"[soft.presets.{p}]") for p, v in value.items()}
    if kind == "softening_presets":
        check_keys(value, tuple(value) if isinstance(value, dict) else (), f"{where} {name}")
        return {p: _read(TABLES["softening.presets"], v, f"[softening.presets.{p}]") for p, v in value.items()}
    if kind in ("table", "cases", "sweeps", "pairs"):
        sub = {"table": name, "cases": "appendix_a.cases", "sweeps": "appendix_a.cases.sweeps",
               "pairs": "appendix_a.pairs"}[kind]
        spec = TABLES[sub]
        if spec.array:
            if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                fail(where, name, value, f"an array of tables [[{sub}]]")
            return [_read(spec, v, f"[[{sub}]] #{i + 1}") for i, v in enumerate(value)]
        return _read(spec, value, f"[{sub}]")
    raise AssertionError(f"unknown kind {kind!r} of {table} {name}")


def _list(value, table: str, key: str) -> list:
    if not isinstance(value, list):
        fail(f"[{table}]", key, value, "a list")
    return value


def load(path: str | Path | None = None) -> Matrix:
    """The matrix file (by default $GRANVAL_MATRIX, else granval/matrix.toml) read and checked: SceneError at the
    first bad key, naming the file, the table and the key."""
    path = Path(path or os.environ.get(MATRIX_VARIABLE) or MATRIX_FILE)
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"{path}: not TOML ({err})") from None
    try:
        top = _read(TABLES["matrix"], raw, "the matrix file")
        a = top["appendix_a"]
        cases = []
        for i, c in enumerate(a["cases"]):
            sweeps = tuple(Sweep(s["parameter"], s["values"], s["base_value"], s["figure"], s["title"])
                           for s in c["sweeps"])
            case = MatrixCase(_scene_case(c), c["label"], c["tags"] or a["tags"], c["figure"], c["title"], sweeps)
            if sweeps and case.tags[0].split("-")[0] != "numba":
                fail(f"[[appendix_a.cases]] #{i + 1}", "tags", list(case.tags), "a Numba base first: the sweeps "
                     "set friction and restitution after settling")
            cases.append(case)
        names = [c.case.name for c in cases]
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            fail("[[appendix_a.cases]]", "scene", dup, "each case (scene, angle, depth) once")
        pairs = tuple(Pair(p["a"], p["b"], p["kind"], p["question"]) for p in a["pairs"])
        for preset, tags in a["restricted"].items():
            for tag, where in tags.items():
                unknown = [c for c in where["cases"] if c not in names]
                if unknown:
                    fail(f"[appendix_a.restricted.{preset}] {tag}", "cases", unknown[0],
                         "the name of a case of [[appendix_a.cases]]: " + ", ".join(names))
    except SceneError as err:
        raise SceneError(f"{path}: {err}") from None
    return Matrix(top["labels"], a["replicas"], a["tags"], tuple(cases), pairs, top["moving_beds"], top["rose_tanaka"],
                  top["curtain"], top["kn_study"], top["soft"], top["softening"], path, a["restricted"])


# --- a preset's runs --------------------------------------------------------------------------------------------

class Expansion:
    """One preset's beds and runs (each once, in the order the studies give them) and what each figure reads."""

    def __init__(self, matrix: Matrix, preset: str, replicas: tuple[int, ...], curtain_tag: str):
        self.matrix, self.preset, self.replicas, self.curtain_tag = matrix, preset, replicas, curtain_tag
        self.runs: dict[str, Run] = {}          # path under runs/ -> run
        m = matrix
        self.cases = [c.case.name for c in m.cases]
        self.stats: list[str] = []              # agreement.csv's and the report's inputs
        self.figures: list[tuple[str, str, str, list[str]]] = []   # (kind, figure, title, stats)
        self.sweep_tags: list[str] = []
        for c in m.cases:
            tags = c.all_tags()
            here = [(k, t) for k in replicas for t in tags if m.runs_in(preset, c.case.name, t, k)]
            names = [self._add(c.case, k, t, preset) + ".stats.json" for k, t in here]
            self.stats += sorted(set(names)) if c.sweeps else names
            if c.figure:
                stats = [self._path(preset, c.case, k, t) + ".stats.json" for k, t in here if t in c.tags]
                self.figures.append(("matrix", c.figure, c.title, stats))
                # the report's appendix figure: every engine and law of the case (Figs. 13-14 hold the paper's pair)
                self.figures.append(("matrix-all", f"{c.figure}-all", f"{c.title}: every engine and law", stats))
            for s in c.sweeps:
                order = sorted([(v, s.tag(c.tags[0], v)) for v in s.values] + [(s.base_value, c.tags[0])])
                self.figures.append(("sweep", s.figure, s.title, [self._path(preset, c.case, k, t) + ".stats.json"
                                                                  for k in replicas for _, t in order
                                                                  if m.runs_in(preset, c.case.name, t, k)]))
            if c.sweeps:
                self.sweep_tags += [t for t in tags if t not in self.sweep_tags]
        rt = m.rose_tanaka
        self.angle_stats = [self._add(_scene_case(rt, angle=a), 1, rt["tag"], preset) + ".stats.json"
                            for a in rt["angles"]]
        self.curtain_stats = [self._add(_scene_case(m.curtain), 1, curtain_tag, preset) + ".curtain.json"]
        kn = m.kn_study
        # a preset whose scene already has the study's depth (slab: 3 D) runs it on the curtain's own case and bed
        # (--depth-diameters would settle the same bed again); its k_n = 32 run is then the curtain run itself
        kn_case = _scene_case(m.curtain) if preset in kn["at_scene_depth"] else _scene_case(kn)
        self.kn_stats = [self._add(kn_case, 1, t, preset) + ".curtain.json" for t in kn["presets"].get(preset, ())]
        # the curtain report's scene pictures (granval snapshot): its last frame, side and top, and a strip of frames
        self.curtain_pictures = [(f"{preset}/figures/{kind}-{m.curtain['scene']}.png", self.curtain_stats[0]
                                  .removesuffix(".curtain.json") + ".h5", strip)
                                 for kind, strip in (("scene", ""), ("frames", " --strip 6"))]
        soft = m.soft["presets"].get(preset)
        self.soft_preset = (soft["runs_in"] or preset) if soft else preset
        self.soft_reference = self.soft_exits = None
        if soft:
            # every replica of every reference and run; the first reference's first replica is the make rule's
            # --reference, the rest (the other replicas, the other friction models' references) follow it
            case, first = _scene_case(m.soft), soft["replicas"][0]
            self.soft_reference = self._add(case, first, soft["reference"], self.soft_preset) + ".exit.json"
            exits = [self._add(case, k, t, self.soft_preset) + ".exit.json" for t in (soft["reference"],
                     *soft["references"], *soft["runs"]) for k in soft["replicas"]]
            self.soft_exits = [e for e in exits if e != self.soft_reference]
        # each softened preset priced: the Appendix A scenes at the preset's (k_n, N) and at the references
        self.softening_stats: list[str] = []
        self.softening_prices: dict[str, str] = {}      # tag -> the published preset whose (k_n, N) it runs
        priced = m.softening.get("presets", {}).get(preset) if m.softening else None
        if priced:
            self.softening_prices = {t: name for name, tags in priced["prices"].items() for t in tags}
            tags = list(dict.fromkeys([*priced["references"], *self.softening_prices, *priced["ladder"]]))
            self.softening_stats = [self._add(Case(scene), k, t, preset) + ".stats.json"
                                    for scene in m.softening["scenes"] for k in priced["replicas"] for t in tags]

    def _path(self, preset: str, case: Case, replica: int, tag: str) -> str:
        return f"{preset}/{case.name}.r{replica}.{tag}"

    def _add(self, case: Case, replica: int, tag: str, preset: str) -> str:
        """Adds the run (once) and returns its path under runs/ without suffix: <preset>/<case>.r<K>.<tag>."""
        moving = case.name in self.matrix.moving_beds.get(preset, ())
        run = Run(Bed(preset, case, replica, moving), parse_tag(tag))
        path = self._path(preset, case, replica, tag)
        self.runs.setdefault(path, run)
        return path

    def beds(self) -> dict[str, Bed]:
        return {f"{r.preset}/{r.bed.name}": r.bed for r in self.runs.values()}

    def pairs(self, case: str, tags) -> list[Pair]:
        """The pairs a case compares among the tags it has (not the replica pairs: `replica_pairs`)."""
        tags = set(tags)
        return [p for p in self.matrix.pairs if p.a in tags and p.b in tags] + self.matrix.sweep_pairs(tags)


def replica_pairs(replicas) -> list[tuple[int, int]]:
    """Every pair of distinct replica numbers: independent draws of one case."""
    return list(itertools.combinations(sorted(replicas), 2))


# --- as make rules ----------------------------------------------------------------------------------------------

def _words(paths) -> str:
    return " ".join(f"$(RUNS)/{p}" for p in paths)


def _cut_parent(bed: Bed) -> str | None:
    """The scene file a bed is cut from ([settle] cut_from at its preset: protocol/cut.py), or None: the bed's rule
    lists it, so make settles the bed again when the parent's scene changes. A preset the scene lacks has none."""
    from granval.scene import parse_sections
    from granval.scenes import scene_path
    try:
        settle = parse_sections(scene_path(f"{bed.case.scene}.toml").read_text(), bed.preset).settle
    except (SceneError, OSError):
        return None
    return settle.cut_from if settle is not None else None


def make_rules(x: Expansion, made_with: str = "") -> str:
    """The makefile of a preset's runs: each bed's and run's rule (its scene, its engine's code: SOLVER_CODE,
    LIGGGHTS_CODE or LAMMPS_CODE, its bed; an external engine's ranks: LIGGGHTS_RANKS, LAMMPS_RANKS; the
    command prefixed by $(RUN_LAUNCHER)), the profile and sweep figures' rules, and the lists the Makefile's own
    rules read (MATRIX_STATS, MATRIX_FIGURES, MATRIX_CASES, ANGLE_STATS, CURTAIN_STATS, KN_STATS, CURTAIN_PICTURES,
    SOFT_*), and the curtain's scene pictures."""
    lines = [f"# written by `granval matrix make {made_with}` from {x.matrix.path}: edit that file, not this one",
             f"MATRIX_MADE_WITH := {made_with}", ""]

    def var(name, words):
        lines.append(f"{name} := {words}")
    var("MATRIX_CASES", " ".join(x.cases))
    var("MATRIX_REPLICAS", " ".join(map(str, x.replicas)))
    var("MATRIX_TAGS", " ".join(dict.fromkeys(t for c in x.matrix.cases if not c.sweeps for t in c.tags)))
    var("SWEEP_TAGS", " ".join(x.sweep_tags))
    var("MATRIX_STATS", _words(x.stats))
    var("MATRIX_FIGURES", " ".join(f"$(RUNS)/{x.preset}/figures/{f}.png" for _, f, _, _ in x.figures))
    var("ANGLE_STATS", _words(x.angle_stats))
    var("CURTAIN_STATS", _words(x.curtain_stats))
    var("KN_STATS", _words(x.kn_stats))
    var("CURTAIN_PICTURES", _words(p for p, _, _ in x.curtain_pictures))
    var("SOFT_R", f"$(RUNS)/{x.soft_preset}")
    var("SOFT_REFERENCE_EXIT", _words([x.soft_reference] if x.soft_reference else []))
    var("SOFT_EXITS", _words(x.soft_exits or []))
    table = f"$(RUNS)/{x.preset}/softening-errors.csv" if x.softening_stats else ""
    scenes = x.matrix.softening.get("scenes", ()) if table else ()
    var("SOFTENING_STATS", _words(x.softening_stats))
    var("SOFTENING_TABLE", table)
    var("SOFTENING_FIGURES", " ".join(f"$(RUNS)/{x.preset}/figures/accuracy-cost-{s}.png" for s in scenes))
    var("SOFTENING_CHEAPEST", f"$(RUNS)/{x.preset}/cheapest-within-5.csv" if table else "")
    lines.append("")
    for path, bed in x.beds().items():
        parent = _cut_parent(bed)
        lines += [f"$(RUNS)/{path}: $(SCENES)/{bed.case.scene}.toml{f' $(SCENES)/{parent}' if parent else ''} "
                  "$(SOLVER_CODE)",
                  "\t$(RUN_LAUNCHER) $(GRANVAL) " + " ".join(bed.args(scene="$<", out="$@"))]
    for path, run in x.runs.items():
        bed = f"$(RUNS)/{run.preset}/{run.bed.name}"
        code = f"$({EXTERNAL[run.tag.engine]}_CODE)" if run.tag.engine in EXTERNAL else "$(SOLVER_CODE)"
        lines += [f"$(RUNS)/{path}.h5: $(SCENES)/{run.bed.case.scene}.toml {bed} {code}",
                  "\t$(RUN_LAUNCHER) $(GRANVAL) " + " ".join(run.args(scene="$<", settled=bed, out="$@", ranks={
                      e: [f"$({prefix}_RANKS)"] for e, prefix in EXTERNAL.items()}))]
    if table:
        prices = " ".join(f"--price {t}={p}" for t, p in x.softening_prices.items())
        lines += [f"{table}: {_words(x.softening_stats)} $(STATS_CODE) $(REPORT_CODE) $(BENCH)",
                  f"\t$(PIPELINE) softening-errors {_words(x.softening_stats)} {prices} $(if $(BENCH),--bench "
                  "$(BENCH)) --out $@",
                  f"$(RUNS)/{x.preset}/cheapest-within-5.csv: {table} $(REPORT_CODE)",
                  "\t$(PIPELINE) cheapest-within $< --out $@"]
        for scene in scenes:
            lines += [f"$(RUNS)/{x.preset}/figures/accuracy-cost-{scene}.png: {table} $(REPORT_CODE)",
                      f"\t$(PIPELINE) accuracy-cost-figure $< --case {scene} --out $@"]
    for picture, run, strip in x.curtain_pictures:
        lines += [f"$(RUNS)/{picture}: $(RUNS)/{run} $(REPORT_CODE)", f"\t$(GRANVAL) snapshot $<{strip} --out $@"]
    for kind, figure, title, stats in x.figures:
        lines += [f"$(RUNS)/{x.preset}/figures/{figure}.png: {_words(stats)} $(STATS_CODE) $(REPORT_CODE) "
                  "$(EXPERIMENT)",
                  f"\t$(PIPELINE) figure {kind} {_words(stats)} $(EXP) --title \"{title}\" --out $@"]
    return "\n".join(lines) + "\n"
