"""Every subcommand's --help prints (argparse expands each help string with %: a stray one breaks the whole list)."""
import contextlib
import io

import pytest

from granval.cli import main


def _help(argv) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 0
    return out.getvalue()


def test_every_subcommand_prints_its_help():
    top = _help(["--help"])
    names = top.split("{", 1)[1].split("}", 1)[0].split(",")
    assert {"plan", "run", "settle", "stats", "matrix", "claims"} <= set(names)
    for name in names:
        assert name in _help([name, "--help"]).splitlines()[0]
