"""Which shown level a live frame can afford: the level policy of the live views
(:mod:`render.live`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: the frame budget: a frame slower than this (on average) shows a coarser surface
FRAME_BUDGET_S = 1 / 60


class LodPolicy:
    """Which shown level (fine → coarse) a frame time allows.

    Each level's cost is an exponential average of its measured frame times (weight 0.3). After
    ``patience`` frames in a row over ``budget_s``, the next coarser level is shown; every
    ``probe`` frames, the next finer level comes back if its predicted cost — its own average
    when it was shown before, else this level's scaled by the ratio of surface points — is under
    ``headroom`` × the budget. ``auto = False`` keeps the level the person chose.

    >>> policy = LodPolicy([34000, 8500], budget_s=0.02, patience=2)
    >>> [policy.observe(0.05) for _ in range(3)]
    [0, 1, 1]
    """

    def __init__(self, points: Sequence[int], budget_s: float = FRAME_BUDGET_S,
                 patience: int = 3, probe: int = 60, headroom: float = 0.7):
        self.points = list(points)
        self.budget_s, self.patience, self.probe, self.headroom = budget_s, patience, probe, \
            headroom
        self.cost = [None] * len(self.points)
        self.index, self.auto = 0, True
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
        if self._over >= self.patience and i + 1 < len(self.points):
            self.choose(i + 1)
        elif self._since >= self.probe and i > 0:
            guess = self.cost[i - 1]
            if guess is None:
                guess = self.cost[i] * self.points[i - 1] / self.points[i]
            self._since = 0
            if guess < self.headroom * self.budget_s:
                self.choose(i - 1)
        return self.index
