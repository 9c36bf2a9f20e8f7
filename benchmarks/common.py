"""Shared helpers for the benchmark scripts: best-of timing and JSON results."""

from __future__ import annotations

import json
import math
import resource
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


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


def save(name: str, results) -> Path:
    """Write ``results/<name>.json`` atomically (a killed benchmark leaves the old file)."""
    from voxmodal.fem.atomic import atomic_path

    path = RESULTS / f"{name}.json"
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(finite_or_null(results), indent=2, allow_nan=False))
    return path
