"""All-or-nothing file writes: a temp file beside the target, renamed into place on success.

Every writer of the project (recordings, reports, plots, GIFs, policies, exports, leaderboards)
goes through `atomic_path`, so a failure never leaves a half-written file behind; writers of a
whole folder (flight reports, exports) build it in `staging_dir` and move it into place.

Temp names carry the writer's process id (``.<name>.tmp-<pid>-<random>``), so the leftovers of a
killed run can be told from the work of a live one: `remove_stale_temps` deletes those whose
process is gone (and unmarked ones older than an hour).
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = [
    "atomic_copy",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "file_mode",
    "process_alive",
    "remove_stale_temps",
    "staging_dir",
]

#: A temp entry of this module: ``.<target name>.tmp-<pid>-<random><suffix>``.
_TEMP = re.compile(r"^\..+\.tmp-(?:(\d+)-)?[^/]*$")
#: Age (s) after which a temp entry without a process id counts as stale.
UNMARKED_STALE_S = 3600.0


def file_mode(directory: bool = False) -> int:
    """Permission bits a normal open()/mkdir() would give under the current umask.

    mkstemp/mkdtemp create 0600/0700 entries; written results should be readable like others.
    """
    umask = os.umask(0)
    os.umask(umask)
    return (0o777 if directory else 0o666) & ~umask


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temp path next to `path` to write; on success it replaces `path`, else it is removed.

    The temp name keeps the target's suffix by default (matplotlib, imageio and numpy pick the
    format or add an extension from it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        dir=path.parent,
        prefix=f".{path.name}.tmp-{os.getpid()}-",
        suffix=path.suffix if suffix is None else suffix,
    )
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write data to path via a temp file in the same folder and os.replace (all or nothing)."""
    with atomic_path(path, ".tmp") as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """atomic_write_bytes for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_copy(src: str | os.PathLike, dst: str | os.PathLike) -> Path:
    """Copy a file so that dst is either its old content or a complete copy of src."""
    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)
    return Path(dst)


@contextmanager
def staging_dir(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a new empty folder next to `target` in which to build it; removed on exit.

    The folder is on the target's file system (so it can be renamed into place) and has the
    permissions a normal mkdir() would give (mkdtemp makes 0700). Whatever the body did not move
    away is deleted when the block ends, on success or failure.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.tmp-{os.getpid()}-"))
    try:
        os.chmod(tmp, file_mode(directory=True))
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def process_alive(pid: int) -> bool:
    """True while process ``pid`` exists and is not a zombie (exited, not yet reaped)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OverflowError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def remove_stale_temps(root: str | os.PathLike, max_depth: int = 4) -> list[Path]:
    """Delete the temp files and staging folders under root left by processes that are gone.

    Entries named by `atomic_path` / `staging_dir` whose process id is not alive (or, for
    names without one, older than UNMARKED_STALE_S) are removed; a live writer's are kept.
    Searches max_depth folder levels below root. Returns what was removed.
    """
    root = Path(root)
    removed: list[Path] = []
    level = [root] if root.is_dir() else []
    now = time.time()
    for _ in range(max_depth + 1):
        below: list[Path] = []
        for folder in level:
            try:
                entries = list(os.scandir(folder))
            except OSError:
                continue
            for entry in entries:
                match = _TEMP.match(entry.name)
                if match is None:
                    if entry.is_dir(follow_symlinks=False):
                        below.append(Path(entry.path))
                    continue
                pid = match.group(1)
                try:
                    stale = (
                        not process_alive(int(pid))
                        if pid
                        else now - entry.stat(follow_symlinks=False).st_mtime > UNMARKED_STALE_S
                    )
                except OSError:
                    continue
                if not stale:
                    continue
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path, ignore_errors=True)
                else:
                    Path(entry.path).unlink(missing_ok=True)
                removed.append(Path(entry.path))
        level = below
    return removed
