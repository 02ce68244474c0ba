"""RUN_LAUNCHER: every run's and every settling's command in the Makefile starts with it (empty by default), so a
cluster fans them out (`make -j64 publish RUN_LAUNCHER="srun -n1 -c16"`); a fake launcher records its calls."""
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from appendix_ci import clean_env
from test_pipeline_make import TINY

ROOT = Path(__file__).parents[2]
GRANVAL = f"{sys.executable} -m granval.cli"
STARTS = re.compile(r"granval\.cli (run|settle) ")    # a run's or a settling's command, as make prints it

LAUNCHER = """#!/bin/sh
# records its argv as one line, then runs it
echo "$*" >> {log}
exec "$@"
"""


def make(*args, timeout=300):
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    return subprocess.run(["make", "-C", str(ROOT), f"VENV_PYTHON={sys.executable}", f"GRANVAL={GRANVAL}", *args],
                          capture_output=True, text=True, env=clean_env(), timeout=timeout)


def launcher(tmp_path):
    log = tmp_path / "calls.txt"
    path = tmp_path / "launch"
    path.write_text(LAUNCHER.format(log=log))
    path.chmod(0o755)
    return path, log


@pytest.mark.parametrize("goal", ["appendix-a", "curtain", "rose-tanaka", "hopper-drain", "demo"])
def test_every_run_and_settle_command_starts_with_the_launcher(tmp_path, goal):
    path, _ = launcher(tmp_path)
    done = make("-n", goal, "PRESET=ci", f"RUNS={tmp_path / 'runs'}", f"BUILD={tmp_path / 'build'}",
                f"RUN_LAUNCHER={path}")
    assert done.returncode == 0, done.stderr[-2000:]
    commands = [line.strip() for line in done.stdout.splitlines() if STARTS.search(line)]
    assert commands, done.stdout[-2000:]
    assert [c for c in commands if not c.startswith(f"{path} {GRANVAL} ")] == []
    plain = make("-n", goal, "PRESET=ci", f"RUNS={tmp_path / 'runs'}", f"BUILD={tmp_path / 'build'}")
    assert [line.strip() for line in plain.stdout.splitlines() if STARTS.search(line)][0].startswith(GRANVAL)


@pytest.mark.slow
def test_a_fake_launcher_is_called_once_per_settling_and_run(tmp_path):
    """A tiny bed and two runs from it through the real Makefile: three calls recorded, each a granval command."""
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    (scenes / "channel_smooth.toml").write_text((ROOT / "scenes/channel_smooth.toml").read_text()
                                                + TINY.format(x_hi=0.025))
    path, log = launcher(tmp_path)
    runs = tmp_path / "runs" / "tiny"
    targets = [str(runs / f"channel_smooth.r1.{tag}.h5") for tag in ("numba-static", "numba-history")]
    done = make("-j2", "PRESET=tiny", f"RUNS={tmp_path / 'runs'}", f"SCENES={scenes}", f"RUN_LAUNCHER={path}",
                *targets, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    calls = log.read_text().splitlines()
    assert len(calls) == 3, calls
    assert sum(call.startswith(f"{GRANVAL} settle ") for call in calls) == 1
    assert sorted(call.split("--out ")[1].split()[0] for call in calls if call.startswith(f"{GRANVAL} run ")) \
        == sorted(targets)
    assert all(Path(t).exists() for t in targets)
