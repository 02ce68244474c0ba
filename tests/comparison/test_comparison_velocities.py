"""Displacement velocities at 30 frames/s (Section 3.3) on trajectories with known motion."""
import numpy as np
import pytest

from synthetic import write_motion
from granval.comparison.velocities import displacement_velocities, frame_stride
from granval.trajectory import read_trajectory


@pytest.mark.parametrize("interval, stride", [(1 / 300, 10), (1 / 30, 1), (1e-5, 3333), (1 / 3000.5, 100)])
def test_stride_is_the_nearest_whole_number_of_frames_to_a_thirtieth(interval, stride):
    assert frame_stride(np.arange(50) * interval) == stride


@pytest.mark.parametrize("interval", [0.004, 0.05, 1 / 29.0 / 1.5])
def test_output_interval_that_misses_a_thirtieth_by_over_one_percent_is_an_error(interval):
    with pytest.raises(ValueError, match="does not divide 1/30 s"):
        frame_stride(np.arange(50) * interval)


def test_uneven_frames_are_an_error():
    with pytest.raises(ValueError, match="not evenly spaced"):
        frame_stride(np.array([0.0, 0.01, 0.03, 0.04]))


def test_velocity_is_displacement_over_a_thirtieth_at_the_midpoint_and_ignores_frames_between(tmp_path):
    rng = np.random.default_rng(1)
    t = np.arange(31) / 300.0                       # stride 10: frames 0, 10, 20, 30 are the 30 fps images
    velocity = np.array([[0.2, -1.0, 0.0], [-0.1, 0.5, 0.3]])
    start = np.array([[0.01, 0.05, 0.002], [0.02, 0.03, 0.004]])
    x = start + t[:, None, None] * velocity
    off = np.arange(len(t)) % 10 != 0
    x[off] += rng.normal(0, 1e-3, x[off].shape)     # rattling between images must not enter
    traj = read_trajectory(write_motion(tmp_path / "r.h5", t, x, radius=[1e-3, 1e-3]))
    s = displacement_velocities(traj)
    assert s.stride == 10 and len(s.time) == 3
    np.testing.assert_allclose(s.velocity, np.broadcast_to(velocity, s.velocity.shape), atol=1e-9)
    np.testing.assert_allclose(s.time, [0.5 / 30, 1.5 / 30, 2.5 / 30])
    np.testing.assert_allclose(s.position, start + s.time[:, None, None] * velocity, atol=1e-12)


def test_velocities_are_continuous_across_a_periodic_boundary(tmp_path):
    t = np.arange(301) / 300.0
    box_lo, box_hi = np.array([0.0, 0.0, 0.0]), np.array([0.02, 0.05, 0.01])
    x = np.array([[0.01, 0.04, 0.005]]) + t[:, None, None] * np.array([[0.03, -0.7, 0.0]])   # 14 box heights
    traj = read_trajectory(write_motion(tmp_path / "p.h5", t, x, radius=[1e-3], box_lo=box_lo, box_hi=box_hi,
                                        periodic=(True, True, False)))
    assert np.ptp(traj.image[:, 0, 1]) >= 10 and np.ptp(traj.position[:, 0, 1]) < 0.05   # it did wrap
    s = displacement_velocities(traj)
    np.testing.assert_allclose(s.velocity[:, 0, :2], np.broadcast_to([0.03, -0.7], (30, 2)), atol=1e-9)
    assert np.all((s.position[..., 1] >= 0) & (s.position[..., 1] < 0.05))   # midpoints wrapped into the box


def test_fixed_particles_are_left_out_and_t_start_skips_the_transient(tmp_path):
    t = np.arange(61) / 30.0
    x = np.zeros((61, 3, 3)) + t[:, None, None] * np.array([0.0, -1.0, 0.0])
    x[:, 2] = 0.0
    traj = read_trajectory(write_motion(tmp_path / "f.h5", t, x, radius=[1e-3] * 3, fixed=[False, False, True]))
    s = displacement_velocities(traj, t_start=1.0)
    assert list(s.particles) == [0, 1]
    assert s.frames[0] == 30 and len(s.time) == 30 and s.time[0] > 1.0
