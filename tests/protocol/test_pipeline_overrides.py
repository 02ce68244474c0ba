"""Overrides of `granval run` (--tangential, --friction, --restitution, --angle) and the explicit settled bed."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from granval.overrides import overrides_of, run_attributes, with_angle, with_model
from granval.protocol import open_settled
from granval.protocol.bed import settled_state_path
from granval.protocol.key import state_key
from granval.scene import SceneError, load_scene

SCENES = Path(__file__).parents[2] / "scenes"


def test_angle_rebuilds_the_hopper_plates_and_keys_its_own_bed():
    scene = load_scene(SCENES / "channel_rough.toml", "ci")
    steep = with_angle(scene, 49.4)
    left = steep.segments[-2]
    rise = (scene.hopper.half_width - 0.5 * scene.hopper.slit) * math.tan(math.radians(49.4))
    assert left.edge1[1] == pytest.approx(rise)
    assert steep.hopper.angle == 49.4 and len(steep.segments) == len(scene.segments)
    np.testing.assert_array_equal(left.edge2, scene.segments[-2].edge2)   # the same depth
    assert dict(steep.overrides) == dict(angle="49.4") and "overrides" not in steep.text
    assert state_key(steep) != state_key(scene)


def test_model_overrides_share_the_bed_and_are_noted_as_a_run_attribute():
    scene = load_scene(SCENES / "channel_smooth.toml", "ci")
    assert scene.contact.tangential == "static"
    changed = with_model(scene, tangential="history", friction=0.05, restitution=0.9, settled="bed.h5")
    assert changed.contact.tangential == "history"
    assert changed.material.friction == 0.05 and changed.material.restitution == 0.9
    noted = dict(tangential="history", friction="0.05", restitution="0.9", settled="bed.h5")
    assert dict(changed.overrides) == noted and changed.text == scene.text
    # stored as one JSON attribute, read back as it was; a run written before keeps its comment lines readable
    attrs = dict(scene=changed.text, **run_attributes(changed))
    assert json.loads(attrs["overrides"]) == noted and overrides_of(attrs) == noted
    old = scene.text + "# overrides: tangential=history friction=0.05\n# overrides: restitution=0.9 settled=bed.h5\n"
    assert overrides_of(dict(scene=old)) == noted and overrides_of(dict(scene=scene.text)) == {}
    # the bed is settled before the model overrides apply, so its key is the unchanged scene's
    assert settled_state_path(scene, Path("s")) == settled_state_path(load_scene(SCENES / "channel_smooth.toml",
                                                                                 "ci"), Path("s"))
    with pytest.raises(SceneError, match="restitution"):
        with_model(scene, restitution=1.5)


def test_a_bed_of_another_geometry_is_refused(tmp_path):
    from granval.protocol.bed import save_state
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


def test_depth_scales_the_box_plates_sample_and_drag_and_keys_its_own_bed():
    from granval.overrides import with_depth, with_replica
    scene = load_scene(SCENES / "curtain.toml", "ci")
    d = 2.0 * float(scene.particles.radius.mean())
    narrow = with_depth(with_replica(scene, 2), 3)
    depth = 3 * 115.5e-6
    assert narrow.box.hi[2] == pytest.approx(depth) and narrow.drag.hi[2] == pytest.approx(depth)
    assert narrow.segments[-1].edge2[2] == pytest.approx(depth)          # the plates span the new depth
    assert narrow.particles.count == round(scene.particles.count * depth / scene.box.hi[2])
    assert narrow.particles.position[:, 2].max() < depth
    assert dict(narrow.overrides) == dict(replica="2", depth_diameters="3")
    assert state_key(narrow) != state_key(with_replica(scene, 2)) and d > 0
    # the replica's seed is kept: another packing than replica 1 at the same depth
    assert not np.array_equal(narrow.particles.position, with_depth(scene, 3).particles.position)
    with pytest.raises(SceneError, match="--depth-diameters.*not periodic along z"):
        with_depth(load_scene(SCENES / "channel_smooth.toml", "ci"), 3)
    with pytest.raises(SceneError, match="--depth-diameters"):
        with_depth(scene, -1.0)


def test_stiffness_steps_and_duration_recompute_dt_and_are_read_back_from_the_run():
    from granval.overrides import scene_of_run, with_depth
    from granval.physics import time_step
    scene = with_depth(load_scene(SCENES / "curtain.toml", "ci"), 3)
    soft = with_model(scene, stiffness=0.32, steps_per_collision=20, duration=0.01)
    assert soft.contact.normal_stiffness == 0.32 and soft.time.steps_per_collision == 20
    assert soft.time.duration == 0.01
    # dt = tau / N: 100 times softer beads collide 10 times longer
    ratio = time_step(soft).collision_time / time_step(scene).collision_time
    assert ratio == pytest.approx(10.0, rel=0.01)
    again = scene_of_run(dict(scene=soft.text, preset="ci", **run_attributes(soft)))
    assert again.contact.normal_stiffness == 0.32 and again.time.steps_per_collision == 20
    assert again.box.hi[2] == pytest.approx(scene.box.hi[2]) and again.time.duration == 0.01
    # a run written before overrides were an attribute: the same scene from its comment lines
    old = soft.text + "# overrides: depth_diameters=3\n# overrides: stiffness=0.32 steps_per_collision=20 duration=0.01\n"
    legacy = scene_of_run(dict(scene=old, preset="ci"))
    assert legacy.contact == again.contact and legacy.time == again.time
    np.testing.assert_array_equal(legacy.box.hi, again.box.hi)
    for bad, field in ((dict(stiffness=0.0), "--stiffness"), (dict(steps_per_collision=2.0), "--steps-per-collision"),
                       (dict(duration=1e-9), "--duration")):
        with pytest.raises(SceneError, match=field):
            with_model(scene, **bad)


def test_a_stiffness_override_scales_the_tangential_spring_with_k_n():
    """k_t follows k_n at the scene's ratio (2/7 by default, Eq. 14; an explicit k_t keeps its own ratio): a
    softened or stiffened history run has the contact's shape, and its time step holds the sticking mode."""
    from granval.overrides import with_case
    from granval.physics import time_step
    flow = load_scene(SCENES / "channel_smooth.toml", "flow")
    assert flow.contact.normal_stiffness == 2.0e3
    stiff = with_model(flow, tangential="history", stiffness=1.0e5, steps_per_collision=50)
    assert stiff.contact.tangential_stiffness == pytest.approx(2.0 / 7.0 * 1.0e5, rel=1e-15)
    case = with_case(flow, dict(k_n=1.0e5, N=50, integrator="verlet", tangential="history"))
    assert case.contact == stiff.contact
    bounce = load_scene(SCENES / "bounce.toml")                    # k_t set in the file: its own ratio is kept
    ratio = bounce.contact.tangential_stiffness / bounce.contact.normal_stiffness
    soft = with_model(bounce, stiffness=10.0)
    assert soft.contact.tangential_stiffness / 10.0 == pytest.approx(ratio, rel=1e-15)
    # the paper's channel softened to 2e3 N/m at the paper's N = 15 with the history model: its sticking mode is the
    # 2e3 N/m contact's, so dt = tau/15 is below the stability limit (with k_t left at 2/7 of 1e5 it was refused)
    paper = load_scene(SCENES / "channel_smooth.toml", "paper")
    time_step(with_model(paper, tangential="history", stiffness=2.0e3, steps_per_collision=15))
