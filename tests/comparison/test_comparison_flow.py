"""Mass flow rate through a plane (Section 3.2) for streams whose rate is known."""
import numpy as np
import pytest

from granval.comparison.flow import downward_crossings, mass_flow_history, mass_flow_rate
from synthetic import write_motion
from granval.trajectory import read_trajectory

R = 1e-3
MASS = 2600.0 * 4 / 3 * np.pi * R ** 3
L = 0.1                       # periodic box height, m


def periodic_stream(path, *, count=20, speed=0.5, seconds=1.0, fps=300.0, jitter=0.0, seed=0):
    """`count` particles evenly spaced over a periodic box of height L, all falling at `speed`."""
    t = np.arange(int(round(seconds * fps)) + 1) / fps
    y0 = (np.arange(count) + 0.25) * L / count
    x = np.zeros((len(t), count, 3))
    x[..., 0] = 0.005
    x[..., 1] = y0 - speed * t[:, None]
    x[..., 1] += jitter * np.random.default_rng(seed).normal(size=x[..., 1].shape)
    x[..., 2] = 0.005
    return write_motion(path, t, x, radius=np.full(count, R), box_lo=(0, 0, 0), box_hi=(0.01, L, 0.01),
                        periodic=(False, True, False))


def test_recycled_stream_counts_every_passage_once(tmp_path):
    traj = read_trajectory(periodic_stream(tmp_path / "s.h5"))
    assert np.ptp(traj.image[..., 1]) >= 4                 # the particles did re-enter through the top
    flow = mass_flow_rate(traj, 0.05)
    # each particle passes y = 0.05 once per L / speed = 0.2 s: 5 times in 1 s
    assert flow.crossings == 100
    assert flow.rate == pytest.approx(100 * MASS / 1.0, rel=1e-12)
    assert flow.err < 0.05 * flow.rate


def test_one_particle_through_two_images_of_the_slit(tmp_path):
    t = np.arange(91) / 300.0                               # 0.3 s falling at 0.5 m/s from y = 0.06: 0.15 m
    x = np.array([[0.005, 0.06, 0.005]]) + t[:, None, None] * np.array([0.0, -0.5, 0.0])
    traj = read_trajectory(write_motion(tmp_path / "one.h5", t, x, radius=[R], box_lo=(0, 0, 0),
                                        box_hi=(0.01, L, 0.01), periodic=(False, True, False)))
    passes = downward_crossings(traj, 0.05)[:, 0]
    assert passes.sum() == 2 and set(passes) == {0, 1}     # at y = 0.05 (t = 0.02 s) and again after re-entry
    np.testing.assert_allclose(traj.time[1:][passes == 1], [0.02 + 1 / 300, 0.22 + 1 / 300], atol=1.1 / 300)


def test_jitter_across_the_plane_adds_nothing(tmp_path):
    t = np.arange(301) / 300.0
    y = 0.05 + 1e-4 * np.sin(2 * np.pi * 7 * t)             # rattles across the plane 14 times
    x = np.zeros((len(t), 1, 3))
    x[:, 0, 1] = y
    traj = read_trajectory(write_motion(tmp_path / "j.h5", t, x, radius=[R]))
    flow = mass_flow_rate(traj, 0.05)
    assert np.abs(downward_crossings(traj, 0.05)).sum() >= 14
    assert abs(flow.crossings) <= 1 and abs(flow.rate) <= MASS / 1.0


def test_noisy_stream_rate_is_recovered_within_its_error(tmp_path):
    traj = read_trajectory(periodic_stream(tmp_path / "n.h5", count=37, speed=0.3, seconds=4.0, jitter=2e-3))
    flow = mass_flow_rate(traj, 0.05, t_start=0.5)
    expected = 37 * MASS * 0.3 / L
    assert flow.duration == pytest.approx(3.5)
    assert abs(flow.rate - expected) < 4 * flow.err + 2 * MASS / flow.duration
    assert 0 < flow.err < 0.1 * expected


def test_draining_column_rate_and_bed_height(tmp_path):
    # a column of 60 particles 2 mm apart above y = 0 moving down at 0.1 m/s: 50 particles per second pass,
    # and the bed top (highest centre + radius) falls at 0.1 m/s
    spacing, speed = 2e-3, 0.1
    t = np.arange(301) / 300.0
    y0 = (np.arange(60) + 0.25) * spacing      # no centre on a 1 D layer's edge (the surface's layers)
    x = np.zeros((len(t), 60, 3))
    x[..., 1] = y0 - speed * t[:, None]
    traj = read_trajectory(write_motion(tmp_path / "d.h5", t, x, radius=np.full(60, R)))
    history = mass_flow_history(traj, 0.0, window=0.2, cross_section=(2 * R) ** 2, bed_quantile=1.0)
    assert list(history.columns) == ["time", "mass_flow_rate", "bed_height", "bed_top"] and len(history) == 5
    np.testing.assert_allclose(history["mass_flow_rate"], MASS * speed / spacing, rtol=1e-12)
    np.testing.assert_allclose(history["time"], [0.1, 0.3, 0.5, 0.7, 0.9])
    np.testing.assert_allclose(history["bed_top"], y0[-1] + R - speed * history["time"], rtol=1e-9)
    # the surface (half the bulk fraction of 1 D layers from the plane): one bead a layer, then none, so it is the
    # upper edge of the top bead's layer, R / 6 to 11 R / 6 above its centre as the column sinks a sixth of a D a
    # frame: over a window's frames the top itself
    np.testing.assert_allclose(history["bed_height"], history["bed_top"], atol=0.05 * R)
