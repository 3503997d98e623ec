"""Can a case's Volt-Var devices put every bus in band under UC1 / UC2 (issue item 8)?

    python examples/uc_feasibility.py --quick                  # the annual peak day only
    python examples/uc_feasibility.py --days 351 358 43        # chosen days
    python examples/uc_feasibility.py --case ieee24-sized --idle-p --opf event --quick
    python examples/uc_feasibility.py --scan --quick --top-load --idle-p   # sizing scan

For every hour of every day and scenario the study asks whether ANY device setting puts every
bus in ``[vm_min_pu, vm_max_pu]`` (0.95-1.05 pu), two ways (docs/feasibility.md has the
results):

1. **Local search** over the joint discrete settings with the project's power flow
   (``PowerFlow.solve_lean``): coordinate descent (one device at a time; short ranges scanned
   fully, long ones coarse-to-fine: every 4th value, then ±3 around the best; sweeps until a
   fixed point) minimising the total band excess (:func:`gridresponder.band.band_excess_pu`,
   the reward's F_volt) from many starts (the other search's and the previous hour's best,
   neutral, all capacitors on, all capacitors on with every tap at full LV boost, ``--starts``
   random ones), then ``--kicks`` random 4-device perturbations of the best (iterated local
   search); it stops at the first point with zero excess. Two device sets: **env** = what
   ``VoltVarEnv`` can command (capacitors on/off, taps -16..16, battery P on its 33 levels,
   battery Q = 0) and **+Q** = the same plus each battery's reactive power on 17 levels in
   ``±q_max_mvar`` (the inverter capability the spec gives; the env does not expose it). A
   tiny tie-break (1e-7 per unit of |P| / p_max) prefers idle batteries; ``--idle-p`` fixes
   battery P at 0 in both searches and in the OPF (no stored energy used at all).
2. **AC OPF** (``pandapower.runopp``, PIPS, power-flow start then flat start), a continuous
   relaxation at the tap positions of the best +Q point: every capacitor a controllable
   reactive injection in ``0 .. q_mvar * vm_max_pu**2`` (the most the shunt delivers inside
   the band, so every discrete setting is inside the relaxation), every battery a
   controllable injection with ``|P| <= p_max_mw`` and ``|Q| <= q_max_mvar``, bus limits
   0.95-1.05 everywhere, generators and static generators at their dispatch, generator and
   slack voltages fixed at the case's setpoints (``controllable = False``; ``--gen-v-free``
   frees the generator voltages within the band), generator / slack Q unlimited and no
   thermal limits (the project's power flow enforces neither). The **plain OPF** answers
   "converges with every bus in band?"; a **diagnostic OPF** adds a virtual reactive source
   at every bus (``|Q| <= 300`` MVAr, cost ``Q**2``) whose MVAr show where and how much
   support is missing (the binding buses). An hour the search solved gets the plain OPF
   first; one it did not gets the diagnostic first, and the plain one where the diagnostic
   misses < 1 MVAr, failed, or ``--plain-always``. ``--opf-taps`` adds an outer coordinate
   search on the tap positions (±3 per tap, one sweep) with the diagnostic OPF inside,
   minimising the missing MVAr, at the worst hour of every day and scenario (``worst``,
   default), every OPF hour (``all``) or none; the plain OPF then re-checks the best taps.
   ``--opf``: which hours get an OPF (default ``failed``: the event hours the +Q search left
   out of band; ``event``: every event hour). PIPS is local: a failure is strong numerical
   evidence, not a certificate.

Loads: the RTS-79 profile of the day with the per-load hourly variation drawn from
``numpy.random.default_rng(day + --seed-offset)``, or with ``--top-load`` every load at the
top of that variation (x 1.05); dispatch follows load
(:class:`gridresponder.grid.operating.DayInjections`). Hours 0-5 precede the UC events (they
start at 06:00): the normal grid, solved once for both scenarios. The study is hour by hour:
battery energy (SoC) is not coupled across hours (the ``P used`` column says whether the best
point needs battery active power; ``--idle-p`` removes it).

``--scan`` (item 3) runs the study, on the given days and ``--hours``, for each pair of an
extra capacitor of ``--cap-sizes`` MVAr at ``--scan-bus`` (0: none) and a reactive capability
of ``--bat-q-sizes`` MVAr for the battery at ``--bat-bus`` (0: the case's own), each case
built in memory from the spec (``dataclasses.replace``), and prints the event hours left out
of band (env, +Q) and OPF-infeasible per scenario.

Output: one line per hour and a summary per day/scenario (markdown tables); ``--json PATH``
writes every number. A variant named ``<case>-<suffix>`` that a scenario file does not list
yet uses ``<case>``'s scenario (same buses and devices).
"""

# ruff: noqa: T201  (a script: it prints its tables)
from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandapower as pp

