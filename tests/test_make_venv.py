"""make main, test and demo work inside the project's own virtual environment, whatever python3 is (a PEP 668
system Python only creates it); the install is done once per pyproject.toml."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from appendix_ci import clean_env

ROOT = Path(__file__).parent.parent


def make(*args):
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    return subprocess.run(["make", "-C", str(ROOT), *args], capture_output=True, text=True, env=clean_env(),
                          timeout=60)


def test_a_missing_venv_is_made_by_python3_and_granval_installed_into_it(tmp_path):
    venv = tmp_path / "v"
    plan = make("-n", "PYTHON=/usr/bin/python3", f"VENV={venv}", "install").stdout
    assert f"/usr/bin/python3 -m venv {venv}" in plan
    assert "apt-get install -y -qq --no-install-recommends python3-venv" in plan   # where venv's pip is missing
    assert f"{venv}/bin/python -m pip install -q -e '.[test]'" in plan


def test_an_installed_venv_is_not_installed_again_and_every_command_runs_in_it(tmp_path):
    venv = tmp_path / "v"
    (venv / "bin").mkdir(parents=True)
    os.symlink(sys.executable, venv / "bin" / "python")
    checksum = subprocess.run(["cksum", str(ROOT / "pyproject.toml")], capture_output=True, text=True).stdout.split()[0]
    (venv / f".installed-{checksum}").touch()
    assert make("-q", f"VENV={venv}", "install").returncode == 0          # up to date: nothing to redo
    (venv / f".installed-{checksum}").rename(venv / ".installed-0")      # another pyproject.toml: install again
    assert make("-q", f"VENV={venv}", "install").returncode != 0
    (venv / ".installed-0").rename(venv / f".installed-{checksum}")
    for target, command in (("demo", f"{venv}/bin/granval run scenes/bounce.toml"),
                            ("test", f"{venv}/bin/python -m pytest -q"),
                            ("bench", f"{venv}/bin/granval bench")):
        lines = make("-n", f"VENV={venv}", target).stdout.splitlines()
        assert any(line.strip().startswith(command) or command in line for line in lines), (target, lines)
        assert not [line for line in lines if line.strip().startswith(("granval ", "python ", "pip "))]
