"""granval bench --quick: the CSV has the documented columns, rows of every engine (LAMMPS beside LIGGGHTS) and
every number is positive (no timing asserted)."""
import csv

from granval.cli import main


def test_quick_bench_writes_positive_rates(tmp_path, liggghts):
    out = tmp_path / "bench.csv"
    assert main(["bench", "--quick", "--out", str(out), "--states", str(tmp_path / "states")]) == 0
    with open(out) as f:
        rows = list(csv.DictReader(f))
    for column in ("scene", "engine", "workers", "particles", "steps", "wall_s", "particle_steps_per_s"):
        assert column in rows[0]
    assert {r["engine"] for r in rows} == {"numba", "liggghts", "lammps"}
    # LAMMPS beside LIGGGHTS on every scene (quick: one process each); the closed beds' settling floor, across the
    # periodic axis, is a plane region with fix wall/gran/region (fix wall/gran would refuse it)
    for scene in ("bed-static", "bed-frictionless", "channel-history", "size-1k"):
        peers = {(r["engine"], r["workers"]) for r in rows if r["scene"] == scene}
        assert ("liggghts", "1") in peers, (scene, peers)
        assert ("lammps", "1") in peers, (scene, peers)
    assert {"bed-static", "bed-frictionless", "channel-history", "size-1k", "compile-warm",
            "profile:bed-static:pairs", "profile:bed-static:body_and_walls", "profile:bed-static:pair_ns_per_entry",
            "profile:bed-static:pair_ns_per_contact"} <= {r["scene"] for r in rows}
    for r in rows:
        assert int(r["particles"]) > 0 and int(r["steps"]) > 0 and int(r["workers"]) >= 1
        assert float(r["wall_s"]) > 0 and float(r["particle_steps_per_s"]) > 0
    # each Numba rate says how many contacts it was made of, at the start and the end of the timed steps
    bed = next(r for r in rows if r["scene"] == "bed-static" and r["engine"] == "numba")
    first, last = (float(c) for c in bed["note"].split("contacts/particle ")[1].split(" -> "))
    assert 1.0 < first < 8.0 and 0.0 < last < 8.0  # a bed at rest (the quick one: 1,000 beads, 1.7 each)
    # memory per particle of every engine and model (bench.memory_rows), the column empty on the other rows
    memory = {(r["engine"], r["scene"]): float(r["bytes_per_particle"]) for r in rows
              if r["scene"].startswith("memory-")}
    assert set(memory) == {(e, f"memory-{m}") for e in ("numba", "liggghts", "lammps") for m in ("static", "history")}
    assert all(200.0 < b < 100e3 for b in memory.values()), memory
    assert all(r["bytes_per_particle"] == "" for r in rows if not r["scene"].startswith("memory-"))



def test_the_channel_scenes_start_from_a_discharging_bed(tmp_path):
    """channel-* measure a flowing channel (particles moving, rebuilds, drag zone busy), not the bed at rest."""
    import numpy as np

    from granval.studies.bench import flowing, settled_bed
    bed = settled_bed(tmp_path, count=1000, log=lambda *a: None)
    flow = flowing(bed, tmp_path, duration=0.05, log=lambda *a: None)
    speed = np.linalg.norm(flow.particles.velocity, axis=1)
    assert np.abs(bed.particles.velocity).max() == 0.0
    assert np.median(speed[~flow.particles.fixed]) > 0.02 and speed.max() > 0.2
    assert flowing(bed, tmp_path, duration=0.05, log=lambda *a: 1 / 0) is not None  # cached: not run again
