"""A bed cut from another scene's bed ([settle] cut_from, protocol/cut.py) lists the parent's scene file in its make
rule, so make settles it again when the parent changes; every other bed's rule is as before."""
from granval import matrix
from granval.matrix import Bed, Case, _cut_parent
from scene_text import scene_toml

SETTLE = "\n[settle]\nduration = 0.1\nrest_speed = 0.01\nfloor_y = 0.0\n"
PRESETS = ('[presets.ci]\n[presets.cut]\nsettle.cut_from = "drain.toml"\nsettle.cut_below_y = 0.01\n')


def test_a_cut_beds_rule_names_its_parents_scene(tmp_path, monkeypatch):
    text = scene_toml(particles=[dict(position=(0.0, 0.005, 0.0), radius=0.001)]) + SETTLE + PRESETS
    (tmp_path / "channel.toml").write_text(text)
    monkeypatch.setattr("granval.scenes.scene_path", lambda name: tmp_path / name)
    assert _cut_parent(Bed("cut", Case("channel"), 1)) == "drain.toml"
    assert _cut_parent(Bed("ci", Case("channel"), 1)) is None
    assert _cut_parent(Bed("nosuch", Case("channel"), 1)) is None        # a preset the scene lacks: no parent


def test_the_published_presets_rules_have_no_parent_yet():
    """No scene cuts its bed yet: the flow preset's bed rules list their own scene and the engine code alone."""
    rules = matrix.make_rules(matrix.load().expand("flow"))
    beds = [line for line in rules.splitlines() if ".settled.h5:" in line]
    assert beds and all(len(line.split(":", 1)[1].split()) == 2 and line.endswith("$(SOLVER_CODE)") for line in beds)
