"""Bad input is refused clearly: fuzzed scene files always give a SceneError naming a key (never a traceback),
and missing files, unwritable outputs and a missing or failing LIGGGHTS give one clear line and a non-zero exit."""
import json
import math
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granval.overrides import settling_scene
from granval.scene import SceneError, parse_scene
from granval.solver.guards import check_initial_overlaps, impact_warnings
from granval.physics import time_step

# A valid scene touching every section of the schema (scenes/README.md).
BASE = {
    "material": {"density": 2600.0, "restitution": 0.9, "friction": 0.3},
    "contact": {"normal_stiffness": 1.0e5, "tangential": "history", "tangential_stiffness": 2.857e4,
                "tangential_damping": 0.0, "variant": "paper"},
    "time": {"steps_per_collision": 50, "integrator": "verlet", "duration": 1.0e-3, "output_interval": 1.0e-4,
             "dt": 1.0e-7},
    "gravity": {"acceleration": [0.0, -9.81, 0.0]},
    "neighbours": {"skin": 0.3},
    "walls": {"plane": [{"point": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0]}],
              "segment": [{"corner": [0.0, 0.0, 0.0], "edge1": [0.01, 0.0, 0.0], "edge2": [0.0, 0.0, 0.01]}]},
    "box": {"lo": [0.0, -0.03, 0.0], "hi": [0.02, 0.02, 0.02], "periodic": [True, False, False]},
    "drag": {"lo": [0.0, 0.0, 0.0], "hi": [0.02, 0.01, 0.02], "terminal_velocity": 1.0},
    "sink": {"below_y": -0.02},   # below the hopper's slit, above the room to park its beads
    "particles": [{"position": [0.005, 0.005, 0.005], "velocity": [0.1, -0.5, 0.0],
                   "angular_velocity": [0.0, 0.0, 10.0], "radius": 0.0015, "fixed": False},
                  {"position": [0.01, 0.004, 0.005], "radius": 0.001, "fixed": True}],
    # the generated sections and the protocol (scenes/README.md, second table)
    "sample": {"count": 4, "mean_diameter": 0.002, "std_fraction": 0.02, "cutoff_sigma": 2.0,
               "region_lo": [0.0, 0.012, 0.0], "region_hi": [0.02, 0.02, 0.02], "placement": "lattice", "seed": 1,
               "velocity": [0.0, -0.1, 0.0]},
    "rough_wall": [{"point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "u": [1.0, 0.0, 0.0], "v": [0.0, 1.0, 0.0],
                    "u_range": [0.001, 0.003], "v_range": [0.001, 0.002], "diameter": 0.001}],
    "hopper": {"half_width": 0.01, "slit": 0.004, "angle": 45.0, "y": -0.01, "z_range": [0.0, 0.02]},
    # a cap long enough for the rest check (scenes/README.md), and a rest speed any bed of this scene meets
    "settle": {"duration": 0.03, "rest_speed": 10.0, "floor_y": 0.0, "restitution": 0.5, "friction": 0.5,
               "tangential": "history"},
    "statistics": {"y_window": [0.0, 0.01], "slit_y": 0.0, "start": 0.0},
    "presets": {"ci": {"sample": {"count": 2, "placement": "random"}, "time": {"duration": 5.0e-4}},
                "quick": {"statistics": {"start": 1.0e-4}, "material": {"friction": 0.0}},
                # a bed cut from another scene's (a file the protocol opens, so no run of BASE takes this preset)
                "cut": {"settle": {"cut_from": "parent.toml", "cut_preset": "ci", "cut_below_y": 0.01}}},
}


