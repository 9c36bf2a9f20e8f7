"""On-disk cache of modal bases: ``.npz`` (no pickle) keyed by a hash of every input.

The key covers K and M (their CSR arrays), the fixed DOFs, the request (count or band), the
solver settings and the package version. A file is trusted only if its stored key matches and
the checksum of its arrays is intact; anything else is reported and recomputed.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from fem.atomic import atomic_path

from .basis import ModalBasis

log = logging.getLogger(__name__)
VERSION = "1"


def _digest_arrays(h, *arrays) -> None:
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.view(np.uint8).ravel())


def cache_key(K, M, fixed_dofs, settings: dict) -> str:
    """Hex digest of the matrices, constraints and settings."""
    h = hashlib.blake2b(digest_size=20)
    for A in (K, M):
        A = sp.csr_matrix(A)
        A.sort_indices()
        _digest_arrays(h, A.indptr, A.indices, A.data)
    _digest_arrays(h, np.sort(np.asarray(fixed_dofs if fixed_dofs is not None else [], np.int64)))
    h.update(json.dumps({**settings, "cache_version": VERSION}, sort_keys=True,
                        default=str).encode())
    return h.hexdigest()


def checksum(basis: ModalBasis) -> str:
    h = hashlib.blake2b(digest_size=20)
    _digest_arrays(h, basis.omega, basis.vectors, basis.residuals)
    return h.hexdigest()


def save(basis: ModalBasis, path: str | os.PathLike, key: str) -> Path:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, key=np.array(key), checksum=np.array(checksum(basis)),
                     **basis.arrays())
    return Path(path)


def load(path: str | os.PathLike, key: str) -> ModalBasis | None:
    """The cached basis, or None (and a warning) if the file is missing, stale or corrupt."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            stored_key, stored_sum = str(data["key"]), str(data["checksum"])
            basis = ModalBasis.from_arrays(data)
    except Exception as exc:  # zip, header or JSON damage: all mean "recompute"
        log.warning("mode cache %s is unreadable (%s); recomputing", path, exc)
        return None
    if stored_key != key:
        log.warning("mode cache %s was made from other inputs; recomputing", path)
        return None
    if checksum(basis) != stored_sum:
        log.warning("mode cache %s fails its checksum (corrupt); recomputing", path)
        return None
    return basis
