"""A bed cut from another scene's settled bed ([settle] cut_from, cut_preset, cut_below_y; granval.protocol.cut).

A tiny hopper drained into a bin (the parent) and a tiny periodic curtain below the same hopper (the child) whose
bed is the parent's cut at y = 6 mm: the cut keeps the parent's free beads below that height, settles them with
the slit closed, is saved under its own key (the parent's key, the height, the cut's code) and reused; a height
outside the bed and a parent of other beads or walls are refused in one line.
"""
import json
import re
from pathlib import Path

import numpy as np
import pytest

from granval.cli import main
from granval.protocol import open_settled, prepare
from granval.protocol.bed import load_state, settled_state_path
from granval.protocol.cut import parent_of, surface
from granval.protocol.key import state_key
from granval.scene import SceneError, load_scene
from granval.trajectory import read_trajectory

DRAIN = """# a tiny hopper drained into a bin: the parent of a cut bed
[material]
density = 2600.0
restitution = 0.97
friction = 0.092

[contact]
normal_stiffness = 32.0
tangential = "static"

[time]
steps_per_collision = 15
duration = 0.02
output_interval = 0.005

[gravity]
acceleration = [0.0, -9.81, 0.0]

[box]
lo = [-0.004, -0.03, 0.0]
hi = [0.004, 0.05, 0.003]
periodic = [false, false, true]

[[walls.plane]]
point = [-0.004, 0.0, 0.0]
normal = [1.0, 0.0, 0.0]
[[walls.plane]]
point = [0.004, 0.0, 0.0]
normal = [-1.0, 0.0, 0.0]
[[walls.plane]]
point = [0.0, -0.025, 0.0]
normal = [0.0, 1.0, 0.0]

[hopper]
half_width = 0.004
slit = 0.002
angle = 60.0
z_range = [0.0, 0.003]

[sample]
count = 200
mean_diameter = 1.0e-3
std_fraction = 0.04
cutoff_sigma = 2.0
region_lo = [-0.004, 0.006, 0.0]
region_hi = [0.004, 0.049, 0.003]
seed = 7

[settle]
duration = 0.4
rest_speed = 0.01
floor_y = 0.0
restitution = 0.5
friction = 0.5
tangential = "history"

[statistics]
slit_y = 0.0
"""

# the child: the same hopper in a box periodic in y (no bin floor), a drag zone, its bed cut from drain.toml's
CURTAIN = (DRAIN.replace("# a tiny hopper drained into a bin: the parent of a cut bed",
                         "# a tiny curtain below the same hopper, its bed cut from drain.toml's")
           .replace("periodic = [false, false, true]", "periodic = [false, true, true]")
           .replace("[[walls.plane]]\npoint = [0.0, -0.025, 0.0]\nnormal = [0.0, 1.0, 0.0]\n", "")
           .replace("[settle]", "[drag]\nlo = [-0.004, 0.03, 0.0]\nhi = [0.004, 0.04, 0.003]\n"
                    "terminal_velocity = 0.2\n\n[settle]")
           .replace('tangential = "history"\n',
                    'tangential = "history"\ncut_from = "drain.toml"\ncut_below_y = 0.006\n'))
CUT_Y = 0.006


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """The two scene files and a states folder holding the parent's bed and the cut one (made once)."""
    folder = tmp_path_factory.mktemp("cut")
    (folder / "drain.toml").write_text(DRAIN)
    (folder / "curtain.toml").write_text(CURTAIN)
    prepare(load_scene(folder / "curtain.toml"), folder / "states", log=lambda *a: None)
    return folder


def granval(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith("granval: error")]
    assert len(lines) == 1, err
    return lines[0]


