"""Where a generated case's devices go, and what the grid does without them.

Every step is a measurement on the case's own power flow (:class:`~gridresponder.grid.PowerFlow`,
the RTS-79 profile of :mod:`gridresponder.cases.profiles`), never a guess:

1. **Generator voltages** (:func:`opf_setpoints`): pandapower's AC OPF at the profile's lightest
   load, with every bus held ``margin_pu`` inside the band (where that OPF does not converge,
   a little less far in, the band itself or slightly wider, then without branch ratings).
   Light load is when the voltages run high; fixing the generators there leaves the day's
   heavy hours to sag, which is the problem the devices are placed for.
2. **The no-control day** (:func:`no_control`): each sampled day's 24 hours solved with every
   device at neutral; per bus, the bus-hours below and above the band and the worst deficit.
3. **Capacitors** (:func:`place_capacitors`): a probe case with a capacitor of ``probe_mvar`` at
   every load bus that no generator regulates gives, at the worst hour, one finite-difference
   column of dV/dQ per candidate (each solved alone). Greedy cover: each round takes the candidate
   whose capacitor removes the most remaining deficit (linear in its sensitivities), sized to its
   own area's largest deficit (5 MVAr steps), until no deficit is left or the count is reached.
   3b. **Reactors** (:func:`reactor_cover`, only when asked for: ``n_reactors``): the same
   cover of the no-control excess above the band itself, at the hour with the highest voltage
   off the generators, with a probe reactor at every bus above the band that no generator
   regulates. (3c, over what the greedy search leaves above the band, is
   :mod:`gridresponder.casegen.residual`.)
4. **OLTCs** (:func:`place_oltcs`): on existing transformers, ranked by the no-control
   deviation of their LV bus over the day (then by rating).
5. **Batteries** (:func:`place_batteries`): at the largest loads (load centres), each sized to
   ``battery_share`` of the peak system load shared among them, 4 h of energy.
6. **Substations** and the WAN: :mod:`gridresponder.casegen.scada_layout`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt
import pandapower as pp

from gridresponder.cases import Case
from gridresponder.cases.calendar import HOURS
from gridresponder.cases.profiles import day_profile
from gridresponder.cases.registry import case_from_spec
from gridresponder.cases.scenarios import Scenario, resolve
from gridresponder.cases.spec import BatterySpec, CapacitorSpec, CaseSpec, OltcSpec
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow, Setpoints
from gridresponder.grid.operating import DayConditions

#: The fallback insets step down from the margin by this much, to the band itself, p.u.
OPF_INSET_STEP_PU = 0.0025
#: Then the band is widened by these, p.u. (insets below 0: outside the band).
OPF_WIDENINGS_PU = (0.01, 0.02)


def opf_insets(margin_pu: float) -> tuple[float, ...]:
    """How far inside the band the OPF tries to hold every bus, in order, p.u.

    The margin, then down in :data:`OPF_INSET_STEP_PU` steps to 0 (the band itself), then
    the band widened by :data:`OPF_WIDENINGS_PU` (negative insets). Some grids' OPF does
    not converge with every bus that far in, with generator voltages alone (case300
    converges at 0.0025 pu, not at 0.005); a slightly narrower or wider band still gives the
    generators an optimised voltage profile, and the devices placed next cover the rest.
    """
    n = math.floor(round(margin_pu / OPF_INSET_STEP_PU, 6))
    steps = [round(margin_pu - k * OPF_INSET_STEP_PU, 6) for k in range(n + 1)]
    if steps[-1] > 0:
        steps.append(0.0)
    return (*steps, *(-w for w in OPF_WIDENINGS_PU))


@dataclass(frozen=True, slots=True)
class OpfSetpoints:
    """Generator voltage set-points from the light-load OPF.

    Attributes:
        vm_setpoints: ``(bus, vm_pu)`` for every in-service generator and slack bus.
        converged: whether pandapower's OPF converged at some inset (when not, the case's
            own set-points are kept, clipped into the shrunk band, and the evidence says so).
        load_scale: the load multiplier the OPF ran at.
        cost: the OPF's objective (NaN when it did not converge).
        inset_pu: how far inside the band the converged OPF held every bus, p.u.: the first
            of :func:`opf_insets` that converged (negative: outside the band; NaN when none
            converged).
        band_pu: ``(vm_min, vm_max)`` the converged OPF held every bus within, p.u. (NaN,
            NaN when none converged).
        branch_limits: whether the converged OPF kept the case's branch ratings (True when
            none converged: nothing was dropped).
    """

    vm_setpoints: tuple[tuple[int, float], ...]
    converged: bool
    load_scale: float
    cost: float
    inset_pu: float
    band_pu: tuple[float, float]
    branch_limits: bool


def opf_setpoints(spec: CaseSpec, margin_pu: float) -> OpfSetpoints:
    """Generator voltages of pandapower's AC OPF at the profile's lightest load (step 1).

    The OPF runs on the spec's network (its ``remove_gen_buses`` applied, no devices). Loads
    and dispatch are scaled by ``spec.profile.load_min``; the generators start from their
    own set-points clipped into ``[vm_min + margin, vm_max - margin]``, and every bus is
    held within ``[vm_min + inset, vm_max - inset]`` for the first of
    :func:`opf_insets` (``margin_pu``) whose OPF converges. Where none does, the same
    insets are tried without the case's branch ratings: the OPF is here for voltages, and
    some cases' own base case overloads their branches (case1354pegase loads 64
    transformers rated 100 MVA to up to 300 %).
    """
    bare = replace(spec, vm_setpoints=(), capacitors=(), oltcs=(), batteries=())
    base = case_from_spec(bare)
    lo, hi = spec.vm_min_pu + margin_pu, spec.vm_max_pu - margin_pu
    scale = spec.profile.load_min

    def light_load() -> pp.pandapowerNet:
        net = base.copy_net()
        net.load[["p_mw", "q_mvar"]] *= scale
        net.gen["p_mw"] *= scale
        net.sgen["p_mw"] *= scale
        net.gen["vm_pu"] = net.gen.vm_pu.clip(lo, hi)
        net.ext_grid["vm_pu"] = net.ext_grid.vm_pu.clip(lo, hi)
        return net

    insets = opf_insets(margin_pu)
    for limits, inset in ((limits, x) for limits in (True, False) for x in insets):
        net = light_load()
        if not limits:
            for table in ("line", "trafo"):
                if len(net[table]):
                    net[table]["max_loading_percent"] = math.inf
        net.bus["min_vm_pu"] = spec.vm_min_pu + inset
        net.bus["max_vm_pu"] = spec.vm_max_pu - inset
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                pp.runopp(net, numba=False, verbose=False)
            except pp.optimal_powerflow.OPFNotConverged:
                continue
        vm_bus = net.res_bus.vm_pu
        break
    else:  # none converged: the case's own set-points, clipped
        net, inset, limits, vm_bus = light_load(), math.nan, True, None
    setpoints: dict[int, float] = {}
    for table in ("gen", "ext_grid"):
        t = net[table]
        for i in t.index[t.in_service.to_numpy(dtype=bool)]:
            b = int(t.at[i, "bus"])
            vm = float(t.at[i, "vm_pu"]) if vm_bus is None else float(vm_bus.at[b])
            setpoints[b + 1] = round(vm, 4)
    converged = vm_bus is not None
    cost = float(net.res_cost) if converged else math.nan
    band = (round(spec.vm_min_pu + inset, 6), round(spec.vm_max_pu - inset, 6))  # 0.9525
    return OpfSetpoints(
        tuple(sorted(setpoints.items())), converged, scale, cost, inset, band, limits
    )


@dataclass(frozen=True, slots=True)
class NoControl:
    """The sampled days with every device at neutral (step 2).

    Attributes:
        days: the days solved.
        under: (n_bus,) bus-hours below the band, summed over the days.
        over: (n_bus,) bus-hours above the band.
        deficit_pu: (n_bus,) worst shortfall below ``vm_min + margin`` (0 where none), p.u.
        excess_pu: (n_bus,) worst excess above ``vm_max - margin``, p.u.
        worst: ``(day, hour)`` with the lowest voltage.
        highest: ``(day, hour)`` with the highest voltage at a bus no generator regulates.
        diverged: hours whose power flow did not converge.
    """

    days: tuple[int, ...]
    under: npt.NDArray[np.int64]
    over: npt.NDArray[np.int64]
    deficit_pu: npt.NDArray[np.float64]
    excess_pu: npt.NDArray[np.float64]
    worst: tuple[int, int]
    highest: tuple[int, int]
    diverged: int

    @property
    def violations_per_day(self) -> float:
        """Bus-hours outside the band per day, over the hours that converged."""
        return float(self.under.sum() + self.over.sum()) / len(self.days)


def hour_setpoints(case: Case, day: int, hour: int, scenario: Scenario) -> Setpoints:
    """The neutral set-points with ``day``'s ``hour`` applied (no per-load variation)."""
    prof = day_profile(case.spec.profile, day, len(case.net.load), None)
    return DayConditions(case, prof, resolve(scenario, case))[hour].apply(Setpoints.neutral(case))


