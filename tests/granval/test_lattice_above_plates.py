"""The [sample] lattice inside a hopper (granval/generators.py `above_plates`): no bead placed behind or in the
plates, so that --angle can make the plates steeper than the scene's own (Fig. 10 and the Rose-Tanaka angles at
60-75 deg rise into regions laid out above 49.4 deg plates); where the plates leave every site free the beads are
the ones the lattice placed before."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from granval.generators import GeneratorError, above_plates, hopper_top, lattice_positions
from granval.overrides import with_angle, with_depth, with_replica
from granval.scene import SceneError, load_scene
from granval.solver.guards import initial_overlaps

SCENES = Path(__file__).parents[2] / "scenes"
W, SLIT, Y = 0.025, 0.013, 0.0


def plate_distance(x: np.ndarray, angle: float) -> np.ndarray:
    """Signed distance of centres (n, 3) above the nearer plate's line (negative: behind it)."""
    a = math.radians(angle)
    rx, ry = np.abs(x[:, 0]) - 0.5 * SLIT, x[:, 1] - Y
    return ry * math.cos(a) - rx * math.sin(a)


def test_a_filter_that_refuses_nothing_leaves_the_lattice_as_it_was():
    lo, hi, spacing = np.array([-W, 0.03, 0.0]), np.array([W, 0.2, 0.02]), 0.003
    plain = lattice_positions(500, lo, hi, spacing, 1e-5, np.random.default_rng(7))
    kept = lattice_positions(500, lo, hi, spacing, 1e-5, np.random.default_rng(7),
                             admissible=lambda s: np.ones(len(s), bool))
    np.testing.assert_array_equal(plain, kept)


def test_steep_plates_take_the_lowest_sites_inside_the_hopper():
    lo, hi, spacing, clearance = np.array([-W, 0.02, 0.0]), np.array([W, 0.2, 0.02]), 0.003, 0.0016
    inside = above_plates(W, SLIT, 75.0, Y, clearance)
    x = lattice_positions(800, lo, hi, spacing, 0.0, np.random.default_rng(1), admissible=inside)
    assert len(x) == 800
    assert plate_distance(x, 75.0).min() >= clearance - 1e-12     # nothing behind or within a radius of a plate
    assert x[:, 1].min() < hopper_top(Y, W, SLIT, 75.0)            # the V is filled, not skipped
    # the lowest admissible sites: every refused-or-unused site lies above the highest taken one, or is refused
    plain = lattice_positions(4000, lo, hi, spacing, 0.0, np.random.default_rng(1))
    unused = plain[~(plain[:, None, :] == x[None, :, :]).all(-1).any(1)]
    lower = unused[unused[:, 1] < x[:, 1].max() - 1e-12]
    assert not inside(lower).any()


def test_a_region_whose_hopper_cannot_hold_the_count_is_refused_in_one_line():
    lo, hi = np.array([-W, 0.02, 0.0]), np.array([W, 0.05, 0.02])
    with pytest.raises(GeneratorError, match="does not fit the region above the hopper's plates"):
        lattice_positions(900, lo, hi, 0.003, 0.0, np.random.default_rng(1),
                          admissible=above_plates(W, SLIT, 75.0, Y, 0.0016))


@pytest.mark.parametrize("preset, angle", [("ci", 60.0), ("ci", 65.0), ("flow", 60.0), ("flow", 75.0)])
def test_a_steeper_angle_places_the_beads_again_inside_its_plates(preset, angle):
    scene = with_replica(load_scene(SCENES / "channel_smooth.toml", preset), 2)
    steep = with_angle(scene, angle)
    assert initial_overlaps(steep) == []                           # was: beads inside the steeper plates
    assert steep.particles.count == scene.particles.count
    free = ~steep.particles.fixed
    assert plate_distance(steep.particles.position[free], angle).min() > steep.particles.radius.max()
    np.testing.assert_array_equal(steep.particles.radius, scene.particles.radius)   # the replica's seed kept
    assert dict(steep.overrides) == dict(replica="2", angle=f"{angle:g}")


def test_plates_that_leave_the_region_free_keep_the_beads_where_they_were():
    scene = load_scene(SCENES / "channel_smooth.toml", "flow")
    for angle in (45.0, 55.0):      # lower than the scene's 49.4 deg, and steeper but below the region's floor
        np.testing.assert_array_equal(with_angle(scene, angle).particles.position, scene.particles.position)


def test_the_depth_override_survives_a_steeper_angle():
    scene = with_depth(load_scene(SCENES / "curtain.toml", "ci"), 3.0)        # the curtain's Fig. 9 slab
    steep = with_angle(scene, scene.hopper.angle + 15.0)
    assert steep.box.hi[2] == pytest.approx(scene.box.hi[2]) and steep.box.hi[2] < load_scene(
        SCENES / "curtain.toml", "ci").box.hi[2]
    assert steep.particles.count == scene.particles.count
    assert initial_overlaps(steep) == []
    assert dict(steep.overrides)["depth_diameters"] == "3"


def test_an_angle_whose_hopper_cannot_hold_the_bed_names_angle():
    with pytest.raises(SceneError, match=r"--angle 75: .*does not fit the region above the hopper's plates"):
        with_angle(load_scene(SCENES / "channel_smooth.toml", "ci"), 75.0)
