"""The paper's protocol (granval.protocol, above the engines; Section 2.4): settle with the slit closed, detect
rest, save the bed, open the slit.

The settled bed is computed once, by the Numba engine (`settling`), and saved as a state file (`bed`) keyed by what
it depends on (`key.state_key`: the scene as it settles and the code that settles it); every run that starts from
it (Numba or LIGGGHTS) loads the same particles, so both engines start from identical states. This module opens
it: `prepare` (settle once or reuse the saved bed), `settle_to` and `open_settled` (the make pipeline's named beds).
"""
from __future__ import annotations

from pathlib import Path

from granval.integrity import DamagedFile, set_aside
from granval.overrides import with_bed
from granval.protocol.bed import check_bed, load_state, save_state, settled_state_path
from granval.protocol.key import state_key
from granval.protocol.settling import check_at_rest, settle
from granval.scene import Scene, SceneError


def bed_attrs(info: dict) -> dict:
    """What a run records of the bed it started from (H5MD run attributes): the settled bed's facts."""
    keys = ("settled_time", "settled_max_speed", "settled_at_rest", "allow_moving_bed")
    return {key: info[key] for key in keys if key in info}


def _opened(scene: Scene, path: Path, allow_moving: bool) -> tuple[Scene, dict]:
    """The scene with its particles replaced by the bed saved at `path`, slit open (no [settle] stage left);
    refused (MovingBed) if that bed is not at rest, unless `allow_moving`."""
    state = load_state(path)
    check_at_rest(scene, state, allow_moving=allow_moving, where=str(path))
    opened = with_bed(scene, state)
    return opened, dict(settled_state=str(path), settled_time=float(state["time"]),
                        settled_max_speed=float(state["max_speed"]), settled_at_rest=bool(state["rested"]),
                        allow_moving_bed=bool(allow_moving))


def prepare(scene: Scene, state_folder: Path, *, progress: bool = False, log=print,
            allow_moving: bool = False) -> tuple[Scene, dict]:
    """The scene a run starts from: opened after settling (reusing a saved bed) if it has a [settle] stage.

    A bed not at rest by the cap is kept in the folder (a second try with `allow_moving` reuses it) and refused.
    """
    if scene.settle is None:
        return scene, {}
    path = settled_state_path(scene, state_folder)
    if path.exists():
        try:
            check_bed(scene, path)
            log(f"settled bed: reusing {path}")
        except DamagedFile as err:
            set_aside(path, str(err).removeprefix(f"{path}: "), "settling the bed again")
    if not path.exists():
        log(f"settling the bed (until at rest, at most {scene.settle.duration:g} s) ...")
        state = settle(scene, progress=progress)
        save_state(path, state, dict(scene=scene.text, preset=scene.preset, key=state_key(scene)))
        log(f"settled bed: {'at rest' if state['rested'] else 'NOT at rest'} after {state['time']:.3f} s "
            f"(fastest particle {state['max_speed']:.2e} m/s; {state.get('quenches', 0)} quenches), saved to {path}")
    return _opened(scene, path, allow_moving)


def settle_to(scene: Scene, path: Path, *, progress: bool = False, allow_moving: bool = False) -> dict:
    """Settle the bed and save it under an explicit name (the make pipeline's target), keyed like `prepare`'s.

    A bed not at rest by the cap is refused (MovingBed) and not written, unless `allow_moving`.
    """
    state = settle(scene, progress=progress)
    check_at_rest(scene, state, allow_moving=allow_moving, where=str(scene.source or path))
    save_state(Path(path), state, dict(scene=scene.text, preset=scene.preset, key=state_key(scene)))
    return state


def open_settled(scene: Scene, path: Path, *, allow_moving: bool = False) -> tuple[Scene, dict]:
    """The scene opened from a bed saved by `settle_to`; refused if the bed was settled from another scene, or is
    not at rest (unless `allow_moving`)."""
    try:
        key = load_state(path)["attrs"].get("key", "")
    except DamagedFile as err:
        raise SceneError(f"--settled {err}; settle it again: granval settle") from None
    # beds saved by `prepare` before they carried their key have it in their name (settled_state_path)
    key = key or path.name.removesuffix(".settled.h5").rsplit("-", 1)[-1]
    if key != state_key(scene):
        raise SceneError(f"{path}: this settled bed belongs to another scene, preset or solver version "
                         "(settle it again: granval settle)")
    try:
        check_bed(scene, path)
    except DamagedFile as err:
        raise SceneError(f"--settled {err}; settle it again: granval settle") from None
    return _opened(scene, path, allow_moving)
