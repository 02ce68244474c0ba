"""Beverloo's slot rate for a slot periodic along its length (issue 40): no end walls, so no end correction."""
import math
from pathlib import Path

import pytest

from granval.comparison.drain import beverloo_band, beverloo_slot_rate, expected_rates
from granval.scene import load_scene

SCENES = Path(__file__).resolve().parents[2] / "scenes"
D = 115.5e-6            # the curtain's mean bead diameter, m
SLAB = dict(density=2600.0, packing=0.6, gravity=9.81, slit_width=0.0032, slit_length=3 * D, diameter=D,
            c=1.03, k=1.5)


def test_periodic_slot_rate_is_the_long_slots_rate_per_length_times_the_depth():
    # W = C rho_b sqrt(g) L (b - k D)^1.5 written out for the slab's 3.2 mm slit, 3 D deep:
    # 1.03 * 0.6 * 2600 * sqrt(9.81) * 3.465e-4 m * (3.2e-3 - 1.5 * 1.155e-4 m)^1.5 = 2.904e-4 kg/s
    known = 1.03 * 0.6 * 2600.0 * 3.1320919526731652 * 3.465e-4 * 3.02675e-3 ** 1.5
    assert known == pytest.approx(2.904e-4, rel=1e-3)
    assert beverloo_slot_rate(**SLAB, periodic=True) == pytest.approx(known, rel=1e-9)
    # the walled form loses k D of the 3 D length: exactly half the rate at 3 D (the "about 2x low")
    walled = beverloo_slot_rate(**SLAB)
    assert beverloo_slot_rate(**SLAB, periodic=True) / walled == pytest.approx(3.0 / 1.5, rel=1e-12)
    # a long walled slot tends to the periodic rate per length (the end correction's share vanishes)
    long = dict(SLAB, slit_length=1000 * D)
    per_length = beverloo_slot_rate(**SLAB, periodic=True) / (3 * D)
    assert beverloo_slot_rate(**long) / (1000 * D) == pytest.approx(per_length, rel=2e-3)
    assert beverloo_slot_rate(**long) / (1000 * D) < per_length


def test_a_periodic_slot_shorter_than_k_d_still_has_a_rate_but_a_narrow_one_none():
    thin = dict(SLAB, slit_length=1.0 * D)          # one diameter deep: the walled form has no free length
    with pytest.raises(ValueError, match="narrower"):
        beverloo_slot_rate(**thin)
    assert beverloo_slot_rate(**thin, periodic=True) > 0.0
    with pytest.raises(ValueError, match="narrower"):
        beverloo_slot_rate(**dict(SLAB, slit_width=1.2 * D), periodic=True)


def test_the_curtain_drains_band_has_no_end_correction_and_the_channels_keeps_it():
    """scenes/curtain_drain.toml is periodic in depth (3 D): its band is the periodic form's; the channel's drain
    (glass walls front and back, no [box]) keeps the walled form."""
    scene = load_scene(SCENES / "curtain_drain.toml", "slab")
    assert scene.box.periodic[2]
    band, paper = expected_rates(scene, D)
    lo, hi = beverloo_band(density=2600.0, gravity=9.81, slit_width=0.0032, slit_length=3 * D, diameter=D,
                           periodic=True)
    assert band == pytest.approx((lo, hi), rel=1e-9) and paper is None
    assert lo < beverloo_slot_rate(**SLAB, periodic=True) < hi
    walled = beverloo_band(density=2600.0, gravity=9.81, slit_width=0.0032, slit_length=3 * D, diameter=D)
    assert band[1] > 1.8 * walled[1]           # 3 D / (3 - 1.4) D at the band's top (k = 1.4)
    channel = load_scene(SCENES / "hopper_drain.toml", None)
    cband, _ = expected_rates(channel, 0.003)
    assert cband == pytest.approx(beverloo_band(density=channel.material.density, gravity=9.81, slit_width=0.013,
                                                slit_length=0.0218, diameter=0.003), rel=1e-6)
    assert math.isfinite(cband[0]) and 0.06 < cband[0] < cband[1] < 0.1
