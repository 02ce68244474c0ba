"""Every run records the commit of the code that wrote it (granval/provenance.py: `code_commit`), and a report
states its runs' commits beside its own: a published pipeline may span several."""
import re
import subprocess

import numpy as np

from granval.provenance import ROOT, code_revision
from granval.reports.html import provenance
from granval.trajectory import read_trajectory
from synthetic import write_motion


def test_the_checkout_gives_its_commit_and_a_folder_outside_git_unknown(tmp_path):
    head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True,
                          cwd=ROOT).stdout.strip()
    assert re.fullmatch(r"[0-9a-f]{12}(\+changes)?", code_revision())
    assert code_revision().startswith(head)
    assert code_revision(str(tmp_path)) == "unknown"


def test_a_run_records_its_commit_and_the_report_counts_the_runs_per_commit(tmp_path):
    out = write_motion(tmp_path / "run.h5", np.array([0.0, 0.1]), np.zeros((2, 1, 3)), radius=[1e-3])
    assert read_trajectory(out).attrs["code_commit"] == code_revision()
    stats = [(("c", 1, "t"), dict(info=dict(code_commit="aaaaaaaaaaaa", run_seconds=1.0))),
             (("c", 2, "t"), dict(info=dict(code_commit="aaaaaaaaaaaa", run_seconds=1.0))),
             (("c", 3, "t"), dict(info=dict(run_seconds=1.0)))]
    line = provenance(stats)
    assert "(the runs: aaaaaaaaaaaa (2), not recorded (1))" in line
