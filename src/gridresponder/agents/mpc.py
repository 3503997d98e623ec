"""The ``mpc`` yardstick: day-ahead model-predictive control.

Day-ahead model-predictive control: a plan of every hour to the end of the day, redone
every hour, of which the current hour is applied.

* Batteries: dynamic programming over ``soc_levels`` (11) SoC grid points
  ``soc_min..soc_max``. The transition from SoC ``s`` to grid point ``s_j`` uses the
  discrete level nearest to the exact power (:func:`level_between`: discharge
  ``(s - s_j) η E / Δt``, charge ``(s - s_j) E / (η Δt)``, a level is ``p_max / 16``);
  it is infeasible when that level lies outside 0..32. The stage cost is the exact
  predicted hour of that level from ``s`` (projection included); the DP then takes the
  battery to be at ``s_j`` (rounding error at most half a level: 0.008 of SoC on both
  cases), and the next hour's replan starts from the true SoC. The first stage starts
  at the true SoC, later ones on the grid. Several batteries (``ieee24``: 4): no joint
  DP (11⁴ states); the DP runs per battery in turn with the others at their current
  plan (coordinate descent over the batteries' schedules).
* Other devices: per hour, in time order, a steepest-ascent local search of the
  predicted reward given the batteries' plan: every single-device move (a capacitor's
  other state, a tap within ±``tap_radius`` steps of the incumbent) scored at once, the
  best one taken, up to ``moves`` moves; started from the better of the previous
  hour's plan (hold) and the last plan of this hour.
* A round is the other devices' pass then the batteries' DP; ``rounds`` (2) rounds at
  hour 0 and whenever the known reachability changes, ``replan_rounds`` (1) round,
  warm-started from the last plan, at every other hour.
* Stage cost: minus the predicted reward of the hour, every env reward term
  (voltages, switching, discharge, the SoC term, losses; a diverged forecast the
  divergence penalty) on a day of its own (a :class:`~gridresponder.env.batch.DayTable`
  row): the current hour exactly as the env has it (its loads, dispatch and outages:
  what the control centre measures now); every later hour a forecast, the day's
  nominal profile **without the per-load variation** (``day_profile(..., rng=None)``:
  base load × the system multiplier; a load perturbation or a load loss shows in the
  current hour only) and dispatch (base × multiplier, exact), with the current hour's
  outages persisting. The hour it controls is thus known exactly (its loads, outages,
  true device states and SoC): like ``greedy`` and ``exhaustive-local``, mpc is an oracle
  for the current hour, which a policy (seeing the hour before) is not; an attacker's
  forced setting is not carried into later hours.
* Reachability: only what the control centre knows. A device whose last poll timed out
  (``reachable == 0`` in the observation's comms block; all reachable when the
  observation has no comms blocks) is taken as unreachable for the rest of the day
  (persistence): its commands are lost in the plan (it holds) and it is sent its
  current setting. Neither :meth:`VoltVarEnv.unreachable_now` nor
  :meth:`VoltVarEnv.action_masks` (which read the scenario's DoS set outside the plant
  mode) is used, nor any injection of the scenario: a DoS that begins this hour is
  discovered an hour later, as in operation.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.agents.baselines import (
    to_env_action,
)
from gridresponder.agents.search_space import (
    MID_LEVEL,
    TOP_LEVEL,
    hold_discrete,
)
from gridresponder.cases.battery import BatteryLimits
from gridresponder.cases.calendar import HOURS
from gridresponder.cases.profiles import day_profile
from gridresponder.env.batch import DayTable, DeviceColumns
from gridresponder.env.candidates import CandidateBatch, CandidateOutcomes
from gridresponder.env.spaces import N_BATTERY_LEVELS
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.grid.operating import InjectionBase

_I64 = npt.NDArray[np.int64]
_F64 = npt.NDArray[np.float64]
_EPS = 1e-12


# -- mpc -----------------------------------------------------------------------------------
def level_between(
    lim: BatteryLimits, soc_from: float, soc_to: float, dt_h: float = 1.0
) -> int | None:
    """The discrete level (0..32) nearest to the power taking ``soc_from`` to ``soc_to``.

    The exact power is ``(soc_from - soc_to) η E / Δt`` when discharging and
    ``(soc_from - soc_to) E / (η Δt)`` when charging (:func:`~gridresponder.cases.battery.next_soc`
    inverted); level ``k`` is ``(k / 16 - 1) p_max``. None when the nearest level lies
    outside 0..32 (more than half a level beyond the rating).
    """
    e, eta = lim.e_max_mwh, lim.efficiency
    d = soc_from - soc_to
    p = d * eta * e / dt_h if d >= 0 else d * e / (eta * dt_h)
    k = MID_LEVEL + round(p / lim.p_max_mw * MID_LEVEL)
    return k if 0 <= k <= TOP_LEVEL else None


def levels_between(lim: BatteryLimits, soc_from: _F64, soc_to: _F64, dt_h: float = 1.0) -> _I64:
    """(a, b) :func:`level_between` of every ``soc_from[i]`` to ``soc_to[j]`` (-1: infeasible)."""
    d = np.asarray(soc_from, dtype=float)[:, None] - np.asarray(soc_to, dtype=float)[None, :]
    e, eta = lim.e_max_mwh, lim.efficiency
    p = np.where(d >= 0, d * eta * e / dt_h, d * e / (eta * dt_h))
    k = MID_LEVEL + np.round(p / lim.p_max_mw * MID_LEVEL).astype(np.int64)
    return np.where((k >= 0) & (k <= TOP_LEVEL), k, -1)


def soc_dp(first: _F64, stages: _F64) -> tuple[list[int], float]:
    """Cheapest path through a layered graph of SoC grid points (backward induction).

    Args:
        first: (S,) cost of the first hour, from the true SoC to grid point ``j``.
        stages: (T - 1, S, S) cost of hour ``t + 1`` from grid point ``i`` to ``j``
            (``inf``: infeasible).

    Returns:
        ``(path, cost)``: the grid point after each of the T hours, and the path's total
        cost. Ties go to the lowest index.
    """
    v = np.zeros(len(first))
    arg = []
    for t in range(len(stages) - 1, -1, -1):
        q = stages[t] + v[None, :]
        a = np.argmin(q, axis=1)
        arg.append(a)
        v = q[np.arange(len(a)), a]
    total = first + v
    j = int(np.argmin(total))
    path = [j]
    for a in reversed(arg):
        j = int(a[j])
        path.append(j)
    return path, float(total[path[0]])


class MpcPolicy:
    """Day-ahead MPC: SoC dynamic programming plus per-hour coordinate search (module docstring).

    Args:
        soc_levels: SoC grid points of the DP, ``soc_min..soc_max``.
        rounds: rounds (other devices, then every battery's DP) of a full plan.
        replan_rounds: rounds of the hourly replan warm-started from the last plan.
        tap_radius: tap steps a move may take from the incumbent.
        moves: most improving moves of the capacitors and taps per hour.
        size: rows of the planner's candidate batch.

    Attributes:
        n_evals: candidates scored so far.
        plan_switched: (24, n_cap + n_oltc) the last plan's capacitor and tap settings.
        plan_levels: (24, n_bat) the last plan's battery levels (0..32).
        plan_soc: (25, n_bat) SoC before each hour in the last plan (hours before the
            plan's first: stale).
        plan_cost: the last plan's predicted cost (minus the reward) to the end of the day.
        known_down: device positions taken as unreachable by the last plan.
    """

    name = "mpc"

    def __init__(
        self,
        soc_levels: int = 11,
        rounds: int = 2,
        replan_rounds: int = 1,
        tap_radius: int = 4,
        moves: int = 4,
        size: int = 256,
    ) -> None:
        if soc_levels < 2 or rounds < 1 or replan_rounds < 1 or tap_radius < 1 or moves < 1:
            msg = (
                "MpcPolicy needs soc_levels >= 2 and rounds, replan_rounds, tap_radius, moves >= 1"
            )
            raise InputError(msg)
        self.soc_levels, self.rounds, self.replan_rounds = soc_levels, rounds, replan_rounds
        self.tap_radius, self.moves, self.size = tap_radius, moves, size
        self.n_evals = 0
        self.plan_cost = math.nan
        self.known_down: frozenset[int] = frozenset()
        self._batch: CandidateBatch | None = None
        self._case_name = ""
        self._planned = False

    # -- setup -----------------------------------------------------------------------------
    def reset(self, env: VoltVarEnv) -> None:
        """Forget the plan; (re)build the planner for the env's case."""
        c = env.case
        if (
            self._batch is None
            or self._case_name != c.name
            or self._batch.grid.weights != env.weights
        ):
            self._batch = CandidateBatch(c, env.weights, self.size)
            self._case_name = c.name
            self._cols = DeviceColumns(c)
            self._table = DayTable(c, self._cols, 1)
            self._base = InjectionBase.of(c)
            self._limits = [BatteryLimits.of(b) for b in c.batteries]
            self._grids = [np.linspace(b.soc_min, b.soc_max, self.soc_levels) for b in c.batteries]
            # grid point i -> j: the level (-1: infeasible), the same every hour
            self._grid_levels = [
                levels_between(lim, g, g) for lim, g in zip(self._limits, self._grids, strict=True)
            ]
            lay = env.discrete_layout
            self._levels_mw = np.array(
                [(np.arange(N_BATTERY_LEVELS) / MID_LEVEL - 1.0) * p for p in lay.battery_p_max_mw]
            ).reshape(lay.n_bat, N_BATTERY_LEVELS)
        nsw, nb = self._cols.n_cap + self._cols.n_oltc, self._cols.n_bat
        self.plan_switched = np.zeros((HOURS, nsw))
        self.plan_levels = np.full((HOURS, nb), MID_LEVEL, dtype=np.int64)
        self.plan_soc = np.tile(self._batch.grid.bank.soc_init, (HOURS + 1, 1))
        self._planned = False
        self.known_down = frozenset()

    # -- what the control centre knows -----------------------------------------------------
    @staticmethod
    def known_unreachable(obs: npt.NDArray[np.float32], env: VoltVarEnv) -> frozenset[int]:
        """Device positions whose last poll timed out (the observation's ``reachable`` block)."""
        if not env.obs_layout.comms:
            return frozenset()
        reach = obs[env.obs_layout.slices()["reachable"]]
        return frozenset(int(k) for k in np.flatnonzero(reach < 0.5))

    def _fill_day(self, env: VoltVarEnv, h0: int, down: frozenset[int]) -> None:
        """The planner's day: hour ``h0`` as the env has it, later hours the forecast."""
        day = env.current_day
        assert day is not None
        c, t = env.case, self._table
        prof = day_profile(c.spec.profile, day.day, len(c.net.load), None)
        b = self._base
        m = prof.multiplier[:, None]
        t.day[0] = day.day
        t.load_p_mw[0] = b.load_p_mw * m
        t.load_q_mvar[0] = b.load_q_mvar * m
        t.gen_p_mw[0] = b.gen_p_mw * m
        t.sgen_p_mw[0] = b.sgen_p_mw * m
        t.load_p_mw[0, h0], t.load_q_mvar[0, h0] = day.load_p_mw[h0], day.load_q_mvar[h0]
        t.gen_p_mw[0, h0], t.sgen_p_mw[0, h0] = day.gen_p_mw[h0], day.sgen_p_mw[h0]
        t.outages[0] = (day.outages[h0],) * HOURS
        t.unreachable[0] = False
        t.unreachable[0, :, sorted(down)] = True
        t.forced[0], t.injection[0], t.any_injection[0] = False, 0.0, False
        assert self._batch is not None
        self._batch.load_day(t, 0)

    # -- evaluation ------------------------------------------------------------------------
    def _eval(self, cmd: _F64, prev: _F64, soc: _F64, hour: _I64 | int) -> CandidateOutcomes:
        assert self._batch is not None
        self.n_evals += len(cmd)
        return self._batch.evaluate(cmd, self._delivered, prev, soc, hour)

    def _command(self, t: int, switched: _F64 | None = None) -> _F64:
        """(n_dev,) the plan's settings of hour ``t`` (held devices at their current setting)."""
        cols = self._cols
        row = self._current.copy()
        row[cols.switched] = self.plan_switched[t] if switched is None else switched
        row[cols.bat] = self._levels_mw[np.arange(cols.n_bat), self.plan_levels[t]]
        return np.where(self._delivered, row, self._current)

    def _prev(self, t: int, h0: int) -> _F64:
        """(n_dev,) the settings held before hour ``t`` in the plan."""
        row = self._current.copy()
        if t > h0:
            row[self._cols.switched] = self.plan_switched[t - 1]
        return row

    def _others_pass(self, h0: int, warm: bool) -> None:
        """Local search of the capacitors and taps, hour by hour (module docstring)."""
        cols = self._cols
        nsw = cols.n_cap + cols.n_oltc
        free = [k for k in range(nsw) if self._delivered[k]]
        lo, hi = cols.lo[:nsw], cols.hi[:nsw]
        old = self.plan_switched.copy()
        for t in range(h0, HOURS):
            prev = self._prev(t, h0)
            soc = self.plan_soc[t]
            starts = [prev[:nsw]]
            if warm and not np.array_equal(old[t], prev[:nsw]):
                starts.append(old[t])
            cmds = np.array([self._command(t, s) for s in starts])
            r = self._eval(cmds, prev, soc, t).reward
            i = int(np.argmax(r))
            best, best_r = starts[i].copy(), float(r[i])
            for _ in range(self.moves):
                # every single-device move at once; the best one is taken (steepest ascent)
                cols_k: list[int] = []
                vals: list[float] = []
                for k in free:
                    if k < cols.n_cap:
                        vk = [1.0 - best[k]]
                    else:
                        a = int(max(lo[k], best[k] - self.tap_radius))
                        z = int(min(hi[k], best[k] + self.tap_radius))
                        vk = [float(v) for v in range(a, z + 1) if v != best[k]]
                    cols_k += [k] * len(vk)
                    vals += vk
                if not vals:
                    break
                cmds = np.tile(self._command(t, best), (len(vals), 1))
                cmds[np.arange(len(vals)), cols_k] = vals
                r = self._eval(cmds, prev, soc, t).reward
                i = int(np.argmax(r))
                if r[i] <= best_r + _EPS:
                    break
                best, best_r = cmds[i, :nsw].copy(), float(r[i])
            self.plan_switched[t] = best

    def stage_costs(self, b: int, h0: int) -> tuple[_F64, _F64, _I64, _I64]:
        """Battery ``b``'s DP costs with everything else at the plan (``T = 24 - h0`` hours).

        Returns:
            ``first`` (S,): hour ``h0`` from the true SoC to grid point ``j``; ``stages``
            (T - 1, S, S): hour ``h0 + 1 + t`` from grid point ``i`` to ``j`` (``inf``:
            infeasible); and their levels, (S,) and (T - 1, S, S) (-1: infeasible).
        """
        grid, n, col = self._grids[b], self.soc_levels, self._cols.bat.start + b
        tl = HOURS - h0 - 1
        s0 = float(self.plan_soc[h0, b])
        k0 = levels_between(self._limits[b], np.array([s0]), grid)[0]
        (j0,) = np.nonzero(k0 >= 0)
        kg = self._grid_levels[b]
        ii, jj = np.nonzero(kg >= 0)
        kk = kg[ii, jj]
        base = np.array([self._command(t) for t in range(h0, HOURS)])
        prevs = np.array([self._prev(t, h0) for t in range(h0, HOURS)])
        cmd = np.vstack([np.tile(base[0], (len(j0), 1)), np.repeat(base[1:], len(ii), axis=0)])
        cmd[: len(j0), col] = self._levels_mw[b, k0[j0]]
        cmd[len(j0) :, col] = np.tile(self._levels_mw[b, kk], tl)
        soc = np.vstack(
            [
                np.tile(self.plan_soc[h0], (len(j0), 1)),
                np.repeat(self.plan_soc[h0 + 1 : HOURS], len(ii), axis=0),
            ]
        )
        soc[: len(j0), b] = s0
        soc[len(j0) :, b] = np.tile(grid[ii], tl)
        prev = np.vstack([np.tile(prevs[0], (len(j0), 1)), np.repeat(prevs[1:], len(ii), axis=0)])
        hours = np.concatenate([np.full(len(j0), h0), np.repeat(np.arange(h0 + 1, HOURS), len(ii))])
        cost = -self._eval(cmd, prev, soc, hours).reward
        first = np.full(n, np.inf)
        first[j0] = cost[: len(j0)]
        first_lv = np.full(n, -1, dtype=np.int64)
        first_lv[j0] = k0[j0]
        stages = np.full((tl, n, n), np.inf)
        stages[:, ii, jj] = cost[len(j0) :].reshape(tl, len(ii))
        stage_lv = np.full((tl, n, n), -1, dtype=np.int64)
        stage_lv[:, ii, jj] = kk
        return first, stages, first_lv, stage_lv

    def _battery_pass(self, b: int, h0: int) -> float:
        """Battery ``b``'s DP; writes its levels and SoC into the plan; the path's cost."""
        first, stages, first_lv, stage_lv = self.stage_costs(b, h0)
        path, cost = soc_dp(first, stages)
        grid = self._grids[b]
        self.plan_levels[h0, b] = first_lv[path[0]]
        for t in range(h0 + 1, HOURS):
            i, j = path[t - h0 - 1], path[t - h0]
            self.plan_levels[t, b] = stage_lv[t - h0 - 1, i, j]
        for t in range(h0 + 1, HOURS + 1):
            self.plan_soc[t, b] = grid[path[t - h0 - 1]]
        return cost

    def _held_soc(self, h0: int) -> None:
        """The SoC plan of held batteries: their current setting, projected, hour by hour."""
        assert self._batch is not None
        bank, cols = self._batch.grid.bank, self._cols
        for b in range(cols.n_bat):
            if self._delivered[cols.bat.start + b]:
                continue
            p_set = self._current[cols.bat.start + b]
            for t in range(h0, HOURS):
                s = self.plan_soc[t].copy()
                p = bank.project(s, np.where(np.arange(cols.n_bat) == b, p_set, 0.0))
                self.plan_soc[t + 1, b] = bank.advance(s, p)[b]

    def _total_cost(self, h0: int) -> float:
        cmds = np.array([self._command(t) for t in range(h0, HOURS)])
        prevs = np.array([self._prev(t, h0) for t in range(h0, HOURS)])
        out = self._eval(cmds, prevs, self.plan_soc[h0:HOURS], np.arange(h0, HOURS))
        return float(-out.reward.sum())

    def plan(self, obs: npt.NDArray[np.float32], env: VoltVarEnv) -> None:
        """(Re)plan hours ``env.hour..23`` (the attributes ``plan_*``)."""
        if self._batch is None:
            self.reset(env)
        h0 = env.hour
        down = self.known_unreachable(obs, env)
        full = not self._planned or down != self.known_down
        self.known_down = down
        cols = self._cols
        self._delivered = np.ones(cols.n_dev, dtype=bool)
        self._delivered[sorted(down)] = False
        d = env.device_state()
        bat_mw = np.array(d.battery_frac) * cols.p_max_mw
        self._current = np.concatenate([d.cap_on, d.tap_pos, bat_mw]).astype(float)
        self._fill_day(env, h0, down)
        self.plan_soc[h0] = env.soc_now()
        if full:  # a new plan: every device holds, the SoC stays
            self.plan_levels[h0:] = MID_LEVEL
            self.plan_switched[h0:] = self._current[cols.switched]
            self.plan_soc[h0 + 1 :] = self.plan_soc[h0]
        self._held_soc(h0)
        for r in range(self.rounds if full else self.replan_rounds):
            self._others_pass(h0, warm=not full or r > 0)
            for b in range(cols.n_bat):
                if self._delivered[cols.bat.start + b]:
                    self._battery_pass(b, h0)
        self.plan_cost = self._total_cost(h0)
        self._planned = True

    def act(self, obs: npt.NDArray[np.float32], env: VoltVarEnv) -> npt.NDArray[Any]:  # noqa: D102
        self.plan(obs, env)
        h0 = env.hour
        cols = self._cols
        hold = hold_discrete(env)
        lay = env.discrete_layout
        a = hold.copy()
        nsw = cols.n_cap + cols.n_oltc
        sw = self.plan_switched[h0]
        a[: cols.n_cap] = sw[: cols.n_cap].astype(np.int64)
        a[cols.n_cap : nsw] = (sw[cols.n_cap :] - np.array(lay.tap_min)).astype(np.int64)
        a[nsw:] = self.plan_levels[h0]
        a[~self._delivered] = hold[~self._delivered]
        return to_env_action(env, a)
