"""The project stands alone: nothing refers to a folder outside it, and every docs/ page the code cites exists."""
import re
from pathlib import Path

ROOT = Path(__file__).parent.parent
FOLDERS = ("granval", "scenes", "solver", "liggghts_inputs", "protocol", "studies", "comparison", "reports", "cli",
           "tests", "docs", ".ci")
OUTSIDE = re.compile(r"(\.\./|/work/)" + "shared")   # spelled in two parts so this file does not match itself


def project_files():
    yield from (ROOT / name for name in ("README.md", "ARCHITECTURE.md", "Makefile", "pyproject.toml"))
    for folder in FOLDERS:
        yield from (p for p in (ROOT / folder).rglob("*") if p.is_file() and "__pycache__" not in p.parts
                    and p.suffix in ("", ".py", ".md", ".toml", ".in", ".txt"))


def test_no_file_refers_to_a_folder_outside_the_project():
    found = [f"{p.relative_to(ROOT)}:{n}" for p in project_files()
             for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1) if OUTSIDE.search(line)]
    assert not found, found


def test_every_cited_docs_page_exists_and_the_three_are_there():
    cited = {m for p in project_files() for m in re.findall(r"docs/([\w.-]+\.md)", p.read_text(errors="replace"))}
    assert {"verification.md", "liggghts.md", "performance.md"} <= cited
    missing = [name for name in cited if not (ROOT / "docs" / name).exists()]
    assert not missing, missing


LOG_SECTION = re.compile(r"\b[Ss]ession \d+|\bsessions? of 20\d\d|\bsessions \d+-\d+")


def test_no_file_cites_a_numbered_log_section_of_past_work():
    """The product speaks in the present tense: the history of the work is in git, not in the docs or the code."""
    found = [f"{p.relative_to(ROOT)}:{n}" for p in project_files()
             for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1) if LOG_SECTION.search(line)]
    assert not found, found


def test_the_readme_and_the_performance_note_stay_short():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 120
    assert "make main" in readme and "make test" in readme and "reports/published/appendix-a-flow.html" in readme
    assert len((ROOT / "docs/performance.md").read_text().splitlines()) <= 200
    assert "make main" in (ROOT / "Makefile").read_text().splitlines()[0]   # the Makefile names the same main job


PACKAGE_FOLDERS = ("granval", "scenes", "solver", "liggghts_inputs", "lammps_inputs", "protocol", "studies",
                   "comparison", "reports", "cli")
WHOLE_PROJECT = ("test_docs.py", "test_architecture_floors.py")   # tests of the whole house, in tests/ itself


def test_the_tests_mirror_the_package_and_every_cited_test_file_exists():
    """A test of a folder's code lives in tests/<folder>/ (tests/pipeline/: the make pipelines), each test file's
    name once (they import each other by it); every test file a file of the project names is there."""
    tests = sorted((ROOT / "tests").rglob("test_*.py"))
    places = {p.relative_to(ROOT / "tests").parent.as_posix() for p in tests}
    assert places <= {".", "pipeline", *PACKAGE_FOLDERS}, places
    assert sorted(p.name for p in tests if p.parent == ROOT / "tests") == sorted(WHOLE_PROJECT)
    names = [p.name for p in tests]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    cited = {m for p in project_files()
             for m in re.findall(r"\btests/[\w/]*test_\w+\.py", p.read_text(errors="replace"))}
    missing = sorted(c for c in cited if not (ROOT / c).exists())
    assert not missing, missing