from gridresponder.band import band_excess_pu
from gridresponder.cases import Case, case_from_spec, load_case
from gridresponder.cases.calendar import HOURS
from gridresponder.cases.profiles import day_profile
from gridresponder.cases.scenarios import ResolvedScenario, get_scenario, resolve
from gridresponder.cases.spec import CapacitorSpec, CaseSpec
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow
from gridresponder.grid.operating import DayInjections

#: The study's days: the heaviest validation/test day of every season run, the annual peak
#: (351, validation week 51) and the heaviest test day (358), and a light day (216, the
#: lightest fall test day) for over-voltage at light load.
DEFAULT_DAYS = (351, 358, 43, 57, 204, 225, 216)
#: ``--quick``: the annual peak day.
QUICK_DAYS = (351,)
P_LEVELS = 33  # battery P: (k / 16 - 1) * p_max_mw, k = 0..32 (the env's levels)
Q_LEVELS = 17  # battery Q: (j / 8 - 1) * q_max_mvar, j = 0..16
REG = 1e-7  # tie-break weight on battery |P| / p_max (prefers idle batteries)
VM_TOL = 1e-6  # the project's band tolerance (gridresponder.band.VM_TOL_PU)
OPF_TOL = 1e-4  # an OPF bus voltage this far outside the band still counts as in band
VIRT_MAX = 300.0  # MVAr, each virtual source of the diagnostic OPF
VIRT_ZERO = 0.1  # MVAr: total virtual need below this is "no support missing"


# -- the hours -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Hour:
    """What the controls do not set in one hour (the power flow's list inputs)."""

    day: int
    hour: int
    multiplier: float
    load_p: list[float]
    load_q: list[float]
    gen_p: list[float]
    sgen_p: list[float]
    outages: frozenset[tuple[str, int]]


def scenario_for(case: Case, name: str) -> ResolvedScenario:
    """``name`` resolved against ``case`` (a variant named ``ieee24-*`` uses ieee24's file)."""
    try:
        scen = get_scenario(case.name, name)
    except InputError:  # a variant not (yet) listed in the scenario file's ``cases``
        scen = get_scenario(case.name.split("-")[0], name)
    return resolve(scen, case)


def day_hours(
    case: Case, scen: ResolvedScenario, day: int, seed: int, *, top_load: bool = False
) -> list[Hour]:
    """The 24 hours of ``day`` under ``scen``.

    Per-load variation from ``default_rng(seed)``, or with ``top_load`` every load at the top
    of the env's range (factor ``1 + bus_variation``: the heaviest hour an episode can draw).
    """
    spec = case.spec.profile
    prof = day_profile(spec, day, len(case.net.load), np.random.default_rng(seed))
    if top_load:
        top = np.full_like(prof.bus_factors, 1.0 + spec.bus_variation)
        prof = dataclasses.replace(prof, bus_factors=top)
    inj = DayInjections.of(case, prof, scen)
    return [
        Hour(
            day,
            h,
            float(prof.multiplier[h]),
            inj.load_p_mw[h].tolist(),
            inj.load_q_mvar[h].tolist(),
            inj.gen_p_mw[h].tolist(),
            inj.sgen_p_mw[h].tolist(),
            scen.outages[h],
        )
        for h in range(HOURS)
    ]


# -- 1. the multi-start local search -----------------------------------------------------------
@dataclass
class SearchResult:
    """The best point one local search found for one hour."""

    excess_pu: float
    x: list[int]
    vm_pu: list[float] | None
    evals: int
    start_excess: list[float] = field(default_factory=list)


