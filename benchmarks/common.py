"""Shared helpers for the benchmark scripts: best-of timing, and results files that say where
they came from.

Every ``results/<name>.json`` is ``{"provenance": {...}, "results": ...}``: the provenance
records the commit (and whether the tree had uncommitted changes), the date, the host, its
CPU, core and thread counts, the library versions and the command that wrote it. Read the
results part with :func:`load`.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
ROOT = Path(__file__).parents[1]
#: the distributions whose versions a results file records
VERSIONED = ("voxmodal", "numpy", "scipy", "numba", "pyvista", "vtk", "threadpoolctl")


def best_of(fn, repeat: int = 3):
    """(best wall time in s, last return value) over ``repeat`` calls."""
    best, value = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - t0)
    return best, value


def peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


def finite_or_null(value):
    """``value`` with every non-finite float (a quantity a row did not measure) as None, so
    the file is strict JSON: no NaN reaches it.

    >>> finite_or_null({"a": [1.0, float("nan")], "b": float("inf"), "c": "x"})
    {'a': [1.0, None], 'b': None, 'c': 'x'}
    """
    if isinstance(value, dict):
        return {k: finite_or_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_null(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _versions() -> dict[str, str | None]:
    found = {}
    for name in VERSIONED:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = None
    found["python"] = platform.python_version()
    try:   # Debian's petsc4py/slepc4py are not pip distributions: ask the libraries
        import petsc4py
        import slepc4py

        found["petsc4py"], found["slepc4py"] = petsc4py.__version__, slepc4py.__version__
        from petsc4py import PETSc
        from slepc4py import SLEPc

        found["PETSc"] = ".".join(map(str, PETSc.Sys.getVersion()))
        found["SLEPc"] = ".".join(map(str, SLEPc.Sys.getVersion()))
    except ImportError:
        pass
    return found


def _threads() -> dict:
    import numba
    from threadpoolctl import threadpool_info

    return {"numba": numba.get_num_threads(),
            "blas": sorted({lib["num_threads"] for lib in threadpool_info()
                            if lib["user_api"] == "blas"}),
            **{k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                           "NUMBA_NUM_THREADS") if k in os.environ}}


#: the code this process runs: the commit checked out when it started (a later commit or edit
#: while a long benchmark runs is not the code that ran)
_CODE = {"commit": _git("rev-parse", "HEAD") or None,
         "uncommitted_changes": bool(_git("status", "--porcelain", "--untracked-files=no"))}


def provenance() -> dict:
    """Where and how a result was measured (the ``provenance`` of every results file)."""
    return {**_CODE,
            "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "host": platform.node(), "cpu": _cpu_model(), "cores": os.cpu_count(),
            "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
            else os.cpu_count(),
            "memory_gb": round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 1e9, 1),
            "threads": _threads(), "versions": _versions(),
            "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])}


def save(name: str, results, merged: bool = False) -> Path:
    """Write ``results/<name>.json`` with its provenance, atomically (a killed benchmark
    leaves the old file). ``merged``: the results keep rows of the file's earlier run, whose
    provenance goes along under ``earlier`` (a file says where each of its runs came from)."""
    from voxmodal.fem.atomic import atomic_path

    path = RESULTS / f"{name}.json"
    now = provenance()
    if merged:
        before = json.loads(path.read_text())["provenance"]
        now["earlier"] = [*before.pop("earlier", []), before]
    record = {"provenance": now, "results": finite_or_null(results)}
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(record, indent=2, allow_nan=False))
    return path


def save_run(name: str, rows: list, replaces) -> Path:
    """Merge one run's ``rows`` into ``results/<name>.json``: the file's earlier rows stay but
    those ``replaces(row)`` says this run measures again (:func:`save`, ``merged``)."""
    try:
        old = [r for r in load(name) if not replaces(r)]
    except FileNotFoundError:
        old = []
    return save(name, old + list(rows), merged=bool(old))


def load(name: str):
    """The results part of ``results/<name>.json``."""
    return json.loads((RESULTS / f"{name}.json").read_text())["results"]
