import os
import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from granval.scene import parse_scene  # noqa: E402
from granval.solver.engine import run_scene  # noqa: E402
from granval.trajectory import read_trajectory  # noqa: E402


@pytest.fixture
def run_numba(tmp_path):
    """Run scene text with the Numba engine; returns the trajectory read back from its H5MD file."""
    counter = iter(range(10 ** 6))

    def run(text: str):
        out = tmp_path / f"run{next(counter)}.h5"
        run_scene(parse_scene(text), out, progress=False)
        return read_trajectory(out)
    return run


LIGGGHTS_INSTALL = "apt-get install -y --no-install-recommends liggghts"


@pytest.fixture
def liggghts():
    """LIGGGHTS must be there in CI (fail, never skip); locally a missing binary skips with the install line."""
    return require_liggghts()


def require_liggghts():
    """The `liggghts` fixture's check, for fixtures of a wider scope (module-scoped runs of both engines)."""
    path = shutil.which("liggghts")
    if path is None:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but `liggghts` is not on PATH; install it with `{LIGGGHTS_INSTALL}`")
        pytest.skip(f"`liggghts` is not installed ({LIGGGHTS_INSTALL})")
    return path


# The heavy session-wide builds go first, each test file as one unit: with `pytest -n 2` (make test) a file's
# module fixtures are built once, on one worker, and every file that uses the ci matrix of the Appendix A pipeline
# (appendix_ci.py, about 10 minutes to build) runs on the worker that built it.
HEAVY_FIRST = ("appendix-ci", "test_curtain_make.py", "test_scenes_ci_runs.py")


def pytest_collection_modifyitems(config, items):
    shared = {item.path.name for item in items if "appendix_ci" in item.fixturenames}
    group = {id(item): "appendix-ci" if item.path.name in shared else item.path.name for item in items}
    first = {name: rank for rank, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: first.get(group[id(item)], len(first)))   # stable: the files' own order otherwise
    for item in items:
        item.add_marker(pytest.mark.xdist_group(group[id(item)]))