def no_control(
    case: Case, days: tuple[int, ...], scenario: Scenario, margin_pu: float
) -> NoControl:
    """Solve every hour of ``days`` with the devices at neutral (step 2)."""
    band = case.spec.band
    flow = PowerFlow(case)
    n = case.n_bus
    under = np.zeros(n, dtype=np.int64)
    over = np.zeros(n, dtype=np.int64)
    deficit = np.zeros(n)
    excess = np.zeros(n)
    worst, worst_vm, diverged = (days[0], 0), math.inf, 0
    highest, highest_vm = (days[0], 0), -math.inf
    regulated = regulated_buses(case)
    free = np.array([int(b) not in regulated for b in case.bus_numbers])
    for day in days:
        prof = day_profile(case.spec.profile, day, len(case.net.load), None)
        cond = DayConditions(case, prof, resolve(scenario, case))
        for h in range(HOURS):
            r = flow.solve(cond[h].apply(Setpoints.neutral(case)))
            if not r.converged:
                diverged += 1
                continue
            vm = r.vm_pu
            under += band.below(vm)
            over += band.above(vm)
            deficit = np.maximum(deficit, band.vm_min_pu + margin_pu - vm)
            excess = np.maximum(excess, vm - (band.vm_max_pu - margin_pu))
            if float(vm.min()) < worst_vm:
                worst, worst_vm = (day, h), float(vm.min())
            top = float(vm[free].max()) if free.any() else -math.inf
            if top > highest_vm:  # where a reactor could act: no generator holds the bus
                highest, highest_vm = (day, h), top
    return NoControl(
        days,
        under,
        over,
        np.maximum(deficit, 0.0),
        np.maximum(excess, 0.0),
        worst,
        highest,
        diverged,
    )


