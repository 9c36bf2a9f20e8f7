"""Terminal output: plain-text tables and progress bars (quiet when not on a terminal)."""

from __future__ import annotations

from collections.abc import Sequence


def format_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """Right-aligned columns under ``header``.

    >>> print(format_table(["a", "bb"], [[1, 22], [333, 4]]))
      a  bb
    ---  --
      1  22
    333   4
    """
    cells = [[str(h) for h in header]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def progress_bar(desc: str, total: int | None):
    """A tqdm progress bar on stderr, silent when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(total=total, desc=f"          {desc}", leave=False, disable=None)
