"""The env's physics for N grids at once: device settings as one (N, n_dev) array.

:class:`GridBatch` is the one implementation of an env hour outside the plant mode: the
single :class:`~gridresponder.env.voltvar.VoltVarEnv` is a batch of one, the
:class:`~gridresponder.env.vector.VoltVarVecEnv` a batch of N. A grid's device state is its
*settings* row, in device order (capacitors 0/1, tap positions, battery set-points in MW,
the currency of :meth:`ActionLayout.to_settings`), plus the delivered battery power and the
SoC. Per step, as array operations over all rows:

1. the commanded settings (:meth:`ActionLayout.settings_batch`) replace the held ones where
   delivered (an undelivered command leaves the device holding);
2. the hour's injections force their devices (resolved into settings when the day is
   filled: capacitor on iff >= 0.5, tap rounded into range, battery clipped to its rating);
3. battery set-points are projected onto what the SoC allows (:class:`BatteryBank`);
4. every grid is solved (:class:`~gridresponder.grid.batch.BatchPowerFlow`, the only loop);
5. the SoC advances and the reward terms of :mod:`gridresponder.env.reward` are computed
   for every row at once (:func:`reward_terms`).

Rows keep their own hour, so a row that diverged and restarted runs out of step with the
others. :class:`DayTable` holds each row's day as (24, n) arrays, refilled at that row's
reset; :class:`DosTelemetry` is the control centre's view through the ideal or DoS channel
(the semantics of :class:`~gridresponder.cyber.channel.DosChannel`, for every row at once).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.battery import BatteryBank, BatteryLimits
from gridresponder.cases.calendar import HOURS
from gridresponder.cases.scenarios import ResolvedScenario
from gridresponder.env import reward as rw
from gridresponder.grid import Setpoints
from gridresponder.grid.batch import BatchPowerFlow, BatchSolution
from gridresponder.grid.operating import DayInjections

_F64 = npt.NDArray[np.float64]
_I64 = npt.NDArray[np.int64]
_B = npt.NDArray[np.bool_]
_ALL = slice(None)

#: Columns of :attr:`BatchStep.terms` (the fields of :class:`~.reward.RewardTerms`).
TERM_COLUMNS = ("f_volt", "f_ctrl_cap", "f_ctrl_reg", "f_ctrl_dis", "f_ctrl_soc", "f_power",
                "f_diverge")  # fmt: skip


class DeviceColumns:
    """Where each kind of device sits in a settings row, and its limits.

    Attributes:
        n_cap, n_oltc, n_bat: device counts; capacitors come first, then OLTCs, then batteries.
        lo, hi: (n_dev,) lowest and highest setting (0/1, tap range, ±p_max_mw).
        tap_min: (n_oltc,) lowest tap position.
        p_max_mw: (n_bat,) battery ratings.
    """

    def __init__(self, case: Case) -> None:
        self.n_cap, self.n_oltc, self.n_bat = (
            len(case.capacitors),
            len(case.oltcs),
            len(case.batteries),
        )
        self.n_dev = self.n_cap + self.n_oltc + self.n_bat
        self.tap_min = np.array([o.tap_min for o in case.oltcs], dtype=np.float64)
        tap_max = np.array([o.tap_max for o in case.oltcs], dtype=np.float64)
        self.p_max_mw = np.array([b.p_max_mw for b in case.batteries], dtype=np.float64)
        self.lo = np.concatenate([np.zeros(self.n_cap), self.tap_min, -self.p_max_mw])
        self.hi = np.concatenate([np.ones(self.n_cap), tap_max, self.p_max_mw])
        self.cap = slice(0, self.n_cap)
        self.tap = slice(self.n_cap, self.n_cap + self.n_oltc)
        self.switched = slice(0, self.n_cap + self.n_oltc)  # capacitors and taps
        self.bat = slice(self.n_cap + self.n_oltc, self.n_dev)
        self.initial = np.concatenate([np.zeros(self.n_cap), np.clip(0.0, self.tap_min, tap_max),
                                       np.zeros(self.n_bat)])  # fmt: skip

    def force(self, value: _F64) -> _F64:
        """Settings an injection forces: capacitor on iff >= 0.5, tap rounded; clipped to range."""
        v = np.asarray(value, dtype=np.float64).copy()
        v[..., self.cap] = v[..., self.cap] >= 0.5
        v[..., self.tap] = np.round(v[..., self.tap])
        return np.clip(v, self.lo, self.hi)


class DayTable:
    """Each row's day: loads, dispatch, outages, DoS and injections per hour.

    Attributes:
        day: (N,) day of the year of each row.
        load_p_mw, load_q_mvar: (N, 24, n_load) float32 demand (lightsim2grid's type).
        gen_p_mw: (N, 24, n_gen) float32 dispatch of ``net.gen``.
        sgen_p_mw: (N, 24, n_sgen) float32 output of ``net.sgen``.
        unreachable: (N, 24, n_dev) bool, devices under DoS (env device order).
        forced: (N, 24, n_dev) bool, devices an injection forces; ``injection`` their settings.
        outages: (N,) per row, the (24,) outage sets.
    """

    def __init__(self, case: Case, columns: DeviceColumns, n: int) -> None:
        net = case.net
        self._names = {name: k for k, name in enumerate(case.devices.names)}
        self._columns = columns
        n_dev = columns.n_dev
        self.day = np.zeros(n, dtype=np.int64)
        self.load_p_mw = np.zeros((n, HOURS, len(net.load)), dtype=np.float32)
        self.load_q_mvar = np.zeros_like(self.load_p_mw)
        self.gen_p_mw = np.zeros((n, HOURS, len(net.gen)), dtype=np.float32)
        self.sgen_p_mw = np.zeros((n, HOURS, len(net.sgen)), dtype=np.float32)
        self.unreachable = np.zeros((n, HOURS, n_dev), dtype=bool)
        self.forced = np.zeros((n, HOURS, n_dev), dtype=bool)
        self.injection = np.zeros((n, HOURS, n_dev))
        self.any_injection = np.zeros(n, dtype=bool)
        self.outages: list[tuple[frozenset[tuple[str, int]], ...]] = [
            (frozenset(),) * HOURS for _ in range(n)
        ]
        # id(scenario) -> (scenario, down, forced, value); the scenario is kept so ids stay unique
        self._scenario_cache: dict[int, tuple[ResolvedScenario, _B, _B, _F64]] = {}

    def fill(self, row: int, day: int, inj: DayInjections, scenario: ResolvedScenario) -> None:
        """Write one row's day (its injections and resolved scenario)."""
        self.day[row] = day
        self.load_p_mw[row] = inj.load_p_mw
        self.load_q_mvar[row] = inj.load_q_mvar
        self.gen_p_mw[row] = inj.gen_p_mw
        self.sgen_p_mw[row] = inj.sgen_p_mw
        self.outages[row] = scenario.outages
        down, forced, value = self._scenario_arrays(scenario)
        self.unreachable[row], self.forced[row], self.injection[row] = down, forced, value
        self.any_injection[row] = forced.any()

    def copy_row(self, source: DayTable, row: int, rows: _I64 | None = None) -> None:
        """Write ``source``'s row ``row`` (a day filled there) into ``rows`` (None: every row).

        ``source`` must be a table of the same case; its day is copied as it is (loads,
        dispatch, outages, DoS, injections).
        """
        r = _ALL if rows is None else rows
        self.day[r] = source.day[row]
        self.load_p_mw[r] = source.load_p_mw[row]
        self.load_q_mvar[r] = source.load_q_mvar[row]
        self.gen_p_mw[r] = source.gen_p_mw[row]
        self.sgen_p_mw[r] = source.sgen_p_mw[row]
        self.unreachable[r] = source.unreachable[row]
        self.forced[r] = source.forced[row]
        self.injection[r] = source.injection[row]
        self.any_injection[r] = source.any_injection[row]
        outages = source.outages[row]
        for i in range(len(self.outages)) if rows is None else rows.tolist():
            self.outages[i] = outages

    def same_row(self, source: DayTable, row: int, mine: int = 0) -> bool:
        """Whether row ``mine`` holds the same day as ``source``'s row ``row`` (every array)."""
        return bool(
            self.day[mine] == source.day[row]
            and self.any_injection[mine] == source.any_injection[row]
            and self.outages[mine] == source.outages[row]
            and np.array_equal(self.load_p_mw[mine], source.load_p_mw[row])
            and np.array_equal(self.load_q_mvar[mine], source.load_q_mvar[row])
            and np.array_equal(self.gen_p_mw[mine], source.gen_p_mw[row])
            and np.array_equal(self.sgen_p_mw[mine], source.sgen_p_mw[row])
            and np.array_equal(self.unreachable[mine], source.unreachable[row])
            and np.array_equal(self.forced[mine], source.forced[row])
            and np.array_equal(self.injection[mine], source.injection[row])
        )

    def _scenario_arrays(self, scenario: ResolvedScenario) -> tuple[_B, _B, _F64]:
        key = id(scenario)
        if key not in self._scenario_cache:
            n_dev = self._columns.n_dev
            down = np.zeros((HOURS, n_dev), dtype=bool)
            forced = np.zeros((HOURS, n_dev), dtype=bool)
            value = np.zeros((HOURS, n_dev))
            for h in range(HOURS):
                for name in scenario.unreachable[h]:
                    down[h, self._names[name]] = True
                for name, v in scenario.injections[h].items():
                    forced[h, self._names[name]] = True
                    value[h, self._names[name]] = v
            value = np.where(forced, self._columns.force(value), 0.0)
            self._scenario_cache[key] = (scenario, down, forced, value)
        _, down, forced, value = self._scenario_cache[key]
        return down, forced, value


class BatchStep(NamedTuple):
    """One hour's outcome for the rows stepped (row ``k`` of every array: ``rows[k]``).

    Attributes:
        setting: (m, n_dev) device settings after the step (0/1, tap, battery set-point MW).
        battery_p_mw: (m, n_bat) delivered (projected) battery power, MW.
        soc: (m, n_bat) SoC after the step.
        vm_pu: (m, n_bus) voltages, p.u. (NaN where diverged).
        converged: (m,) the power flow converged.
        losses_mw, load_mw, total_mw: (m,) losses, demand, total power injected, MW.
        terms: (m, 7) the reward terms, columns :data:`TERM_COLUMNS`.
        reward: (m,) ``R = -F_volt - F_ctrl - F_power (- F_diverge)``.
        delivered: (m, n_dev) each device's command was delivered.
        switches: (m,) capacitor changes plus tap steps.
    """

    setting: _F64
    battery_p_mw: _F64
    soc: _F64
    vm_pu: _F64
    converged: _B
    losses_mw: _F64
    load_mw: _F64
    total_mw: _F64
    terms: _F64
    reward: _F64
    delivered: _B
    switches: _F64


class GridBatch:
    """N grids of one case under the env's physics (see the module docstring).

    Args:
        case: the case.
        n: number of grids.
        weights: the reward weights.
        solver: ``"lightsim2grid"`` or ``"pandapower"`` (the reference: every row solved by
            :func:`~gridresponder.grid.reference.solve_reference`, ~500x slower).

    Attributes:
        setting: (N, n_dev) true device settings (capacitors 0/1, taps, battery set-points MW).
        battery_p_mw, soc: (N, n_bat) delivered battery power (MW) and SoC.
        vm_pu: (N, n_bus) voltages of each row's last solve (NaN after a diverged one).
        converged, losses_mw, load_mw: (N,) of each row's last solve.
        hour: (N,) the hour each row's next step controls.
        days: the rows' :class:`DayTable`.
    """

    def __init__(
        self, case: Case, n: int, weights: rw.RewardWeights, solver: str = "lightsim2grid"
    ) -> None:
        self.case, self.n, self.weights, self.solver = case, n, weights, solver
        self.flow = BatchPowerFlow(case, n)
        self.bank = BatteryBank([BatteryLimits.of(b) for b in case.batteries])
        self.cols = cols = DeviceColumns(case)
        self.days = DayTable(case, cols, n)
        band = case.spec.band
        self.vm_min_pu, self.vm_max_pu = band.vm_min_pu, band.vm_max_pu
        #: (n_cap + n_oltc + 2 n_bat, 4) F_ctrl as one product: rows are the capacitor
        #: changes, tap steps, delivered discharge (MW) and SoC deviations; columns the
        #: cap, reg, dis and soc terms of :mod:`gridresponder.env.reward`.
        w, nc, no, nb = weights, cols.n_cap, cols.n_oltc, cols.n_bat
        self.ctrl_weights = np.zeros((nc + no + 2 * nb, 4))
        self.ctrl_weights[:nc, 0] = w.w_cap
        self.ctrl_weights[nc : nc + no, 1] = w.w_reg
        self.ctrl_weights[nc + no : nc + no + nb, 2] = w.w_dis / cols.p_max_mw
        self.ctrl_weights[nc + no + nb :, 3] = w.w_soc
        self.setting = np.tile(cols.initial, (n, 1))
        self.battery_p_mw = np.zeros((n, cols.n_bat))
        self.soc = np.tile(self.bank.soc_init, (n, 1))
        self.vm_pu = np.full((n, case.n_bus), np.nan)
        self.converged = np.ones(n, dtype=bool)
        self.losses_mw = np.zeros(n)
        self.load_mw = np.zeros(n)
        self.hour = np.zeros(n, dtype=np.int64)
        self._all = np.arange(n)

    # -- views by device kind ------------------------------------------------------------
    def cap_on(self, row: int) -> list[int]:
        """(n_cap,) row's capacitor status, 0/1."""
        return self.setting[row, self.cols.cap].astype(np.int64).tolist()

    def tap_pos(self, row: int) -> list[int]:
        """(n_oltc,) row's tap positions."""
        return self.setting[row, self.cols.tap].astype(np.int64).tolist()

    def battery_set_mw(self, row: int) -> list[float]:
        """(n_bat,) row's battery set-points, MW."""
        return self.setting[row, self.cols.bat].tolist()

    # -- episodes ------------------------------------------------------------------------
    def start(self, rows: _I64) -> None:
        """Start the rows' days (filled in :attr:`days`): nominal devices, hour 0 solved.

        Capacitors off, taps at 0 (clipped into range), batteries idle at ``soc_init``.
        """
        r = np.asarray(rows, dtype=np.int64)
        self.setting[r] = self.cols.initial
        self.battery_p_mw[r] = 0.0
        self.soc[r] = self.bank.soc_init
        self.hour[r] = 0
        self.flow.reset_warm_start(r.tolist())
        sol = self._solve(r, self.hour[r], self.setting[r], self.battery_p_mw[r])
        self.vm_pu[r], self.converged[r] = sol.vm_pu, sol.converged
        self.losses_mw[r], self.load_mw[r] = sol.losses_mw, sol.load_mw

    # -- one hour ------------------------------------------------------------------------
    def transition(self, rows: _I64 | None, command: _F64, delivered: _B) -> BatchStep:
        """The hour's outcome for ``rows`` (does not change the state: see :meth:`commit`).

        The power-flow models do move on (their warm start and applied setpoints).

        Args:
            rows: (m,) grid indices, each at most once, each before its hour 24; None: all
                (the fast path: basic slicing instead of fancy indexing).
            command: (m, n_dev) the settings asked for.
            delivered: (m, n_dev) which commands reached their device.
        """
        cols = self.cols
        sel = _ALL if rows is None else rows
        idx = self._all if rows is None else rows
        h = self.hour[sel]
        prev, soc0 = self.setting[sel], self.soc[sel]
        setting = np.where(delivered, command, prev)
        if self.days.any_injection[sel].any():
            d = self.days
            setting = np.where(d.forced[idx, h], d.injection[idx, h], setting)
        p = self.bank.project(soc0, setting[:, cols.bat])
        sol = self._solve(idx, h, setting, p)
        soc = self.bank.advance(soc0, p)
        dsw = np.abs(setting[:, cols.switched] - prev[:, cols.switched])
        terms, total = reward_terms(self, h, dsw, p, soc0, soc, sol)
        reward = -(terms[:, 0] + (terms[:, 1] + terms[:, 2] + terms[:, 3] + terms[:, 4])
                   + terms[:, 5] + terms[:, 6])  # fmt: skip
        return BatchStep(setting, p, soc, sol.vm_pu, sol.converged, sol.losses_mw, sol.load_mw,
                         total, terms, reward, delivered, dsw.sum(axis=1))  # fmt: skip

    def commit(self, rows: _I64 | None, step: BatchStep) -> None:
        """Make ``step`` the rows' state and move them to the next hour (None: all rows)."""
        r = _ALL if rows is None else rows
        self.setting[r], self.battery_p_mw[r], self.soc[r] = (
            step.setting,
            step.battery_p_mw,
            step.soc,
        )
        self.vm_pu[r], self.converged[r] = step.vm_pu, step.converged
        self.losses_mw[r], self.load_mw[r] = step.losses_mw, step.load_mw
        self.hour[r] += 1

    def _solve(self, rows: _I64, hour: _I64, setting: _F64, p: _F64) -> BatchSolution:
        d, h, cols = self.days, np.minimum(hour, HOURS - 1), self.cols
        if self.solver == "pandapower":
            return self._solve_reference(rows, setting, p, h)
        rl = rows.tolist()
        return self.flow.solve(
            None if rows is self._all else rl,
            setting[:, cols.switched],
            p,
            d.load_p_mw[rows, h],
            d.load_q_mvar[rows, h],
            d.gen_p_mw[rows, h],
            d.sgen_p_mw[rows, h],
            [d.outages[i][hh] for i, hh in zip(rl, h.tolist(), strict=True)],
        )

    def _solve_reference(self, rows: _I64, setting: _F64, p: _F64, h: _I64) -> BatchSolution:
        """The rows solved by pandapower (same inputs, float32 loads included)."""
        from gridresponder.grid.reference import solve_reference

        d, cols, out = self.days, self.cols, []
        for k, (i, hh) in enumerate(zip(rows.tolist(), h.tolist(), strict=True)):
            sp = Setpoints(setting[k, cols.tap].astype(np.int64), setting[k, cols.cap] >= 0.5,
                           p[k].astype(np.float32).astype(float), np.zeros(cols.n_bat),
                           d.load_p_mw[i, hh].astype(float), d.load_q_mvar[i, hh].astype(float),
                           d.gen_p_mw[i, hh].astype(float), d.outages[i][hh],
                           d.sgen_p_mw[i, hh].astype(float))  # fmt: skip
            out.append(solve_reference(self.case, sp))
        return BatchSolution(
            np.array([r.vm_pu for r in out]).reshape(len(rows), -1),
            np.array([r.converged for r in out], dtype=bool),
            np.array([r.losses_mw if r.converged else np.nan for r in out]),
            np.array([r.load_mw for r in out]),
        )


def reward_terms(
    batch: GridBatch,
    hour: _I64,
    switch_steps: _F64,
    p_mw: _F64,
    soc_before: _F64,
    soc_after: _F64,
    sol: BatchSolution,
) -> tuple[_F64, _F64]:
    """(m, 7) reward terms (columns :data:`TERM_COLUMNS`) and (m,) total injected power, MW.

    :mod:`gridresponder.env.reward`'s formulas on arrays, for rows at ``hour`` (m,), with
    ``switch_steps`` (m, n_cap + n_oltc) the capacitor changes and tap steps; a diverged row
    has ``F_volt = F_power = 0`` and ``F_diverge = w_diverge * n_bus * (24 - hour)``.
    """
    w = batch.weights
    vm, ok = sol.vm_pu, sol.converged
    out = np.empty((len(hour), 7))
    # fmax ignores NaN: a diverged row adds nothing
    excess = np.fmax(vm - batch.vm_max_pu, 0.0) + np.fmax(batch.vm_min_pu - vm, 0.0)
    out[:, 0] = excess.sum(axis=1)
    soc_c = soc_after if w.soc_at == "next" else soc_before
    per_device = np.hstack(
        [switch_steps, np.maximum(p_mw, 0.0), np.abs(soc_c - batch.bank.soc_init)]
    )
    # F_ctrl's four terms at once (a sum, not a BLAS product: rows stay exact whatever m is)
    out[:, 1:5] = (per_device[:, :, None] * batch.ctrl_weights).sum(axis=1)
    total = sol.load_mw + sol.losses_mw + np.maximum(-p_mw, 0.0).sum(axis=1)
    usable = ok & (total > 0.0)
    out[:, 5] = w.w_power * np.divide(sol.losses_mw, total, out=np.zeros_like(total), where=usable)
    out[:, 6] = 0.0
    if not ok.all():
        bad = ~ok
        out[bad, 0] = 0.0
        out[bad, 6] = w.w_diverge * batch.case.n_bus * (HOURS - hour[bad])
    return out, total


class DosTelemetry:
    """What the control centre holds per device through the ideal or the DoS channel.

    :class:`~gridresponder.cyber.channel.DosChannel`'s semantics for N rows at once: a device
    under DoS times out (RTT = ``timeout_ms``), keeps the values last received and ages; one
    never heard from reads its nominal state (off, tap 0, initial SoC) and age ``inf``; any
    other answers at ``rtt_ms`` with fresh values. The ideal channel is this with nothing
    attacked.

    Attributes:
        setting: (N, n_dev) the settings the control centre holds (batteries: unused).
        soc: (N, n_bat) the SoC it holds.
        reachable: (N, n_dev) 1.0 where the last poll got an answer.
        rtt_ms, age_s: (N, n_dev) the last poll's RTT and the telemetry's age.
    """

    def __init__(self, batch: GridBatch, rtt_ms: float = 15.0, timeout_ms: float = 5000.0) -> None:
        n, n_dev = batch.n, batch.cols.n_dev
        self._b, self.rtt_ok_ms, self.timeout_ms = batch, rtt_ms, timeout_ms
        self.setting = np.tile(batch.cols.initial, (n, 1))
        self.soc = np.tile(batch.bank.soc_init, (n, 1))
        self.heard = np.zeros((n, n_dev), dtype=bool)
        self.reachable = np.ones((n, n_dev))
        self.rtt_ms = np.full((n, n_dev), rtt_ms)
        self.age_s = np.zeros((n, n_dev))

    def reset(self, rows: _I64) -> None:
        """Forget what the rows' devices reported (a new episode)."""
        b = self._b
        self.setting[rows], self.soc[rows] = b.cols.initial, b.bank.soc_init
        self.heard[rows] = False
        self.reachable[rows], self.rtt_ms[rows], self.age_s[rows] = 1.0, self.rtt_ok_ms, 0.0

    def poll(self, rows: _I64 | None, attacked: _B, dt_s: float) -> None:
        """Poll the rows' devices (their true state now; None: all rows).

        Args:
            rows: (m,) grid indices, or None for all.
            attacked: (m, n_dev) devices under DoS this hour.
            dt_s: seconds since the previous poll.
        """
        r = _ALL if rows is None else rows
        b, fresh = self._b, ~attacked
        if attacked.any():
            self.setting[r] = np.where(fresh, b.setting[r], self.setting[r])
            self.soc[r] = np.where(fresh[:, b.cols.bat], b.soc[r], self.soc[r])
            heard = self.heard[r] | fresh
            self.heard[r] = heard
            self.age_s[r] = np.where(fresh, 0.0, np.where(heard, self.age_s[r] + dt_s, np.inf))
            self.reachable[r] = fresh
            self.rtt_ms[r] = np.where(fresh, self.rtt_ok_ms, self.timeout_ms)
            return
        self.setting[r], self.soc[r] = b.setting[r], b.soc[r]
        self.heard[r], self.age_s[r], self.reachable[r], self.rtt_ms[r] = (
            True,
            0.0,
            1.0,
            self.rtt_ok_ms,
        )
