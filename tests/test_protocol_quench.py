"""Settling quenches a nearly still bed (protocol/settling.py): a bead rolling on the floor has no rolling
resistance and no slip, so nothing dissipates its motion and it rolls for ever; reset to rest, it stays."""
import numpy as np
import pytest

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
velocity = [0.05, 0.0, 0.0]
angular_velocity = [0.0, 0.0, {spin}]
radius = 0.0015
"""


@pytest.fixture(scope="module")
def rolling_scene():
    radius, rest_overlap = 0.0015, 2600.0 * 4.0 / 3.0 * np.pi * 0.0015 ** 3 * 9.81 / 1.0e5
    return parse_scene(ROLLING.format(y=radius - rest_overlap, spin=-0.05 / radius))


def test_a_rolling_bead_never_rests_without_the_quench(rolling_scene, monkeypatch):
    monkeypatch.setattr(settling, "QUENCH_BELOW", 0.0)
    state = settling.settle(rolling_scene)
    assert not state["rested"] and state["quenches"] == 0
    assert state["max_speed"] == pytest.approx(0.05, rel=0.05)   # it still rolls at its start speed


def test_the_quench_brings_it_to_rest_from_rest(rolling_scene):
    state = settling.settle(rolling_scene)
    assert state["rested"] and state["quenches"] >= 1
    assert state["max_speed"] < rolling_scene.settle.rest_speed
    assert state["time"] < 0.2                                    # quenched at the first frame, then watched
    assert np.abs(state["position"][0, 0]) < 0.05 * 0.02 * 2      # it moved at most a frame's roll before the quench
