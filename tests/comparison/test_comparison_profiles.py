"""Bin statistics (Sections 3.3, 4.1) on synthetic trajectories whose means, fluctuations and beta are known."""
import numpy as np
import pandas as pd
import pytest

from granval.comparison.profiles import COLUMNS, channel_profile, curtain_profile, profile_path, write_profile
from granval.trajectory import read_trajectory
from profile_csv import read_profile
from synthetic import write_motion

R = 1.5e-3                      # D = 3 mm, bins 1.5 D = 4.5 mm
W = 9e-3                        # half width: 18 mm = 4 bins
FPS = 300.0                     # stored frames; the 30 fps images are every 10th
A, B = 0.05e-3, 0.1e-3          # Gaussian position noise (m) of each image, in x and y


def lanes(count):
    """Bin centres across [-W, W]."""
    return -W + 4.5e-3 * (np.arange(count) + 0.5)


def u_field(x):
    return 3e-4 * x / W


def v_field(x):
    return -0.1 * (1.0 - 0.3 * (x / W) ** 2)


def noisy_channel(path, seconds=5.0, per_lane=10, seed=0):
    """Particles in lanes at the bin centres moving with u(x), v(x), each image jittered by N(0, A), N(0, B).

    A velocity over 1/30 s is then u(x) + (a1 - a0)/dt: mean u(x), standard deviation sqrt(2) A / dt (likewise v).
    y is periodic (L = 0.1 m), so the particles recycle through the window many times.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * FPS) + 1) / FPS
    x_lane = np.repeat(lanes(4), per_lane)
    n = len(x_lane)
    z = np.tile((np.arange(per_lane) + 0.5) * 2e-3, 4)
    y0 = rng.uniform(0, 0.1, n)
    tc = t[:, None] - t[-1] / 2
    x = np.empty((len(t), n, 3))
    x[..., 0] = x_lane + u_field(x_lane) * tc + rng.normal(0, A, (len(t), n))
    x[..., 1] = y0 + v_field(x_lane) * t[:, None] + rng.normal(0, B, (len(t), n))
    x[..., 2] = z
    return write_motion(path, t, x, radius=np.full(n, R), box_lo=(-W, 0, 0), box_hi=(W, 0.1, 0.02),
                        periodic=(False, True, True))


@pytest.fixture(scope="module")
def channel(tmp_path_factory):
    return read_trajectory(noisy_channel(tmp_path_factory.mktemp("ch") / "channel.h5"))


def test_means_and_fluctuations_are_recovered_within_their_uncertainty(channel):
    p = channel_profile(channel, y_window=(0.0, 0.1))
    assert list(p.columns) == COLUMNS and len(p) == 4
    np.testing.assert_allclose(p["x"], lanes(4), atol=1e-12)
    np.testing.assert_allclose(p["x_over_W"], [-0.75, -0.25, 0.25, 0.75], atol=1e-12)
    dt = 1 / 30
    truth = dict(u_mean=u_field(p["x"]), v_mean=v_field(p["x"]),
                 u_std=np.full(4, np.sqrt(2) * A / dt), v_std=np.full(4, np.sqrt(2) * B / dt))
    for q, expected in truth.items():
        err = p[f"{q}_err"].to_numpy()
        assert np.all(err > 0), q
        assert np.all(np.abs(p[q] - expected) < 4 * err + 1e-12), (q, p[q].tolist(), list(expected), err)
    # The errors are honest but not inflated: u' and v' known to a few per cent from ~1500 samples per bin.
    assert np.all(p["v_std_err"] < 0.05 * p["v_std"]) and np.all(p["u_std_err"] < 0.05 * p["u_std"])
    assert np.all(p["n"] == 10 * 150)
    assert p.attrs["D"] == pytest.approx(2 * R) and p.attrs["stride"] == 10


def test_y_window_selects_the_samples_in_it(channel):
    full = channel_profile(channel, y_window=(0.0, 0.1))
    half = channel_profile(channel, y_window=(0.0, 0.05))
    ratio = half["n"].sum() / full["n"].sum()
    assert 0.4 < ratio < 0.6
    np.testing.assert_allclose(half["v_mean"], full["v_mean"], atol=1e-3)


def test_profile_csv_round_trips_next_to_the_run(channel, tmp_path):
    p = channel_profile(channel, y_window=(0.0, 0.1))
    path = write_profile(p, profile_path(tmp_path / "RUN.h5"))
    assert path == tmp_path / "RUN.profiles.csv"
    back = read_profile(path)
    pd.testing.assert_frame_equal(back, p, check_exact=False, rtol=1e-8)


def lattice(path, nx, ny, nz, spacing, *, x0=0.0, frames=11):
    """A still simple-cubic lattice (centres at (i + 1/2) spacing) of spheres of radius R, stored at 30 fps."""
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    centres = np.stack([x0 + (i.ravel() + 0.5) * spacing[0], (j.ravel() + 0.5) * spacing[1],
                        (k.ravel() + 0.5) * spacing[2]], axis=1)
    t = np.arange(frames) / 30.0
    x = np.broadcast_to(centres, (frames,) + centres.shape)
    return write_motion(path, t, x, radius=np.full(len(centres), R))


def test_volume_fraction_of_a_lattice_in_channel_bins(tmp_path):
    d = 2 * R
    # one lattice column per 1.5 D bin, spacing D in y and z: beta = (pi/6 D^3) / (1.5 D^3) = pi/9
    traj = read_trajectory(lattice(tmp_path / "l.h5", 4, 6, 5, (1.5 * d, d, d)))
    p = channel_profile(traj, x_range=(0.0, 6 * d), y_window=(0.0, 6 * d), depth=5 * d)
    np.testing.assert_allclose(p["beta"], np.pi / 9, rtol=1e-12)
    np.testing.assert_allclose(p["beta_err"], 0.0, atol=1e-12)
    np.testing.assert_allclose(p["v_mean"], 0.0, atol=1e-12)          # still: zero velocity, zero fluctuation
    np.testing.assert_allclose(p["u_std"], 0.0, atol=1e-12)


def test_volume_fraction_of_a_lattice_on_the_curtain_grid(tmp_path):
    d = 2 * R
    # touching spheres: beta = pi/6 in every full 2 D x 10 D bin; 5 D of lattice below the top leaves the
    # lowest row (cut at the range's bottom) half as full as its height suggests: [0, 5D) holds 5 layers of 10.
    traj = read_trajectory(lattice(tmp_path / "c.h5", 4, 25, 4, (d, d, d), x0=-2 * d))
    p = curtain_profile(traj, x_range=(-2 * d, 2 * d), y_range=(-5 * d, 25 * d), depth=4 * d)
    assert sorted(set(p["iy"])) == [0, 1, 2] and sorted(set(p["ix"])) == [0, 1]
    np.testing.assert_allclose(p.groupby("iy")["y_hi"].first(), [5 * d, 15 * d, 25 * d], rtol=1e-12)
    np.testing.assert_allclose(p.loc[p["iy"] > 0, "beta"], np.pi / 6, rtol=1e-12)
    np.testing.assert_allclose(p.loc[p["iy"] == 0, "beta"], np.pi / 6 / 2, rtol=1e-12)


def test_depth_is_required_without_a_box(tmp_path):
    traj = read_trajectory(lattice(tmp_path / "l.h5", 2, 2, 2, (2 * R, 2 * R, 2 * R)))
    with pytest.raises(ValueError, match="depth"):
        channel_profile(traj, x_range=(0, 4 * R), y_window=(0, 4 * R))


def test_bins_with_fewer_than_ten_samples_are_masked(tmp_path):
    d = 2 * R
    counts = [10, 4, 5]                              # particles in bins 0, 1, 2; two frame pairs -> 20, 8, 10 samples
    centres = np.array([[(b + 0.5) * 1.5 * d, 0.01, (k + 0.5) * 1e-3] for b, c in enumerate(counts) for k in range(c)])
    t = np.arange(3) / 30.0
    x = centres + t[:, None, None] * np.array([0.0, -0.01, 0.0])
    traj = read_trajectory(write_motion(tmp_path / "m.h5", t, x, radius=np.full(len(centres), R)))
    p = channel_profile(traj, x_range=(0.0, 4.5 * d), y_window=(0.0, 0.02), depth=0.02, n_blocks=2)
    assert list(p["n"]) == [20, 8, 10]
    assert np.isnan(p.loc[1, ["u_mean", "v_mean", "u_std", "v_std", "v_mean_err"]].astype(float)).all()
    assert p.loc[0, "v_mean"] == pytest.approx(-0.01) and p.loc[2, "v_mean"] == pytest.approx(-0.01)
    assert p.loc[1, "beta"] > 0                      # beta is not masked: the volume is there


def test_bins_are_symmetric_about_the_centre_line_and_cut_at_the_walls(channel):
    p = channel_profile(channel, y_window=(0.0, 0.1), bin_width_diameters=1.0)   # 18 mm / 3 mm = 6 bins
    assert len(p) == 6
    p = channel_profile(channel, y_window=(0.0, 0.1), bin_width_diameters=2.5)   # 18 mm / 7.5 mm: 3 bins, cut
    np.testing.assert_allclose(p["x_lo"], [-W, -3.75e-3, 3.75e-3], atol=1e-12)
    np.testing.assert_allclose(p["x_over_W"], -p["x_over_W"][::-1].to_numpy(), atol=1e-12)
