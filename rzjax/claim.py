"""One run per folder: a process claims its run folder before it writes anything there.

The claim is an exclusive ``flock`` on ``<folder>/.rzjax-claim``, a file opened with
``O_NOFOLLOW`` (a link planted under its name is refused, never followed). Two processes that
start at the same instant both open the same file, and the kernel gives the lock to exactly one;
the other is refused at once with ``FolderClaimedError``, naming the process that holds it (the
file holds its pid, host and start time). The kernel drops the lock when the holder exits,
however it ends (``kill -9`` and crashes included), so a claim is never stale: a later run takes
it, and says so when the last holder ended without releasing it. A run releases its claim when
it ends; within one process a folder claimed twice is the same claim (a notebook that reruns a
cell after an error is not refused by its own earlier run).

Locks need a file system that honours ``flock`` between the processes that share it: local
disks do, and NFS v4 does for processes on different hosts only through its lock service.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import time

from rzjax.errors import UserError

CLAIM_FILE = ".rzjax-claim"

__all__ = ["CLAIM_FILE", "Claim", "FolderClaimedError", "claim", "held"]


class FolderClaimedError(UserError):
    """Another running process holds the folder's claim."""


class Claim:
    """This process's claim on ``folder`` (``release()`` it, or let the process end)."""

    def __init__(self, folder: str, fd: int, stale: str | None):
        self.folder = folder
        self._fd: int | None = fd
        self.stale = stale  # who held the claim last and ended without releasing it, if anyone

    @property
    def active(self) -> bool:
        """Whether the claim is still held."""
        return self._fd is not None

    def release(self) -> None:
        """Give the folder up (idempotent); its claim file is emptied, not removed."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        _HELD.pop(self.folder, None)
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)  # released in order: the next run reads no stale holder
        os.close(fd)  # closing drops the lock

    def __enter__(self) -> Claim:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


_HELD: dict[str, Claim] = {}  # folder (real path) -> this process's claim on it


def held(folder: str) -> Claim | None:
    """This process's claim on ``folder``, if it holds one."""
    return _HELD.get(os.path.realpath(folder))


def _holder(fd: int) -> str:
    try:
        text = os.pread(fd, 200, 0).decode(errors="replace").split()
    except OSError:
        text = []
    if len(text) >= 2:
        return f"pid {text[0]} on {text[1]}" + (f", since {' '.join(text[2:])}" if text[2:] else "")
    return _NO_PID


_NO_PID = "a process that has not written its pid yet"


def _holder_when_written(fd: int, wait_s: float = 2.0) -> str:
    # The holder writes its record right after taking the lock; a loser that arrives in between
    # waits briefly so that its message can name the process that won.
    deadline = time.monotonic() + wait_s
    who = _holder(fd)
    while who == _NO_PID and time.monotonic() < deadline:
        time.sleep(0.02)
        who = _holder(fd)
    return who


def claim(folder: str) -> Claim:
    """Claim ``folder`` (made if missing) for this process; ``FolderClaimedError`` if another
    running process holds it."""
    folder = os.path.realpath(folder)
    if folder in _HELD:
        return _HELD[folder]
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, CLAIM_FILE)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as e:
        if os.path.islink(path) or (os.path.lexists(path) and not os.path.isfile(path)):
            kind = "a link" if os.path.islink(path) else "not a plain file"
            raise UserError(f"cannot claim {folder}: {path} is {kind}; remove it") from e
        raise  # e.g. no permission: the caller names the folder
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        who = _holder_when_written(fd)
        os.close(fd)
        raise FolderClaimedError(f"{folder} is in use by another run ({who}); wait for it to "
                                 "end, or write this run to another folder") from None
    except OSError as e:
        os.close(fd)
        raise UserError(f"cannot lock {path} ({e.strerror}); this file system does not support "
                        "the locks that keep two runs out of one folder: use a local disk") from e
    previous = os.pread(fd, 200, 0).decode(errors="replace").strip()
    stale = _holder(fd) if previous else None
    record = f"{os.getpid()} {socket.gethostname()} {time.strftime('%Y-%m-%d %H:%M:%S')}\n"
    os.ftruncate(fd, 0)
    os.pwrite(fd, record.encode(), 0)
    _HELD[folder] = result = Claim(folder, fd, stale)
    return result
