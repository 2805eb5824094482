"""Worker processes that end with the process that started them.

A pool's worker (``runner sweep``, ``study``, ``benchmark``: `runner.grid.execute`) or a
forked evaluation child (`evaluate.run_episodes_parallel`) that outlived a driver killed
by SIGKILL would go on training and holding its run directory's lock, with nobody left
to collect its result. `die_with_parent`, called first thing in the child, ends it as
soon as its parent ends, however the parent ends.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

#: prctl's option that sends the calling process a signal when its parent ends (Linux).
PR_SET_PDEATHSIG = 1
#: Seconds between two looks at the parent, where no death signal can be set.
POLL_SECONDS = 0.25


def die_with_parent(parent: int) -> str:
    """End this process (SIGKILL, as the parent's own end may have been) when the process
    ``parent`` ends: Linux's parent-death signal (``prctl(PR_SET_PDEATHSIG)``), else a
    daemon thread that looks at `os.getppid` every `POLL_SECONDS`.

    The death signal fires when the thread that started this process ends: the process
    pools of this project start their workers from the thread that drives them.

    Args:
        parent: pid of the process this one must not outlive (read by the parent before
            it started this one: if it already ended, this process ends now).

    Returns:
        How the parent is watched: ``"prctl"`` or ``"thread"``.
    """
    how = "prctl" if _death_signal() else "thread"
    if how == "thread":
        watcher = threading.Thread(target=_watch, args=(parent,), name="die-with-parent")
        watcher.daemon = True
        watcher.start()
    if os.getppid() != parent:  # the parent ended before the signal was set
        os._exit(1)
    return how


def _death_signal() -> bool:
    """Ask Linux for SIGKILL when the parent ends; False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        return int(libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    """The fallback: end the process once its parent is no longer ``parent``."""
    while os.getppid() == parent:
        time.sleep(POLL_SECONDS)
    os._exit(1)
