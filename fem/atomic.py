"""Write files atomically: nothing half-written is left on disk when a writer fails."""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path

#: part of every temporary name, followed by the writing process's id
TAG = "partial-"
_TEMPORARY = re.compile(rf"^\..*\.{TAG}(\d+)-")


def remove_stale_temporaries(directory: str | os.PathLike) -> list[Path]:
    """Delete temporaries of :func:`atomic_path` in ``directory`` and its sub-folders (a
    series' frames, say) whose writer is gone (a process killed mid-write leaves one behind);
    returns what was removed."""
    removed = []
    folder = Path(directory)
    if not folder.is_dir():
        return removed
    for path in folder.rglob(".*"):
        match = _TEMPORARY.match(path.name)
        if match and path.is_file() and not _alive(int(match.group(1))):
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


def check_writable(directory: str | os.PathLike, what: str) -> None:
    """Refuse, in one line naming ``what``, an output folder no file can be written to — before
    the expensive stages, not after them. A folder still to be made counts by its nearest
    existing parent.

    >>> check_writable(tempfile.gettempdir(), "output.dir")
    """
    from .errors import VoxmodalError

    folder = Path(directory).absolute()
    existing = next(p for p in (folder, *folder.parents) if p.exists())
    if not existing.is_dir():
        raise VoxmodalError(f"{what} = {directory}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise VoxmodalError(f"{what} = {directory}: {existing} is not writable")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` only if the block succeeds.

    The temporary name keeps the suffix, so writers that choose a format by extension work.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.{TAG}{os.getpid()}-",
                               suffix="".join(target.suffixes), dir=target.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a written file should look ordinary
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
