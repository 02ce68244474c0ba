"""Specialisation you can trust: the switches are written in exactly once or not at all (a clear error), the
kernels' cache key follows the source they import and nothing else, and a settled bed's key follows what the
settling depends on (the settling scene, its rest test, the kernels and the engine), not the file's text."""
import shutil
import subprocess
from pathlib import Path

import pytest

from granval.protocol.key import state_key
from granval.overrides import with_replica
from granval.scene import parse_scene
from granval.solver import specialise
from granval.effects import effects_of
from granval.solver.specialise import SpecialisationError, kernels_key, specialised_source, switches_of

ROOT = Path(__file__).parents[2]
SOLVER = ROOT / "solver"
SWITCHES = switches_of(effects_of(parse_scene((ROOT / "scenes/bounce.toml").read_text())))


def test_the_template_is_specialised_with_every_switch_written_once():
    source = specialised_source((SOLVER / "kernels.py").read_text(), SWITCHES)
    for name, value in SWITCHES.items():
        assert source.count(f"\n{name} = ") == 1 and f"\n{name} = {value!r}\n" in source


@pytest.mark.parametrize("edit,words", [
    (lambda t: t.replace("# --- switches", "# --- switchez", 1),
     ["kernels.py", "exactly one switches block", "found 0"]),
    (lambda t: t.replace("# --- end of switches ---", "# --- end of switches", 1), ["found 0"]),
    (lambda t: t + "\n# --- switches\nDRAG = True\n# --- end of switches ---\n", ["found 2"]),
    (lambda t: t.replace("\nDRAG = True", "\nDRAGS = True", 1), ["DRAGS", "must be the same names"]),
])
def test_an_edited_marker_in_a_template_copy_is_a_clear_error(tmp_path, edit, words):
    copy = tmp_path / "kernels.py"
    copy.write_text(edit((SOLVER / "kernels.py").read_text()))
    with pytest.raises(SpecialisationError) as err:
        specialised_source(copy.read_text(), SWITCHES, str(copy))
    assert all(word in str(err.value) for word in words), err.value
    assert "\n" not in str(err.value)


