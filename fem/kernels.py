"""Compiled kernels, cached per user.

``numba.njit(cache=True)`` writes its machine code next to the source (``__pycache__``), which
an installed package's folder does not allow (numba then looks elsewhere, file by file).
:func:`compiled` keeps voxmodal's kernels in one per-user folder instead —
``$XDG_CACHE_HOME/voxmodal/numba`` (``~/.cache/voxmodal/numba``) — unless ``NUMBA_CACHE_DIR``
names one, which is then used as numba itself would. Other packages' numba caches are left as
they are: the folder is set only while voxmodal's own functions are decorated (numba fixes a
function's cache folder when it is decorated).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from pathlib import Path

import numba


def cache_folder() -> Path:
    """The folder compiled kernels are kept in.

    >>> folder = cache_folder()
    >>> mine = os.environ.get("NUMBA_CACHE_DIR")
    >>> str(folder) == mine or folder.parts[-2:] == ("voxmodal", "numba")
    True
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "voxmodal" / "numba"


@contextlib.contextmanager
def _caching_in(folder: Path):
    before = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(folder)
    try:
        yield
    finally:
        numba.config.CACHE_DIR = before


def compiled(**options) -> Callable[[Callable], Callable]:
    """``numba.njit(cache=True, **options)``, its cache in :func:`cache_folder` (as numba
    caches only functions defined in files, so does this: ``tests/fem/test_kernels.py``
    compiles one in a child process and finds its cache there)."""
    def decorate(function: Callable) -> Callable:
        with _caching_in(cache_folder()):
            return numba.njit(cache=True, **options)(function)
    return decorate
