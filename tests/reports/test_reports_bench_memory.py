"""The report's bench table (reports/html.py) shows the bench's memory per particle: per engine both models'
bytes per particle (granval bench's memory-static and memory-history rows) and their ratio, beneath the rates."""
import pandas as pd

from granval.reports.html import _bench


def bench_table(memory=True):
    rows = [dict(scene="bed-static", engine="numba", workers=1, particles=10000, steps=2000, wall_s=1.0,
                 particle_steps_per_s=6e6, note="", bytes_per_particle=None),
            dict(scene="bed-static", engine="liggghts", workers=1, particles=10000, steps=2000, wall_s=1.0,
                 particle_steps_per_s=5e6, note="", bytes_per_particle=None)]
    if memory:
        rows += [dict(scene=f"memory-{m}", engine=e, workers=1, particles=100000, steps=50, wall_s=0.5,
                      particle_steps_per_s=1e7, note=f"peak RSS of {e} {m}", bytes_per_particle=b)
                 for e, m, b in (("numba", "static", 1012.0), ("numba", "history", 1881.0),
                                 ("liggghts", "static", 888.0), ("liggghts", "history", 1231.0),
                                 ("lammps", "static", 854.0), ("lammps", "history", 1455.0))]
    return pd.DataFrame(rows)


def test_the_bench_table_shows_each_engines_memory_per_particle():
    html = _bench(bench_table())
    assert "Memory per particle" in html and "full / static" in html
    memory = html[html.index("Memory per particle"):]
    for name, static, full, ratio in (("Numba", "1012", "1881", "1.86"), ("LIGGGHTS", "888", "1231", "1.39"),
                                      ("LAMMPS", "854", "1455", "1.70")):
        row = memory[memory.index(f"<td class=l>{name}</td>"):].split("</tr>")[0]
        assert f"<td>{static}</td><td>{full}</td><td>{ratio}</td>" in row, row
    assert "peak RSS of liggghts history" in memory
    rates = html[:html.index("Memory per particle")]
    assert "memory-static" not in rates and "6.00" in rates          # the memory rows are not rate rows


def test_a_bench_without_memory_rows_has_no_memory_table():
    html = _bench(bench_table(memory=False))
    assert "Memory per particle" not in html and "6.00" in html
    assert "Memory per particle" not in _bench(bench_table(memory=False).drop(columns="bytes_per_particle"))
