"""Settling quenches a nearly still bed (protocol/settling.py): a bead rolling on the floor has no rolling
resistance and no slip, so nothing dissipates its motion and it rolls for ever; reset to rest, it stays."""
import numpy as np
import pytest

from granval.physics import rest_frames
from granval.protocol import settling
from granval.scene import parse_scene

ROLLING = """
[material]
density = 2600.0
restitution = 0.97
friction = 0.092
[contact]
normal_stiffness = 1.0e5
tangential = "history"
[time]
steps_per_collision = 20
duration = 0.5
output_interval = 0.02
[gravity]
acceleration = [0.0, -9.81, 0.0]
[[walls.plane]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
[settle]
duration = 0.5
rest_speed = 0.01
floor_y = -1.0
restitution = 0.5
friction = 0.5
tangential = "history"
[[particles]]
position = [0.0, {y}, 0.0]
velocity = [0.02, 0.0, 0.0]
angular_velocity = [0.0, 0.0, {spin}]
radius = 0.0015
"""


@pytest.fixture(scope="module")
def rolling_scene():
    radius, rest_overlap = 0.0015, 2600.0 * 4.0 / 3.0 * np.pi * 0.0015 ** 3 * 9.81 / 1.0e5
    return parse_scene(ROLLING.format(y=radius - rest_overlap, spin=-0.02 / radius))


def test_a_rolling_bead_never_rests_without_the_quench(rolling_scene, monkeypatch):
    monkeypatch.setattr(settling, "QUENCH_BELOW", 0.0)
    state = settling.settle(rolling_scene)
    assert not state["rested"] and state["quenches"] == 0
    assert state["max_speed"] == pytest.approx(0.02, rel=0.05)   # it still rolls at its start speed


def test_the_quench_brings_it_to_rest_from_rest(rolling_scene):
    state = settling.settle(rolling_scene)
    assert state["rested"] and state["quenches"] >= 1
    assert state["max_speed"] < rolling_scene.settle.rest_speed
    frames = rest_frames(rolling_scene)
    # quenched once calm for the rest test's frames (it rolls slower than QUENCH_BELOW rest_speeds), then watched
    assert state["time"] == pytest.approx(2 * frames * 0.02)
    assert np.abs(state["position"][0, 0]) == pytest.approx(0.02 * frames * 0.02, rel=0.02)


def test_a_bed_still_settling_is_not_quenched(rolling_scene):
    """A bead faster than QUENCH_BELOW rest_speeds (falling or sliding into place) is left alone."""
    fast = parse_scene(ROLLING.format(y=0.0015, spin=0.0).replace("[0.02, 0.0, 0.0]", "[0.05, 0.0, 0.0]"))
    state = settling.settle(fast)
    assert state["quenches"] == 0 and not state["rested"]
