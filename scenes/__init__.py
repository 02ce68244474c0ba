"""The scene files as package data (granval.scenes): the paper's scenes, the bench bed and scenes/README.md ship
with granval, so the studies find them in a checkout and in an installed wheel alike (`scene_path`)."""
from importlib import resources
from pathlib import Path


def scene_path(name: str) -> Path:
    """The file `name` of this folder (e.g. "channel_smooth.toml") as a path on disk, wherever granval is installed."""
    return Path(str(resources.files(__name__).joinpath(name)))