def _key(k) -> str:
    k = str(k)   # (a mutation may index a table with a list position)
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def toml_value(v) -> str:
    """TOML for a value, dicts as inline tables (enough to write any nested structure)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


def to_toml(data: dict) -> str:
    return "\n".join(f"{_key(k)} = {toml_value(v)}" for k, v in data.items()) + "\n"


def vocabulary(data, out=None) -> set:
    """Every key and section name of the schema, as messages spell them."""
    out = set() if out is None else out
    if isinstance(data, dict):
        for k, v in data.items():
            out.add(k)
            vocabulary(v, out)
    elif isinstance(data, list):
        for v in data:
            vocabulary(v, out)
    return out


KEYS = vocabulary(BASE)


def paths(data, prefix=()):
    """Paths to every value and table of a nested structure (list indices included)."""
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else []
    for k, v in items:
        yield prefix + (k,)
        yield from paths(v, prefix + (k,))


PATHS = list(paths(BASE))

printable = st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=8)
special = st.sampled_from([0, -1, 1e308, -1e-300, 5e-324, 1e-30, 1e30, 2000000000, math.nan, math.inf, -math.inf])
scalars = st.one_of(st.booleans(), st.integers(-2 ** 63, 2 ** 63 - 1), st.floats(), printable, special)
# wrong types inside lists where numbers go: strings, booleans, nested lists, NaN and inf among numbers
in_lists = st.lists(st.one_of(st.floats(-0.05, 0.05), special, st.booleans(), printable,
                              st.lists(st.floats(-1, 1), max_size=2)), min_size=1, max_size=4)
garbage = st.recursive(st.one_of(scalars, in_lists), lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.from_regex(r"[a-z_]{1,8}", fullmatch=True), inner, max_size=3)),
    max_leaves=8)
mutation = st.tuples(st.sampled_from(["replace", "delete", "extra"]), st.sampled_from(PATHS), garbage,
                     st.from_regex(r"[a-z_]{1,10}", fullmatch=True))


def mutate(base, action, path, value, extra_key):
    data = json.loads(json.dumps(base))
    parent = data
    for k in path[:-1]:
        parent = parent[k]
    last = path[-1]
    if action == "replace":
        parent[last] = value
    elif action == "delete":
        del parent[last]
    else:
        target = parent[last]
        if isinstance(target, dict):
            target[extra_key] = value
        else:
            parent[last] = [target, value] if not isinstance(target, list) else target + [value]
    return data, {str(k) for k in path if isinstance(k, str)} | {extra_key}


def check_refused_clearly(text, named, preset=None):
    """parse_scene (with `preset` merged) and the run-start guards, of the run and of its settling stage, either
    accept the scene or raise SceneError naming a key or section as a whole word."""
    try:
        scene = parse_scene(text, "fuzz.toml", preset)
        for stage in (scene, settling_scene(scene)) if scene.settle is not None else (scene,):
            time_step(stage)
            check_initial_overlaps(stage)
            impact_warnings(stage)
    except SceneError as err:
        message = str(err)
        assert message.startswith("fuzz.toml: "), message
        words = KEYS | named | {"[[particles]]", "[walls]", "scene", "TOML"}
        assert any(re.search(rf"(?<![A-Za-z0-9_]){re.escape(w)}(?![A-Za-z0-9_])", message) for w in words), message


def test_the_base_scene_is_valid():
    scene = parse_scene(to_toml(BASE))
    # 2 listed + 4 sampled + the rough layer (rows of 3 and 2); the wall segment and the two hopper plates
    assert scene.particles.count == 11 and int(scene.particles.fixed.sum()) == 6
    assert len(scene.segments) == 3 and scene.drag is not None
    assert scene.statistics.y_window == (0.0, 0.01) and scene.settle.restitution == 0.5
    assert parse_scene(to_toml(BASE), preset="ci").particles.count == 9
    time_step(settling_scene(scene))
    check_initial_overlaps(scene)


def test_every_table_and_key_of_the_schema_is_fuzzed():
    """The fuzzer's base scene holds every key scenes/README.md documents, so a mutation can reach each one."""
    readme = (Path(__file__).parents[2] / "scenes" / "README.md").read_text()
    documented = set()
    for row in re.findall(r"(?m)^\| (.*)\|$", readme):
        cells = [c.strip() for c in row.split("|")]
        documented |= set(re.findall(r"`([a-z_]+)`", cells[1] if len(cells) > 1 else ""))
        for table in re.findall(r"`\[+([a-z_.]+)", cells[0]):     # [[walls.plane]] -> walls, plane
            documented |= set(filter(None, table.split(".")))
    documented -= {"none", "static", "history", "paper", "liggghts", "verlet", "rk2", "lattice", "random"}
    assert {"sample", "rough_wall", "hopper", "settle", "statistics", "y_window", "count", "z_range"} <= documented
    assert documented - KEYS == set()


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutations=st.lists(mutation, min_size=1, max_size=3), preset=st.sampled_from([None, "ci", "quick"]))
def test_fuzzed_scenes_are_refused_with_a_key_never_a_traceback(mutations, preset):
    data, named = BASE, set()
    for action, path, value, extra in mutations:
        try:
            data, more = mutate(data, action, path, value, extra)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced this path
        named |= more
    check_refused_clearly(to_toml(data), named, preset)


