"""Which shown level a live frame can afford: the level policy of the live views
(:mod:`render.live`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: the frame budget: a frame slower than this (on average) shows a coarser surface
FRAME_BUDGET_S = 1 / 60
#: fewest modes a live linear drawing keeps when it sheds detail on its coarsest level
MIN_DRAWN_MODES = 4


class LodPolicy:
    """Which shown level (fine → coarse) a frame time allows, and how many modes it draws.

    Each level's cost is an exponential average of its measured frame times (weight 0.3). After
    ``patience`` frames in a row over ``budget_s``, the next coarser level is shown; on the
    coarsest, with ``modes`` given (a linear model's drawing, whose higher modes carry the
    least), half as many modes are drawn, down to ``min_modes``. Every ``probe`` frames the
    detail shed last comes back — the modes first, then the next finer level — if its
    predicted cost (the level's own average when it was shown before, else this one's scaled
    by the ratio of points, or of modes) is under ``headroom`` × the budget. ``auto = False``
    keeps the level the person chose.

    >>> policy = LodPolicy([34000, 8500], budget_s=0.02, patience=2, modes=20)
    >>> [policy.observe(0.05) for _ in range(3)], policy.drawn
    ([0, 1, 1], 20)
    >>> _ = [policy.observe(0.05) for _ in range(2)]; policy.drawn
    10
    """

    def __init__(self, points: Sequence[int], budget_s: float = FRAME_BUDGET_S,
                 patience: int = 3, probe: int = 60, headroom: float = 0.7,
                 modes: int | None = None, min_modes: int = MIN_DRAWN_MODES):
        self.points = list(points)
        self.budget_s, self.patience, self.probe, self.headroom = budget_s, patience, probe, \
            headroom
        self.cost = [None] * len(self.points)
        self.index, self.auto = 0, True
        self.modes, self.drawn = modes, modes
        self.min_modes = min(min_modes, modes) if modes else min_modes
        self._over = self._since = 0

    def choose(self, index: int) -> None:
        """Show level ``index`` (clipped to the levels there are)."""
        self.index = int(np.clip(index, 0, len(self.points) - 1))
        self._over = self._since = 0

    def observe(self, seconds: float) -> int:
        """Record a frame time of the shown level; return the level to show next."""
        i = self.index
        self.cost[i] = seconds if self.cost[i] is None else 0.7 * self.cost[i] + 0.3 * seconds
        self._over = self._over + 1 if self.cost[i] > self.budget_s else 0
        self._since += 1
        if not self.auto:
            return i
        fewer = self.modes is not None and self.drawn > self.min_modes
        if self._over >= self.patience and (i + 1 < len(self.points) or fewer):
            if i + 1 < len(self.points):
                self.choose(i + 1)
            else:
                self._shed_modes(max(self.min_modes, self.drawn // 2))
        elif self._since >= self.probe and (i > 0 or self.drawn != self.modes):
            self._since = 0
            if self.drawn != self.modes:           # the modes come back first
                more = min(self.modes, 2 * self.drawn)
                if self.cost[i] * more / self.drawn < self.headroom * self.budget_s:
                    self._shed_modes(more)
                return self.index
            guess = self.cost[i - 1]
            if guess is None:
                guess = self.cost[i] * self.points[i - 1] / self.points[i]
            if guess < self.headroom * self.budget_s:
                self.choose(i - 1)
        return self.index

    def _shed_modes(self, drawn: int) -> None:
        """Draw ``drawn`` modes from now on; the level's cost is measured afresh."""
        self.drawn, self.cost[self.index] = drawn, None
        self._over = self._since = 0