def regulated_buses(case: Case) -> frozenset[int]:
    """Case bus numbers whose voltage a generator or the slack holds."""
    net = case.net
    out: set[int] = set()
    for table in ("gen", "ext_grid"):
        t = net[table]
        out |= {int(b) + 1 for b in t.bus[t.in_service.to_numpy(dtype=bool)]}
    return frozenset(out)


def dv_dq(
    spec: CaseSpec, candidates: tuple[int, ...], setpoints: Setpoints, probe_mvar: float
) -> npt.NDArray[np.float64]:
    """(n_cand, n_bus) dV/dQ by finite differences, p.u. per MVAr (steps 3 and 3b).

    One probe capacitor of ``probe_mvar`` per candidate bus, switched on alone at
    ``setpoints``' hour (an absent column, all zeros, where that solve diverges). A negative
    ``probe_mvar`` probes with reactors: the rows are then the drop per MVAr absorbed.
    """
    probes = tuple(CapacitorSpec(f"probe {b}", b, probe_mvar) for b in candidates)
    case = case_from_spec(replace(spec, capacitors=probes, oltcs=(), batteries=()))
    flow = PowerFlow(case)
    sp = setpoints.with_(cap_on=np.zeros(len(probes), dtype=bool))
    base = flow.solve(sp)
    if not base.converged:
        msg = f"{spec.name}: the probed no-control hour diverges: no sensitivities to place by"
        raise InputError(msg)
    out = np.zeros((len(candidates), case.n_bus))
    for k in range(len(candidates)):
        on = np.zeros(len(probes), dtype=bool)
        on[k] = True
        r = flow.solve(sp.with_(cap_on=on))
        if r.converged:
            out[k] = (r.vm_pu - base.vm_pu) / probe_mvar
    return out


