"""fem.cache: keys cover content, stale or corrupt files are recomputed, a read-only cache
directory never stops a run."""

import logging
import os

import numpy as np
import pytest
import scipy.sparse as sp

from voxmodal import fem
from voxmodal.fem.cache import ArrayCache, NoDigest, digest, file_digest, read_arrays, write_arrays


def test_digest_follows_content_not_identity():
    a = np.arange(12.0).reshape(3, 4)
    assert digest("k", a) == digest("k", a.copy())
    b = a.copy()
    b[2, 3] += 1e-12                                   # one value, one ulp-scale change
    assert digest("k", b) != digest("k", a)
    assert digest("k", a.astype(np.float32)) != digest("k", a)   # dtype counts
    assert digest("k", a.reshape(4, 3)) != digest("k", a)       # shape counts
    assert digest({"x": 1, "y": 2}) == digest({"y": 2, "x": 1})  # key order does not
    K = sp.random(20, 20, density=0.2, random_state=1, format="csr")
    K2 = K.copy()
    K2.data[0] *= 1 + 1e-14
    assert digest(K) == digest(K.tocoo()) != digest(K2)


def test_an_operator_digest_follows_its_fields():
    from voxmodal import fem

    mesh = fem.VoxelMesh.from_mask(np.ones((3, 2, 2), bool), 0.01)
    op = fem.ElasticOperator.of(mesh, fem.Material())
    assert digest(op) == digest(fem.ElasticOperator.of(mesh, fem.Material()))
    assert digest(op) != digest(fem.ElasticOperator.of(mesh, fem.Material(E=2e5)))
    assert digest(op) != digest(op.restricted(np.arange(3, mesh.n_dofs)))


def test_a_key_never_comes_from_an_address():
    """Containers are hashed item by item (a sparse matrix inside a list by its bytes); an object
    names its content by ``cache_parts()``, and one that cannot is refused."""

    class Named:
        def __init__(self, parts):
            self.parts = parts

        def cache_parts(self):
            return self.parts

    K = sp.random(200, 200, density=0.1, random_state=1, format="csr")
    K2 = K.copy()
    K2.data[K.nnz // 2] += 1.0   # a sparse matrix's str elides its middle: its bytes do not
    assert digest([K]) != digest([K2]) and digest({"x": (K,)}) == digest({"x": (K.copy(),)})
    a = np.zeros(1000)
    b = a.copy()
    b[500] = 1.0
    assert digest(Named([a, 1])) == digest(Named([a.copy(), 1])) != digest(Named([b, 1]))
    with pytest.raises(NoDigest, match="function has no content digest"):
        digest({"solver": lambda: None})
    with pytest.raises(NoDigest, match="object has no content digest"):
        digest([object()])


def test_file_digest_sees_an_in_place_edit(tmp_path):
    path = tmp_path / "volume.raw"
    path.write_bytes(bytes(range(256)) * 4)
    before = file_digest(path)
    stat = os.stat(path)
    with open(path, "r+b") as fh:                     # same size, same name, one byte
        fh.seek(517)
        fh.write(b"\xff")
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # even with the old mtime
    assert file_digest(path) != before


def test_round_trip_and_refusals(tmp_path, caplog):
    cache = ArrayCache(tmp_path)
    arrays = {"u": np.linspace(0, 1, 7), "n": np.array(3)}
    path = cache.save("stage-abc", arrays)
    got = cache.load("stage-abc")
    assert set(got) == {"u", "n"} and np.array_equal(got["u"], arrays["u"])
    with caplog.at_level(logging.WARNING):
        assert read_arrays(path, "stage-other") is None          # made from other inputs
    assert "other inputs" in caplog.text
    with np.load(path) as data:
        tampered = dict(data)
    tampered["u"] = tampered["u"] + 1e-9
    with open(path, "wb") as fh:
        np.savez(fh, **tampered)
    with caplog.at_level(logging.WARNING):
        assert cache.load("stage-abc") is None                   # checksum
    assert "corrupt" in caplog.text
    path.write_bytes(b"PK\x03\x04 not really a zip")
    assert cache.load("stage-abc") is None
    assert ArrayCache(None).load("stage-abc") is None and ArrayCache(None).save("k", {}) is None


def test_an_unwritable_cache_warns_once_and_carries_on(tmp_path, caplog):
    blocker = tmp_path / "cache"
    blocker.write_text("a file where the cache directory should be")
    cache = ArrayCache(blocker)
    with caplog.at_level(logging.WARNING):
        assert cache.save("a", {"x": np.zeros(2)}) is None
        assert cache.save("b", {"x": np.zeros(2)}) is None
    assert caplog.text.count("cannot write the cache") == 1
    assert cache.load("a") is None


def test_write_arrays_is_atomic(tmp_path):
    class Boom:
        def __array__(self, *args, **kwargs):
            raise RuntimeError("writer failed")

    with pytest.raises(RuntimeError):
        write_arrays(tmp_path / "x.npz", {"ok": np.zeros(3), "bad": Boom()}, key="k")
    assert list(tmp_path.iterdir()) == []   # neither the target nor a temporary file


def test_the_element_is_part_of_every_key():
    from dataclasses import replace

    from voxmodal.fem.cache import digest

    mesh = fem.VoxelMesh.from_mask(np.ones((2, 1, 1), bool), 0.01)
    q1, incompatible = fem.Material(element="q1"), fem.Material()
    assert digest(q1) != digest(incompatible) == digest(replace(q1, element="q1-incompatible"))
    ops = [fem.ElasticOperator.of(mesh, m) for m in (q1, incompatible)]
    assert digest(ops[0]) != digest(ops[1])
