"""Many candidate settings of one hour scored at once, without touching the env.

:class:`CandidateBatch` is a :class:`~gridresponder.env.batch.GridBatch` of its own, ``size``
rows (256 by default), that scores any number of candidates in chunks of ``size``: for every
chunk it writes the state the candidates start from (the held settings, the SoC, the hour)
into its rows and calls :meth:`GridBatch.transition` (never ``commit``), so each candidate
is one row of the env's own physics: undelivered commands hold, injections force, battery
set-points are projected, the grid is solved and the reward terms computed exactly as
:meth:`VoltVarEnv.step` would. The day (loads, dispatch, outages, DoS, injections) is a
:class:`~gridresponder.env.batch.DayTable` row copied into every row (:meth:`load_day`),
again only when it changed.

:meth:`VoltVarEnv.simulate_many` is this with the env's row: the env's day, its current
settings, SoC and hour, commands to this hour's DoS targets lost. A planner (the ``mpc``
yardstick) fills a day of its own (a forecast) and passes per-candidate start states.

Each row's power flow is warm-started from the last candidate solved in that row. Row ``r``
of chunk ``c`` solves candidate ``r * n_chunks + c``, so every row walks a contiguous run of
the candidates: in an enumerated neighbourhood, neighbours in the order are neighbours in
the settings, and a row's next candidate starts from a near solution (about 3 Newton
iterations instead of 4 on ``wscc9``) and pushes only the tap or capacitor that changed.
A converged solution does not depend on the warm start beyond the Newton tolerance (1e-10
p.u. mismatch): rewards agree with :meth:`VoltVarEnv.simulate` to ~1e-12. Whether Newton
converges at all can depend on the warm start for settings near voltage collapse (a
tripped line and taps far from the current ones), for :meth:`VoltVarEnv.simulate` too,
which is warm-started from the env's last solve: two calls with the same action can then
differ.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.calendar import HOURS
from gridresponder.env import reward as rw
from gridresponder.env.batch import DayTable, GridBatch
from gridresponder.errors import InputError

_F64 = npt.NDArray[np.float64]
_I64 = npt.NDArray[np.int64]
_B = npt.NDArray[np.bool_]

#: Rows of a :class:`CandidateBatch` unless told otherwise (chunk size).
DEFAULT_SIZE = 256
#: From this many candidates on, duplicates (same end settings, delivered battery power and
#: start state) are solved once.
_DEDUPE_MIN = 64


class CandidateOutcomes(NamedTuple):
    """One hour's predicted outcome for ``m`` candidates (row ``i``: candidate ``i``).

    Attributes:
        reward: (m,) the step reward ``R = -F_volt - F_ctrl - F_power (- F_diverge)``, the
            same number :meth:`VoltVarEnv.step` would return.
        violations: (m,) buses outside the band (tolerance included; ``n_bus`` where the
            power flow diverged), as ``info["violations"]``.
        converged: (m,) the power flow converged.
        losses_mw: (m,) active losses, MW (NaN where diverged).
        terms: (m, 7) the reward terms, columns :data:`~gridresponder.env.batch.TERM_COLUMNS`.
        setting: (m, n_dev) device settings after the hour (capacitors 0/1, taps, battery
            set-points MW): the commands where delivered, else held, injections applied.
        battery_p_mw: (m, n_bat) delivered (projected) battery power, MW, + discharge.
        soc: (m, n_bat) SoC after the hour, fractions.
    """

    reward: _F64
    violations: _I64
    converged: _B
    losses_mw: _F64
    terms: _F64
    setting: _F64
    battery_p_mw: _F64
    soc: _F64


class CandidateBatch:
    """Score candidates of one hour in chunks of ``size`` rows (see the module docstring).

    Args:
        case: the case.
        weights: the reward weights (the env's).
        size: rows of the batch: candidates are solved in chunks of this many.
        solver: ``"lightsim2grid"`` or ``"pandapower"`` (as :class:`GridBatch`).

    Raises:
        InputError: ``size < 1``.
    """

    def __init__(
        self,
        case: Case,
        weights: rw.RewardWeights,
        size: int = DEFAULT_SIZE,
        solver: str = "lightsim2grid",
    ) -> None:
        if size < 1:
            msg = f"a candidate batch needs size >= 1, got {size}"
            raise InputError(msg)
        self.size = size
        self.grid = GridBatch(case, size, weights, solver)
        band = case.spec.band
        self._lo, self._hi, self._n_bus = band.lo_pu, band.hi_pu, case.n_bus
        self._rows = np.arange(size, dtype=np.int64)
        self._loaded = False
        #: candidates scored so far (all calls, duplicates included)
        self.n_evals = 0

    @property
    def days(self) -> DayTable:
        """The batch's day table (every row holds the same day)."""
        return self.grid.days

    def load_day(self, days: DayTable, row: int = 0) -> None:
        """Make ``days``'s row ``row`` the day of every row (copied only when it changed)."""
        if self._loaded and self.grid.days.same_row(days, row):
            return
        self.grid.days.copy_row(days, row)
        self._loaded = True

    def mark_day_changed(self) -> None:
        """Say that :attr:`days` was written directly (so the next :meth:`load_day` copies)."""
        self._loaded = False

    def evaluate(
        self,
        command: npt.ArrayLike,
        delivered: npt.ArrayLike,
        setting: npt.ArrayLike,
        soc: npt.ArrayLike,
        hour: int | npt.ArrayLike,
    ) -> CandidateOutcomes:
        """The hour's outcome of every candidate on the loaded day (no state kept).

        Args:
            command: (m, n_dev) the settings each candidate asks for (capacitors 0/1, taps,
                battery MW; :meth:`ActionLayout.settings_batch`).
            delivered: (m, n_dev) or (n_dev,) which commands reach their device.
            setting: (m, n_dev) or (n_dev,) the settings held before the hour.
            soc: (m, n_bat) or (n_bat,) the SoC before the hour.
            hour: the hour each candidate controls, 0..23 (one int or (m,)).

        Returns:
            The (m, ...) :class:`CandidateOutcomes`.

        Raises:
            InputError: wrong shapes or an hour outside 0..23.
        """
        g, cols = self.grid, self.grid.cols
        cmd = np.asarray(command, dtype=np.float64)
        if cmd.ndim != 2 or cmd.shape[1] != cols.n_dev:
            msg = f"candidates must be (m, {cols.n_dev}) settings, got shape {cmd.shape}"
            raise InputError(msg)
        m = len(cmd)
        try:
            dl = np.broadcast_to(np.asarray(delivered, dtype=bool), (m, cols.n_dev))
            prev = np.broadcast_to(np.asarray(setting, dtype=np.float64), (m, cols.n_dev))
            soc0 = np.broadcast_to(np.asarray(soc, dtype=np.float64), (m, cols.n_bat))
            hrs = np.broadcast_to(np.asarray(hour, dtype=np.int64), (m,))
        except ValueError as exc:
            raise InputError(f"candidate state does not fit {m} candidates: {exc}") from exc
        if m and (hrs.min() < 0 or hrs.max() >= HOURS):
            msg = f"candidate hours must be in 0..{HOURS - 1}, got {hrs.min()}..{hrs.max()}"
            raise InputError(msg)
        # the settings each candidate ends with (transition's arithmetic): candidates alike in
        # them, their delivered battery power and their start state are solved once
        eff = np.where(dl, cmd, prev)
        d = g.days
        if m and d.any_injection[0]:
            eff = np.where(d.forced[0, hrs], d.injection[0, hrs], eff)
        if m >= _DEDUPE_MIN:
            p = g.bank.project(soc0, eff[:, cols.bat])
            sw = cols.switched
            key = np.hstack([eff[:, sw], prev[:, sw], p, soc0, hrs[:, None]])
            _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
            if len(first) < m:
                by_first = np.argsort(first)
                rank = np.empty(len(first), dtype=np.int64)
                rank[by_first] = np.arange(len(first))
                keep = first[by_first]  # in the candidates' order (warm starts)
                sub = self._solve(cmd[keep], dl[keep], prev[keep], soc0[keep], hrs[keep])
                take = rank[inverse.reshape(-1)]
                out = CandidateOutcomes(
                    sub.reward[take],
                    sub.violations[take],
                    sub.converged[take],
                    sub.losses_mw[take],
                    sub.terms[take],
                    eff.copy(),
                    sub.battery_p_mw[take],
                    sub.soc[take],
                )
                self.n_evals += m
                return out
        self.n_evals += m
        return self._solve(cmd, dl, prev, soc0, hrs)

    def _solve(self, cmd: _F64, dl: _B, prev: _F64, soc0: _F64, hrs: _I64) -> CandidateOutcomes:
        """Every candidate through :meth:`GridBatch.transition`, in chunks of :attr:`size`."""
        g, cols = self.grid, self.grid.cols
        m = len(cmd)
        out = _empty(m, cols.n_dev, cols.n_bat)
        k = self.size
        n_chunks = -(-m // k)
        # row r of chunk c solves candidate r * n_chunks + c: each row walks a contiguous run
        # of the candidates, so its warm start is the candidate before (the docstring)
        order = np.arange(n_chunks * k).reshape(k, n_chunks).T.ravel()
        order = order[order < m]
        a = 0
        for c in range(n_chunks):
            n = (m - c + n_chunks - 1) // n_chunks
            sel = order[a : a + n]
            a += n
            rows = None if n == k else self._rows[:n]
            g.setting[:n], g.soc[:n], g.hour[:n] = prev[sel], soc0[sel], hrs[sel]
            st = g.transition(rows, cmd[sel], dl[sel])
            vm = st.vm_pu
            viol = ((vm < self._lo) | (vm > self._hi)).sum(axis=1)
            viol[~st.converged] = self._n_bus
            out.reward[sel], out.violations[sel], out.converged[sel] = (
                st.reward,
                viol,
                st.converged,
            )
            out.losses_mw[sel], out.terms[sel], out.setting[sel] = (
                st.losses_mw,
                st.terms,
                st.setting,
            )
            out.battery_p_mw[sel], out.soc[sel] = st.battery_p_mw, st.soc
        return out

    def evaluate_row(
        self, source: GridBatch, command: npt.ArrayLike, row: int = 0
    ) -> CandidateOutcomes:
        """``source``'s row ``row`` this hour under every command (``VoltVarEnv.simulate``'s rule).

        The row's day, held settings, SoC and hour; commands to the hour's DoS targets lost.
        """
        self.load_day(source.days, row)
        h = int(source.hour[row])
        if h >= HOURS:
            msg = "the day is over: no hour left to simulate"
            raise InputError(msg)
        down = source.days.unreachable[row, h]
        return self.evaluate(command, ~down, source.setting[row], source.soc[row], h)


def _empty(m: int, n_dev: int, n_bat: int) -> CandidateOutcomes:
    return CandidateOutcomes(
        np.empty(m),
        np.empty(m, dtype=np.int64),
        np.empty(m, dtype=bool),
        np.empty(m),
        np.empty((m, 7)),
        np.empty((m, n_dev)),
        np.empty((m, n_bat)),
        np.empty((m, n_bat)),
    )
