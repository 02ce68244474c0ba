"""Overrides of `granval run` (--tangential, --friction, --restitution, --angle) and the explicit settled bed."""
import math
from pathlib import Path

import numpy as np
import pytest

from granval.comparison.runstats import overrides_of
from granval.overrides import with_angle, with_model
from granval.protocol import open_settled, settled_state_path, state_key
from granval.scene import SceneError, load_scene

SCENES = Path(__file__).parent.parent / "scenes"


def test_angle_rebuilds_the_hopper_plates_and_keys_its_own_bed():
    scene = load_scene(SCENES / "channel_rough.toml", "ci")
    steep = with_angle(scene, 49.4)
    left = steep.segments[-2]
    rise = (scene.hopper.half_width - 0.5 * scene.hopper.slit) * math.tan(math.radians(49.4))
    assert left.edge1[1] == pytest.approx(rise)
    assert steep.hopper.angle == 49.4 and len(steep.segments) == len(scene.segments)
    np.testing.assert_array_equal(left.edge2, scene.segments[-2].edge2)   # the same depth
    assert "# overrides: angle=49.4" in steep.text
    assert state_key(steep) != state_key(scene)


def test_model_overrides_share_the_bed_and_are_noted_in_the_text():
    scene = load_scene(SCENES / "channel_smooth.toml", "ci")
    assert scene.contact.tangential == "static"
    changed = with_model(scene, tangential="history", friction=0.05, restitution=0.9, settled="bed.h5")
    assert changed.contact.tangential == "history"
    assert changed.material.friction == 0.05 and changed.material.restitution == 0.9
    assert overrides_of(changed.text) == dict(tangential="history", friction="0.05", restitution="0.9",
                                              settled="bed.h5")
    # the bed is settled before the model overrides apply, so its key is the unchanged scene's
    assert settled_state_path(scene, Path("s")) == settled_state_path(load_scene(SCENES / "channel_smooth.toml",
                                                                                 "ci"), Path("s"))
    with pytest.raises(SceneError, match="restitution"):
        with_model(scene, restitution=1.5)


def test_a_bed_of_another_geometry_is_refused(tmp_path):
    from granval.protocol import save_state
    scene = load_scene(SCENES / "channel_rough.toml", "ci")
    bed = tmp_path / "bed.h5"
    p = scene.particles
    state = dict(position=p.position, velocity=p.velocity, angular_velocity=p.angular_velocity, radius=p.radius,
                 fixed=p.fixed, time=0.0, max_speed=0.0, rested=True)
    save_state(bed, state, dict(key=state_key(scene)))
    opened, info = open_settled(scene, bed)
    assert opened.settle is None and info["settled_state"] == str(bed)
    with pytest.raises(SceneError, match="another scene"):
        open_settled(with_angle(scene, 49.4), bed)
