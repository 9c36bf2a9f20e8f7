"""fem.petsc: the heap a destroyed factor leaves behind goes back to the system."""

import ctypes
import sys

import pytest

from voxmodal.fem.petsc import release_heap


def resident_bytes() -> int:
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmRSS"))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim")
def test_release_heap_returns_freed_small_allocations():
    """Many heap-sized chunks (below glibc's mmap threshold, as a factor's supernodes are),
    touched and freed, with one kept at the top so the heap cannot shrink by itself: they stay
    resident until release_heap hands them back."""
    libc = ctypes.CDLL("libc.so.6")
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = [ctypes.c_void_p]
    size, count = 100_000, 3000                    # 300 MB in 100 kB chunks
    chunks = [libc.malloc(size) for _ in range(count)]
    pin = libc.malloc(size)
    for c in chunks:
        ctypes.memset(c, 1, size)
    for c in chunks:
        libc.free(c)
    before = resident_bytes()
    assert release_heap()
    released = before - resident_bytes()
    libc.free(pin)
    assert released > 0.8 * size * count
