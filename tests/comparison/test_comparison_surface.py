"""The bed's surface, the arrival speed on it and the regime's two bed criteria (comparison/surface.py, regime.py),
and the drain's critical height read back from its CSV (comparison/drain.py), on made-up beds with known answers."""
import math

import numpy as np
import pandas as pd
import pytest

from granval.comparison.drain import drain_of_history
from granval.comparison.regime import LANDING_RATIO, bed_regime, is_channel_flow
from granval.comparison.surface import (arrival_sums, bed_surface, layer_fractions, surface_heights,
                                        trajectory_surface)
from granval.trajectory import TrajectoryWriter, read_trajectory

D = 0.003
WIDTH, DEPTH = 0.05, 0.02
SPHERE = math.pi / 6.0 * D ** 3


def bed(rng, frames, surface, *, beta=0.55, rain_beta=0.04, top=0.2, rain_speed=1.0, plug_speed=0.1):
    """Frames of centres y and velocities vy: a bed of fraction `beta` up to `surface` (each frame's own height),
    moving down at the plug speed, below a rain of fraction `rain_beta` falling at `rain_speed`."""
    per_metre = WIDTH * DEPTH / SPHERE
    n_bed, n_rain = int(beta * per_metre * max(surface)), int(rain_beta * per_metre * top)
    ys, vys = [], []
    for k in range(frames):
        y_bed = rng.uniform(0.0, surface[k], n_bed)
        y_rain = rng.uniform(surface[k], top, n_rain)
        ys.append(np.concatenate([y_bed, y_rain]))
        vys.append(np.concatenate([np.full(n_bed, -plug_speed), np.full(n_rain, -rain_speed)]))
    return np.array(ys), np.array(vys)


def test_the_surface_is_where_the_fraction_falls_to_half_its_bulk():
    rng = np.random.default_rng(1)
    heights = np.array([0.10, 0.11, 0.105, 0.12])
    y, vy = bed(rng, len(heights), heights)
    s = bed_surface(y, vy, np.full(y.shape[1], SPHERE), diameter=D, cross_section=WIDTH * DEPTH,
                    y_window=(0.02, 0.06), y_top=0.2, base=0.01)
    assert s.frames == 4
    assert s.low == pytest.approx(0.10 - 0.01, abs=D)
    assert s.high == pytest.approx(0.12 - 0.01, abs=D)
    assert s.mean == pytest.approx(heights.mean() - 0.01, abs=D)
    # the rain lands at its own speed: the bed's beads 1-3 D below its top are not counted
    assert s.arrival_speed == pytest.approx(1.0)
    assert s.arrival_samples > 20


def test_the_first_crossing_up_from_the_window_is_the_surface_not_a_dense_drag_zone_above():
    centres = np.arange(10) + 0.5
    fractions = np.array([[0.6, 0.6, 0.6, 0.58, 0.1, 0.05, 0.6, 0.6, 0.05, 0.05]])
    h = surface_heights(fractions, centres, bulk=0.6)
    # 0.3 lies between 0.58 (centre 3.5) and 0.1 (centre 4.5): 0.28 / 0.48 of the way
    assert h[0] == pytest.approx(3.5 + 0.28 / 0.48)
    assert np.isnan(surface_heights(np.full((1, 10), 0.6), centres, bulk=0.6)[0])


def test_a_bed_that_meets_the_drag_zone_has_its_surface_there_and_arrives_at_the_zones_speed():
    """A dense zone at the bed's own speed sits on the bed (the flow preset's zone at its bed's top): the surface is
    the zone's lower edge, the arrival the speed the beads leave the zone with, not the rain's above the zone."""
    rng = np.random.default_rng(3)
    y, vy = bed(rng, 4, np.full(4, 0.15), rain_speed=2.5)   # dense to 0.15 m, then the rain
    zone = 0.12                                              # the zone's edge lies inside the dense part
    s = bed_surface(y, vy, np.full(y.shape[1], SPHERE), diameter=D, cross_section=WIDTH * DEPTH,
                    y_window=(0.02, 0.06), y_top=0.2, base=0.0, zone_bottom=zone)
    assert s.frames == 4 and s.low == s.high == pytest.approx(zone)
    assert s.arrival_speed == pytest.approx(0.1)            # the plug's speed, leaving the zone
    # without the zone's edge the dense zone would read as bed and the rain above it as the landing
    unaware = bed_surface(y, vy, np.full(y.shape[1], SPHERE), diameter=D, cross_section=WIDTH * DEPTH,
                          y_window=(0.02, 0.06), y_top=0.2, base=0.0)
    assert unaware.low == pytest.approx(0.15, abs=D) and unaware.arrival_speed == pytest.approx(2.5)


