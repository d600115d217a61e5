"""PyBullet imported without its "pybullet build time: ..." banner on stderr.

The banner is printed by the C extension when it loads, straight to file descriptor 2, so the
`cdeform` command line's promise (an error is one line on stderr) would break on every command
that flies. Every module of the project imports PyBullet as
``from cdeform_env.flight.physics.quiet import pybullet``: the first import points fd 2 at
/dev/null for the duration of loading the extension (and restores it, also on failure).
"""

from __future__ import annotations

import os
import sys
from types import ModuleType

__all__ = ["pybullet"]


def _import_quietly() -> ModuleType:
    """``import pybullet`` with fd 2 silenced while the extension loads."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    try:
        sys.stderr.flush()
    except (AttributeError, OSError, ValueError):  # a closed or replaced stderr
        pass
    try:
        saved = os.dup(2)
    except OSError:  # no fd 2 at all: nothing to keep the banner off
        import pybullet as module

        return module
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet as module
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return module


pybullet = _import_quietly()
