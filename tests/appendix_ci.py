"""The ci preset of the Appendix A pipeline, built with the real Makefile once per test session and reused: make
redoes nothing for targets another test already built."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from granval.matrix import load

ROOT = Path(__file__).parent.parent
# the Appendix A models and replicas, as the run matrix (granval/matrix.toml) gives them to the Makefile
MATRIX = load().tags


def clean_env():
    """The environment without a calling make's flags (`make test` runs pytest: its jobserver is not ours)."""
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MAKELEVEL", "MFLAGS", "MAKEOVERRIDES")}
    return dict(env, NUMBA_THREADING_LAYER="omp", NUMBA_NUM_THREADS="1")


@pytest.fixture(scope="session")
def appendix_ci(tmp_path_factory):
    """build(*names) makes runs/ci/<name> for each name (e.g. 'channel_smooth.numba-static.stats.json') and
    returns the runs/ci folder. Tests needing LIGGGHTS request the `liggghts` fixture before calling it."""
    base = tmp_path_factory.getbasetemp() / "appendix-ci"
    folder = base / "ci"

    def build(*names):
        cmd = ["make", "-C", str(ROOT), "-j2", f"RUNS={base}", "PRESET=ci", f"VENV_PYTHON={sys.executable}",
               f"GRANVAL={sys.executable} -m granval.cli", *(str(folder / n) for n in names)]
        done = subprocess.run(cmd, capture_output=True, text=True, env=clean_env(), timeout=3600)   # the whole ci matrix: ~10 min on 2 idle cores
        assert done.returncode == 0, f"make failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
        return folder
    return build


REPLICAS = load().replicas


def stats_names(case, tags=MATRIX, replicas=REPLICAS):
    return [f"{case}.r{k}.{tag}.stats.json" for k in replicas for tag in tags]
