"""Run a scene in LAMMPS and convert its dump into the same H5MD trajectory the other engines write.

`run_lammps(scene, out)` renders the scene into a scratch folder, runs `lmp -in explicit.in` there (for K > 1
ranks under the MPI launcher: `launcher_command`, the mpiexec installed beside `lmp` by default, srun in a
cluster allocation; the deck's `processors` grid balances the particles over the ranks), streams the step count
to a progress bar, and on success converts the dump frame by frame with `granval.trajectory.TrajectoryWriter`.
A failed run raises `LammpsError` with the ERROR line of LAMMPS and leaves no trajectory behind (the scratch
folder is kept for inspection).

Resuming: with a checkpoint cadence the run lives in RUN.h5.lammps/ next to the output and runs in segments, a
LAMMPS restart file after each (explicit.in). Killed, it leaves
restart.STEP and the dump parts frames.START.dump; the same command again continues from the last restart
(`read_restart`), writing a new dump part, and the parts are spliced at the restart steps. A changed scene, other
ranks or another cadence start over (granval-resume.json says what the folder holds), as does --fresh.
"""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from granval import external
from granval.external import COLUMNS, NOMINAL_RATE, RESUME_FILE, segment_frames, wrap  # noqa: F401 (its names)
from granval.scene import Scene

from .render import LammpsError, render_scene

INSTALL_HINT = "python -m pip install lammps mpich (make install does it)"


def find_lmp() -> str:
    """Path of LAMMPS' `lmp` (the `lammps` wheel's entry point): beside this Python first (a virtual environment's
    bin/, on PATH or not), then PATH; LammpsError with the install command when it is missing."""
    beside = Path(sys.executable).parent / "lmp"
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    path = shutil.which("lmp")
    if path is None:
        raise LammpsError(f"the LAMMPS binary `lmp` is neither beside {sys.executable} nor on PATH; install it "
                          f"with `{INSTALL_HINT}`")
    return path


def restart_folder(out) -> Path:
    """Where a resumable LAMMPS run keeps its deck, restart files and dump parts: RUN.h5.lammps/."""
    return external.restart_folder(out, "lammps")


LAUNCHER_SETTING = "GRANVAL_MPI_LAUNCHER"
# the mpiexec of the mpich wheel, installed beside lmp ({bin}: that folder): the MPI the wheel's lmp is linked to
DEFAULT_LAUNCHER = "{bin}/mpiexec -n {ranks}"
LAUNCHER_EXAMPLES = ("e.g. 'mpiexec -n {ranks}' (the MPICH that lmp is linked to) or, in a cluster allocation, "
                     "'srun -n {ranks}'")


def launcher_command(ranks: int, template: str | None = None) -> list[str]:
    """The words that start `ranks` MPI ranks: the template `--launcher`, else $GRANVAL_MPI_LAUNCHER, else
    DEFAULT_LAUNCHER, with {ranks} replaced by the rank count (and {bin} by lmp's folder); LammpsError (one line
    naming the setting) for a template without {ranks}, with other fields or unbalanced quotes, or whose program
    is not found."""
    return external.launcher_words(LammpsError, ranks, template, LAUNCHER_SETTING, DEFAULT_LAUNCHER,
                                   LAUNCHER_EXAMPLES, lambda: dict(bin=str(Path(find_lmp()).parent)),
                                   lambda program: " (python -m pip install mpich)" if program.endswith("mpiexec")
                                   else "")


def _version(line: str) -> str:
    if not line.startswith("LAMMPS ("):
        return ""
    return line.strip()[len("LAMMPS ("):].rstrip(")")


ENGINE = external.Engine(name="LAMMPS", key="lammps", error=LammpsError, find_binary=find_lmp,
                         launcher_command=launcher_command, version=_version,
                         own_attrs=lambda rendered: dict(lammps_pair_style=rendered.pair_style))


def run_lammps(scene: Scene, out, *, progress: bool = True, scene_path: str = "", ranks: int = 1,
                 keep_folder=None, checkpoint_frames: int | None = None, checkpoint_seconds: float | None = None,
                 resume: bool = False, say=print, attrs: dict | None = None, launcher: str | None = None) -> dict:
    """Run `scene` in LAMMPS and write an H5MD trajectory to `out`; returns run metadata (the arguments and
    metadata: `granval.external.run_external`).
    """
    return external.run_external(ENGINE, render_scene, scene, Path(out), progress=progress, scene_path=scene_path,
                                 ranks=ranks, keep_folder=keep_folder, checkpoint_frames=checkpoint_frames,
                                 checkpoint_seconds=checkpoint_seconds, resume=resume, say=say, attrs=attrs,
                                 launcher=launcher)
