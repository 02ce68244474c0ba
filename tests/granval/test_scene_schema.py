"""The scene schema (granval/schema.py) is the one place a key is declared: the dataclasses have its keys as
fields, scenes/README.md's tables are written from it, every key's bad value is one line naming the table and the
key, and the parser built on it gives every scene file exactly the Scene the parser before it gave."""
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from granval import schema
from granval.scene import DATACLASSES, SCENE_FIELDS, Scene, SceneError, parse_scene
from granval.schema import TABLES, SceneError as SchemaError

HERE = Path(__file__).parents[1]
sys.path.insert(0, str(HERE))
from scene_snapshot import SNAPSHOT, fingerprint            # noqa: E402
from test_robust_input import BASE, to_toml                  # noqa: E402

NEW_FIELDS = {"hopper.z_range", "hopper.z_range[0]", "hopper.z_range[1]",   # kept since the snapshot (not rebuilt)
              "settle.cut_from", "settle.cut_preset", "settle.cut_below_y", "sink"}


def test_every_scene_parses_to_the_scene_the_parser_before_the_schema_gave():
    snapshot = json.loads(SNAPSHOT.read_text())
    assert len(snapshot["parses"]) >= 40
    for entry in snapshot["parses"]:
        scene = parse_scene(snapshot["texts"][entry["name"]], entry["name"], entry["preset"],
                            seed_offset=entry["seed_offset"])
        now, before = fingerprint(scene), entry["fields"]
        assert {k: v for k, v in now.items() if k not in NEW_FIELDS} == before, (entry["name"], entry["preset"])
        if scene.hopper is not None:
            # z_range is the one the plates were made from (the hopper's plates end the segments)
            plate = scene.segments[-1]
            assert scene.hopper.z_range == pytest.approx((plate.corner[2], plate.corner[2] + plate.edge2[2]))


def test_each_dataclass_has_exactly_its_tables_keys_as_fields():
    assert set(DATACLASSES) | set(SCENE_FIELDS) | {"particles"} == {t.name for t in TABLES}
    for name, cls in DATACLASSES.items():
        assert tuple(f.name for f in dataclasses.fields(cls)) == schema.TABLE[name].names(), name
    from granval.scene import Particles
    assert tuple(f.name for f in dataclasses.fields(Particles)) == schema.TABLE["particles"].names()
    scene_fields = {f.name for f in dataclasses.fields(Scene)}
    for name, (key, field) in SCENE_FIELDS.items():
        assert schema.TABLE[name].names() == (key,) and field in scene_fields
    assert SceneError is SchemaError


def test_the_readme_tables_are_the_schemas():
    readme = schema.README.read_text()
    assert schema.readme_text(readme) == readme, "scenes/README.md is stale: run python -m granval.schema"
    for table in TABLES:
        for key in table.keys:
            assert f"| `{key.name}` | {schema.type_text(key)} |" in readme


def test_the_readme_writer_fills_its_markers_and_refuses_a_file_without_them(tmp_path):
    readme = schema.README.read_text()
    stale = tmp_path / "README.md"
    stale.write_text(readme.replace("| `[hopper]` | `half_width` |", "| `[hopper]` | `half_widht` |"))
    assert schema.main(["--check", str(stale)]) == 1
    assert schema.main([str(stale)]) == 0 and stale.read_text() == readme
    stale.write_text(readme.replace("<!-- end schema: base -->", ""))
    assert schema.main([str(stale)]) == 2


def _wrong(key):
    """A value of the wrong type for `key`."""
    return "x" if key.kind not in (schema.CHOICE, schema.TEXT) else 3


@pytest.mark.parametrize("table,key", [(t, k) for t in TABLES for k in t.keys], ids=lambda v: getattr(v, "name", v))
def test_every_keys_wrong_value_is_one_line_naming_the_table_and_the_key(table, key):
    data = json.loads(json.dumps(BASE))
    section, _, sub = table.name.partition(".")
    target = data[section][sub] if sub else data[section]
    (target[0] if table.array else target)[key.name] = _wrong(key)
    with pytest.raises(SceneError) as err:
        parse_scene(to_toml(data), "s.toml")
    where = f"{table.where} #1" if table.array else table.where
    assert str(err.value).startswith(f"s.toml: {where}: {key.name} = {_wrong(key)!r} is not allowed; expected ")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("section,key,value,words", [
    ("statistics", "y_window", ["a", "b"], ["two finite numbers", "hi > lo"]),
    ("statistics", "y_window", [0.01, 0.0], ["hi > lo"]),
    ("statistics", "y_window", [0.0, 0.0], ["hi > lo"]),
    ("statistics", "y_window", [0.0, 0.01, 0.02], ["[lo, hi]"]),
    ("hopper", "z_range", [0.02, 0.0], ["hi > lo"]),
    ("hopper", "slit", 0.02, ["(0.0, 2W = 0.02)"]),
    ("time", "output_interval", 2e-3, ["(0.0, duration = 0.001]"]),
    ("sample", "seed", 1.5, ["a whole number in [0, inf]"]),
    ("sample", "count", 2.5, ["a whole number in [1, inf]"]),
    ("sample", "region_hi", [0.02, 0.012, 0.02], ["every component larger than region_lo"]),
    ("box", "hi", [0.02, -0.04, 0.02], ["every component larger than lo = [0.0, -0.03, 0.0]"]),
    ("box", "periodic", [True, 1, False], ["three booleans"]),
])
def test_ranges_pairs_and_whole_numbers_are_checked(section, key, value, words):
    data = json.loads(json.dumps(BASE))
    data[section][key] = value
    with pytest.raises(SceneError) as err:
        parse_scene(to_toml(data), "s.toml")
    assert f"[{section}]: {key} = " in str(err.value)
    for word in words:
        assert word in str(err.value), err.value


def test_defaults_come_from_the_schema():
    data = json.loads(json.dumps(BASE))
    for section, key in (("contact", "tangential_stiffness"), ("time", "dt"), ("sample", "seed"),
                         ("settle", "tangential"), ("statistics", "y_window"), ("box", "periodic")):
        del data[section][key]
    scene = parse_scene(to_toml(data))
    assert scene.contact.tangential_stiffness == 2.0 / 7.0 * scene.contact.normal_stiffness
    assert scene.time.dt is None and scene.settle.tangential is None and scene.statistics.y_window is None
    assert scene.box.periodic == (False, False, False)
    seeded = json.loads(json.dumps(data))
    seeded["sample"]["seed"] = 12345
    np.testing.assert_array_equal(parse_scene(to_toml(seeded)).particles.position, scene.particles.position)
    assert not math.isnan(scene.particles.position.sum())
