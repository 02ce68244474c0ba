"""Files that are read back are never trusted: checksums of what was written, and damaged files moved aside.

Checkpoints, settled beds and the frame log carry a digest of their arrays; a reader recomputes it. A file
that fails (cut short by a full disk, a bit flipped, another scene's file under the same name) is renamed to
`NAME.corrupt` with a one-line warning, and the work it would have saved is redone.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np


class DamagedFile(ValueError):
    """A file that cannot be trusted: unreadable, structurally wrong, or its checksum does not match."""


class DamagedFileWarning(UserWarning):
    """A damaged file was moved aside and its work is redone."""


def digest(*arrays) -> str:
    """SHA-256 of arrays: dtype, shape and bytes of each, in order."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def move_aside(path: Path) -> Path:
    """Rename a damaged file to NAME.corrupt (replacing an older one) and return the new name."""
    path = Path(path)
    corrupt = path.with_name(path.name + ".corrupt")
    os.replace(path, corrupt)
    return corrupt


def set_aside(path: Path, reason: str, redo: str):
    """Move a damaged file aside with a one-line warning saying why and what is redone."""
    corrupt = move_aside(path)
    warnings.warn(f"{path} is damaged ({reason}); moved aside to {corrupt.name}; {redo}", DamagedFileWarning,
                  stacklevel=3)


def partial_name(path, *, keep_suffix: bool = False, per_process: bool = False) -> Path:
    """Where `path` is written before it is renamed into place: NAME.partial; NAME.partial.EXT with `keep_suffix`
    (for writers that pick the format from the suffix: savefig, a browser's PDF); NAME.PID.partial with
    `per_process` (for files several processes may write at once: each renames a whole file of its own)."""
    path = Path(path)
    if per_process:
        return path.with_name(f"{path.name}.{os.getpid()}.partial")
    if keep_suffix:
        return path.with_name(f"{path.stem}.partial{path.suffix}")
    return path.with_name(path.name + ".partial")


def remove_with_partials(path):
    """Remove `path` and the per-process partials of it (`partial_name`) left by writers that no longer run: a
    process killed while writing never renames its NAME.PID.partial into place. A live writer's is kept."""
    path = Path(path)
    path.unlink(missing_ok=True)
    for partial in path.parent.glob(path.name + ".*.partial"):
        pid = partial.name[len(path.name) + 1:-len(".partial")]
        if pid.isdigit() and not _running(int(pid)):
            partial.unlink(missing_ok=True)


def _running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it runs, as another user
        return True
    return True


@contextmanager
def written_whole(path, *, keep_suffix: bool = False, per_process: bool = False):
    """Yield a partial name next to `path` (`partial_name`) that is renamed onto `path` when the block ends, and
    removed if it fails: a full disk or a file-size limit leaves no half-written file and the earlier `path`
    untouched. The one write-then-rename of the project (the rename is atomic on POSIX). A shared partial name
    is claimed for the block (`granval.claim`: another process writing `path` is refused, ClaimError, before the
    partial is touched); `per_process` partials need no claim, each writer renaming a whole file of its own."""
    from granval.claim import claimed
    path = Path(path)
    partial = partial_name(path, keep_suffix=keep_suffix, per_process=per_process)
    with claimed(*(() if per_process else (path,))):
        try:
            yield partial
            os.replace(partial, path)
        except BaseException:
            partial.unlink(missing_ok=True)
            raise


def check_room(path: Path, needed: float):
    """OSError (ENOSPC or EFBIG, naming `path`) before a file of about `needed` bytes is begun that the disk or
    the file-size limit could not take: HDF5 failing a write mid-file is not a clean error, this is."""
    import errno
    import resource
    path = Path(path)
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY and needed > limit:
        raise OSError(errno.EFBIG, f"File too large: about {needed:.3g} bytes needed, the file-size limit is "
                                   f"{limit} bytes", str(path))
    free = shutil.disk_usage(path.parent).free
    if needed > free:
        raise OSError(errno.ENOSPC, f"No space left on device: about {needed:.3g} bytes needed, {free} free",
                      str(path))
