"""The report's bed top (reports/appendix_a.py, reports/html.py's regime table): the arrival speed against the
drag zone's terminal velocity, the surface against the critical height granval drain measured beside the runs
(or 'not measured'), on made-up statistics."""
import numpy as np
import pandas as pd
import pytest

from fake_stats import fake_run
from granval.reports.appendix_a import bed_line, bed_top, critical_height
from granval.reports.html import _regime


def runs_with_top(tmp_path, rng, *, arrival=0.12, low=0.18):
    out = []
    for k in (1, 2):
        s = fake_run(rng)
        s["run"] = str(tmp_path / f"channel_smooth.r{k}.numba-static.h5")
        s["statistics"] = dict(y_window=[0.04, 0.12])
        s["info"].update(hopper_top=0.02, bed_height=low + 0.01, surface_low=low + 0.002 * k,
                         arrival_speed=arrival + 0.002 * k, arrival_err=0.003, terminal_velocity=0.1,
                         drag_bottom=0.25)
        out.append((("channel_smooth", k, "numba-static"), s))
    return out


def drain_csv(path, critical=0.166, tops=True):
    """RUN.drain.csv of a drain whose rate falls below `critical` (the surface); `tops`: as granval drain writes it
    now, the bead tops beside the surface (bed_top, 1 cm higher here), else as an older one did (bed_height the
    tops)."""
    heights = np.linspace(0.30, 0.02, 40)
    rates = np.where(heights >= critical, 0.05, 0.05 * (heights / critical) ** 2)
    table = dict(time=np.arange(40) * 0.2, mass_flow_rate=rates, bed_height=heights)
    if tops:
        table["bed_top"] = heights + 0.01
    pd.DataFrame(table).to_csv(path, index=False)


def test_no_drain_for_the_preset_is_not_measured_and_the_verdict_not_established(tmp_path):
    rng = np.random.default_rng(1)
    stats = runs_with_top(tmp_path, rng)
    critical, source = critical_height(stats)
    assert critical is None and source.startswith("not measured")
    top = bed_top([s for _, s in stats], critical)
    assert top["arrival"] == pytest.approx(0.123) and top["surface_low"] == pytest.approx(0.182)
    assert top["regime"]["landing"][2] is True and top["regime"]["above H_c"][2] is None
    line = bed_line("channel_smooth", top, source)
    assert "123 +- 2 mm/s" in line and "1.2 x the drag zone's terminal velocity 100 mm/s" in line
    assert "H_c not measured" in line and "6.0 cm above the mean surface" in line
    html = _regime(stats)
    assert "landing (v / v_t)" in html and "not measured" in html and "channel flow</span>" not in html


def test_the_drains_critical_height_beside_the_runs_judges_the_surface(tmp_path):
    rng = np.random.default_rng(2)
    drain_csv(tmp_path / "hopper_drain.numba.drain.csv")
    stats = runs_with_top(tmp_path, rng, arrival=1.0, low=0.15)
    critical, source = critical_height(stats)
    assert critical == pytest.approx(0.166, abs=0.008) and source == "hopper_drain.numba.drain.csv"
    top = bed_top([s for _, s in stats], critical)
    assert top["regime"]["landing"][2] is False          # 10 x v_t: beads fall 8 cm below the zone
    assert top["regime"]["above H_c"][2] is False        # 15.2 cm at the lowest frame
    line = bed_line("channel_smooth", top, source)
    assert "beyond the 1.5 x allowed" in line and "NOT above H_c" in line
    assert "not the paper's channel flow" in _regime(stats)
    # the drain's own summary, where granval drain wrote one, is read first
    (tmp_path / "hopper_drain.numba.drain.json").write_text(
        '{"critical_height": 0.14, "angle": 49.4, "height_measure": "surface", "critical_top": 0.15}')
    assert critical_height(stats) == (0.14, "hopper_drain.numba.drain.json, alpha = 49.4 deg")
    assert "Bed height, for the runs and for granval drain's H<sub>c</sub> alike: the bed's surface" in _regime(stats)


def test_a_drain_measured_on_the_bead_tops_is_not_set_beside_the_surface(tmp_path):
    """An older granval drain's H_c (bed_height the 0.99 quantile of the bead tops, a few D above the surface):
    the surface is not judged against it, the regime is not established, and the line says why."""
    rng = np.random.default_rng(3)
    stats = runs_with_top(tmp_path, rng, low=0.17)
    drain_csv(tmp_path / "hopper_drain.numba.drain.csv", tops=False)
    critical, source = critical_height(stats)
    assert critical is None and "on the bead tops by an older granval drain" in source
    assert bed_top([s for _, s in stats], critical)["regime"]["above H_c"][2] is None
    (tmp_path / "hopper_drain.numba.drain.json").write_text('{"critical_height": 0.166, "angle": 49.4}')
    critical, source = critical_height(stats)
    assert critical is None and source.startswith("not measured on the surface (hopper_drain.numba.drain.json")
    assert "not established" in _regime(stats)


def test_a_rough_case_reads_its_own_hoppers_drain_and_else_names_the_smooth_one(tmp_path):
    """Each case's bed is set beside its own hopper's H_c: a rough case beside the rough hopper's drain
    (make hopper-drain-rough), and where none ran, beside the smooth one's, named as the smooth hopper's."""
    rng = np.random.default_rng(4)
    smooth = runs_with_top(tmp_path, rng, low=0.15)
    rough = [(("channel_rough", k, tag), dict(s, run=s["run"].replace("channel_smooth", "channel_rough")))
             for (_, k, tag), s in runs_with_top(tmp_path, rng, low=0.15)]
    stats = smooth + rough
    (tmp_path / "hopper_drain.numba.drain.json").write_text(
        '{"critical_height": 0.14, "angle": 49.4, "height_measure": "surface"}')
    assert critical_height(stats, "channel_smooth") == (0.14, "hopper_drain.numba.drain.json, alpha = 49.4 deg")
    critical, source = critical_height(stats, "channel_rough")
    assert critical == 0.14 and "the smooth hopper's: no hopper_drain-rough.numba.drain.json" in source
    (tmp_path / "hopper_drain-rough.numba.drain.json").write_text(
        '{"critical_height": 0.16, "angle": 54.2, "height_measure": "surface"}')
    assert critical_height(stats, "channel_rough") == (0.16, "hopper_drain-rough.numba.drain.json, alpha = 54.2 deg")
    assert critical_height(stats, "channel_rough-a49.4")[0] == 0.16
    assert critical_height(stats, "channel_smooth")[0] == 0.14            # the smooth case keeps its own
    html = _regime(stats)
    # the smooth beds (15.1-15.4 cm at their lowest) stand above 14 cm; the rough ones, as low, not above 16 cm
    assert html.count("alpha = 54.2 deg") == 1 and "NOT above H_c = 16.0 cm" in html
    assert "above H_c = 14.0 cm" in html