def place_capacitors(
    candidates: tuple[int, ...],
    sens: npt.NDArray[np.float64],
    deficit_pu: npt.NDArray[np.float64],
    bus_numbers: npt.NDArray[np.int64],
    n_max: int,
    *,
    q_max_mvar: float,
    step_mvar: float = 5.0,
) -> tuple[CapacitorSpec, ...]:
    """Greedy deficit cover (step 3): at most ``n_max`` capacitors, one per bus.

    Each round sizes every remaining candidate to the largest deficit of its own area (the
    buses it moves by at least half as much as its own bus), rounded up to ``step_mvar`` and
    capped at ``q_max_mvar``, and takes the one that covers the most remaining deficit.
    """
    cover = _cover(candidates, sens, deficit_pu, bus_numbers, n_max, q_max_mvar, step_mvar)
    return tuple(CapacitorSpec(f"Capacitor {b}", b, q) for b, q in cover)


def place_reactors(
    candidates: tuple[int, ...],
    drop: npt.NDArray[np.float64],
    excess_pu: npt.NDArray[np.float64],
    bus_numbers: npt.NDArray[np.int64],
    n_max: int,
    *,
    q_max_mvar: float,
    step_mvar: float = 5.0,
) -> tuple[CapacitorSpec, ...]:
    """The same cover of the excess above the band (step 3b): at most ``n_max`` reactors.

    ``drop`` is (n_cand, n_bus), the voltage drop per MVAr absorbed at each candidate (p.u.,
    :func:`dv_dq` with a negative probe); the reactors come back as switched shunts of
    negative ``q_mvar``.
    """
    cover = _cover(candidates, drop, excess_pu, bus_numbers, n_max, q_max_mvar, step_mvar)
    return tuple(CapacitorSpec(f"Reactor {b}", b, -q) for b, q in cover)


def _cover(
    candidates: tuple[int, ...],
    sens: npt.NDArray[np.float64],
    need_pu: npt.NDArray[np.float64],
    bus_numbers: npt.NDArray[np.int64],
    n_max: int,
    q_max_mvar: float,
    step_mvar: float,
) -> list[tuple[int, float]]:
    """``(bus, MVAr)`` of the greedy cover of ``need_pu`` (n_bus,) by ``sens``, by bus."""
    left = need_pu.astype(np.float64).copy()
    free = list(range(len(candidates)))
    out: list[tuple[int, float]] = []
    pos = {int(b): k for k, b in enumerate(bus_numbers)}
    while len(out) < n_max and left.max() > 1e-6 and free:
        best, best_cover, best_q = -1, 0.0, 0.0
        for k in free:
            s = sens[k]
            own = s[pos[candidates[k]]]
            if own <= 0:
                continue
            area = s >= 0.5 * own
            need = float(np.max(left[area] / s[area])) if area.any() else 0.0
            if need <= 0:
                continue
            q = float(min(q_max_mvar, step_mvar * math.ceil(need / step_mvar)))
            cover = float(np.minimum(left, np.maximum(s, 0.0) * q).sum())
            if cover > best_cover:
                best, best_cover, best_q = k, cover, q
        if best < 0:
            break
        left = np.maximum(left - np.maximum(sens[best], 0.0) * best_q, 0.0)
        free.remove(best)
        out.append((candidates[best], best_q))
    return sorted(out)


