"""Which code made a file: the git commit of granval's checkout, recorded in every run (`code_commit`) and stated
by every report, so a report whose runs span several commits says which."""
from __future__ import annotations

import subprocess
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@lru_cache(maxsize=None)
def code_revision(folder: str = str(ROOT)) -> str:
    """The short commit of the checkout `folder` lies in, '+changes' where its tracked files differ from it, or
    'unknown' outside a git checkout (an installed wheel) or without git."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True,
                              cwd=folder, timeout=10)
        if head.returncode != 0 or not head.stdout.strip():
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, cwd=folder, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head.stdout.strip() + ("+changes" if dirty else "")