class LocalSearch:
    """Coordinate descent over the case's joint discrete device settings.

    ``x`` = capacitor status (0/1) ..., tap positions ..., battery P level (0..32) ...,
    battery Q level (0..16) ... in the case's device order.
    """

    def __init__(self, case: Case, pf: PowerFlow, *, battery_q: bool, idle_p: bool = False) -> None:
        self.case, self.pf, self.with_q = case, pf, battery_q
        self.nc, self.no, self.nb = len(case.capacitors), len(case.oltcs), len(case.batteries)
        self.p_lev = [[(k / 16 - 1) * b.p_max_mw for k in range(P_LEVELS)] for b in case.batteries]
        self.q_lev = [[(j / 8 - 1) * b.q_max_mvar for j in range(Q_LEVELS)] for b in case.batteries]
        self.values: list[list[int]] = (
            [[0, 1]] * self.nc
            + [list(range(o.tap_min, o.tap_max + 1)) for o in case.oltcs]
            + [[P_LEVELS // 2] if idle_p else list(range(P_LEVELS))] * self.nb
            + [list(range(Q_LEVELS)) if battery_q else [Q_LEVELS // 2]] * self.nb
        )
        self.lo, self.hi = case.spec.vm_min_pu, case.spec.vm_max_pu
        self.evals = 0

    # the layout of x
    def caps(self, x: Sequence[int]) -> list[int]:
        """Capacitor status of ``x``."""
        return list(x[: self.nc])

    def taps(self, x: Sequence[int]) -> list[int]:
        """Tap positions of ``x``."""
        return list(x[self.nc : self.nc + self.no])

    def battery_p(self, x: Sequence[int]) -> list[float]:
        """Battery active power of ``x`` (generator convention), MW."""
        o = self.nc + self.no
        return [self.p_lev[i][x[o + i]] for i in range(self.nb)]

    def battery_q(self, x: Sequence[int]) -> list[float]:
        """Battery reactive power of ``x`` (generator convention), MVAr."""
        o = self.nc + self.no + self.nb
        return [self.q_lev[i][x[o + i]] for i in range(self.nb)]

    def neutral(self) -> list[int]:
        """Capacitors off, taps 0, batteries idle."""
        return [0] * (self.nc + self.no) + [P_LEVELS // 2] * self.nb + [Q_LEVELS // 2] * self.nb

    def solve(self, x: Sequence[int], hr: Hour) -> list[float] | None:
        """Bus voltages at ``x`` (None: diverged)."""
        self.evals += 1
        vm, _ = self.pf.solve_lean(
            self.taps(x),
            self.caps(x),
            self.battery_p(x),
            self.battery_q(x),
            hr.load_p,
            hr.load_q,
            hr.gen_p,
            hr.outages,
            hr.sgen_p,
        )
        return None if vm is None else vm.tolist()

    def cost(self, x: Sequence[int], hr: Hour) -> tuple[float, float, list[float] | None]:
        """``(objective, band excess, vm)``; a diverged solve costs infinity."""
        vm = self.solve(x, hr)
        if vm is None:
            return math.inf, math.inf, None
        e = band_excess_pu(vm, self.lo, self.hi)
        o = self.nc + self.no
        reg = REG * sum(abs(x[o + i] - P_LEVELS // 2) / 16 for i in range(self.nb))
        return e + reg, e, vm

    def _candidates(self, k: int, cur: int, probe: Any) -> list[int]:
        """Values of coordinate ``k`` to try (``probe`` evaluates a coarse set first).

        All of them for a short range (capacitors, battery Q), else coarse-to-fine: every 4th
        value and the ends, then every value within ±3 of the best of those.
        """
        vals = self.values[k]
        if len(vals) <= 9:
            return [v for v in vals if v != cur]
        coarse = sorted({*vals[::4], vals[-1]} - {cur})
        best_v = probe(coarse)
        return [v for v in vals if abs(v - best_v) <= 3 and v != cur and v not in coarse]

    def descend(
        self, x: list[int], hr: Hour, rng: np.random.Generator, max_sweeps: int = 12
    ) -> tuple[float, float, list[int], list[float] | None]:
        """Coordinate descent from ``x`` (one device at a time, its best value kept).

        Returns ``(objective, band excess, x, vm)``; stops as soon as the excess is 0.
        """
        state = list(self.cost(x, hr)) + [x]  # objective, excess, vm, x
        order = list(range(len(x)))

        def probe(k: int, values: Sequence[int]) -> int:
            base, best_v = state[3], state[3][k]
            for v in values:
                y = list(base)
                y[k] = v
                c, e, w = self.cost(y, hr)
                if c < state[0] - 1e-12:
                    state[:] = [c, e, w, y]
                    best_v = v
            return best_v

        for _ in range(max_sweeps):
            before = state[0]
            rng.shuffle(order)
            for k in order:
                cur = state[3][k]
                rest = self._candidates(k, cur, lambda vs, k=k: probe(k, vs))
                probe(k, rest)
                if state[1] <= 0.0:
                    return state[0], state[1], state[3], state[2]
            if state[0] >= before - 1e-12:
                break
        return state[0], state[1], state[3], state[2]

    def random_point(self, rng: np.random.Generator) -> list[int]:
        """A uniformly random setting."""
        return [int(vals[rng.integers(len(vals))]) for vals in self.values]

    def polish(self, x: list[int], hr: Hour) -> tuple[list[int], list[float] | None]:
        """Idle every battery whose active power a feasible point does not need."""
        vm = self.solve(x, hr)
        o = self.nc + self.no
        for i in range(self.nb):
            if x[o + i] == P_LEVELS // 2:
                continue
            y = list(x)
            y[o + i] = P_LEVELS // 2
            w = self.solve(y, hr)
            if w is not None and band_excess_pu(w, self.lo, self.hi) <= 0.0:
                x, vm = y, w
        return x, vm

    def run(
        self,
        hr: Hour,
        rng: np.random.Generator,
        *,
        n_random: int,
        kicks: int,
        extra_starts: Sequence[list[int]] = (),
    ) -> SearchResult:
        """Multi-start coordinate descent plus ``kicks`` perturbations of the best point.

        Stops at the first point with zero excess (then idles the batteries it can).
        """
        self.evals = 0
        boost = [1] * self.nc + [o.tap_min for o in self.case.oltcs]
        boost += [P_LEVELS // 2] * self.nb + [Q_LEVELS // 2] * self.nb
        all_on = [1] * self.nc + [0] * self.no + [P_LEVELS // 2] * self.nb
        all_on += [Q_LEVELS // 2] * self.nb
        starts = [*[self._legal(s) for s in extra_starts], self.neutral(), all_on, boost]
        starts += [self.random_point(rng) for _ in range(n_random)]
        found = []
        for s in starts:
            found.append(self.descend(list(s), hr, rng))
            if found[-1][1] <= 0.0:
                break
        best = min(found, key=lambda r: r[0])
        for _ in range(kicks):
            if best[1] <= 0.0:
                break
            y = list(best[2])
            for k in rng.choice(len(y), size=min(4, len(y)), replace=False):
                vals = self.values[int(k)]
                y[int(k)] = int(vals[rng.integers(len(vals))])
            cand = self.descend(y, hr, rng)
            if cand[0] < best[0]:
                best = cand
        x, vm = list(best[2]), best[3]
        if best[1] <= 0.0:
            x, vm = self.polish(x, hr)
        return SearchResult(best[1], x, vm, self.evals, [r[1] for r in found])

    def _legal(self, x: Sequence[int]) -> list[int]:
        """``x`` with every coordinate moved into this search's value set."""
        return [
            v if v in vals else vals[len(vals) // 2] for v, vals in zip(x, self.values, strict=True)
        ]


# -- 2. the AC OPF relaxation ---------------------------------------------------------------
@dataclass
class OpfResult:
    """What the OPF said about one hour (at ``taps``, the best tap vector tried)."""

    taps: list[int]
    plain: bool | None  # plain relaxation converged with every bus in band (None: not run)
    need_mvar: float | None  # diagnostic OPF: total virtual support (None: not run / failed)
    need_by_bus: dict[int, float] = field(default_factory=dict)
    opf_runs: int = 0
    seconds: float = 0.0

    @property
    def feasible(self) -> bool:
        """The plain relaxation converged with every bus in band."""
        return self.plain is True


class Opf:
    """The hour's relaxation as a pandapower net; :meth:`study` gives an hour's verdict."""

    def __init__(
        self,
        case: Case,
        *,
        gen_v_free: bool = False,
        idle_p: bool = False,
        plain_always: bool = False,
    ) -> None:
        self.case = case
        self.gen_v_free = gen_v_free
        self.p_frac = 0.0 if idle_p else 1.0
        self.plain_always = plain_always

    def net(self, hr: Hour, taps: Sequence[int], *, virtual: bool) -> pp.pandapowerNet:
        """The OPF network of ``hr`` at ``taps`` (a modified copy of the case's net)."""
        case = self.case
        net = case.copy_net()
        net.load["p_mw"] = hr.load_p
        net.load["q_mvar"] = hr.load_q
        net.gen["p_mw"] = hr.gen_p
        net.sgen["p_mw"] = hr.sgen_p
        for element, idx in hr.outages:
            net[element].at[idx, "in_service"] = False
        for o, t in zip(case.oltcs, taps, strict=True):
            net.trafo.at[o.trafo_index, "tap_pos"] = int(t)
        net.sgen["controllable"] = False
        net.gen["controllable"] = self.gen_v_free
        net.gen["min_q_mvar"], net.gen["max_q_mvar"] = -1e4, 1e4
        if self.gen_v_free:  # P fixed at the dispatch, voltage free inside the band
            net.gen["min_p_mw"] = net.gen["p_mw"]
            net.gen["max_p_mw"] = net.gen["p_mw"]
            net.gen["min_vm_pu"] = case.spec.vm_min_pu
            net.gen["max_vm_pu"] = case.spec.vm_max_pu
        net.ext_grid["controllable"] = False
        net.ext_grid["min_p_mw"], net.ext_grid["max_p_mw"] = -1e4, 1e4
        net.ext_grid["min_q_mvar"], net.ext_grid["max_q_mvar"] = -1e4, 1e4
        net.line["max_loading_percent"] = 1e5
        net.trafo["max_loading_percent"] = 1e5
        net.bus["min_vm_pu"] = case.spec.vm_min_pu
        net.bus["max_vm_pu"] = case.spec.vm_max_pu
        net.poly_cost = net.poly_cost.iloc[0:0]
        net.pwl_cost = net.pwl_cost.iloc[0:0]
        qmax = case.spec.vm_max_pu**2
        for c in case.capacitors:
            net.shunt.at[c.shunt_index, "in_service"] = False
            pp.create_sgen(net, c.bus - 1, p_mw=0.0, q_mvar=0.0, name=f"cap:{c.name}",
                           controllable=True, min_p_mw=0.0, max_p_mw=0.0,
                           min_q_mvar=min(0.0, c.q_mvar * qmax),
                           max_q_mvar=max(0.0, c.q_mvar * qmax))  # fmt: skip
        for b in case.batteries:
            net.storage.at[b.storage_index, "in_service"] = False
            pp.create_sgen(net, b.bus - 1, p_mw=0.0, q_mvar=0.0, name=f"bat:{b.name}",
                           controllable=True, min_p_mw=-b.p_max_mw * self.p_frac,
                           max_p_mw=b.p_max_mw * self.p_frac,
                           min_q_mvar=-b.q_max_mvar, max_q_mvar=b.q_max_mvar)  # fmt: skip
        if virtual:
            for bus in net.bus.index:
                i = pp.create_sgen(net, bus, p_mw=0.0, q_mvar=0.0, name=f"virt:{bus + 1}",
                                   controllable=True, min_p_mw=0.0, max_p_mw=0.0,
                                   min_q_mvar=-VIRT_MAX, max_q_mvar=VIRT_MAX)  # fmt: skip
                pp.create_poly_cost(net, i, "sgen", cp1_eur_per_mw=0.0, cq2_eur_per_mvar2=1.0)
        else:  # a feasibility problem: minimise the slack's import (the losses), nothing else
            pp.create_poly_cost(net, net.ext_grid.index[0], "ext_grid", cp1_eur_per_mw=1.0)
        return net

    def _solve(self, net: pp.pandapowerNet) -> bool:
        """``runopp`` from a power-flow start, then (if that fails) from a flat one."""
        for init in ("pf", "flat"):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    pp.runopp(net, numba=False, verbose=False, init=init)
            except (pp.OPFNotConverged, pp.LoadflowNotConverged):
                continue
            if net.OPF_converged:
                return True
        return False

    def feasible(self, hr: Hour, taps: Sequence[int]) -> bool:
        """Does the plain relaxation converge with every bus in band?"""
        net = self.net(hr, taps, virtual=False)
        if not self._solve(net):
            return False
        vm = net.res_bus.vm_pu.to_numpy()
        lo, hi = self.case.spec.vm_min_pu - OPF_TOL, self.case.spec.vm_max_pu + OPF_TOL
        return bool(np.all((vm >= lo) & (vm <= hi)))

    def need(self, hr: Hour, taps: Sequence[int]) -> tuple[float | None, dict[int, float]]:
        """Diagnostic OPF: total virtual MVAr and the buses that need some (|Q| >= 0.5)."""
        net = self.net(hr, taps, virtual=True)
        if not self._solve(net):
            return None, {}
        names = net.sgen["name"].fillna("")
        virt = net.res_sgen.q_mvar[names.str.startswith("virt:")]
        by_bus = {
            int(names[i].split(":")[1]): round(float(q), 1)
            for i, q in virt.items()
            if abs(q) >= 0.5
        }
        return float(np.abs(virt.to_numpy()).sum()), by_bus

    def study(
        self, hr: Hour, taps: list[int], *, search_taps: bool, plain_first: bool = False
    ) -> OpfResult:
        """The OPF verdict on one hour at ``taps`` (then, optionally, a tap search).

        ``plain_first``: run the plain relaxation first (an hour the local search solved).
        Otherwise the diagnostic OPF first; the plain one settles the hour when the missing
        support is under 1 MVAr, when the diagnostic failed, when ``search_taps`` or when
        ``plain_always``.
        """
        t0 = time.perf_counter()
        runs, plain = 0, None
        if plain_first:
            plain, runs = self.feasible(hr, taps), 1
            if plain:
                return OpfResult(taps, True, 0.0, {}, runs, time.perf_counter() - t0)
        need, by_bus = self.need(hr, taps)
        runs += 1
        best = list(taps)
        if search_taps and need is not None and need >= VIRT_ZERO:
            for k, o in enumerate(self.case.oltcs):
                for move in (-3, 3):
                    cand = list(best)
                    cand[k] = min(o.tap_max, max(o.tap_min, cand[k] + move))
                    if cand[k] == best[k]:
                        continue
                    n2, b2 = self.need(hr, cand)
                    runs += 1
                    if n2 is not None and n2 < need - 1e-3:
                        best, need, by_bus = cand, n2, b2
                if need < VIRT_ZERO:
                    break
        if plain is None and (need is None or need < 1.0 or search_taps or self.plain_always):
            plain = self.feasible(hr, best)
            runs += 1
        if plain:
            need, by_bus = 0.0, {}
        return OpfResult(best, plain, need, by_bus, runs, time.perf_counter() - t0)


# -- the study ------------------------------------------------------------------------------
@dataclass
class HourRow:
    """One hour's findings."""

    scenario: str
    day: int
    hour: int
    multiplier: float
    env_excess: float
    env_out: dict[int, float]
    q_excess: float
    q_out: dict[int, float]
    q_x: list[int]
    q_needs_p: bool
    opf: OpfResult | None = None


def out_of_band(case: Case, vm: list[float] | None) -> dict[int, float]:
    """Bus number → voltage of the buses outside the band (tolerance included)."""
    if vm is None:
        return {0: float("nan")}
    lo, hi = case.spec.vm_min_pu - VM_TOL, case.spec.vm_max_pu + VM_TOL
    return {b + 1: round(v, 4) for b, v in enumerate(vm) if v < lo or v > hi}


def study(
    case: Case,
    scenarios: Sequence[str],
    days: Sequence[int],
    *,
    n_random: int,
    kicks: int,
    opf_mode: str,
    opf_taps: str,
    seed_offset: int = 0,
    gen_v_free: bool = False,
    idle_p: bool = False,
    plain_always: bool = False,
    hours_only: Sequence[int] | None = None,
    top_load: bool = False,
    verbose: bool = True,
) -> list[HourRow]:
    """Run both methods on every hour; print one line per hour as it goes."""
    pf = PowerFlow(case, validate=False)
    env_ls = LocalSearch(case, pf, battery_q=False, idle_p=idle_p)
    q_ls = LocalSearch(case, pf, battery_q=True, idle_p=idle_p)
    opf = Opf(case, gen_v_free=gen_v_free, idle_p=idle_p, plain_always=plain_always)
    rows: list[HourRow] = []
    cache: dict[tuple[int, int, frozenset[tuple[str, int]]], HourRow] = {}
    for name in scenarios:
        scen = scenario_for(case, name)
        for day in days:
            hours = day_hours(case, scen, day, day + seed_offset, top_load=top_load)
            day_rows: list[HourRow] = []
            prev: list[int] | None = None
            for hr in hours:
                if hours_only is not None and hr.hour not in hours_only:
                    continue
                key = (hr.day, hr.hour, hr.outages)
                if key in cache:  # pre-event hours: the same grid for both scenarios
                    row = dataclasses.replace(cache[key], scenario=name)
                    rows.append(row)
                    day_rows.append(row)
                    prev = row.q_x
                    continue
                rng = np.random.default_rng([day, hr.hour, len(hr.outages)])
                extra = [prev] if prev is not None else []
                e = env_ls.run(hr, rng, n_random=n_random, kicks=kicks, extra_starts=extra)
                q = q_ls.run(hr, rng, n_random=n_random, kicks=kicks, extra_starts=[e.x, *extra])
                row = HourRow(
                    name,
                    day,
                    hr.hour,
                    hr.multiplier,
                    e.excess_pu,
                    out_of_band(case, e.vm_pu),
                    q.excess_pu,
                    out_of_band(case, q.vm_pu),
                    q.x,
                    any(p != 0.0 for p in q_ls.battery_p(q.x)),
                )
                prev = q.x
                if opf_mode == "all" or (
                    hr.outages
                    and (opf_mode == "event" or (opf_mode == "failed" and bool(row.q_out)))
                ):
                    row.opf = opf.study(
                        hr, q_ls.taps(q.x), search_taps=opf_taps == "all", plain_first=not row.q_out
                    )
                cache[key] = row
                rows.append(row)
                day_rows.append(row)
                if verbose:
                    print(hour_line(row), flush=True)
            if opf_taps == "worst" and opf_mode != "none":
                event = [r for r in day_rows if r.opf is not None and not r.opf.feasible]
                if event:
                    worst = max(event, key=lambda r: r.q_excess)
                    hr = hours[worst.hour]
                    worst.opf = opf.study(hr, worst.opf.taps, search_taps=True)  # type: ignore[union-attr]
                    if verbose:
                        print("  tap search at the worst hour:", hour_line(worst), flush=True)
    return rows


# -- tables -----------------------------------------------------------------------------------
def _fmt_out(d: dict[int, float]) -> str:
    return " ".join(f"{b}:{v:.3f}" for b, v in sorted(d.items())) or "-"


def _fmt_opf(r: OpfResult | None) -> str:
    if r is None:
        return "n/a"
    if r.feasible:
        return "feasible"
    plain = {None: "", True: "", False: "; plain OPF: no"}[r.plain]
    if r.need_mvar is None:
        return f"infeasible (diagnostic did not converge){plain}"
    need = " ".join(f"{b}:{q:+.0f}" for b, q in sorted(r.need_by_bus.items()))
    need = need or "< 0.5 at every bus"
    return f"infeasible: {r.need_mvar:.1f} MVAr missing ({need}){plain}"


def hour_line(r: HourRow) -> str:
    """One markdown row of the hour table."""
    taps = "" if r.opf is None else f" taps {r.opf.taps}"
    return (
        f"| {r.scenario} | {r.day} | {r.hour:2d} | {r.multiplier:.3f} | {r.env_excess:.4f} | "
        f"{_fmt_out(r.env_out)} | {r.q_excess:.4f} | {_fmt_out(r.q_out)} | "
        f"{'yes' if r.q_needs_p else 'no'} | {_fmt_opf(r.opf)}{taps} |"
    )


HOUR_HEAD = (
    "| scen | day | h | load× | excess env | out of band (env) | excess +Q | out of band (+Q) "
    "| P used | OPF relaxation |\n|---|---|---|---|---|---|---|---|---|---|"
)


def summary(rows: Sequence[HourRow]) -> str:
    """Per day and scenario: violated hours / bus-hours for both device sets, OPF verdicts."""
    lines = [
        "| scen | day | viol. h (env) | bus-h (env) | viol. h (+Q) | bus-h (+Q) | "
        "OPF infeasible h | binding buses (+Q) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    keys = sorted({(r.scenario, r.day) for r in rows}, key=lambda k: (k[0], k[1]))
    for scen, day in keys:
        rs = [r for r in rows if r.scenario == scen and r.day == day]
        env_h = sum(1 for r in rs if r.env_out)
        env_bh = sum(len(r.env_out) for r in rs)
        q_h = sum(1 for r in rs if r.q_out)
        q_bh = sum(len(r.q_out) for r in rs)
        with_opf = [r for r in rs if r.opf is not None]
        opf_bad = sum(1 for r in with_opf if not r.opf.feasible)  # type: ignore[union-attr]
        opf_txt = f"{opf_bad} of {len(with_opf)}" if with_opf else "n/a"
        buses = sorted({b for r in rs for b in r.q_out})
        lines.append(
            f"| {scen} | {day} | {env_h} | {env_bh} | {q_h} | {q_bh} | {opf_txt} | "
            f"{', '.join(map(str, buses)) or '-'} |"
        )
    return "\n".join(lines)


# -- 3. the sizing scan -----------------------------------------------------------------------
def sized_spec(base: CaseSpec, bus: int, cap_mvar: float, bat_bus: int, bat_q: float) -> CaseSpec:
    """``base`` with an extra capacitor and a larger battery Q capability.

    A capacitor of ``cap_mvar`` at ``bus`` (0: none); the battery at ``bat_bus`` gets ``bat_q``
    MVAr of reactive capability (0: its own).
    """
    caps = base.capacitors
    if cap_mvar > 0:
        caps = (*caps, CapacitorSpec(f"Capacitor {bus}", bus, float(cap_mvar)))
    bats = tuple(
        dataclasses.replace(b, q_max_mvar=float(bat_q)) if b.bus == bat_bus and bat_q > 0 else b
        for b in base.batteries
    )
    name = f"{base.name}-c{bus}x{cap_mvar:g}-b{bat_bus}q{bat_q:g}"
    return dataclasses.replace(base, name=name, capacitors=caps, batteries=bats)


def scan(
    base: Case,
    scenarios: Sequence[str],
    days: Sequence[int],
    cap_bus: int,
    cap_sizes: Sequence[float],
    bat_bus: int,
    bat_q_sizes: Sequence[float],
    *,
    n_random: int,
    kicks: int,
    opf_mode: str,
    hours_only: Sequence[int] | None = None,
    top_load: bool = False,
    idle_p: bool = False,
) -> list[dict[str, Any]]:
    """For each size pair: event hours left out of band (+Q search) and OPF-infeasible."""
    out = []
    for cap in cap_sizes:
        for bq in bat_q_sizes:
            case = case_from_spec(sized_spec(base.spec, cap_bus, cap, bat_bus, bq))
            t0 = time.perf_counter()
            rows = study(case, scenarios, days, n_random=n_random, kicks=kicks,
                         opf_mode=opf_mode, opf_taps="none", hours_only=hours_only,
                         top_load=top_load, idle_p=idle_p, verbose=False)  # fmt: skip
            ev = [r for r in rows if r.hour >= 6]
            res = {
                "cap_bus": cap_bus,
                "cap_mvar": cap,
                "bat_bus": bat_bus,
                "bat_q_mvar": bq or None,
                "env_bad_hours": {s: sum(1 for r in ev if r.scenario == s and r.env_out)
                                  for s in scenarios},
                "q_bad_hours": {s: sum(1 for r in ev if r.scenario == s and r.q_out)
                                for s in scenarios},
                "q_worst_excess": max(r.q_excess for r in ev),
                "opf_bad_hours": "n/a" if opf_mode == "none" else {
                    s: sum(1 for r in ev if r.scenario == s and r.opf is not None
                           and not r.opf.feasible) for s in scenarios},
                "buses": sorted({b for r in ev for b in r.q_out}),
                "seconds": round(time.perf_counter() - t0, 1),
            }  # fmt: skip
            print(
                f"| {cap:g} | {bq or 'as case'} | {res['env_bad_hours']} | {res['q_bad_hours']} | "
                f"{res['q_worst_excess']:.4f} | {res['opf_bad_hours']} | {res['buses']} |",
                flush=True,
            )
            out.append(res)
    return out


# -- main -------------------------------------------------------------------------------------
def _jsonable(rows: Sequence[HourRow]) -> list[dict[str, Any]]:
    return [dataclasses.asdict(r) for r in rows]


def main() -> None:
    """Parse the options, run the study (or the scan), print the tables."""
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--case", default="ieee24", help="case name or spec .toml")
    ap.add_argument("--scenarios", nargs="+", default=["uc1", "uc2"])
    ap.add_argument("--days", type=int, nargs="+", default=None)
    ap.add_argument("--quick", action="store_true", help="one day: the annual peak (351)")
    ap.add_argument("--starts", type=int, default=5, help="random starts per hour and search")
    ap.add_argument("--kicks", type=int, default=3, help="perturbations of the best point")
    ap.add_argument("--opf", choices=("failed", "event", "all", "none"), default="failed",
                    help="hours that get the OPF: event hours the +Q search left out of band "
                         "(failed), every event hour (event), every hour (all)")  # fmt: skip
    ap.add_argument("--opf-taps", choices=("worst", "all", "none"), default="worst",
                    help="hours whose OPF gets the outer tap search")  # fmt: skip
    ap.add_argument("--idle-p", action="store_true",
                    help="battery P = 0 in both searches and the OPF (no energy)")  # fmt: skip
    ap.add_argument("--plain-always", action="store_true",
                    help="run the plain OPF in every OPF hour (default: only where the "
                         "diagnostic misses < 1 MVAr, and at the tap-searched hours)")  # fmt: skip
    ap.add_argument("--gen-v-free", action="store_true",
                    help="OPF: generator voltages free in the band (P still fixed)")  # fmt: skip
    ap.add_argument("--seed-offset", type=int, default=0)
    ap.add_argument("--hours", type=int, nargs="+", default=None, help="only these hours")
    ap.add_argument("--top-load", action="store_true",
                    help="every load at 1 + bus_variation (not the seeded draw)")  # fmt: skip
    ap.add_argument("--scan", action="store_true", help="the sizing scan instead of the study")
    ap.add_argument("--scan-bus", type=int, default=3)
    ap.add_argument("--cap-sizes", type=float, nargs="+", default=[0, 60, 80, 100, 120])
    ap.add_argument("--bat-bus", type=int, default=22)
    ap.add_argument("--bat-q-sizes", type=float, nargs="+", default=[0, 30, 35])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    logging.getLogger("pandapower").setLevel(logging.ERROR)
    days = tuple(args.days) if args.days else (QUICK_DAYS if args.quick else DEFAULT_DAYS)
    case = load_case(args.case)
    t0 = time.perf_counter()
    print(f"case {case.name}, scenarios {args.scenarios}, days {list(days)}, "
          f"{args.starts} random starts + {args.kicks} kicks, OPF {args.opf} / taps "
          f"{args.opf_taps}{', generator voltages free' if args.gen_v_free else ''}"
          f"{', every load at its top factor' if args.top_load else ''}"
          f"{', batteries at P = 0' if args.idle_p else ''}\n")  # fmt: skip
    if args.scan:
        print("| cap MVAr | bat Q MVAr | env: bad event h | +Q: bad event h | +Q worst excess "
              "| OPF infeasible h | buses |\n|---|---|---|---|---|---|---|")  # fmt: skip
        res: Any = scan(case, args.scenarios, days, args.scan_bus, args.cap_sizes, args.bat_bus,
                        args.bat_q_sizes, n_random=args.starts, kicks=args.kicks,
                        opf_mode=args.opf, hours_only=args.hours,
                        top_load=args.top_load, idle_p=args.idle_p)  # fmt: skip
    else:
        print(HOUR_HEAD)
        rows = study(case, args.scenarios, days, n_random=args.starts, kicks=args.kicks,
                     opf_mode=args.opf, opf_taps=args.opf_taps, seed_offset=args.seed_offset,
                     gen_v_free=args.gen_v_free, idle_p=args.idle_p,
                     plain_always=args.plain_always, hours_only=args.hours,
                     top_load=args.top_load)  # fmt: skip
        print("\n" + summary(rows))
        res = _jsonable(rows)
    print(f"\n{time.perf_counter() - t0:.0f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=1, default=str))


if __name__ == "__main__":
    main()
