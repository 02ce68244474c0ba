"""The grazing wall-impact sweep: one bead striking a flat wall at mu = 0.5, 60-85 deg from the normal, both
friction models, in every engine; its kinetic energy (translational + rotational) before and after each impact.

A wall at rest cannot give a bead energy: after/before <= 1 for any contact law with a dashpot and a Coulomb cap
(the history spring gives back at most what it stored). A ratio above 1 + GAIN_TOLERANCE is a fault of the engine
that ran it. The sweep is the scene upstream LAMMPS pull request #5007 names (`fix wall/gran hooke/history`
gaining up to +34 % at mu = 0.5 near 76 deg, fixed in May 2026); docs/verification-benchmarks.md says what it shows.

Each engine runs one scene per friction model: the impacts side by side on the plane y = 0 (studies/verify.py's
`impact_scene`), contact a few steps after the start, run until all have separated; the energies are those of the
first and the last frame the engine wrote.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from granval.physics import INERTIA_FACTOR
from granval.scene import parse_scene

from .verify import MASS, RADIUS, Impact, impact_scene, run_numba, run_peer

MU = 0.5
SPEED = 1.0                 # m/s, the incident speed of every impact
RESTITUTION = 0.9           # the normal dashpot's e
ANGLES = (60.0, 65.0, 70.0, 75.0, 76.0, 78.0, 80.0, 85.0)   # degrees from the wall normal
N = 50.0                    # steps per contact
# (engine, law variant) pairs: the Numba engine with the paper's laws and with each peer's, and the peers themselves
RUNS = (("numba", "paper"), ("numba", "liggghts"), ("numba", "lammps"), ("liggghts", "liggghts"),
        ("lammps", "lammps"))
COLUMNS = ("engine", "variant", "tangential", "angle_deg", "speed", "mu", "e", "N", "ke_before", "ke_after",
           "energy_ratio", "normal_ratio", "tangential_ratio", "spin_after", "gains", "engine_version")


def gain_tolerance(n: float) -> float:
    """The largest after/before a conservative impact may show from integration alone: Verlet's rebound speed errs by
    up to 3/N^2 relative (studies/verify.py's restitution_tolerance at e = 1), its energy by twice that."""
    return 6.0 / n ** 2


def impacts(angles=ANGLES, speed: float = SPEED) -> list[Impact]:
    return [Impact(speed * math.cos(math.radians(a)), speed * math.sin(math.radians(a))) for a in angles]


def kinetic_energy(v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Translational + rotational kinetic energy of each bead (I = 0.4 m R^2)."""
    inertia = INERTIA_FACTOR * MASS * RADIUS ** 2
    return 0.5 * MASS * np.sum(v ** 2, axis=1) + 0.5 * inertia * np.sum(w ** 2, axis=1)


def run_engine(engine: str, text: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]:
    """(v, w) of the first and the last frame of a sweep in `engine`, and the engine's version."""
    if engine == "numba":
        from granval import __version__
        from granval.solver.engine import build_model, initial_state
        model = build_model(parse_scene(text))
        state = initial_state(model)
        v0, w0 = state.v.copy(), state.w.copy()
        v1, w1, _ = run_numba(text)
        return v0, w0, v1, w1, f"granval {__version__}"
    traj = run_peer(engine, text)
    version = str(traj.attrs.get("engine_version", "")) or "unknown"
    return traj.velocity[0], traj.angular_velocity[0], traj.velocity[-1], traj.angular_velocity[-1], version


def sweep_rows(runs=RUNS, angles=ANGLES, tangentials=("static", "history"), n: float = N, say=print) -> list[dict]:
    """One row per engine, law variant, friction model and angle: the energies and the ratios after/before."""
    rows = []
    hits = impacts(angles)
    tol = gain_tolerance(n)
    for engine, variant in runs:
        for tangential in tangentials:
            text = impact_scene(hits, "wall", tangential, variant, n, e=RESTITUTION, mu=MU)
            v0, w0, v1, w1, version = run_engine(engine, text)
            before, after = kinetic_energy(v0, w0), kinetic_energy(v1, w1)
            for k, (angle, hit) in enumerate(zip(angles, hits)):
                ratio = float(after[k] / before[k])
                rows.append(dict(engine=engine, variant=variant, tangential=tangential, angle_deg=angle,
                                 speed=SPEED, mu=MU, e=RESTITUTION, N=n, ke_before=float(before[k]),
                                 ke_after=float(after[k]), energy_ratio=ratio,
                                 normal_ratio=float(v1[k, 1] / -v0[k, 1]),
                                 tangential_ratio=float(v1[k, 0] / v0[k, 0]), spin_after=float(w1[k, 2]),
                                 gains=bool(ratio > 1.0 + tol), engine_version=version))
            part = rows[-len(angles):]
            say(f"grazing: {engine} ({variant}) {tangential}: energy after/before "
                f"{min(r['energy_ratio'] for r in part):.4f} to {max(r['energy_ratio'] for r in part):.4f}")
    return rows


def gains(table: pd.DataFrame) -> list[str]:
    """One line per engine, variant and friction model whose impacts gain energy: by how much, where, which version
    (empty: no engine gains)."""
    lines = []
    for (engine, variant, tangential), g in table.groupby(["engine", "variant", "tangential"], sort=False):
        up = g[g.gains.astype(bool)]
        if up.empty:
            continue
        worst = up.loc[up.energy_ratio.idxmax()]
        upstream = " (upstream LAMMPS pull request #5007)" if engine == "lammps" else ""
        lines.append(f"{engine} {worst.engine_version} ({variant} laws, {tangential}) gains energy at "
                     f"{len(up)} of {len(g)} angles: up to {100.0 * (worst.energy_ratio - 1.0):+.1f} % at "
                     f"{worst.angle_deg:g} deg{upstream}")
    return lines


def law_differences(table: pd.DataFrame) -> list[dict]:
    """Each peer against the Numba engine running the peer's own documented laws (the same variant): per friction
    model, the largest |difference| of after/before over the angles and where (one law, two codes)."""
    out = []
    for (engine, variant, tangential), g in table[table.engine != "numba"].groupby(
            ["engine", "variant", "tangential"], sort=False):
        own = table[(table.engine == "numba") & (table.variant == variant) & (table.tangential == tangential)]
        both = g.merge(own, on="angle_deg", suffixes=("", "_numba"))
        if both.empty:
            continue
        diff = (both.energy_ratio - both.energy_ratio_numba).abs()
        worst = both.loc[diff.idxmax()]
        out.append(dict(engine=engine, variant=variant, tangential=tangential, version=worst.engine_version,
                        largest=float(diff.max()), angle_deg=float(worst.angle_deg),
                        ratio=float(worst.energy_ratio), ratio_numba=float(worst.energy_ratio_numba)))
    return out


def figure(table: pd.DataFrame, path: Path) -> Path:
    """Energy after/before against the impact angle, one line per engine and law, a panel per friction model."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    style = {("numba", "paper"): ("o-", "#1f77b4", "Numba, paper laws"),
             ("numba", "liggghts"): ("s--", "#2ca02c", "Numba, LIGGGHTS laws"),
             ("numba", "lammps"): ("^--", "#9467bd", "Numba, LAMMPS laws"),
             ("liggghts", "liggghts"): ("x-", "#d62728", "LIGGGHTS"),
             ("lammps", "lammps"): ("D-", "#ff7f0e", "LAMMPS")}
    models = list(dict.fromkeys(table.tangential))
    fig, axes = plt.subplots(1, len(models), figsize=(5 * len(models), 4), sharey=True, squeeze=False)
    for ax, tangential in zip(axes[0], models):
        for (engine, variant), g in table[table.tangential == tangential].groupby(["engine", "variant"], sort=False):
            marker, colour, label = style.get((engine, variant), (".-", "k", f"{engine} ({variant})"))
            if engine != "numba":   # the version beside the name (LIGGGHTS' own names it)
                version = str(g.engine_version.iloc[0])
                label = version if engine in version.lower() else f"{label} {version}"
            ax.plot(g.angle_deg, g.energy_ratio, marker, color=colour, mfc="none", ms=5, label=label)
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set(xlabel="impact angle from the wall normal (deg)", title=f"{tangential} friction, mu = {MU:g}")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("kinetic energy after / before")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_grazing(out_dir: Path, *, runs=RUNS, angles=ANGLES, n: float = N, say=print) -> list[str]:
    """The sweep in every engine of `runs`: grazing.csv and grazing.png in out_dir; returns the gains found."""
    out_dir.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame(sweep_rows(runs, angles, n=n, say=say), columns=list(COLUMNS))
    table.to_csv(out_dir / "grazing.csv", index=False)
    figure(table, out_dir / "grazing.png")
    found = gains(table)
    say("grazing: " + ("; ".join(found) if found else "no engine gains energy") + f"; written to {out_dir}")
    return found
