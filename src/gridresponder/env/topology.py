"""The observation's ``closed`` block in the env: which branches the breakers report closed.

The block's order and arithmetic live in :mod:`gridresponder.cases.observation`
(:func:`~gridresponder.cases.observation.branch_keys`); this turns the rows' hourly outage
sets (:class:`~gridresponder.env.batch.DayTable`'s ``outages``) into it for N grids at once.
Generator outages have no branch breaker and do not show here (they show in the voltages).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.calendar import HOURS
from gridresponder.cases.observation import branch_keys

_OutageSet = frozenset[tuple[str, int]]


class BranchStatus:
    """Breaker status of every line and transformer, per row, from the rows' outage sets.

    Args:
        case: the case (its branch order is :func:`branch_keys`).
    """

    def __init__(self, case: Case) -> None:
        self._pos = {key: k for k, key in enumerate(branch_keys(case))}
        self.n_branch = len(self._pos)
        self._cache: dict[_OutageSet, npt.NDArray[np.float64]] = {}

    def row(self, outages: _OutageSet) -> npt.NDArray[np.float64]:
        """(n_branch,) 1.0 where the branch is in service, 0.0 where ``outages`` has it."""
        got = self._cache.get(outages)
        if got is None:
            got = np.ones(self.n_branch)
            for key in outages:
                k = self._pos.get(key)
                if k is not None:
                    got[k] = 0.0
            self._cache[outages] = got
        return got

    def closed(self, outages: Sequence[_OutageSet]) -> npt.NDArray[np.float64]:
        """(m, n_branch) the block for m rows, one outage set each."""
        if not outages:
            return np.ones((0, self.n_branch))
        return np.stack([self.row(o) for o in outages])


def observed_hour(next_hour: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """(m,) the hour an observation's voltages were solved in.

    From the hour the next action controls: the previous hour, and hour 0 for the first
    observation of a day.
    """
    return np.clip(next_hour - 1, 0, HOURS - 1)
