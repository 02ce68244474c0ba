"""Generated packings and geometry (Sections 2.4, 3.1, 4.1), and presets."""
import math

import numpy as np
import pytest

from granval.generators import (hcp_layer, hopper_segments, lattice_positions, random_positions,
                                truncated_gaussian_diameters)
from granval.scene import SceneError, load_scene
from pathlib import Path

SCENES = Path(__file__).parents[2] / "scenes"


def test_truncated_gaussian_has_the_paper_bounds_and_moments():
    rng = np.random.default_rng(1)
    d = truncated_gaussian_diameters(200_000, 115.5e-6, 4.75e-6, 2.0, rng)
    assert d.min() >= 115.5e-6 - 9.5e-6 and d.max() <= 115.5e-6 + 9.5e-6  # 106 .. 125 um
    assert d.mean() == pytest.approx(115.5e-6, rel=1e-3)
    # the std of a Gaussian truncated at +-2 sigma is 0.880 sigma
    assert d.std() == pytest.approx(0.8796 * 4.75e-6, rel=0.01)


def min_gap(pos, radius):
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return (d - radius[:, None] - radius[None]).min()


def test_lattice_and_random_placements_do_not_overlap():
    rng = np.random.default_rng(2)
    radius = 0.5 * truncated_gaussian_diameters(300, 0.003, 0.0213 * 0.003, 2.0, rng)
    spacing = 1.03 * 2 * radius.max()
    pos = lattice_positions(300, (0, 0, 0), (0.04, 0.1, 0.02), spacing, 0.001 * spacing, rng)
    assert min_gap(pos, radius) > 0
    assert pos[:, 1].max() < 0.5 * 0.1  # filled from the bottom
    pos = random_positions(radius, (0, 0, 0), (0.04, 0.1, 0.02), rng)
    assert min_gap(pos, radius) > 0
    assert (pos - radius[:, None] >= 0).all() and (pos + radius[:, None] <= [0.04, 0.1, 0.02]).all()


def test_lattice_refuses_a_count_that_does_not_fit():
    with pytest.raises(ValueError, match="count = 1000 does not fit"):
        lattice_positions(1000, (0, 0, 0), (0.01, 0.01, 0.01), 0.003, 0.0, np.random.default_rng(0))


def test_hcp_layer_touches_the_wall_with_hexagonal_neighbours():
    centres = hcp_layer((-0.025, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0.03), (0, 0.02), 0.003)
    np.testing.assert_allclose(centres[:, 0], -0.025 + 0.0015)
    d = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min() == pytest.approx(0.003, rel=1e-9)
    inner = (centres[:, 1] > 0.005) & (centres[:, 1] < 0.025) & (centres[:, 2] > 0.004) & (centres[:, 2] < 0.016)
    touching = (np.abs(d - 0.003) < 1e-9).sum(axis=1)
    assert (touching[inner] == 6).all()


def test_hopper_plates_close_the_channel_to_the_slit_at_alpha():
    (c1, e1, _), (c2, f1, _) = hopper_segments(0.025, 0.013, 49.4, 0.0, 0.0, 0.0218)
    assert c2[0] - c1[0] == pytest.approx(0.013)
    assert math.degrees(math.atan2(e1[1], -e1[0])) == pytest.approx(49.4)
    assert c1[0] + e1[0] == pytest.approx(-0.025) and c2[0] + f1[0] == pytest.approx(0.025)


@pytest.mark.parametrize("name", ["channel_smooth", "channel_rough", "hopper_drain", "curtain"])
@pytest.mark.parametrize("preset", ["ci", "quick", "paper"])
def test_paper_scenes_load_in_their_presets(name, preset):
    scene = load_scene(SCENES / f"{name}.toml", preset)
    p = scene.particles
    free = ~p.fixed
    assert scene.settle is not None and scene.hopper is not None
    assert min_gap(p.position[free][:3000], p.radius[free][:3000]) > 0
    w = scene.hopper.half_width
    assert (np.abs(p.position[:, 0]) + p.radius <= w + 1e-12).all()
    if name == "channel_rough":
        assert p.fixed.sum() > 100
    if name == "curtain":
        d = 2 * p.radius[free]
        assert d.min() >= 106e-6 - 1e-12 and d.max() <= 125e-6 + 1e-12
        assert scene.box.periodic == (False, True, True)
        if preset == "paper":
            assert p.count == 1_500_000  # Section 4.2: "approximately 1.5 million particles"


def test_presets_merge_into_the_scene_and_unknown_ones_are_named():
    base = load_scene(SCENES / "channel_smooth.toml")
    ci = load_scene(SCENES / "channel_smooth.toml", "ci")
    assert base.contact.normal_stiffness == 1e5 and ci.contact.normal_stiffness == 2e3
    assert ci.material == base.material  # untouched tables stay
    assert ci.particles.count == 1500
    with pytest.raises(SceneError, match="presets are: ci, flow, paper, quick"):
        load_scene(SCENES / "channel_smooth.toml", "huge")
