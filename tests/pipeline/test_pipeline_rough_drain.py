"""`make publish` drains the rough channel's hopper first where the preset has a `<preset>-rough` drain
(scenes/hopper_drain.toml [presets.flow-rough]) and copies it beside the report; a preset without one does not."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from appendix_ci import clean_env

ROOT = Path(__file__).parents[2]


def planned(tmp_path, preset: str) -> str:
    cmd = ["make", "-n", "-C", str(ROOT), f"RUNS={tmp_path / 'runs'}", f"PRESET={preset}", f"VENV_PYTHON={sys.executable}",
           f"GRANVAL={sys.executable} -m granval.cli", "publish"]
    return subprocess.run(cmd, capture_output=True, text=True, env=clean_env(), check=True, timeout=300).stdout


def test_publish_drains_the_rough_hopper_where_the_preset_has_one(tmp_path):
    if shutil.which("make") is None:
        pytest.fail("make is not installed")
    flow = planned(tmp_path, "flow")
    assert "hopper_drain.toml --preset flow-rough --engine numba" in flow
    assert f"drain {tmp_path}/runs/flow/hopper_drain-rough.numba.h5" in flow
    assert "hopper-drain-rough-flow.$f" in flow or "hopper-drain-rough-flow" in flow
    quick = planned(tmp_path, "quick")
    assert "hopper_drain.toml --preset quick --engine numba" in quick and "-rough" not in quick
