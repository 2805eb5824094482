"""One process per run directory: an exclusive ``fcntl.flock`` on ``DIR/.lock``.

The lock is taken before anything else is written into the directory and held for the
life of the process (`release_all` at the end of a command; `hold` for a block). The
operating system drops it when the holder dies, even by ``SIGKILL``, so a crashed run
never blocks the next one. The holder writes its pid into the lock file; a second
process is refused with `RunLocked`, naming the directory and that pid, and writes
nothing. Taking a lock this process already holds nests (a study locks its directory,
then each of its cells).
"""

from __future__ import annotations

import fcntl
import os
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

#: The lock file inside a run directory (the directory counts as empty with only it).
LOCKFILE = ".lock"


class RunLocked(RuntimeError):
    """Another process holds the run directory."""


#: Run directories this process holds: resolved path -> (lock file descriptor, depth).
_held: dict[Path, tuple[int, int]] = {}


def holder(folder: Path) -> str:
    """The pid written in ``folder``'s lock file, or ``"unknown"``."""
    try:
        text = (Path(folder) / LOCKFILE).read_text().strip()
    except OSError:
        return "unknown"
    return text if text.isdigit() else "unknown"


def check_free(folder: Path) -> None:
    """Raise `RunLocked` when another process holds ``folder`` (nothing is written)."""
    folder = Path(folder)
    if folder.resolve() in _held:
        return
    try:
        fd = os.open(folder / LOCKFILE, os.O_RDONLY)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        raise _locked(folder) from None
    finally:
        os.close(fd)


def held_elsewhere(folders: Iterable[Path]) -> dict[Path, str]:
    """The ``folders`` another process holds, each with its holder's pid (`holder`).

    Args:
        folders: run directories (missing ones are free).

    Returns:
        Folder -> pid (or ``"unknown"``), for those held; nothing is written.
    """
    held = {}
    for folder in folders:
        try:
            check_free(folder)
        except RunLocked:
            held[Path(folder)] = holder(folder)
    return held


def wait_free(folders: Iterable[Path], seconds: float, poll: float = 0.2) -> dict[Path, str]:
    """Wait up to ``seconds`` until no other process holds any of ``folders`` (a worker
    of a driver that was just killed ends within a second).

    Args:
        folders: run directories.
        seconds: the longest wait.
        poll: seconds between two looks.

    Returns:
        The folders still held after the wait, with their holders' pids (`held_elsewhere`):
        empty when every one is free.
    """
    folders = list(folders)
    deadline = time.monotonic() + seconds
    held = held_elsewhere(folders)
    while held and time.monotonic() < deadline:
        time.sleep(poll)
        held = held_elsewhere(held)
    return held


def _locked(folder: Path) -> RunLocked:
    return RunLocked(
        f"{folder} is in use by another runner process (pid {holder(folder)}); "
        "wait for it to end or use another --out"
    )


def acquire(folder: Path) -> None:
    """Hold ``folder`` (created if missing) until `release`; `RunLocked` if taken."""
    folder = Path(folder)
    key = folder.resolve()
    if key in _held:
        fd, depth = _held[key]
        _held[key] = (fd, depth + 1)
        return
    fd = _open(folder / LOCKFILE, folder)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise _locked(folder) from None
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
    except BaseException:
        os.close(fd)
        raise
    _held[key] = (fd, 1)


def release(folder: Path) -> None:
    """Undo one `acquire` of ``folder``; the last one drops the lock."""
    key = Path(folder).resolve()
    fd, depth = _held[key]
    if depth > 1:
        _held[key] = (fd, depth - 1)
        return
    del _held[key]
    os.close(fd)


def release_all() -> None:
    """Drop every lock this process holds (the end of a command)."""
    for key in list(_held):
        os.close(_held.pop(key)[0])


@contextmanager
def hold(folder: Path) -> Iterator[Path]:
    """`acquire` ``folder`` for the ``with`` block."""
    acquire(folder)
    try:
        yield Path(folder)
    finally:
        release(folder)


def _open(path: Path, folder: Path) -> int:
    """The lock file, opened without changing it when it exists (a second process
    then writes nothing)."""
    try:
        return os.open(path, os.O_RDWR)
    except FileNotFoundError:
        folder.mkdir(parents=True, exist_ok=True)
        return os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
