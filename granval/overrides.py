"""Command-line overrides of a loaded scene (Appendix A: the friction-model and parameter comparisons).

Three kinds, applied at two moments of the settle-then-open protocol (`protocol.py`):
- replica (`with_replica`): another random packing of the same scene, an independent replica; applied BEFORE
  settling, like geometry.
- geometry (`with_angle`): the hopper angle alpha moves the plates, so the bed must settle again. It is applied
  BEFORE settling, so such a run gets its own bed (keyed by the scene as it settles: `protocol.state_key`).
- model (`with_model`): tangential model, law variant, mu, e. Settling uses the [settle] values, so every model shares the bed;
  they are applied AFTER opening.
Each override appends a TOML comment line `# overrides: ...` to scene.text; the text is stored with every
trajectory (attrs['scene']), so a run says what it was run with without a change to either engine's writer.
"""
from __future__ import annotations

import dataclasses
import re

from granval.generators import hopper_segments
from granval.scene import Scene, SceneError, Segment, parse_scene

TANGENTIAL = ("none", "static", "history")
VARIANTS = ("paper", "liggghts")


def note(scene: Scene, **items) -> Scene:
    """The scene with `# overrides: key=value ...` appended to its text (None values left out)."""
    words = " ".join(f"{key}={value}" for key, value in items.items() if value is not None)
    if not words:
        return scene
    text = scene.text if scene.text.endswith("\n") or not scene.text else scene.text + "\n"
    return dataclasses.replace(scene, text=text + f"# overrides: {words}\n")


def with_replica(scene: Scene, replica: int | None) -> Scene:
    """Independent replica `replica` (1, 2, ...) of the scene: the [sample] drawn with seed + replica - 1, so the
    bed settles from another random packing (replica 1 is the scene as written). Applied before settling
    (so each replica has its own bed: another packing is another key) and noted in the text."""
    if replica is None or replica == 1:
        return scene
    if not isinstance(replica, int) or replica < 1:
        raise SceneError(f"--replica {replica!r}: a replica is numbered 1, 2, ...")
    if "[sample]" not in scene.text:
        raise SceneError("--replica: the scene has no [sample] generator whose seed could change")
    from granval.scene import parse_scene
    again = parse_scene(scene.text, scene.source or "<scene>", scene.preset or None, seed_offset=replica - 1)
    again = dataclasses.replace(again, source=scene.source)
    return note(again, replica=replica)


def with_angle(scene: Scene, angle: float | None) -> Scene:
    """The hopper plates rebuilt at alpha = `angle` degrees over the hopper's own z_range (the plates are the
    scene's last two segments, granval.scene.build)."""
    if angle is None:
        return scene
    if scene.hopper is None:
        raise SceneError("--angle: the scene has no [hopper] whose angle could change")
    if not 0.0 < angle < 90.0:
        raise SceneError(f"--angle {angle!r}: alpha must lie in (0, 90) degrees")
    h = scene.hopper
    plates = tuple(Segment(corner=c, edge1=e1, edge2=e2)
                   for c, e1, e2 in hopper_segments(h.half_width, h.slit, angle, h.y, *h.z_range))
    opened = dataclasses.replace(scene, segments=scene.segments[:-2] + plates,
                                 hopper=dataclasses.replace(h, angle=float(angle)))
    return note(opened, angle=f"{angle:g}")


def with_model(scene: Scene, *, tangential: str | None = None, friction: float | None = None,
               restitution: float | None = None, variant: str | None = None, settled: str | None = None) -> Scene:
    """The scene with another tangential model, mu, e or law variant (and the settled bed it started from noted)."""
    if tangential is not None and tangential not in TANGENTIAL:
        raise SceneError(f"--tangential {tangential!r}: use one of {', '.join(TANGENTIAL)}")
    if variant is not None and variant not in VARIANTS:
        raise SceneError(f"--variant {variant!r}: use one of {', '.join(VARIANTS)}")
    if friction is not None and not friction >= 0.0:
        raise SceneError(f"--friction {friction!r}: mu must be >= 0")
    if restitution is not None and not 0.0 < restitution <= 1.0:
        raise SceneError(f"--restitution {restitution!r}: e must lie in (0, 1]")
    material = dataclasses.replace(
        scene.material,
        friction=scene.material.friction if friction is None else float(friction),
        restitution=scene.material.restitution if restitution is None else float(restitution))
    contact = dataclasses.replace(scene.contact, tangential=tangential or scene.contact.tangential,
                                  variant=variant or scene.contact.variant)
    changed = dataclasses.replace(scene, material=material, contact=contact)
    return note(changed, tangential=tangential, variant=variant, friction=None if friction is None else f"{friction:g}",
                restitution=None if restitution is None else f"{restitution:g}", settled=settled)


def overrides_of(text: str) -> dict:
    """The `# overrides: key=value ...` lines a run's scene text carries, merged."""
    found = {}
    for line in re.findall(r"^# overrides: (.*)$", text, flags=re.M):
        found.update(word.split("=", 1) for word in line.split() if "=" in word)
    return found


def scene_of_run(attrs: dict, preset: str | None = None) -> Scene | None:
    """The scene a run was made from: the text and preset stored in it, its geometry override (alpha) applied
    again, so walls, plates, slit, drag zone and [statistics] are those the engine ran with. None without a scene
    (synthetic trajectories)."""
    text = attrs.get("scene")
    if not text:
        return None
    scene = parse_scene(text, attrs.get("scene_path") or "<run>", preset or attrs.get("preset") or None)
    angle = overrides_of(text).get("angle")
    return with_angle(scene, float(angle)) if angle is not None else scene
