"""Run a scene in LIGGGHTS and convert its dump into the same H5MD trajectory the Numba engine writes.

`run_liggghts(scene, out)` renders the scene into a scratch folder, runs `liggghts -in explicit.in` there
(for K > 1 ranks under the MPI launcher: `launcher_command`, mpirun by default, srun in a cluster allocation;
the deck's `processors` grid balances the particles over the ranks, render.processor_grid), streams the step
count to a progress bar, and on success converts the dump frame by frame with `granval.trajectory.TrajectoryWriter`.
A failed run raises `LiggghtsError` with the ERROR line of LIGGGHTS and leaves no trajectory behind (the scratch
folder is kept for inspection).

Resuming (the Numba engine's checkpoints, for LIGGGHTS): with a checkpoint cadence the run lives in RUN.h5.liggghts/
next to the output and runs in segments, a LIGGGHTS restart file after each (explicit.in). Killed, it leaves
restart.STEP and the dump parts frames.START.dump; the same command again continues from the last restart
(`read_restart`), writing a new dump part, and the parts are spliced at the restart steps. A changed scene, other
ranks or another cadence start over (granval-resume.json says what the folder holds), as does --fresh.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from granval import external
from granval.claim import claimed
from granval.external import COLUMNS, NOMINAL_RATE, RESUME_FILE, segment_frames, wrap  # noqa: F401 (its names)
from granval.scene import Scene

from .render import LiggghtsError, render_scene

INSTALL_HINT = "apt-get install -y --no-install-recommends liggghts"


def find_liggghts() -> str:
    """Path of the `liggghts` binary; LiggghtsError with the install command when it is missing."""
    path = shutil.which("liggghts")
    if path is None:
        raise LiggghtsError(f"the LIGGGHTS binary `liggghts` is not on PATH; install it with `{INSTALL_HINT}` "
                            "(run `apt-get update` first)")
    return path


def restart_folder(out) -> Path:
    """Where a resumable LIGGGHTS run keeps its deck, restart files and dump parts: RUN.h5.liggghts/."""
    return external.restart_folder(out, "liggghts")


LAUNCHER_SETTING = "GRANVAL_MPI_LAUNCHER"
DEFAULT_LAUNCHER = "mpirun --allow-run-as-root -np {ranks}"
LAUNCHER_EXAMPLES = "e.g. 'mpirun -np {ranks}' or, inside a cluster allocation, 'srun -n {ranks}'"


def launcher_command(ranks: int, template: str | None = None) -> list[str]:
    """The words that start `ranks` MPI ranks: the template `--launcher`, else $GRANVAL_MPI_LAUNCHER, else
    DEFAULT_LAUNCHER, with {ranks} replaced by the rank count; LiggghtsError (one line naming the setting) for a
    template without {ranks}, with other fields or unbalanced quotes, or whose program is not found."""
    return external.launcher_words(LiggghtsError, ranks, template, LAUNCHER_SETTING, DEFAULT_LAUNCHER,
                                   LAUNCHER_EXAMPLES, dict,
                                   lambda program: " (apt-get install -y openmpi-bin)" if program == "mpirun" else "")


def _version(line: str) -> str:
    if not line.startswith("LIGGGHTS (Version"):
        return ""
    return line.strip()[len("LIGGGHTS ("):].split(",")[0].replace("Version ", "")


ENGINE = external.Engine(name="LIGGGHTS", key="liggghts", error=LiggghtsError, find_binary=find_liggghts,
                         launcher_command=launcher_command, version=_version,
                         own_attrs=lambda rendered: dict(liggghts_tangential=rendered.tangential))


def read_dump_frames(path: Path, n: int, stop: int | None = None):
    """Yield (step, columns (n, 13) float array) per frame of a `dump custom` file sorted by id, up to (not
    including) step `stop`."""
    return external.read_dump_frames(path, n, stop, LiggghtsError)


def run_liggghts(scene: Scene, out, *, progress: bool = True, scene_path: str = "", ranks: int = 1,
                 keep_folder=None, checkpoint_frames: int | None = None, checkpoint_seconds: float | None = None,
                 resume: bool = False, say=print, attrs: dict | None = None, launcher: str | None = None) -> dict:
    """Run `scene` in LIGGGHTS and write an H5MD trajectory to `out`; returns run metadata (the arguments and
    metadata: `granval.external.run_external`).
    The run claims `out` first (`granval.claim`): a second writer of it, and of `restart_folder(out)`, is refused
    with ClaimError before anything is rendered.
    """
    with claimed(out):
        return _run_claimed(scene, Path(out), progress=progress, scene_path=scene_path, ranks=ranks,
                            keep_folder=keep_folder, checkpoint_frames=checkpoint_frames,
                            checkpoint_seconds=checkpoint_seconds, resume=resume, say=say, attrs=attrs,
                            launcher=launcher)


def _run_claimed(scene: Scene, out: Path, **options) -> dict:
    """run_liggghts' work, under the claim on `out` (render_scene looked up here, where a test replaces it)."""
    return external.run_external(ENGINE, render_scene, scene, out, **options)
