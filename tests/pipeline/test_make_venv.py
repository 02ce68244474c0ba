"""make main, test and demo work inside the project's own virtual environment, whatever python3 is (a PEP 668
system Python only creates it); the install is done once per pyproject.toml."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from appendix_ci import clean_env

ROOT = Path(__file__).parents[2]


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
    (venv / "bin" / "granval").write_text(f'#!/bin/sh\nexec {sys.executable} -m granval.cli "$@"\n')
    (venv / "bin" / "granval").chmod(0o755)
    checksum = subprocess.run(["cksum", str(ROOT / "pyproject.toml")], capture_output=True, text=True).stdout.split()[0]
    (venv / f".installed-{checksum}").touch()
    assert make("-q", f"VENV={venv}", "install").returncode == 0          # up to date: nothing to redo
    (venv / f".installed-{checksum}").rename(venv / ".installed-0")      # another pyproject.toml: install again
    assert make("-q", f"VENV={venv}", "install").returncode != 0
    (venv / ".installed-0").rename(venv / f".installed-{checksum}")
    for target, command in (("demo", f"{venv}/bin/granval run scenes/bounce.toml"),
                            ("test", f"{venv}/bin/python -m pytest -q"),
                            ("bench", f"{venv}/bin/granval bench")):
        lines = make("-n", f"VENV={venv}", f"RUNS={tmp_path / 'runs'}", target).stdout.splitlines()
        assert any(line.strip().startswith(command) or command in line for line in lines), (target, lines)
        assert not [line for line in lines if line.strip().startswith(("granval ", "python ", "pip "))]


FAKE_PYTHON = """#!/bin/sh
# `python3 -m venv DIR` makes a stand-in venv: its python is the test's, its pip install writes bin/granval
[ "$1 $2" = "-m venv" ] || exec {python} "$@"
mkdir -p "$3/bin"
cat > "$3/bin/python" <<'END'
#!/bin/sh
if [ "$1 $2" = "-m pip" ]; then
  printf '#!/bin/sh\\nexec {python} -m granval.cli "$@"\\n' > "$(dirname "$0")/granval" && chmod +x "$(dirname "$0")/granval"
  exit 0
fi
exec {python} "$@"
END
chmod +x "$3/bin/python"
"""


def fresh_copy(tmp_path):
    """The project's files as a fresh clone has them (tracked and not ignored): no .venv, no runs."""
    names = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                           capture_output=True, check=True).stdout.decode().split("\0")
    clone = tmp_path / "clone"
    for name in filter(None, names):
        if (ROOT / name).is_file():
            (clone / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, clone / name)
    return clone


def test_a_fresh_clone_installs_before_the_first_granval_call_of_make_report(tmp_path):
    """make report PRESET=ci in a clone without .venv: the venv and the install come before any granval command
    (the matrix's makefile and every bed, run and statistic), so the README's command works as it stands."""
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    clone = fresh_copy(tmp_path)
    assert not (clone / ".venv").exists()
    python = tmp_path / "python3"
    python.write_text(FAKE_PYTHON.format(python=sys.executable))
    python.chmod(0o755)
    done = subprocess.run(["make", "-C", str(clone), "-n", "report", "PRESET=ci", f"PYTHON={python}"],
                          capture_output=True, text=True, env=clean_env(), timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    install = next(k for k, line in enumerate(lines) if "-m pip install" in line)
    assert f"{python} -m venv .venv" in "\n".join(lines[:install])
    granval = [k for k, line in enumerate(lines) if ".venv/bin/granval " in line]
    assert granval and install < granval[0], lines[:granval[0] + 1]
    assert any(" run scenes/channel_smooth.toml" in lines[k] for k in granval)
