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

from granval.scene import SceneError, parse_scene
from granval.solver.guards import check_initial_overlaps, impact_warnings
from granval.solver.parameters import time_step

# A valid scene touching every section of the schema (scenes/README.md).
BASE = {
    "material": {"density": 2600.0, "restitution": 0.9, "friction": 0.3},
    "contact": {"normal_stiffness": 1.0e5, "tangential": "history", "tangential_stiffness": 2.857e4,
                "tangential_damping": 0.0, "variant": "paper"},
    "time": {"steps_per_collision": 50, "integrator": "verlet", "duration": 1.0e-3, "output_interval": 1.0e-4},
    "gravity": {"acceleration": [0.0, -9.81, 0.0]},
    "neighbours": {"skin": 0.3},
    "walls": {"plane": [{"point": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0]}],
              "segment": [{"corner": [0.0, 0.0, 0.0], "edge1": [0.01, 0.0, 0.0], "edge2": [0.0, 0.0, 0.01]}]},
    "box": {"lo": [0.0, 0.0, 0.0], "hi": [0.02, 0.02, 0.02], "periodic": [True, False, False]},
    "drag": {"lo": [0.0, 0.0, 0.0], "hi": [0.02, 0.01, 0.02], "terminal_velocity": 1.0},
    "particles": [{"position": [0.005, 0.005, 0.005], "velocity": [0.1, -0.5, 0.0],
                   "angular_velocity": [0.0, 0.0, 10.0], "radius": 0.0015, "fixed": False},
                  {"position": [0.01, 0.004, 0.005], "radius": 0.001, "fixed": True}],
}


def _key(k: str) -> str:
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
scalars = st.one_of(st.booleans(), st.integers(-2 ** 63, 2 ** 63 - 1), st.floats(), printable,
                    st.sampled_from([0, -1, 1e308, -1e-300, 5e-324, 1e-30, 1e30]))
garbage = st.recursive(scalars, lambda inner: st.one_of(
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


def check_refused_clearly(text, named):
    """parse_scene and the run-start guards either accept the scene or raise SceneError naming a key."""
    try:
        scene = parse_scene(text, "fuzz.toml")
        time_step(scene)
        check_initial_overlaps(scene)
        impact_warnings(scene)
    except SceneError as err:
        message = str(err)
        assert message.startswith("fuzz.toml: "), message
        words = KEYS | named | {"[[particles]]", "[walls]", "scene", "TOML"}
        assert any(w in message for w in words), message


def test_the_base_scene_is_valid():
    scene = parse_scene(to_toml(BASE))
    assert scene.particles.count == 2 and len(scene.segments) == 1 and scene.drag is not None


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutations=st.lists(mutation, min_size=1, max_size=3))
def test_fuzzed_scenes_are_refused_with_a_key_never_a_traceback(mutations):
    data, named = BASE, set()
    for action, path, value, extra in mutations:
        try:
            data, more = mutate(data, action, path, value, extra)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced this path
        named |= more
    check_refused_clearly(to_toml(data), named)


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


def test_liggghts_missing_from_path(tmp_path):
    scene = tmp_path / "ok.toml"
    scene.write_text(to_toml(BASE))
    env = dict(os.environ, PATH=str(tmp_path))  # nothing on PATH: no liggghts (python is called by full path)
    done = cli("run", str(scene), "--engine", "liggghts", "--out", str(tmp_path / "r.h5"), "--quiet", env=env)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "`liggghts` is not on PATH" in done.stderr and "apt-get install" in done.stderr
    assert not (tmp_path / "r.h5").exists()


def test_liggghts_failing(tmp_path):
    scene = tmp_path / "ok.toml"
    scene.write_text(to_toml(BASE))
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
