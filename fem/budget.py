"""What a run may cost, checked before it is paid: a volume's declared size against the
memory available, before its data are read.

The floor is measured (``benchmarks/bench_memory.py`` → ``results/memory.json``): reading,
filtering and segmenting a volume costs 17 bytes per voxel for uint8 input and 20 for float32,
whatever its body, on top of Python and its libraries; a header whose voxels need more than
the memory available now is refused in one line before anything is allocated.
"""

from __future__ import annotations

import os

from .errors import VoxmodalError

#: what any run costs per declared voxel besides the input's own bytes (measured: 17 bytes for
#: uint8, 20 for float32 — ``results/memory.json``)
FLOOR_BYTES_PER_VOXEL = 15


def available_memory() -> int:
    """Bytes of memory available now (MemAvailable), for refusing impossible volumes early."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def check_declared(src: str, shape, itemsize: int, data_bytes: int | None = None) -> None:
    """Refuse, before anything is allocated, a header whose declared size cannot be right:
    more data than the file holds (``data_bytes``), or more than memory can work on (at least
    :data:`FLOOR_BYTES_PER_VOXEL` + ``itemsize`` per voxel)."""
    dims = [int(d) for d in shape]
    if len(dims) != 3 or min(dims) <= 0:
        raise VoxmodalError(f"{src}: declares a shape of {tuple(dims)}; expected 3 positive sizes")
    n = dims[0] * dims[1] * dims[2]  # Python ints: no overflow for absurd headers
    if data_bytes is not None and n * itemsize > data_bytes:
        raise VoxmodalError(f"{src}: declares {tuple(dims)} voxels of {itemsize} byte(s) = "
                            f"{n * itemsize:,} bytes, but the file holds only {data_bytes:,}")
    need, avail = n * (FLOOR_BYTES_PER_VOXEL + itemsize), available_memory()
    if need > avail:
        raise VoxmodalError(f"{src}: declares {tuple(dims)} = {n:,} voxels; working on them "
                            f"needs about {need / 1e9:.3g} GB, more than the "
                            f"{avail / 1e9:.3g} GB available")