def reactor_cover(
    bare: CaseSpec,
    case: Case,
    nc: NoControl,
    margin_pu: float,
    n_max: int,
    *,
    q_max_mvar: float,
    probe_mvar: float,
    scenario: Scenario,
) -> tuple[CapacitorSpec, ...]:
    """Step 3b: at most ``n_max`` reactors over the no-control excess above the band itself.

    Only the buses the no-control days take above the band are covered, and only to the band
    (``nc.excess_pu`` less ``margin_pu``): an excess inside the margin is the taps' and the
    capacitors' to correct (switched out at night). Candidates: those buses, where no generator
    regulates; their drops per MVAr absorbed (:func:`dv_dq`, a reactor probe of ``probe_mvar``)
    at the hour with the highest voltage. None when ``n_max`` is 0 or no bus is above the band.

    Args:
        bare: ``case``'s spec without devices.
        case: the round's case (set-points applied, no devices).
        nc: its no-control day, measured with ``margin_pu``.
        margin_pu: the round's margin, p.u.
        n_max: most reactors.
        q_max_mvar: the largest reactor, MVAr.
        probe_mvar: the probe's size, MVAr (> 0).
        scenario: the scenario of the highest hour (``normal``).
    """
    over = np.maximum(nc.excess_pu - margin_pu, 0.0)
    regulated = regulated_buses(case)
    cands = tuple(
        int(b) for k, b in enumerate(case.bus_numbers) if over[k] > 0 and int(b) not in regulated
    )
    if n_max == 0 or not cands:
        return ()
    sp = hour_setpoints(case, *nc.highest, scenario)
    drop = dv_dq(bare, cands, sp, -probe_mvar)
    return place_reactors(cands, drop, over, case.bus_numbers, n_max, q_max_mvar=q_max_mvar)


def place_oltcs(case: Case, nc: NoControl, n_max: int) -> tuple[OltcSpec, ...]:
    """OLTCs on the ``n_max`` existing transformers whose LV bus deviates most (step 4).

    Rank: bus-hours outside the band at the LV bus, then its worst deficit or excess, then the
    transformer's rating; transformers with a parallel unit are left out.
    """
    net = case.net
    rows: list[tuple[float, float, float, int, int]] = []
    pairs = list(zip(net.trafo.hv_bus.astype(int), net.trafo.lv_bus.astype(int), strict=True))
    for i, (hv, lv) in zip(net.trafo.index, pairs, strict=True):
        if pairs.count((hv, lv)) > 1 or not bool(net.trafo.at[i, "in_service"]):
            continue  # parallel units share one tap changer in practice: not placed here
        hours = float(nc.under[lv] + nc.over[lv])
        dev = float(max(nc.deficit_pu[lv], nc.excess_pu[lv]))
        rows.append((hours, dev, float(net.trafo.at[i, "sn_mva"]), hv + 1, lv + 1))
    rows.sort(reverse=True)
    return tuple(OltcSpec(f"OLTC {h}-{lo}", h, lo) for *_, h, lo in rows[:n_max])


def place_batteries(case: Case, n: int, share: float) -> tuple[BatterySpec, ...]:
    """``n`` batteries at the buses with the largest load (step 5), 4 h of energy each.

    Power: ``share`` of the peak system load (``profile.load_max`` × the case's load) over
    ``n``, rounded down to 5 MW (at least 5 MW).
    """
    net = case.net
    by_bus = net.load.groupby("bus").p_mw.sum().sort_values(ascending=False)
    peak_mw = float(net.load.p_mw.sum()) * case.spec.profile.load_max
    p_mw = max(5.0, 5.0 * math.floor(share * peak_mw / max(n, 1) / 5.0))
    return tuple(
        BatterySpec(f"Battery {int(b) + 1}", int(b) + 1, p_mw, 4.0 * p_mw)
        for b in sorted(int(x) for x in by_bus.index[:n])
    )