def test_the_cut_bed_is_the_parents_beads_below_y_and_the_run_starts_from_it(scenes, tmp_path, capsys):
    child = load_scene(scenes / "curtain.toml")
    parent = parent_of(child)
    parent_bed = load_state(settled_state_path(parent, scenes / "states"))
    below = ~parent_bed["fixed"] & (parent_bed["position"][:, 1] < CUT_Y)
    assert 0 < below.sum() < (~parent_bed["fixed"]).sum()
    cut_path = settled_state_path(child, scenes / "states")
    cut = load_state(cut_path)
    assert len(cut["radius"]) == below.sum() and not cut["fixed"].any()
    np.testing.assert_array_equal(cut["radius"], parent_bed["radius"][below])    # the same beads, in order
    assert cut["rested"] and cut["max_speed"] < child.settle.rest_speed
    # settled from the cut: they moved, a little (the release of the weight above them)
    moved = np.linalg.norm(cut["position"] - parent_bed["position"][below], axis=1).max()
    assert 0 < moved < 2 * cut["radius"].max()
    run = tmp_path / "run.h5"
    code, out, err = granval(capsys, "run", scenes / "curtain.toml", "--states", scenes / "states", "--out", run,
                             "--quiet")
    assert code == 0, err
    assert f"reusing {cut_path}" in out and "cutting" not in out
    first = read_trajectory(run)
    assert json.loads(first.attrs["overrides"])["settled"] == str(cut_path)
    np.testing.assert_array_equal(first.radius, cut["radius"])
    np.testing.assert_array_equal(first.position[0], cut["position"])   # frame 0 is the cut bed, slit open
    # the run records which bed it was cut from, and where
    assert first.attrs["settled_cut_below_y"] == CUT_Y
    assert first.attrs["settled_cut_parent_key"] == state_key(parent) == cut["attrs"]["cut_parent_key"]
    assert int(cut["attrs"]["cut_kept"]) == below.sum()


def test_the_key_is_the_parents_key_the_height_and_the_code_not_the_childs_own_sample(scenes):
    child = load_scene(scenes / "curtain.toml")
    key = state_key(child)
    lower = CURTAIN.replace(f"cut_below_y = {CUT_Y}", "cut_below_y = 0.005")
    (scenes / "lower.toml").write_text(lower)
    assert state_key(load_scene(scenes / "lower.toml")) != key
    # the parent's bed settles otherwise: another key for the parent, so for the cut
    (scenes / "drain2.toml").write_text(DRAIN.replace("rest_speed = 0.01", "rest_speed = 0.009"))
    (scenes / "other_parent.toml").write_text(CURTAIN.replace('cut_from = "drain.toml"', 'cut_from = "drain2.toml"'))
    assert state_key(load_scene(scenes / "other_parent.toml")) != key
    # what the cut replaces (the scene's own [sample] packing) and what a bed never depends on leave it
    (scenes / "same.toml").write_text(CURTAIN.replace("count = 200", "count = 150").replace("seed = 7", "seed = 8")
                                      .replace("[statistics]", "# a comment\n[statistics]"))
    assert state_key(load_scene(scenes / "same.toml")) == key
    # a plain scene's bed keeps its own key (the scene as it settles)
    assert state_key(parent_of(child)) == state_key(load_scene(scenes / "drain.toml"))


def test_a_bed_with_another_key_is_refused(scenes):
    child = load_scene(scenes / "curtain.toml")
    parent_bed = settled_state_path(parent_of(child), scenes / "states")
    with pytest.raises(SceneError, match="another scene"):
        open_settled(child, parent_bed)
    opened, info = open_settled(child, settled_state_path(child, scenes / "states"))
    assert opened.settle is None and opened.particles.count == len(load_state(info["settled_state"])["radius"])


@pytest.mark.parametrize("height, words", [
    (0.03, r"cut_below_y = 0.03 is not allowed; expected a height in \(0, 0\.0\d+\) m: above the closed slit"),
    (0.0, r"cut_below_y = 0.0 is not allowed; expected a number in \(floor_y = 0.0, inf\]"),
])
def test_a_height_above_the_surface_or_at_the_slit_is_refused_in_one_line(scenes, tmp_path, capsys, height, words):
    child = scenes / f"bad{height}.toml"
    child.write_text(CURTAIN.replace(f"cut_below_y = {CUT_Y}", f"cut_below_y = {height}"))
    code, _, err = granval(capsys, "settle", child, "--states", scenes / "states", "--out", tmp_path / "bed.h5",
                           "--quiet")
    assert code == 2 and re.search(words, error_line(err)), err
    assert not (tmp_path / "bed.h5").exists()
    surface_y = surface(load_state(settled_state_path(load_scene(scenes / "drain.toml"), scenes / "states")))
    assert surface_y < 0.03


@pytest.mark.parametrize("change, words", [
    (("density = 2600.0", "density = 2500.0"), "another material"),
    (("angle = 60.0", "angle = 55.0"), "other segment walls"),
    (("std_fraction = 0.04", "std_fraction = 0.05"), "other bead sizes"),
    (("floor_y = 0.0", "floor_y = 0.0005"), "other plane walls (or settling floor)"),
])
def test_a_parent_of_other_beads_or_walls_is_refused_in_one_line(scenes, tmp_path, capsys, change, words):
    (tmp_path / "drain.toml").write_text(DRAIN.replace(*change))
    (tmp_path / "curtain.toml").write_text(CURTAIN)
    # which beads are kept is known from the parent's bed alone: it settles (tiny), then the cut is refused
    code, _, err = granval(capsys, "settle", tmp_path / "curtain.toml", "--out", tmp_path / "bed.h5", "--quiet")
    line = error_line(err)
    assert code == 2 and "cut_from = 'drain.toml' is not allowed" in line and words in line, err
    assert not (tmp_path / "bed.h5").exists()


