"""The paper's protocol (granval.protocol, above the engines; Section 2.4): settle with the slit closed, detect
rest, save the bed, open the slit.

The settled bed is computed once, by the Numba engine (`settling`), and saved as a state file (`bed`) keyed by what
it depends on (`key.state_key`: the scene as it settles and the code that settles it); every run that starts from
it (Numba or LIGGGHTS) loads the same particles, so both engines start from identical states. A scene whose
[settle] names cut_from takes that scene's bed cut at a height (`cut`), itself reused or settled. This module opens
it: `prepare` (settle once or reuse the saved bed), `settle_to` and `open_settled` (the make pipeline's named beds).
"""
from __future__ import annotations

from pathlib import Path

from granval.integrity import DamagedFile, set_aside
from granval.overrides import with_bed
from granval.protocol.bed import check_bed, load_state, save_state, settled_state_path
from granval.protocol.cut import cut_bed, parent_of
from granval.protocol.key import state_key
from granval.protocol.settling import check_at_rest, settle
from granval.scene import Scene, SceneError


def bed_attrs(info: dict) -> dict:
    """What a run records of the bed it started from (H5MD run attributes): the settled bed's facts."""
    keys = ("settled_time", "settled_max_speed", "settled_at_rest", "allow_moving_bed", "settled_cut_parent_key",
            "settled_cut_below_y")
    return {key: info[key] for key in keys if key in info}


def _opened(scene: Scene, path: Path, allow_moving: bool) -> tuple[Scene, dict]:
    """The scene with its particles replaced by the bed saved at `path`, slit open (no [settle] stage left);
    refused (MovingBed) if that bed is not at rest, unless `allow_moving`."""
    state = load_state(path)
    check_at_rest(scene, state, allow_moving=allow_moving, where=str(path))
    opened = with_bed(scene, state)
    info = dict(settled_state=str(path), settled_time=float(state["time"]),
                settled_max_speed=float(state["max_speed"]), settled_at_rest=bool(state["rested"]),
                allow_moving_bed=bool(allow_moving))
    if "cut_below_y" in state["attrs"]:     # a bed cut from another scene's: which bed, and where
        info.update(settled_cut_parent_key=state["attrs"]["cut_parent_key"],
                    settled_cut_below_y=float(state["attrs"]["cut_below_y"]))
    return opened, info


def prepare(scene: Scene, state_folder: Path, *, progress: bool = False, log=print,
            allow_moving: bool = False) -> tuple[Scene, dict]:
    """The scene a run starts from: opened after settling (reusing a saved bed) if it has a [settle] stage.

    A bed not at rest by the cap is kept in the folder (a second try with `allow_moving` reuses it) and refused.
    """
    if scene.settle is None:
        return scene, {}
    path = _saved(scene, Path(state_folder), progress=progress, log=log, allow_moving=allow_moving)
    return _opened(scene, path, allow_moving)


def _saved(scene: Scene, folder: Path, *, progress: bool, log, allow_moving: bool) -> Path:
    """The scene's bed in `folder` under its key: reused if it reads back whole, else made (`_made`) and saved."""
    path = settled_state_path(scene, folder)
    if path.exists():
        try:
            check_bed(scene, path)
            log(f"settled bed: reusing {path}")
        except DamagedFile as err:
            set_aside(path, str(err).removeprefix(f"{path}: "), "settling the bed again")
    if not path.exists():
        state = _made(scene, folder, progress=progress, log=log, allow_moving=allow_moving)
        save_state(path, state, _bed_facts(scene, state))
        log(f"settled bed: {'at rest' if state['rested'] else 'NOT at rest'} after {state['time']:.3f} s "
            f"(fastest particle {state['max_speed']:.2e} m/s; {state.get('quenches', 0)} quenches), saved to {path}")
    return path


def _made(scene: Scene, folder: Path, *, progress: bool, log, allow_moving: bool) -> dict:
    """The scene's bed settled: from its own particles, or cut from its parent's bed (reused from `folder` by its
    key, or settled there first; refused if not at rest, unless `allow_moving`) and settled from the cut."""
    s = scene.settle
    if s.cut_from is None:
        log(f"settling the bed (until at rest, at most {s.duration:g} s) ...")
        return settle(scene, progress=progress)
    parent = parent_of(scene)
    parent_path = _saved(parent, folder, progress=progress, log=log, allow_moving=allow_moving)
    parent_state = load_state(parent_path)
    check_at_rest(parent, parent_state, allow_moving=allow_moving, where=str(parent_path))
    start = cut_bed(scene, parent, parent_state)
    kept = int((~start["fixed"]).sum())
    log(f"cutting {parent_path} at y = {s.cut_below_y:g} m: {kept} of {int((~parent_state['fixed']).sum())} free "
        f"beads kept; settling them (until at rest, at most {s.duration:g} s) ...")
    state = settle(scene, progress=progress, start=start)
    state["cut"] = dict(cut_parent=str(parent_path), cut_parent_key=parent_state["attrs"].get("key", ""),
                        cut_below_y=float(s.cut_below_y), cut_kept=kept)
    return state


def _bed_facts(scene: Scene, state: dict) -> dict:
    """What a saved bed's file says of itself: its scene, preset and key (and, cut, where from)."""
    return dict(scene=scene.text, preset=scene.preset, key=state_key(scene), **state.get("cut", {}))


def settle_to(scene: Scene, path: Path, *, progress: bool = False, allow_moving: bool = False,
              states: Path | None = None, log=print) -> dict:
    """Settle the bed and save it under an explicit name (the make pipeline's target), keyed like `prepare`'s; a
    bed cut from another scene's finds (or settles) that one in `states` (default: states/ beside `path`).

    A bed not at rest by the cap is refused (MovingBed) and not written, unless `allow_moving`.
    """
    path = Path(path)
    folder = Path(states) if states is not None else path.parent / "states"
    state = _made(scene, folder, progress=progress, log=log, allow_moving=allow_moving)
    check_at_rest(scene, state, allow_moving=allow_moving, where=str(scene.source or path))
    save_state(path, state, _bed_facts(scene, state))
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
