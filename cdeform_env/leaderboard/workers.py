"""Leaderboard worker processes that die with their parent.

A ``--jobs N`` run flies in a process pool. When its parent is killed (SIGKILL, the OOM killer,
a closed terminal), nothing tells the pool's workers, which would fly on as orphans. Each
worker therefore starts with :func:`die_with_parent`: on Linux the kernel sends it SIGKILL when
its parent exits (``prctl(PR_SET_PDEATHSIG)``), and on every platform a daemon thread checks
once a second that the parent is still the same process, and exits the worker when it is not.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

__all__ = ["die_with_parent"]

PR_SET_PDEATHSIG = 1
POLL_S = 1.0


def _watch(parent: int) -> None:
    while True:
        time.sleep(POLL_S)
        if os.getppid() != parent:
            os._exit(1)  # the parent is gone: stop now, without cleanup of a half-done flight


def die_with_parent(parent: int) -> None:
    """Pool initializer: end this process when the process ``parent`` (its creator) exits."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - an unusual libc
            pass
    if os.getppid() != parent:  # it died before the line above took effect
        os._exit(1)
    threading.Thread(target=_watch, args=(parent,), daemon=True, name="die-with-parent").start()