@pytest.mark.parametrize("section,key,value", [
    ("statistics", "y_window", ["a", "b"]), ("statistics", "y_window", [True, 2]),
    ("statistics", "y_window", [[0.0], [1.0]]), ("statistics", "y_window", [0.0, math.inf]),
    ("statistics", "y_window", [math.nan, 1.0]), ("hopper", "z_range", ["0", "1"]),
    ("hopper", "z_range", [0.0, math.inf]), ("sample", "count", 2000000000), ("sample", "region_hi", [1.0, "x", 1.0]),
    ("sample", "velocity", [0.0, math.nan, 0.0]), ("sample", "cutoff_sigma", 60.0), ("settle", "floor_y", math.inf),
])
def test_wrong_types_inside_lists_are_refused_naming_the_key(section, key, value):
    data = json.loads(json.dumps(BASE))
    data[section][key] = value
    with pytest.raises(SceneError, match=rf"\[{section}\].*{key}"):
        parse_scene(to_toml(data), "fuzz.toml")


def test_rough_wall_ranges_of_wrong_types():
    for value in (["a", 1.0], [False, True], [0.0, [1.0]], [0.0, math.inf], [0.0, 1e300]):
        data = json.loads(json.dumps(BASE))
        data["rough_wall"][0]["u_range"] = value
        with pytest.raises(SceneError, match=r"\[\[rough_wall\]\] #1: (u_range|.*memory)"):
            parse_scene(to_toml(data), "fuzz.toml")


@settings(max_examples=200, deadline=None)
@given(text=st.text(max_size=200))
def test_arbitrary_text_is_refused_as_toml_or_as_a_scene(text):
    with pytest.raises(SceneError, match=r"^junk\.toml: "):
        parse_scene(text, "junk.toml")


@pytest.mark.parametrize("mutations,expected", [
    ([("replace", ("time", "duration"), "long", "")], "duration"),
    ([("replace", ("particles",), {"position": 1}, "")], "[[particles]]"),
    ([("extra", ("contact",), [1, {"a": 2}], "spring")], "spring"),
    ([("delete", ("material", "density"), None, "")], "density"),
    ([("replace", ("material", "density"), 1e-300, "")], "collision time"),
    ([("replace", ("particles", 0, "velocity"), [1e3, 0.0, 0.0], "")], "pass through"),
])
def test_bad_scenes_through_the_cli_exit_2_with_one_line(tmp_path, mutations, expected):
    data = BASE
    for action, path, value, extra in mutations:
        data, _ = mutate(data, action, path, value, extra)
    scene = tmp_path / "bad.toml"
    scene.write_text(to_toml(data))
    for command in (["plan", str(scene)], ["run", str(scene), "--out", str(tmp_path / "r.h5"), "--quiet"]):
        done = subprocess.run([sys.executable, "-m", "granval.cli", *command], capture_output=True, text=True)
        assert done.returncode == 2, done.stderr
        assert "Traceback" not in done.stderr
        assert done.stderr.startswith("granval: error: ") and expected in done.stderr, done.stderr
    assert not list(tmp_path.glob("r.h5*"))


