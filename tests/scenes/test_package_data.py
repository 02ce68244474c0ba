"""The studies find their scenes as package data (granval.scenes), so they work from an installed wheel, not only
from a checkout: every scene file is shipped, `scene_path` finds each, and no module reaches above its folder."""
import fnmatch
import re
import tomllib
from pathlib import Path

from granval import schema
from granval.studies import accuracy, bench
from granval.scenes import scene_path

ROOT = Path(__file__).parents[2]
CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_scene_file_is_package_data_and_found():
    assert CONFIG["package-dir"]["granval.scenes"] == "scenes" and "granval.scenes" in CONFIG["packages"]
    patterns = CONFIG["package-data"]["granval.scenes"]
    files = [p for p in (ROOT / "scenes").iterdir() if p.is_file() and p.suffix != ".py"]
    assert {"channel_smooth.toml", "bench_bed.toml", "README.md"} <= {p.name for p in files}
    for path in files:
        assert any(fnmatch.fnmatch(path.name, pattern) for pattern in patterns), f"{path.name} is not shipped"
        assert scene_path(path.name).read_bytes() == path.read_bytes()
    assert bench.BENCH_SCENE.name == "bench_bed.toml" and bench.BENCH_SCENE.is_file()
    assert accuracy.CHANNEL.name == "channel_smooth.toml" and accuracy.CHANNEL.is_file()
    assert schema.README.name == "README.md" and schema.README.is_file()


def test_no_module_finds_files_above_its_own_folder():
    """`HERE.parent` or `__file__` ... `.parent.parent` only exist in a checkout; an installed package has no
    scenes/ beside it."""
    above = re.compile(r"HERE\.parent|__file__\)(\.resolve\(\))?\.parent\.parent")
    for folder in CONFIG["package-dir"].values():
        for path in (ROOT / folder).glob("*.py"):
            assert not above.search(path.read_text()), f"{folder}/{path.name} looks above its folder"
