"""One bed height beside the critical height (comparison/surface.py `draining_surface`, comparison/flow.py
`mass_flow_history`, comparison/drain.py): a draining bed is measured by the half-fraction surface the flowing beds
are measured by, the bead tops' quantile kept beside it, on lattice beds whose surface and top are known."""
import json

import numpy as np
import pytest

from granval.comparison.drain import SURFACE, drain_analysis, drain_of_history, on_surface
from granval.comparison.surface import HALF, draining_surface, held_bulk
from granval.trajectory import read_trajectory
from synthetic import lattice_drain

D = 3e-3
SECTION = 8 * 3 * D * D          # lattice_drain's 8 x 3 beads across
FLOOR = 0.02                     # the plates' top of a made-up hopper


def expected_surface(top_plane, floor=FLOOR):
    """The half-fraction rule worked by hand on lattice_drain's bed: the layer [floor + i D, floor + (i + 1) D)
    holding the top dense plane is full, the one above holds a cap plane at a quarter of the bulk, so the fraction
    crosses half the bulk 2/3 of the way from that layer's centre to the next one's."""
    i = np.floor((np.asarray(top_plane) - floor) / D)
    return floor + (i + 0.5) * D + 2.0 / 3.0 * D


def test_the_draining_surface_is_the_half_fraction_height_and_the_tops_stand_above_it(tmp_path):
    traj = read_trajectory(lattice_drain(tmp_path / "d.h5", duration=2.0))
    h = 0.4 - 0.045 * traj.time                               # above hc throughout: H(t) = h0 - speed t
    y = traj.position[:, :, 1]
    surface, bulk = draining_surface(y, 4.0 / 3.0 * np.pi * traj.radius ** 3, diameter=D, cross_section=SECTION,
                                     floor=FLOOR)
    assert bulk == pytest.approx(np.pi / 6.0)                  # one plane of the simple cubic lattice per layer
    np.testing.assert_allclose(surface, expected_surface(h - D / 2), atol=1e-9)
    top = (y + D / 2).max(axis=1)
    np.testing.assert_allclose(top, h + 2 * D, atol=1e-9)
    # the top beads stand 4/3 to 7/3 D above the surface, by where the layers cut the lattice
    assert ((top - surface > 4 / 3 * D - 1e-9) & (top - surface < 7 / 3 * D + 1e-9)).all()


def test_a_bed_below_the_floor_has_no_surface_and_a_drained_layer_does_not_dilute_the_bulk():
    fractions = np.array([[0.6, 0.6, 0.1, 0.0], [0.6, 0.1, 0.0, 0.0], [0.1, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    assert held_bulk(fractions) == pytest.approx(0.6)          # the mean over all frames would say 0.325
    y = np.array([[0.5], [-1.0]])                              # one bead above the floor, then none
    surface, _ = draining_surface(y, np.array([1.0]), diameter=1.0, cross_section=1.0, floor=0.0)
    assert np.isfinite(surface[0]) and np.isnan(surface[1])
    assert HALF == 0.5


def test_the_drains_history_and_critical_height_are_on_the_surface_and_the_tops_beside_it(tmp_path):
    hc = 0.15
    traj = read_trajectory(lattice_drain(tmp_path / "d.h5", hc=hc))
    drain = drain_analysis(traj, 0.0, cross_section=SECTION, floor=FLOOR, window=0.2, t_start=0.2,
                           tolerance=0.1, bed_quantile=1.0)
    h = drain.history
    assert list(h.columns) == ["time", "mass_flow_rate", "bed_height", "bed_top", "smoothed_rate"]
    # each window's bed_height is the hand-worked surface averaged over its frames, bed_top the highest top's
    height = traj.position[:, :, 1].max(axis=1) - 1.5 * D      # H(t): the highest centre stands 1.5 D above it
    for _, row in h.iterrows():
        k = np.flatnonzero(np.abs(traj.time - row["time"]) <= 0.1 + 1e-9)
        assert row["bed_height"] == pytest.approx(expected_surface(height[k] - D / 2).mean(), abs=1e-9)
        assert row["bed_top"] == pytest.approx((height[k] + 2 * D).mean(), abs=1e-9)
    # the critical window: H_c on the surface, within a window of hc (0.9 hc is 10 % off the plateau)
    assert 0.85 * hc <= drain.critical_height <= 1.05 * hc
    critical = h[h["bed_height"] == drain.critical_height].iloc[0]
    assert drain.critical_top == pytest.approx(critical["bed_top"])
    assert 4 / 3 * D < drain.critical_top - drain.critical_height < 7 / 3 * D
    # the CSV read back gives the same critical heights; an older CSV without bed_top has no critical_top
    again = drain_of_history(h, tolerance=0.1)
    assert (again.critical_height, again.critical_top) == (drain.critical_height, drain.critical_top)
    assert np.isnan(drain_of_history(h.drop(columns="bed_top"), tolerance=0.1).critical_top)


def test_granval_drain_writes_the_surface_measure_and_the_tops_beside_it(tmp_path, capsys):
    from granval.cli import main
    from granval.comparison.drain import drain_geometry
    from granval.scene import load_scene
    from granval.scenes import scene_path
    scene = load_scene(scene_path("hopper_drain.toml"), None)
    floor, section = drain_geometry(scene)
    assert floor == pytest.approx((0.025 - 0.0065) * np.tan(np.radians(49.4)))
    assert section == pytest.approx(0.05 * 0.0218)
    run = lattice_drain(tmp_path / "hopper_drain.numba.h5",
                        attrs=dict(scene=scene_path("hopper_drain.toml").read_text(), preset=""))
    assert main(["drain", str(run), "--tolerance", "0.1"]) == 0
    assert "m (the bed's surface, half its bulk volume fraction; the bead tops' 0.99 quantile" in capsys.readouterr().out
    result = json.loads((tmp_path / "hopper_drain.numba.drain.json").read_text())
    assert result["height_measure"] == SURFACE and on_surface(result)
    assert 0.85 * 0.15 <= result["critical_height"] <= 1.05 * 0.15
    # the default 0.99 quantile of the tops: in this lattice inside the top dense plane (its cap holds under 1 %)
    assert abs(result["critical_top"] - result["critical_height"]) < 2 * D
    assert result["tallest_bed_top"] == pytest.approx(0.4 - 0.045 * 0.2, abs=2 * D)
    csv = (tmp_path / "hopper_drain.numba.drain.csv").read_text().splitlines()[0]
    assert csv.split(",")[:4] == ["time", "mass_flow_rate", "bed_height", "bed_top"]
    assert not on_surface({"critical_height": 0.166})     # an older drain's, on the bead tops
