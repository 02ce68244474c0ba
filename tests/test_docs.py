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
