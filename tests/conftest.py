import os
import shutil
import sys
from pathlib import Path

import pytest

# tests/ mirrors the package's folders (tests/solver/, tests/comparison/, ...); the shared helpers live in tests/
# itself (scene_text.py, synthetic.py, appendix_ci.py, ...), and a test file may import another's helpers by its
# module name (each test file's name is unique), wherever it lives
TESTS = Path(__file__).parent
sys.path[:0] = [str(TESTS)] + sorted(str(p) for p in TESTS.iterdir()
                                     if p.is_dir() and p.name not in ("data", "__pycache__"))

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


# The slow tier: `make test` runs every test, `make test-fast` (pytest -m "not slow", pyproject's marker) leaves out
# the tests that build a pipeline through make or run whole scenes: those that use one of these fixtures, every test
# of these files, those named here (FILE::TEST, or FILE::TEST[ID] for one case), and those marked
# @pytest.mark.slow in their own file.
SLOW_FIXTURES = {
    None: ("appendix_ci",                        # the ci matrix of the Appendix A pipeline, built through make
           "ci_runs"),                           # every paper scene's ci preset, settled and run in both engines
    "test_curtain_make.py": ("curtain",),        # make curtain PRESET=ci
    "test_pipeline_make.py": ("pipeline",),      # the tiny pipeline through make
    "test_robust_resume.py": ("reference",),     # a run, then runs killed and resumed from it
    "test_stats_from_scene.py": ("hopper",),     # a ci hopper run
}
SLOW_FILES = (
    "test_liggghts_resume.py",                   # LIGGGHTS runs killed and resumed
    "test_solver_startup.py",                    # kernel sets compiled cold in fresh processes
    "test_bench.py",                             # granval bench --quick in every engine, with a cold compile
    "test_solver_objectivity.py",                # a quarter turn stepped from Python: 47,000 kernel calls a case
)
SLOW_TESTS = (
    "test_pipeline_matrix.py::test_a_held_out_case_added_to_the_matrix_file_alone_is_run_compared_and_reported",
    "test_verify.py::test_cli_writes_curves_and_figures",   # granval verify whole, every engine
    # a cold compile in a fresh process, by design (an empty kernel or Numba cache)
    "test_protocol_rest.py::test_run_time_excludes_the_jit_compile",
    "test_solver_neighbours.py::test_a_first_build_compiles_each_function_once",
    "test_guards_pairs.py::test_the_guard_compiles_no_list_builder",
    # long runs, in fresh processes or through make
    "test_plan_cost.py::test_the_plan_is_within_2x_of_a_run_of_4_beads_and_of_10000",   # granval bench and 10,000 beads
    "test_plan_cost.py::test_make_paper_prints_the_cost_first",                        # make paper-plan
    "test_plan_cost.py::test_granval_run_says_when_it_runs_far_off_its_plan",          # a run past its first minute
    "test_solver_conservation.py::test_one_and_two_threads_give_the_same_bits",        # 1,331 beads, two processes
    "test_solver_springs_parallel.py::test_threaded_springs_are_written_and_the_same_on_one_and_two_threads",
    "test_robust_stability.py::test_elastic_bouncing_bed_keeps_kinetic_plus_potential_energy",
    "test_lammps_runner.py::test_two_ranks_under_the_default_launcher",                # LAMMPS under mpiexec
    "test_robust_damaged.py::test_stats_on_a_damaged_trajectory_is_one_line",          # a run, then granval stats
    "test_robust_damaged.py::test_a_bed_that_cannot_be_written_is_one_line_and_leaves_nothing",
    "test_robust_input.py::test_liggghts_failing",                                     # LIGGGHTS runs that fail
    # one case each stays in the fast tier: the first command, the bad scenes but the one that runs
    "test_robust_headers.py::test_a_damaged_header_in_a_run_is_one_line_from_every_command[stats-json]",
    "test_robust_headers.py::test_a_damaged_header_in_a_run_is_one_line_from_every_command[snapshot]",
    "test_robust_headers.py::test_a_damaged_header_in_a_run_is_one_line_from_every_command[drain]",
    "test_robust_input.py::test_bad_scenes_through_the_cli_exit_2_with_one_line[mutations5-pass through]",
)


def is_slow(item) -> bool:
    name = item.path.name
    fixtures = SLOW_FIXTURES[None] + SLOW_FIXTURES.get(name, ())
    return (name in SLOW_FILES or {f"{name}::{item.originalname}", f"{name}::{item.name}"} & set(SLOW_TESTS)
            or any(f in item.fixturenames for f in fixtures))


def pytest_collection_modifyitems(config, items):
    for item in items:
        if is_slow(item):
            item.add_marker(pytest.mark.slow)
    files = {item.path.name for item in items}
    names = {f"{item.path.name}::{n}" for item in items for n in (item.originalname, item.name)}
    stale = [t for t in SLOW_TESTS if t.split("::")[0] in files and t not in names]
    if stale:   # a renamed test would otherwise leave the slow tier silently
        raise pytest.UsageError(f"tests/conftest.py names slow tests that do not exist: {stale}")
    shared = {item.path.name for item in items if "appendix_ci" in item.fixturenames}
    group = {id(item): "appendix-ci" if item.path.name in shared else item.path.name for item in items}
    first = {name: rank for rank, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: first.get(group[id(item)], len(first)))   # stable: the files' own order otherwise
    for item in items:
        item.add_marker(pytest.mark.xdist_group(group[id(item)]))