def test_the_arrival_layer_ends_at_the_ceiling():
    y = np.array([[1.1, 1.5, 2.5]])
    vy = np.array([[-2.0, -1.0, -9.0]])
    count, speed = arrival_sums(y, vy, np.array([0.8]), lo=1.0, hi=2.0, ceiling=2.0)   # [1.8, 2.8) -> [1.0, 2.0)
    np.testing.assert_array_equal(count, [2])
    np.testing.assert_allclose(speed, [3.0])


def test_layer_fractions_add_the_sphere_volumes_per_layer():
    y = np.array([[0.5, 0.6, 1.5, 3.0]])
    f = layer_fractions(y, np.array([1.0, 2.0, 4.0, 8.0]), np.array([0.0, 1.0, 2.0, 3.0]), layer_volume=10.0)
    np.testing.assert_allclose(f, [[0.3, 0.4, 0.0]])


def test_arrival_counts_the_downward_beads_in_the_layer_above_the_surface_only():
    y = np.array([[1.0, 1.5, 1.6, 2.5, 0.5], [1.0, 1.5, 1.6, 2.5, 0.5]])
    vy = np.array([[-2.0, -1.0, +3.0, -9.0, -7.0], [-2.0, -1.0, -3.0, -9.0, -7.0]])
    count, speed = arrival_sums(y, vy, np.array([0.0, np.nan]), lo=1.0, hi=2.0)
    np.testing.assert_array_equal(count, [2, 0])     # 1.6 moves up; 2.5 and 0.5 outside; no surface: none
    np.testing.assert_allclose(speed, [3.0, 0.0])


def test_bed_regime_landing_and_critical_height():
    met = bed_regime(0.12, 0.1, 0.20, 0.17)
    assert met["landing"] == (pytest.approx(1.2), LANDING_RATIO, True)
    assert met["above H_c"] == (0.20, 0.17, True)
    assert is_channel_flow(met)
    fails = bed_regime(1.0, 0.1, 0.15, 0.166)
    assert fails["landing"][2] is False and fails["above H_c"][2] is False
    unknown = bed_regime(0.1, 0.1, 0.2, None)
    assert unknown["above H_c"][2] is None
    assert not is_channel_flow(unknown)     # not measured is not met
    assert bed_regime(0.1, None, 0.2, 0.1)["landing"][2] is None


def test_the_critical_height_from_the_drain_csv_is_drain_analysis_own():
    heights = np.linspace(0.30, 0.02, 30)
    rates = np.where(heights > 0.12, 0.05, 0.05 * heights / 0.12)
    history = pd.DataFrame(dict(time=np.arange(30) * 0.2 + 0.3, mass_flow_rate=rates, bed_height=heights,
                                smoothed_rate=rates))
    d = drain_of_history(history)
    assert d.plateau_rate == pytest.approx(0.05, rel=0.01)
    # the lowest window within 5 % of the plateau: 0.1166 m (rate 0.0486), the next 0.107 m (0.0446) is off it
    assert d.critical_height == pytest.approx(heights[heights * 0.05 / 0.12 >= 0.95 * 0.05].min())


def test_trajectory_surface_reads_the_stored_velocities(tmp_path):
    rng = np.random.default_rng(2)
    heights = np.full(5, 0.1)
    y, vy = bed(rng, 5, heights, rain_speed=0.7)
    n = y.shape[1]
    out = tmp_path / "bed.h5"
    writer = TrajectoryWriter(out, radius=np.full(n, D / 2), mass=np.ones(n), fixed=np.zeros(n, bool),
                              box_lo=(0.0, 0.0, 0.0), box_hi=(WIDTH, 0.2, DEPTH), periodic=(False, False, False),
                              attrs=dict(engine="synthetic"))
    for k in range(5):
        position = np.column_stack([rng.uniform(0, WIDTH, n), y[k], rng.uniform(0, DEPTH, n)])
        velocity = np.column_stack([np.zeros(n), vy[k], np.zeros(n)])
        writer.append(k, 0.1 * k, position=position, image=np.zeros((n, 3), np.int32), velocity=velocity,
                      angular_velocity=np.zeros((n, 3)), kinetic_energy=0.0)
    writer.close()
    s = trajectory_surface(read_trajectory(out), y_window=(0.02, 0.06), t_start=0.15, base=0.0)
    assert s.frames == 3                              # the frames from t_start on
    assert s.mean == pytest.approx(0.1, abs=D)
    assert s.arrival_speed == pytest.approx(0.7)