def cli(*args, env=None, cwd=None):
    return subprocess.run([sys.executable, "-m", "granval.cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd)


def test_a_missing_scene_file(tmp_path):
    done = cli("run", str(tmp_path / "nowhere.toml"), "--out", str(tmp_path / "r.h5"))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "nowhere.toml: scene file not found" in done.stderr


def test_unwritable_outputs(tmp_path):
    scene = tmp_path / "ok.toml"
    scene.write_text(to_toml(BASE))
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    targets = [blocker / "r.h5", tmp_path]  # a folder under a file; a folder given as the output file
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(stat.S_IRUSR | stat.S_IXUSR)
    if os.geteuid() != 0:  # root writes into read-only folders anyway
        targets.append(locked / "r.h5")
    for out in targets:
        done = cli("run", str(scene), "--out", str(out), "--quiet")
        assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
        assert done.stderr.startswith(f"granval: error: --out {out}"), done.stderr
    locked.chmod(stat.S_IRWXU)


# BASE for LIGGGHTS, which has no [sink] (refused before LIGGGHTS is looked for: tests/solver/test_solver_sink.py)
FOR_LIGGGHTS = {section: table for section, table in BASE.items() if section != "sink"}


def test_liggghts_missing_from_path(tmp_path):
    scene = tmp_path / "ok.toml"
    scene.write_text(to_toml(FOR_LIGGGHTS))
    env = dict(os.environ, PATH=str(tmp_path))  # nothing on PATH: no liggghts (python is called by full path)
    done = cli("run", str(scene), "--engine", "liggghts", "--out", str(tmp_path / "r.h5"), "--quiet", env=env)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "`liggghts` is not on PATH" in done.stderr and "apt-get install" in done.stderr
    assert not (tmp_path / "r.h5").exists()


def test_liggghts_failing(tmp_path):
    scene = tmp_path / "ok.toml"
    scene.write_text(to_toml(FOR_LIGGGHTS))
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "liggghts"
    fake.write_text("#!/bin/sh\necho 'LIGGGHTS (Version fake)'\necho 'ERROR: Lost atoms: original 2 current 1'\n"
                    "exit 1\n")
    fake.chmod(0o755)
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    out = tmp_path / "r.h5"
    out.write_bytes(b"an earlier run")
    done = cli("run", str(scene), "--engine", "liggghts", "--out", str(out), "--quiet", env=env)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "LIGGGHTS failed (exit status 1)" in done.stderr and "ERROR: Lost atoms" in done.stderr
    assert out.read_bytes() == b"an earlier run"


# --- the command line's numeric options ------------------------------------------------------------------------

OPTIONS = {  # option: (subcommand, the values it accepts)
    "--np": ("run", "int>=1"), "--checkpoint-seconds": ("run", ">=0"), "--checkpoint-frames": ("run", "int>=0"),
    "--friction": ("run", ">=0"), "--restitution": ("run", "(0,1]"), "--angle": ("run", "(0,90)"),
    "--stiffness": ("run", ">0"), "--steps-per-collision": ("run", ">=4"), "--duration": ("run", ">0"),
    "--depth-diameters": ("run", ">0"),
    "--slit-y": ("stats", "finite"), "--bin-width-diameters": ("stats", ">0"), "--depth": ("stats", ">0"),
    "--t-start": ("stats", ">=0"), "--blocks": ("stats", "int>=2"), "--window": ("drain", ">0"),
    "--tolerance": ("drain", "(0,1)"), "--steps": ("bench", "int>=1"), "--repeats": ("bench", "int>=1"),
    "--threads": ("plan", "int>=1"), "--ranks": ("plan", "int>=1"),
}


def accepted(rule: str, text: str) -> bool:
    """The oracle: does `text` meet `rule`?"""
    try:
        value = int(text) if rule.startswith("int") else float(text)
    except ValueError:
        return False
    if not math.isfinite(value):
        return False
    return {"int>=1": value >= 1, "int>=0": value >= 0, "int>=2": value >= 2, ">=0": value >= 0, ">0": value > 0, ">=4": value >= 4,
            "(0,1]": 0 < value <= 1, "(0,1)": 0 < value < 1, "(0,90)": 0 < value < 90, "finite": True}[rule]


option_values = st.one_of(st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1", "2", "0.5", "90", "1e400", "abc",
                                           "", "1.5", "-0.0", "3e-320", "0x10", "1_0"]),
                          st.floats().map(repr), st.integers(-10 ** 20, 10 ** 20).map(str), printable)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(option=st.sampled_from(sorted(OPTIONS)), value=option_values)
def test_fuzzed_numeric_options_give_one_line_and_exit_2(option, value, tmp_path_factory, capsys, monkeypatch):
    """Every value either is refused naming the option, or passes to a command that then stops at its missing
    input file: exit 2 and one line on stderr either way, never a traceback (nothing is run: bench is stubbed)."""
    from granval import cli
    from granval.studies import bench
    monkeypatch.setattr(bench, "run_bench", lambda **kw: pytest.fail("bench ran with a refused option"))
    command, rule = OPTIONS[option]
    missing = str(tmp_path_factory.getbasetemp() / "missing.h5")
    argv = {"run": ["run", "missing.toml", "--out", missing], "stats": ["stats", missing],
            "drain": ["drain", missing], "bench": ["bench", "--numba-only"],
            "plan": ["plan", "missing.toml"]}[command] + [f"{option}={value}"]
    if command == "bench" and accepted(rule, value):
        return  # a valid bench option would start the bench; the refusals are what is tried here
    try:
        code = cli.main(argv)
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2, (argv, err)
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    if accepted(rule, value):
        assert "missing" in err, err
    else:
        assert f"argument {option}" in err, err
