"""The report's Verification section: granval verify's impact tests (Chung & Ooi 2011, tests 1-6) against the
linear model's closed forms in every engine, each peer beside the Numba engine running its documented laws, and the
grazing wall-impact sweep in every engine, which names any engine that gains energy
(docs/verification-benchmarks.md). Self-contained: one folder in, HTML out."""
from __future__ import annotations

import base64
import html
from pathlib import Path

import pandas as pd

from granval.studies.grazing import gain_tolerance, gains, law_differences
from granval.studies.verify import (SAME_LAW_TOLERANCE, check, fault_line, normal_same_law, normal_tolerance,
                                    peer_faults, same_law, tolerance)

# the engines' columns, in this order (Numba with each peer's laws beside that peer)
COLUMNS = (("numba", "paper", "Numba, paper laws"), ("numba", "liggghts", "Numba, LIGGGHTS laws"),
           ("liggghts", "liggghts", "LIGGGHTS"), ("numba", "lammps", "Numba, LAMMPS laws"),
           ("lammps", "lammps", "LAMMPS"))


def _figure(path: Path, caption: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return (f'<figure><img alt="{html.escape(path.stem)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def grazing_part(folder: Path) -> str:
    """HTML of the grazing sweep (grazing.csv, grazing.png): which engine gains energy, by how much, its version;
    each peer against its own documented laws; the energy ratios per engine, model and angle."""
    table = pd.read_csv(folder / "grazing.csv")
    found = gains(table)
    n = float(table.N.iloc[0])
    angles = sorted(table.angle_deg.unique())
    verdict = ("<p class=verdict>Energy gained: " + "; ".join(html.escape(line) for line in found) + ".</p>"
               if found else
               f"<p class=verdict>No engine gains energy: every after/before is at most 1 + "
               f"{gain_tolerance(n):.1e} (largest {table.energy_ratio.max():.4f}).</p>")
    versions = "; ".join(f"{html.escape(e)}: {html.escape(str(v))}" for e, v in
                         table.groupby("engine", sort=False).engine_version.first().items())
    law_rows = "".join(
        f"<tr><td class=l>{html.escape(d['engine'])} {html.escape(str(d['version']))}</td>"
        f"<td class=l>{html.escape(d['tangential'])}</td><td>{d['largest']:.2e}</td><td>{d['angle_deg']:g}</td>"
        f"<td>{d['ratio']:.4f}</td><td>{d['ratio_numba']:.4f}</td></tr>" for d in law_differences(table))
    head_cells = "".join(f"<th>{a:g}&deg;</th>" for a in angles)
    ratio_rows = []
    for (engine, variant, tangential), g in table.groupby(["engine", "variant", "tangential"], sort=False):
        by = dict(zip(g.angle_deg, g.energy_ratio))
        # a gain in bold
        cells = "".join((f"<td><b>{by[a]:.4f}</b></td>" if by[a] > 1 + gain_tolerance(n) else f"<td>{by[a]:.4f}</td>")
                        if a in by else "<td>-</td>" for a in angles)
        ratio_rows.append(f"<tr><td class=l>{html.escape(engine)}</td><td class=l>{html.escape(variant)}</td>"
                          f"<td class=l>{html.escape(tangential)}</td>{cells}</tr>")
    row = table.iloc[0]
    parts = [
        "<h3>Grazing wall impacts: energy before and after</h3>",
        f"<p>One bead striking a flat wall at {row.speed:g} m/s, &mu; = {row.mu:g}, e = {row.e:g}, N = {n:g}, "
        f"60-85&deg; from the normal, history-free (static) and history friction: its kinetic energy "
        "(translational + rotational) after the impact over before. A wall at rest can give a bead no energy, so a "
        "ratio above 1 (beyond Verlet's 6/N&sup2;) is the engine's fault. Upstream LAMMPS pull request #5007 "
        "(merged May 2026, after the LAMMPS wheel used here was built) reports fix wall/gran hooke/history gaining "
        f"up to +34 % at &mu; = 0.5 near 76&deg;. Versions: {versions}.</p>",
        verdict,
        "<p>Each peer against the Numba engine running that peer's documented laws (the same variant): the "
        "largest difference of after/before over the angles. A difference beyond round-off is the peer not doing "
        "what its documentation says; LAMMPS' history wall scales its tangential spring by the contact radius "
        "(docs/lammps.md), so it keeps the bead's tangential speed (a wall nearly without friction) where its "
        "documented law takes energy out.</p>",
        "<table><tr><th class=l>peer</th><th class=l>friction</th><th>largest |&Delta; after/before|</th>"
        "<th>at (deg)</th><th>peer</th><th>Numba, same laws</th></tr>" + law_rows + "</table>",
        "<table><tr><th class=l>engine</th><th class=l>laws</th><th class=l>friction</th>" + head_cells + "</tr>"
        + "".join(ratio_rows) + "</table>",
    ]
    if (folder / "grazing.png").exists():
        parts.append(_figure(folder / "grazing.png", "Kinetic energy after / before against the impact angle, "
                                                      "one line per engine and laws; left static, right history "
                                                      "friction."))
    return "\n".join(parts)


def engines_table(oblique: pd.DataFrame) -> str:
    """Largest |Psi2 error| (|chi2 error|) per friction model and impact (rows) and engine with its laws (columns:
    every engine that ran, LAMMPS' among them)."""
    present = [c for c in COLUMNS if ((oblique.engine == c[0]) & (oblique.variant == c[1])).any()]
    head = "".join(f"<th>{html.escape(label)}</th>" for _, _, label in present)
    rows = []
    for (tangential, geometry), g in oblique.groupby(["tangential", "geometry"], sort=False):
        cells = []
        for engine, variant, _ in present:
            p = g[(g.engine == engine) & (g.variant == variant)]
            cells.append("<td>-</td>" if p.empty else
                         f"<td>{(p.psi2 - p.psi2_closed).abs().max():.4f} "
                         f"({(p.chi2 - p.chi2_closed).abs().max():.4f})</td>")
        rows.append(f"<tr><td class=l>{html.escape(tangential)}</td><td class=l>{html.escape(geometry)}</td>"
                    + "".join(cells) + "</tr>")
    return ("<table><tr><th class=l>friction</th><th class=l>impact</th>" + head + "</tr>" + "".join(rows)
            + "</table>")


def same_law_part(oblique: pd.DataFrame, normal: pd.DataFrame) -> str:
    """Each peer against the Numba engine running that peer's documented laws, impact by impact, and the peers'
    groups that are off their closed form where that law is on it (the peer not running its documented law)."""
    both = same_law(oblique)
    if both.empty:
        return ""
    normal_both = normal_same_law(normal)
    rows = []
    for (engine, tangential, geometry), g in both.groupby(["engine", "tangential", "geometry"], sort=False):
        rows.append(f"<tr><td class=l>{html.escape(engine)}</td><td class=l>{html.escape(tangential)}</td>"
                    f"<td class=l>{html.escape(geometry)}</td><td>{len(g)}</td><td>{g.law_difference.max():.1e}"
                    "</td></tr>")
    for (engine, geometry), g in (normal_both.groupby(["engine", "geometry"], sort=False)
                                  if not normal_both.empty else []):
        largest = max(g.contact_time_difference.max(), g.e_difference.max())
        rows.append(f"<tr><td class=l>{html.escape(engine)}</td><td class=l>normal (t<sub>c</sub>, e)</td>"
                    f"<td class=l>{html.escape(geometry)}</td><td>{len(g)}</td><td>{largest:.1e}</td></tr>")
    faults = peer_faults(oblique)
    verdict = ("<p class=verdict>Not the documented law: " + "; ".join(html.escape(fault_line(f)) for f in faults)
               + ". These points are named, not counted as off the closed form.</p>" if faults else
               "<p class=verdict>Every peer runs its documented law wherever that law is on its closed form.</p>")
    return ("<h3>Each peer against its own documented laws</h3>"
            "<p>The Numba engine runs each peer's laws as the peer documents them (variants \"liggghts\" and "
            "\"lammps\"); the peer and that variant on the same impacts: the largest difference of &Psi;<sub>2"
            "</sub> and &chi;<sub>2</sub> over max(1, |&Psi;<sub>1</sub>|), and of t<sub>c</sub> and e (relative), "
            f"against like for like's {SAME_LAW_TOLERANCE:g}. A peer off its closed form where the Numba engine "
            "running its documented law is on it, and apart from that law, does not run that law there.</p>"
            + verdict
            + "<table><tr><th class=l>peer</th><th class=l>friction</th><th class=l>impact</th><th>points</th>"
            "<th>largest difference</th></tr>" + "".join(rows) + "</table>")


def section(folder: str | Path | None) -> str:
    """HTML of the Verification section from a `granval verify --out-dir` folder (a note when it is missing)."""
    head = "<h2>Verification</h2>"
    folder = Path(folder) if folder else None
    if folder is not None and not (folder / "oblique.csv").exists() and (folder / "grazing.csv").exists():
        return head + grazing_part(folder)
    if folder is None or not (folder / "oblique.csv").exists():
        return head + "<p class=note>No verification run given (make verify writes reports/build/verify).</p>"
    oblique = pd.read_csv(folder / "oblique.csv", dtype={"test": str})
    normal = pd.read_csv(folder / "normal.csv", dtype={"test": str})
    bad = check(oblique, normal)
    rows = []
    for (engine, variant, tangential, geometry), g in oblique.groupby(["engine", "variant", "tangential",
                                                                       "geometry"], sort=False):
        err = (g.psi2 - g.psi2_closed).abs().max()
        spin = (g.chi2 - g.chi2_closed).abs().max()
        tol = tolerance(float(g.N.iloc[0]), variant, engine)
        rows.append(f"<tr><td class=l>{html.escape(engine)}</td><td class=l>{html.escape(variant)}</td>"
                    f"<td class=l>{html.escape(tangential)}</td><td class=l>{html.escape(geometry)}</td>"
                    f"<td>{len(g)}</td><td>{err:.4f}</td><td>{spin:.4f}</td><td>{tol:.3f}</td></tr>")
    if "engine" not in normal:     # a table written before the engines were named: the Numba engine's
        normal = normal.assign(engine="numba", variant="paper")
    normal_rows = "".join(
        f"<tr><td class=l>{html.escape(r.engine)} ({html.escape(r.variant)})</td><td class=l>{r.test}</td>"
        f"<td class=l>{html.escape(r.geometry)}</td><td>{r.e:g}</td>"
        f"<td>{r.e_measured:.5f}</td><td>{r.contact_time:.6e}</td><td>{r.contact_time_closed:.6e}</td>"
        f"<td>{abs(r.contact_time / r.contact_time_closed - 1):.1e}</td>"
        f"<td>{normal_tolerance(r.N, r.e, r.variant):.1e}</td></tr>" for r in normal.itertuples())
    n = float(oblique.N.iloc[0])
    named = " (the peers' groups named below aside: not their documented law)" if peer_faults(oblique) else ""
    verdict = (f"Every impact sits on its closed form within its tolerance{named}." if not bad else
               f"{len(bad)} points are off their closed form: " + "; ".join(html.escape(b) for b in bad[:5]))
    parts = [
        head,
        "<p>Single impacts with exact answers for the linear spring-dashpot with a Coulomb cap: normal impacts "
        "(Chung &amp; Ooi tests 1-3: restitution and the contact time of Eq. 17 with its ln&sup2;e term) and "
        "oblique impacts (tests 4-6: constant speed over the incidence angle, constant normal speed over the "
        "tangential speed, and with initial spin), sphere-wall and sphere-sphere, for the history spring "
        "(&kappa; = 2/7) and static friction, e = 1. &Psi; = &kappa; V<sub>c</sub> / (&mu; V<sub>n</sub>) is the "
        "normalised sliding speed of the contact point, &chi; = &kappa; R&omega; / (&mu; V<sub>n</sub>) the spin. "
        "Lines: closed forms (di Maio &amp; di Renzo 2004); points: the Numba engine with the paper's, LIGGGHTS' "
        "and LAMMPS' laws, LIGGGHTS and LAMMPS (open markers: test 6, with spin).</p>",
        f"<p class=verdict>{verdict}</p>",
        engines_table(oblique),
        same_law_part(oblique, normal),
        "<table><tr><th class=l>engine</th><th class=l>laws</th><th class=l>friction</th><th class=l>impact</th>"
        "<th>points</th><th>max |&Psi;<sub>2</sub> error|</th><th>max |&chi;<sub>2</sub> error|</th>"
        f"<th>tolerance (N = {n:g})</th></tr>" + "".join(rows) + "</table>",
        "<table><tr><th class=l>engine (laws)</th><th class=l>test</th><th class=l>impact</th><th>e</th>"
        "<th>e measured</th><th>t<sub>c</sub> (s)</th><th>Eq. 17</th><th>relative error</th><th>tolerance</th></tr>"
        + normal_rows + "</table>",
        f"<p class=note>Tolerances from N: 8/N in &Psi; (O(1/N) at the stick-slip kinks), +0.02 for lever arms "
        f"R &minus; d/2; {normal_tolerance(n):.1e} relative for t<sub>c</sub> (3/N&sup2;), plus |ln e|/2N for "
        "the laws whose dashpot sees Verlet's half-step velocity (LIGGGHTS', LAMMPS': the dashpot lags by dt/2 "
        "and shortens t<sub>c</sub> at first order); e within &minus;ln e (1 + 1/e)/N + 3/N&sup2;.</p>",
    ]
    captions = {"history": "history spring", "static": "static friction (Eq. 16)"}
    for path in sorted(folder.glob("verify-*.png")):
        _, geometry, tangential = path.stem.split("-")
        parts.append(_figure(path, f"{'Sphere-wall' if geometry == 'wall' else 'Sphere-sphere'} impacts, "
                                   f"{captions.get(tangential, tangential)}: Psi2 (left) and the spin change "
                                   "(right) against Psi1; lines closed form, points every engine."))
    if (folder / "grazing.csv").exists():
        parts.append(grazing_part(folder))
    return "\n".join(parts)
