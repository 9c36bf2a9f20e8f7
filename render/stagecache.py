"""Disk cache for pipeline stages: arrays in ``.npz`` (no pickle), keyed by a content hash.

A file is used only when its stored key equals the one asked for and the checksum of its
arrays matches; anything else is logged and the stage recomputed.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import numpy as np

from fem.atomic import atomic_path

log = logging.getLogger(__name__)
CODE_VERSION = "voxmodal-0.1.0/stage-1"


def stage_key(name: str, *parts) -> str:
    h = hashlib.blake2b(digest_size=16)
    h.update(json.dumps([CODE_VERSION, name, *parts], sort_keys=True, default=str).encode())
    return f"{name}-{h.hexdigest()}"


def _checksum(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.blake2b(digest_size=16)
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode() + str((a.dtype.str, a.shape)).encode())
        h.update(a.view(np.uint8).ravel() if a.dtype != object else b"")
    return h.hexdigest()


class StageCache:
    def __init__(self, directory: str | Path | None):
        self.dir = None if directory is None else Path(directory)

    def path(self, key: str) -> Path | None:
        return None if self.dir is None else self.dir / f"{key}.npz"

    def load(self, key: str) -> dict[str, np.ndarray] | None:
        path = self.path(key)
        if path is None or not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except Exception as exc:  # a damaged zip or header: recompute
            log.warning("cache file %s is unreadable (%s); recomputing", path, exc)
            return None
        stored_key = str(arrays.pop("__key__", ""))
        stored_sum = str(arrays.pop("__checksum__", ""))
        if stored_key != key or stored_sum != _checksum(arrays):
            log.warning("cache file %s is stale or corrupt; recomputing", path)
            return None
        return arrays

    def save(self, key: str, arrays: dict[str, np.ndarray]) -> None:
        path = self.path(key)
        if path is None:
            return
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, __key__=np.array(key), __checksum__=np.array(_checksum(arrays)),
                         **arrays)
