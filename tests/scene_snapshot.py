"""A fingerprint of every field of a parsed Scene, and the parses the schema rewrite must keep
(tests/data/scene_snapshot.json, written once by `python tests/scene_snapshot.py` with the parser of before the
rewrite: the scene texts of that day with each of their presets and a second replica, and the fuzzer's base scene)."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import tomllib
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
SNAPSHOT = HERE / "data" / "scene_snapshot.json"


def fingerprint(value, path: str = "", out: dict | None = None) -> dict:
    """path -> 'type:value' for every compared dataclass field, arrays as dtype, shape and SHA-256 of the bytes."""
    out = {} if out is None else out
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            if f.compare:
                fingerprint(getattr(value, f.name), f"{path}.{f.name}" if path else f.name, out)
    elif isinstance(value, tuple):
        out[path] = f"tuple[{len(value)}]"
        for k, item in enumerate(value):
            fingerprint(item, f"{path}[{k}]", out)
    elif isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        out[path] = f"ndarray:{a.dtype}{a.shape}:{hashlib.sha256(a.tobytes()).hexdigest()[:20]}"
    else:
        out[path] = f"{type(value).__name__}:{value!r}"
    return out


def cases(texts: dict[str, str]):
    """(name, text, preset, seed_offset) of every scene text, preset and, with a [sample], a second replica."""
    for name, text in texts.items():
        data = tomllib.loads(text)
        for preset in [None, *sorted(data.get("presets", {}))]:
            for offset in (0, 1) if "sample" in data else (0,):
                yield name, text, preset, offset


def main():
    from granval.scene import parse_scene
    sys.path.insert(0, str(HERE))
    from test_robust_input import BASE, to_toml
    texts = {p.name: p.read_text() for p in sorted((HERE.parent / "scenes").glob("*.toml"))}
    texts["fuzz_base.toml"] = to_toml(BASE)
    parses = [dict(name=name, preset=preset, seed_offset=offset,
                   fields=fingerprint(parse_scene(text, name, preset, seed_offset=offset)))
              for name, text, preset, offset in cases(texts)]
    SNAPSHOT.write_text(json.dumps(dict(texts=texts, parses=parses), indent=0, sort_keys=True) + "\n")
    print(f"{SNAPSHOT}: {len(parses)} parses of {len(texts)} scene texts")


if __name__ == "__main__":
    main()
