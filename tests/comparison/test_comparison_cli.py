"""`granval stats RUN.h5`: profile CSV next to the run (or --out), mass flow rate with --slit-y."""
import numpy as np
import pandas as pd

from granval.cli import main
from synthetic import write_motion

R = 1.5e-3


def falling_lanes(path, interval=1 / 300):
    """8 lanes across a 24 mm periodic box, 5 particles each, falling at 0.2 m/s; y periodic over 0.1 m."""
    t = np.arange(int(round(2.0 / interval)) + 1) * interval
    x_lane = np.repeat(-0.012 + 3e-3 * (np.arange(8) + 0.5), 5)
    y0 = np.tile(np.arange(5) * 0.02 + 0.005, 8)
    x = np.zeros((len(t), 40, 3))
    x[..., 0] = x_lane
    x[..., 1] = y0 - 0.2 * t[:, None]
    x[..., 2] = 0.005
    return write_motion(path, t, x, radius=np.full(40, R), box_lo=(-0.012, 0, 0), box_hi=(0.012, 0.1, 0.01),
                        periodic=(False, True, True))


def test_stats_writes_the_profile_and_prints_the_flow_rate(tmp_path, capsys):
    run = falling_lanes(tmp_path / "RUN.h5")
    out = tmp_path / "profiles.csv"
    assert main(["stats", str(run), "--out", str(out), "--y-window", "0.0", "0.1", "--slit-y", "0.05"]) == 0
    table = pd.read_csv(out)
    assert len(table) == 6                                   # 24 mm / 4.5 mm -> 6 bins, the outer two cut
    assert {"x_over_W", "n", "u_mean", "v_mean_err", "v_std", "beta", "beta_err"} <= set(table.columns)
    np.testing.assert_allclose(table["v_mean"], -0.2, atol=1e-9)
    printed = capsys.readouterr().out
    mass = 2600 * 4 / 3 * np.pi * R ** 3
    rate = 40 * mass * 0.2 / 0.1                             # every particle passes once per 0.5 s
    assert "mass flow rate" in printed and f"{rate:.6g}" in printed


def test_stats_defaults_to_a_csv_next_to_the_run_with_a_wider_bin(tmp_path):
    run = falling_lanes(tmp_path / "RUN.h5")
    assert main(["stats", str(run), "--bin-width-diameters", "2"]) == 0
    table = pd.read_csv(tmp_path / "RUN.profiles.csv")
    assert len(table) == 4                                   # 24 mm / 6 mm


def test_stats_refuses_an_output_interval_that_misses_thirty_frames_per_second(tmp_path, capsys):
    run = falling_lanes(tmp_path / "RUN.h5", interval=0.004)
    assert main(["stats", str(run), "--out", str(tmp_path / "p.csv")]) == 2
    assert "does not divide 1/30 s" in capsys.readouterr().err
    assert not (tmp_path / "p.csv").exists()


def test_stats_curtain_grid_bins_two_by_ten_diameters(tmp_path, capsys):
    run = falling_lanes(tmp_path / "RUN.h5")
    out = tmp_path / "curtain.csv"
    assert main(["stats", str(run), "--curtain", "--out", str(out), "--y-window", "0.0", "0.09"]) == 0
    table = pd.read_csv(out)
    # 24 mm / (2 D = 6 mm) = 4 columns; 90 mm / (10 D = 30 mm) = 3 rows
    assert sorted(set(table["ix"])) == [0, 1, 2, 3] and sorted(set(table["iy"])) == [0, 1, 2]
    np.testing.assert_allclose(table["v_mean"], -0.2, atol=1e-9)
    np.testing.assert_allclose(table["u_mean"], 0.0, atol=1e-12)
    assert "2 D x 10 D" in capsys.readouterr().out