def test_cut_keys_need_cut_from_and_name_a_file(tmp_path, capsys):
    for text, words in ((CURTAIN.replace('cut_from = "drain.toml"\n', ""), "cut_below_y = 0.006 is not allowed; "
                         "expected no value without cut_from"),
                        (CURTAIN.replace(f"cut_below_y = {CUT_Y}\n", ""), "missing key 'cut_below_y'"),
                        (CURTAIN, "cut_from = 'drain.toml' is not allowed; expected a scene file (there is none"),
                        (CURTAIN.replace('"drain.toml"', "3"), "cut_from = 3 is not allowed; expected a non-empty "
                         "string")):
        (tmp_path / "curtain.toml").write_text(text)
        code, _, err = granval(capsys, "plan", tmp_path / "curtain.toml")
        assert code == 2 and words in error_line(err), err


def test_a_second_settle_reuses_both_beds(scenes, tmp_path, capsys):
    out = tmp_path / "curtain.settled.h5"
    code, first, err = granval(capsys, "settle", scenes / "curtain.toml", "--states", scenes / "states", "--out",
                               out, "--quiet")
    assert code == 0, err
    parent_bed = settled_state_path(load_scene(scenes / "drain.toml"), scenes / "states")
    assert f"reusing {parent_bed}" in first and "settling the bed" not in first   # the parent's, by its key
    stamp = parent_bed.stat().st_mtime_ns
    code, again, err = granval(capsys, "settle", scenes / "curtain.toml", "--states", scenes / "states", "--out",
                               out, "--quiet")
    assert code == 0 and f"reusing {parent_bed}" in again and parent_bed.stat().st_mtime_ns == stamp
    # the named bed is the one prepare keeps under the key (the same cut, settled alike)
    kept = load_state(settled_state_path(load_scene(scenes / "curtain.toml"), scenes / "states"))
    np.testing.assert_array_equal(load_state(out)["position"], kept["position"])
    code, _, err = granval(capsys, "run", scenes / "curtain.toml", "--settled", out, "--out", tmp_path / "r.h5",
                           "--quiet")
    assert code == 0, err


def test_plan_prices_the_parents_settling_only_while_its_bed_is_missing(scenes, tmp_path, capsys):
    code, out, err = granval(capsys, "plan", scenes / "curtain.toml", "--states", tmp_path / "none", "--cost-only")
    assert code == 0, err
    assert "settle drain.toml (preset base)" in out and "not in" in out and "at most its free beads" in out
    code, out, err = granval(capsys, "plan", scenes / "curtain.toml", "--states", scenes / "states")
    assert code == 0, err
    parent = load_state(settled_state_path(load_scene(scenes / "drain.toml"), scenes / "states"))
    kept = int((~parent["fixed"] & (parent["position"][:, 1] < CUT_Y)).sum())
    assert "settle drain.toml" not in out and "cut at y = 0.006 m" in out
    assert f"{kept} of its {int((~parent['fixed']).sum())} free beads" in out
    assert re.search(rf"run \(numba, \d+ threads?\): {kept} particles", out), out


def test_a_box_that_does_not_hold_the_kept_beads_is_refused(scenes, tmp_path, capsys):
    low = CURTAIN.replace("lo = [-0.004, -0.03, 0.0]", "lo = [-0.004, 0.002, 0.0]").replace(
        "periodic = [false, true, true]", "periodic = [false, false, true]")
    (scenes / "short_box.toml").write_text(low)
    code, _, err = granval(capsys, "settle", scenes / "short_box.toml", "--states", scenes / "states", "--out",
                           tmp_path / "bed.h5", "--quiet")
    line = error_line(err)
    assert code == 2 and "cut_below_y = 0.006 is not allowed" in line and "outside [box]" in line, err


def test_a_replica_is_cut_from_the_parents_replica(scenes):
    from granval.overrides import with_replica
    child = load_scene(scenes / "curtain.toml")
    second = with_replica(child, 2)
    assert not np.array_equal(parent_of(second).particles.position, parent_of(child).particles.position)
    assert state_key(parent_of(second)) == state_key(with_replica(load_scene(scenes / "drain.toml"), 2))
    assert state_key(second) != state_key(child)
