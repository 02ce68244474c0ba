"""One writer per output: a process claims an output's name before it starts the work that writes it.

The claim is NAME.lock beside the output, held with an exclusive `flock` and naming its holder (PID, host, since
when). A second writer of the same name is refused at once (`ClaimError`, one line naming the holder), so no two
processes share the output's scratch files (NAME.partial, NAME.frames, NAME.checkpoint, NAME.liggghts/). The
kernel drops the lock when its holder exits, however it exits: a claim left by a killed process is stale and the
next writer takes it over. Claims nest within a process (the command line claims `--out`, the engine's writer
claims it again): the inner claim is the outer one. The lock file is removed on release; a taker checks that the
file it locked is still the one under the name, so a claim released at that moment is never held twice.
"""
from __future__ import annotations

import errno
import fcntl
import os
import socket
import threading
import time
from contextlib import contextmanager
from pathlib import Path

_held: dict[Path, list] = {}        # resolved lock path -> [fd, depth, pid of the holder]
_guard = threading.Lock()


class ClaimError(OSError):
    """Another live process holds the claim on an output (errno EBUSY); the message names it in one line."""

    def __init__(self, output: Path, holder: str, lock: Path):
        super().__init__(errno.EBUSY, f"{output} is being written by {holder} (its claim: {lock}); wait for it "
                                      f"to finish or write another file", str(output))
        self.output, self.holder, self.lock = Path(output), holder, Path(lock)

    def __str__(self):
        return self.strerror


def lock_path(output) -> Path:
    """NAME.lock beside NAME: where the claim on NAME is held."""
    output = Path(output)
    return output.with_name(output.name + ".lock")


def _key(output) -> Path:
    lock = lock_path(output)
    return lock.parent.resolve() / lock.name


def holder_of(output) -> str | None:
    """Who holds the claim on `output` ('PID 123 on host h since 02:10:11 UTC'), None when no live process does."""
    lock = lock_path(output)
    try:
        fd = os.open(lock, os.O_RDONLY)
    except FileNotFoundError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _describe(fd)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _describe(fd: int) -> str:
    """The holder as the lock file we failed to lock names it (read through our descriptor: the same file even if
    the holder has released it and its name since); a holder that has not written its name yet is waited for."""
    fields: dict = {}
    for _ in range(50):
        try:
            text = os.pread(fd, 4096, 0).decode(errors="replace").strip()
        except OSError:
            text = ""
        fields = dict(part.split("=", 1) for part in text.split() if "=" in part)
        if "pid" in fields and not _gone(fields):
            break
        time.sleep(0.002)     # not written yet, or still the name of a stale holder the new one is replacing
    if "pid" not in fields:
        return "another process (its lock file names no holder yet)"
    since = f" since {fields['since']} UTC" if "since" in fields else ""
    return f"PID {fields['pid']} on host {fields.get('host', '?')}{since}"


def _gone(fields: dict) -> bool:
    """Whether the holder a lock file names is a process of this host that no longer runs."""
    if fields.get("host") != socket.gethostname() or not fields.get("pid", "").isdigit():
        return False
    try:
        os.kill(int(fields["pid"]), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def acquire(output) -> None:
    """Claim `output` for this process (ClaimError if a live process holds it); nested claims count up."""
    key = _key(output)
    with _guard:
        _forget_inherited()
        if key in _held:
            _held[key][1] += 1
            return
        key.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(key, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _describe(fd)
                os.close(fd)
                raise ClaimError(Path(output), holder, lock_path(output)) from None
            except BaseException:
                os.close(fd)
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(key).st_ino
            except FileNotFoundError:     # released and removed between our open and our lock
                same = False
            if same:
                break
            os.close(fd)                  # we locked a removed file: take the name again
        since = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime())
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid={os.getpid()} host={socket.gethostname()} since={since}\n".encode(), 0)
        _held[key] = [fd, 1, os.getpid()]


def _forget_inherited():
    """A forked child inherits its parent's table of claims, not the claims: it holds none of them (its copies of
    the descriptors are closed; the parent's lock stays, being the parent's open file)."""
    for key, entry in list(_held.items()):
        if entry[2] != os.getpid():
            del _held[key]
            os.close(entry[0])


def release(output) -> None:
    """Give back one level of this process's claim on `output`; the last removes the lock file and unlocks."""
    key = _key(output)
    with _guard:
        _forget_inherited()
        entry = _held.get(key)
        if entry is None:
            return
        entry[1] -= 1
        if entry[1] > 0:
            return
        del _held[key]
        fd = entry[0]
        try:
            os.unlink(key)                # while still locked: a taker that opened it re-checks the name
        except FileNotFoundError:
            pass
        finally:
            os.close(fd)                  # (closing drops the flock)


def holds(output) -> bool:
    """Whether this process holds the claim on `output`."""
    entry = _held.get(_key(output))
    return entry is not None and entry[2] == os.getpid()


@contextmanager
def claimed(*outputs, where_writable: bool = False):
    """Hold the claims on `outputs` for the block (all or none: a refused one gives back those taken). With
    `where_writable`, an output whose lock file cannot be made (its folder under a file, not writable) is left
    unclaimed: the command refuses it in its own words, and its writer would claim it again."""
    taken = []
    try:
        for output in outputs:
            try:
                acquire(output)
            except ClaimError:
                raise
            except OSError:
                if not where_writable:
                    raise
                continue
            taken.append(output)
        yield
    finally:
        for output in reversed(taken):
            release(output)