@pytest.fixture
def solver_copy(tmp_path, monkeypatch):
    """The solver's sources copied to a folder the digests read instead (so a test may edit them); edit(name,
    text) appends a line to one of them."""
    copy = tmp_path / "solver"
    shutil.copytree(SOLVER, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(specialise, "HERE", copy)

    def edit(name, line):
        with open(copy / name, "a") as f:
            f.write(f"\n{line}\n")
    return edit


def test_the_kernel_key_follows_the_imported_source_only(solver_copy):
    imported = specialise.imported_modules("kernels")
    assert {f"granval.solver.{m}" for m in ("kernels", "laws", "neighbours", "geometry")} <= set(imported)
    assert not {f"granval.solver.{m}" for m in ("guards", "checkpoint", "engine")} & set(imported)
    key = kernels_key(SWITCHES)
    solver_copy("guards.py", "# a comment in the guards")
    solver_copy("checkpoint.py", "FORMAT_NOTE = 'not read by a kernel'")
    assert kernels_key(SWITCHES) == key
    assert kernels_key(dict(SWITCHES, DRAG=not SWITCHES["DRAG"])) != key
    solver_copy("laws.py", "# a comment in a law the kernels call")
    assert kernels_key(SWITCHES) != key
    after_laws = kernels_key(SWITCHES)
    solver_copy("kernels.py", "# a comment in the template")
    assert kernels_key(SWITCHES) != after_laws


def test_the_bed_key_follows_the_settling_code(solver_copy):
    scene = parse_scene((ROOT / "scenes/channel_smooth.toml").read_text(), "channel_smooth.toml", "ci")
    key = state_key(scene)
    solver_copy("checkpoint.py", "def unrelated():\n    return 'a checkpoint helper settling never calls'")
    assert state_key(scene) == key
    solver_copy("neighbours.py", "# a kernel's import")
    assert state_key(scene) != key
    key = state_key(scene)
    solver_copy("parameters.py", "# the kernels' contact parameters")
    assert state_key(scene) != key


def test_the_bed_and_resume_keys_follow_the_ground_floors_physics(tmp_path, monkeypatch):
    """dt, masses and effects live in granval/physics.py and granval/effects.py, outside solver/, and still count."""
    scene = parse_scene((ROOT / "scenes/channel_smooth.toml").read_text(), "channel_smooth.toml", "ci")
    bed, resume = state_key(scene), specialise._solver_digest()
    module_file = specialise._module_file
    for name in ("physics", "effects"):
        copy = tmp_path / f"{name}.py"
        copy.write_text(module_file(f"granval.{name}").read_text() + f"\n# an edit of {name}\n")
        monkeypatch.setattr(specialise, "_module_file",
                            lambda m, f=specialise._module_file, n=name, c=copy: c if m == f"granval.{n}" else f(m))
        assert state_key(scene) != bed and specialise._solver_digest() != resume
        bed, resume = state_key(scene), specialise._solver_digest()


def test_the_bed_key_follows_the_settling_scene_not_the_text():
    text = (ROOT / "scenes/hopper_drain.toml").read_text()
    key = state_key(parse_scene(text, "a.toml", "ci"))
    assert "[statistics]" in text and "restitution = 0.97" in text and "restitution = 0.5" in text
    same = [text + "\n# a comment\n", text.replace("[statistics]", "[statistics]\nstart = 0.123\n#", 1),
            # the material's e: [settle] sets its own, so the bed is the same
            text.replace("restitution = 0.97", "restitution = 0.96", 1)]
    for other in same:
        assert state_key(parse_scene(other, "b.toml", "ci")) == key
    assert parse_scene(same[1], "b.toml", "ci").statistics.start == 0.123
    differs = [text.replace("rest_speed = 0.01", "rest_speed = 0.011", 1),
               text.replace("restitution = 0.5", "restitution = 0.4", 1)]
    for other in differs:
        assert state_key(parse_scene(other, "b.toml")) != state_key(parse_scene(text, "b.toml"))
    assert state_key(with_replica(parse_scene(text, "a.toml", "ci"), 2)) != key


def make_lists(*names: str) -> dict[str, set[str]]:
    """The Makefile's file lists as make expands them (`make -pn`: the database printed, nothing run)."""
    out = subprocess.run(["make", "-pn", "clean"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    found = {line.split(" := ", 1)[0]: set(line.split(" := ", 1)[1].split()) for line in out.splitlines()
             if " := " in line and line.split(" := ", 1)[0] in names}
    assert set(found) == set(names), found
    return found


def test_a_runs_make_target_depends_on_the_code_its_bed_key_hashes():
    """A moved module must not drop out of a make dependency: a bed's and a Numba run's target depends on every
    module the bed key hashes (the kernels, the engine and what they import of solver/ and the ground floor's
    physics) and on the protocol that settles it; a LIGGGHTS run's on its folder and the same ground physics."""
    code = make_lists("SOLVER_CODE", "LIGGGHTS_CODE")
    hashed = specialise.imported_modules("kernels") + specialise.imported_modules(
        "engine", within=("granval.solver", *specialise.GROUND_PHYSICS), skip=("checkpoint",))
    numba = {str(specialise._module_file(m).relative_to(ROOT)) for m in hashed}
    numba |= {f"protocol/{p.name}" for p in (ROOT / "protocol").glob("*.py")}
    assert {"solver/kernels.py", "granval/physics.py", "protocol/key.py"} <= numba
    assert numba <= code["SOLVER_CODE"], numba - code["SOLVER_CODE"]
    ground = {str(specialise._module_file(m).relative_to(ROOT)) for m in specialise.GROUND_PHYSICS}
    liggghts = {f"liggghts_inputs/{p.name}" for p in (ROOT / "liggghts_inputs").iterdir() if p.suffix in (".py", ".in")}
    assert ground | liggghts | {"granval/scene.py"} <= code["LIGGGHTS_CODE"], code["LIGGGHTS_CODE"]
