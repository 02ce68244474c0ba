"""granval bench --quick: the CSV has the documented columns and every number is positive (no timing asserted)."""
import csv

from granval.cli import main


def test_quick_bench_writes_positive_rates(tmp_path, liggghts):
    out = tmp_path / "bench.csv"
    assert main(["bench", "--quick", "--out", str(out), "--states", str(tmp_path / "states")]) == 0
    with open(out) as f:
        rows = list(csv.DictReader(f))
    for column in ("scene", "engine", "workers", "particles", "steps", "wall_s", "particle_steps_per_s"):
        assert column in rows[0]
    assert {r["engine"] for r in rows} == {"numba", "liggghts"}
    assert {"bed-static", "bed-frictionless", "channel-history", "size-1k", "compile-warm"} <= {r["scene"] for r in rows}
    for r in rows:
        assert int(r["particles"]) > 0 and int(r["steps"]) > 0 and int(r["workers"]) >= 1
        assert float(r["wall_s"]) > 0 and float(r["particle_steps_per_s"]) > 0
