"""The report's Verification section: granval verify's impact tests (Chung & Ooi 2011, tests 1-6) against the
linear model's closed forms, both engines (docs/verification-benchmarks.md). Self-contained: one folder in, HTML out."""
from __future__ import annotations

import base64
import html
from pathlib import Path

import pandas as pd

from granval.studies.verify import check, normal_tolerance, tolerance


def _figure(path: Path, caption: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return (f'<figure><img alt="{html.escape(path.stem)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def section(folder: str | Path | None) -> str:
    """HTML of the Verification section from a `granval verify --out-dir` folder (a note when it is missing)."""
    head = "<h2>Verification</h2>"
    folder = Path(folder) if folder else None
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
    normal_rows = "".join(
        f"<tr><td class=l>{r.test}</td><td class=l>{html.escape(r.geometry)}</td><td>{r.e:g}</td>"
        f"<td>{r.e_measured:.5f}</td><td>{r.contact_time:.6e}</td><td>{r.contact_time_closed:.6e}</td>"
        f"<td>{abs(r.contact_time / r.contact_time_closed - 1):.1e}</td></tr>" for r in normal.itertuples())
    n = float(oblique.N.iloc[0])
    verdict = ("Every impact sits on its closed form within its tolerance." if not bad else
               f"{len(bad)} points are off their closed form: " + "; ".join(html.escape(b) for b in bad[:5]))
    parts = [
        head,
        "<p>Single impacts with exact answers for the linear spring-dashpot with a Coulomb cap: normal impacts "
        "(Chung &amp; Ooi tests 1-3: restitution and the contact time of Eq. 17 with its ln&sup2;e term) and "
        "oblique impacts (tests 4-6: constant speed over the incidence angle, constant normal speed over the "
        "tangential speed, and with initial spin), sphere-wall and sphere-sphere, for the history spring "
        "(&kappa; = 2/7) and static friction, e = 1. &Psi; = &kappa; V<sub>c</sub> / (&mu; V<sub>n</sub>) is the "
        "normalised sliding speed of the contact point, &chi; = &kappa; R&omega; / (&mu; V<sub>n</sub>) the spin. "
        "Lines: closed forms (di Maio &amp; di Renzo 2004); points: the Numba engine with the paper's and with "
        "LIGGGHTS' laws, and LIGGGHTS (open markers: test 6, with spin).</p>",
        f"<p class=verdict>{verdict}</p>",
        "<table><tr><th class=l>engine</th><th class=l>laws</th><th class=l>friction</th><th class=l>impact</th>"
        "<th>points</th><th>max |&Psi;<sub>2</sub> error|</th><th>max |&chi;<sub>2</sub> error|</th>"
        f"<th>tolerance (N = {n:g})</th></tr>" + "".join(rows) + "</table>",
        "<table><tr><th class=l>test</th><th class=l>impact</th><th>e</th><th>e measured</th><th>t<sub>c</sub> (s)"
        "</th><th>Eq. 17</th><th>relative error</th></tr>" + normal_rows + "</table>",
        f"<p class=note>Tolerances from N: 8/N in &Psi; (O(1/N) at the stick-slip kinks), +0.02 for lever arms "
        f"R &minus; d/2; {normal_tolerance(n):.1e} relative for t<sub>c</sub> and e (3/N&sup2;).</p>",
    ]
    captions = {"history": "history spring", "static": "static friction (Eq. 16)"}
    for path in sorted(folder.glob("verify-*.png")):
        _, geometry, tangential = path.stem.split("-")
        parts.append(_figure(path, f"{'Sphere-wall' if geometry == 'wall' else 'Sphere-sphere'} impacts, "
                                   f"{captions.get(tangential, tangential)}: Psi2 (left) and the spin change "
                                   "(right) against Psi1; lines closed form, points both engines."))
    return "\n".join(parts)
