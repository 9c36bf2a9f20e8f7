"""The one on-disk cache of voxmodal: arrays in ``.npz`` (no pickle) under a content digest.

Every cached result — a modal basis from :func:`modal.eigenmodes`, a scene's static solves,
modes, responses — is stored by :class:`ArrayCache` under ``<name>-<digest>.npz``, where the
digest (:func:`digest`) covers the *content* of every input: arrays and sparse matrices by their
bytes, files by their bytes (:func:`file_digest`), settings by value, and :data:`CACHE_VERSION`.
A file is used only when the key stored inside it equals the one asked for and the checksum of
its arrays matches; anything else is logged and recomputed. A cache that cannot be written is
reported once and the run carries on without it.

Examples
--------
>>> import tempfile, numpy as np
>>> cache = ArrayCache(tempfile.mkdtemp())
>>> key = "demo-" + digest("demo", np.arange(3), {"tol": 1e-8})
>>> cache.load(key) is None
True
>>> _ = cache.save(key, {"x": np.arange(3.0)})
>>> cache.load(key)["x"].tolist()
[0.0, 1.0, 2.0]
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .atomic import atomic_path

log = logging.getLogger(__name__)

#: part of every key: bump it when a cached result's meaning changes
CACHE_VERSION = "voxmodal-5"
_KEY, _SUM = "__key__", "__checksum__"


def _update(h, part) -> None:
    if sp.issparse(part):
        A = sp.csr_matrix(part)
        A.sort_indices()
        for a in (np.asarray(A.shape), A.indptr, A.indices, A.data):
            _update(h, a)
    elif isinstance(part, np.ndarray):
        a = np.ascontiguousarray(part)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.view(np.uint8).ravel() if a.dtype != object else repr(a.tolist()).encode())
    elif isinstance(part, bytes):
        h.update(part)
    elif dataclasses.is_dataclass(part) and not isinstance(part, type):
        # e.g. a matrix-free operator or a solver: its class and every field's content
        h.update(type(part).__qualname__.encode())
        for field in dataclasses.fields(part):
            _update(h, getattr(part, field.name))
    elif hasattr(part, "cache_parts"):   # an object that names what its results depend on
        h.update(type(part).__qualname__.encode())
        _update(h, part.cache_parts())
    elif isinstance(part, list | tuple):
        h.update(f"{type(part).__name__}[{len(part)}]".encode())
        for item in part:
            _update(h, item)
    elif isinstance(part, dict):
        h.update(f"dict[{len(part)}]".encode())
        for key in sorted(part, key=str):
            _update(h, str(key))
            _update(h, part[key])
    else:
        h.update(json.dumps(part, sort_keys=True, default=_json_default).encode())


class NoDigest(TypeError):
    """A value whose content :func:`digest` cannot cover (e.g. a function): no key for it."""


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    # a plain object's str is often its address: a key from it would never hit again, or
    # (worse) hit for other content
    raise NoDigest(f"{type(value).__qualname__} has no content digest")


def digest(*parts) -> str:
    """Hex digest (blake2b, 160 bits) of ``parts`` and :data:`CACHE_VERSION`.

    Arrays and sparse matrices count by dtype, shape and bytes, dataclass instances (e.g. a
    :class:`fem.ElasticOperator`) by their class and fields, objects with a ``cache_parts()``
    method by what it returns, lists, tuples and dicts item by item, other values by their
    JSON. Anything else (a function, a plain object) raises :class:`NoDigest`.

    >>> digest("a", [1, 2]) == digest("a", [1, 2]) != digest("a", [1, 3])
    True
    >>> digest([np.zeros(2)]) != digest([np.zeros(3)])
    True
    """
    h = hashlib.blake2b(digest_size=20)
    _update(h, CACHE_VERSION)
    for part in parts:
        _update(h, part)
    return h.hexdigest()


def file_digest(path: str | os.PathLike) -> str:
    """Hex digest of a file's bytes (streamed): a changed file always changes its keys."""
    h = hashlib.blake2b(digest_size=20)
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def checksum(arrays: dict[str, np.ndarray]) -> str:
    """Digest of named arrays (names, dtypes, shapes and bytes), order-independent."""
    h = hashlib.blake2b(digest_size=20)
    for name in sorted(arrays):
        h.update(name.encode())
        _update(h, np.asarray(arrays[name]))
    return h.hexdigest()


def write_arrays(path: str | os.PathLike, arrays: dict[str, np.ndarray], key: str) -> Path:
    """Write ``arrays`` to ``path`` atomically, with ``key`` and their checksum inside."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **{_KEY: np.array(key), _SUM: np.array(checksum(arrays))}, **arrays)
    return Path(path)


def read_arrays(path: str | os.PathLike, key: str | None = None) -> dict[str, np.ndarray] | None:
    """The arrays of a file from :func:`write_arrays`, or None (and a warning) when it is
    missing, unreadable, made from other inputs (its key is not ``key``) or corrupt."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # a damaged zip or header: recompute
        log.warning("cache file %s is unreadable (%s); recomputing", path, exc)
        return None
    stored_key, stored_sum = str(arrays.pop(_KEY, "")), str(arrays.pop(_SUM, ""))
    if key is not None and stored_key != key:
        log.warning("cache file %s was made from other inputs; recomputing", path)
        return None
    if stored_sum != checksum(arrays):
        log.warning("cache file %s fails its checksum (corrupt); recomputing", path)
        return None
    return arrays


class ArrayCache:
    """Named arrays on disk under content keys; ``ArrayCache(None)`` caches nothing."""

    def __init__(self, directory: str | os.PathLike | None):
        self.dir = None if directory is None else Path(directory)
        self._warned = False

    def path(self, key: str) -> Path | None:
        return None if self.dir is None else self.dir / f"{key}.npz"

    def load(self, key: str) -> dict[str, np.ndarray] | None:
        path = self.path(key)
        return None if path is None else read_arrays(path, key)

    def save(self, key: str, arrays: dict[str, np.ndarray]) -> Path | None:
        """Store ``arrays``; when the directory cannot be written, warn once and go on."""
        path = self.path(key)
        if path is None:
            return None
        try:
            return write_arrays(path, arrays, key)
        except OSError as exc:
            if not self._warned:
                log.warning("cannot write the cache in %s (%s); continuing without it",
                            self.dir, exc)
                self._warned = True
            return None
