"""Case-level RID: the operating point of a scenario hour, its states, controllers and roles.

:func:`rid_for_case` is the whole pipeline of RID.md §2.1 on a shipped (or user) case:

1. **Operating point.** Day ``[rid].day`` of the case spec (default: the typical winter
   weekday, day 8) through :class:`~gridresponder.grid.operating.DayConditions`; loads and
   dispatch × ``[rid].load_scale``; every device at neutral (capacitors off, taps 0, batteries
   idle); the scenario's outages of that hour removed. Solved with
   ``pandapower.runpp(enforce_q_lims=True)`` after the spec's ``q_limit_overrides``, so bus
   types are those after Q-limit enforcement.
2. **Hour.** ``hour`` if given, else ``[rid].hour``, else the hour with the most severe
   uncontrolled violation: the largest sum over PQ buses of ``max(v_min − |V|, 0) +
   max(|V| − v_max, 0)`` (p.u.), among the hours at which the scenario's events are active
   (every hour for an event-free day); ties go to the earliest hour.
3. **States.** Voltage rows for the violated PQ buses (or ``[rid].monitored_buses``) and MW flow
   rows for the overloaded branches (pandapower ``loading_percent > 100``).
4. **Controllers.** ``"Capacitor k"`` (Q), ``"Battery k:P"`` / ``"Battery k:Q"``, OLTC taps
   when ``include_taps`` (per tap step), generators of ``[rid].controllable_gens``
   (``"Generator b:P"`` and ``":V"`` at a PV/REF bus, ``":Q"`` at a PQ bus).
5. **Ψ** decoupled by default (DC PTDF with ``[rid].slack_bus``), roles by name with
   device-level aggregation, then the scenario's DoS (``DeviceUnreachable`` at that hour)
   through :func:`~gridresponder.rid.analysis.rid_after_loss`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import pandapower as pp

from gridresponder.cases import Case, load_case
from gridresponder.cases.profiles import day_profile, typical_winter_weekday
from gridresponder.cases.scenarios import ResolvedScenario, get_scenario, resolve
from gridresponder.cases.spec import RidSpec
from gridresponder.errors import InputError
from gridresponder.grid.operating import DayConditions
from gridresponder.grid.reference import apply_to_net
from gridresponder.grid.setpoints import Setpoints
from gridresponder.rid.analysis import RidDelta, RidResult, rid_after_loss, rid_analyze
from gridresponder.rid.from_pandapower import (
    internal_branch,
    internal_bus,
    operating_point_from_pandapower,
    solve_pandapower,
)
from gridresponder.rid.jacobian import OperatingPoint
from gridresponder.rid.psi import Controller, PsiMatrix, State, build_psi

logger = logging.getLogger(__name__)

MODES = ("exact", "practical")


@dataclass(frozen=True)
class RidSettings:
    """The resolved modelling choices of one case-level RID run (``[rid]`` table + defaults).

    Attributes:
        day: day of the year (0–363).
        load_scale: extra multiplier on loads and dispatch.
        flow_model: ``"dc"`` or ``"ac"``.
        slack_bus: DC slack (case bus number), or None for the reference bus.
        q_limit_overrides: ``(bus, q_min_mvar, q_max_mvar)``.
        include_taps: OLTC tap channels in the voltage block.
        controllable_gens: generator buses with RID channels.
        monitored_buses: explicit voltage states, or None for the violated PQ buses.
        hour: the spec's fixed hour, or None.
    """

    day: int
    load_scale: float
    flow_model: str
    slack_bus: int | None
    q_limit_overrides: tuple[tuple[int, float, float], ...]
    include_taps: bool
    controllable_gens: tuple[int, ...]
    monitored_buses: tuple[int, ...] | None
    hour: int | None

    @classmethod
    def from_spec(cls, r: RidSpec, *, include_taps: bool | None = None) -> RidSettings:
        """Defaults for every field the spec leaves open."""
        return cls(
            day=typical_winter_weekday() if r.day is None else r.day,
            load_scale=1.0 if r.load_scale is None else float(r.load_scale),
            flow_model=r.flow_model or "dc",
            slack_bus=r.slack_bus,
            q_limit_overrides=r.q_limit_overrides,
            include_taps=bool(r.include_taps) if include_taps is None else include_taps,
            controllable_gens=r.controllable_gens or (),
            monitored_buses=r.monitored_buses,
            hour=r.hour,
        )


@dataclass(frozen=True)
class HourPoint:
    """One solved hour (devices at neutral).

    Attributes:
        hour: hour of the day.
        net: the solved pandapower net (treat as read-only).
        op: its operating point (internal numbering).
        severity_pu: sum of band violations over PQ buses, p.u.
    """

    hour: int
    net: pp.pandapowerNet = field(repr=False)
    op: OperatingPoint = field(repr=False)
    severity_pu: float


@dataclass(frozen=True)
class CaseRidResult:
    """RID of one case, scenario and hour, by DEVICE name.

    The role fields describe the controllers the operator still has: after the DoS when the
    scenario has one at that hour (``dos`` then holds the before / after comparison).

    Reduction percentages (the RL spaces, :func:`~gridresponder.rid.case_report.reductions`):

    * ``action_space_reduction_percent = 100 · (1 − n_acting / n_devices)``: the full env has
      one action per device of the case (capacitors, OLTCs, batteries, plus controllable
      generators); the reduced env lets only the acting devices act (the essential devices,
      critical ⊆ essential, of the post-DoS RID).
    * ``state_space_reduction_percent = 100 · (1 − (m + n_acting) / (n_bus + n_branch +
      n_devices))``: the full observation is every bus |V|, every branch flow and every
      device's state; the reduced one keeps the m monitored states (voltage and flow rows of
      Ψ) and the acting devices' states.

    Attributes:
        case: case name.
        scenario: scenario name.
        hour: analysed hour.
        mode: ``exact`` / ``practical``.
        settings: the modelling choices used.
        psi: the labelled Ψ with every controller (before any DoS).
        result: channel-level RID of the controllers left (after the DoS, if any).
        dos: the loss analysis, or None when no modelled device is unreachable at that hour.
        unreachable: devices under DoS at that hour (all of them, modelled or not).
        essential: essential devices (pivot order of their first channel).
        critical: critical devices (sorted).
        redundant: devices with an effective channel but none essential.
        ineffective: devices whose every channel is ineffective.
        groups: control support groups by device (a device may sit in two groups).
        fully_controllable: rank == number of states.
        states: state names (``"V bus 5"``, ``"P Line 14-16"``).
        state_buses: per state, its case bus numbers (one bus, or a branch's two ends).
        acting: devices that act in the reduced env.
        n_devices: devices in the full env.
        n_bus: buses of the case.
        n_branch: branches (lines + transformers) of the case.
        action_space_reduction_percent: see above.
        state_space_reduction_percent: see above.
        severity_by_hour: (24,) uncontrolled severity per hour (NaN = diverged or not solved).
    """

    case: str
    scenario: str
    hour: int
    mode: str
    settings: RidSettings
    psi: PsiMatrix = field(repr=False)
    result: RidResult = field(repr=False)
    dos: RidDelta | None = field(repr=False)
    unreachable: tuple[str, ...]
    essential: tuple[str, ...]
    critical: tuple[str, ...]
    redundant: tuple[str, ...]
    ineffective: tuple[str, ...]
    groups: tuple[tuple[str, ...], ...]
    fully_controllable: bool
    states: tuple[str, ...]
    state_buses: tuple[tuple[int, ...], ...]
    acting: tuple[str, ...]
    n_devices: int
    n_bus: int
    n_branch: int
    action_space_reduction_percent: float
    state_space_reduction_percent: float
    severity_by_hour: tuple[float, ...]


def _severity(op: OperatingPoint, vmin: float, vmax: float) -> float:
    vm = np.abs(op.v[op.pq])
    return float(np.sum(np.maximum(vmin - vm, 0.0) + np.maximum(vm - vmax, 0.0)))


def solve_hour(
    case: Case, day: DayConditions, hour: int, settings: RidSettings
) -> HourPoint | None:
    """Solve ``hour`` with devices at neutral and Q limits enforced; None if it diverges."""
    hc = day[hour]
    sp = hc.apply(Setpoints.neutral(case), settings.load_scale)
    net = apply_to_net(case, sp)
    for bus, lo, hi in settings.q_limit_overrides:
        rows = net.gen.index[net.gen.bus == bus - 1]
        if len(rows) == 0:
            raise InputError(f"{case.name}: [rid] q_limit_overrides: no generator at bus {bus}")
        net.gen.loc[rows, ["min_q_mvar", "max_q_mvar"]] = (lo, hi)
    try:
        solve_pandapower(net)
    except pp.LoadflowNotConverged:
        logger.warning("%s hour %d: power flow diverged", case.name, hour)
        return None
    op = operating_point_from_pandapower(net)
    return HourPoint(hour, net, op, _severity(op, case.spec.vm_min_pu, case.spec.vm_max_pu))


def active_hours(resolved: ResolvedScenario) -> range:
    """Hours at which the scenario's events are active (all 24 for an event-free day)."""
    first = resolved.scenario.first_event_hour
    return range(24) if first is None else range(first, 24)


def _branch_names(case: Case) -> dict[tuple[str, int], str]:
    from gridresponder.grid.powerflow import branch_info

    info = branch_info(case)
    return {(k, int(i)): n for k, i, n in zip(info.kind, info.index, info.names, strict=True)}


def select_states(
    case: Case, pt: HourPoint, settings: RidSettings
) -> tuple[list[State], list[tuple[int, ...]]]:
    """Voltage rows (violated PQ buses or the spec's monitored buses), then overloaded flows.

    Returns:
        The states and, for each, its case bus numbers (one bus, or a branch's two ends).
    """
    net, op = pt.net, pt.op
    if settings.monitored_buses is not None:
        buses = list(settings.monitored_buses)
        for b in buses:
            if not 1 <= b <= case.n_bus:
                raise InputError(f"{case.name}: [rid] monitored_buses: no bus {b}")
    else:
        vm = np.abs(op.v[op.pq])
        bad = op.pq[(vm < case.spec.vm_min_pu) | (vm > case.spec.vm_max_pu)]
        ids = op.bus_ids if op.bus_ids is not None else np.arange(op.nb)
        buses = sorted(int(ids[b]) + 1 for b in bad)
    states = [State(f"V bus {b}", "v", int(internal_bus(net, b - 1)[0])) for b in buses]
    where: list[tuple[int, ...]] = [(b,) for b in buses]
    names = _branch_names(case)
    for element in ("line", "trafo"):
        res = net[f"res_{element}"]
        over = res.index[(res.loading_percent > 100.0) & net[element].in_service]
        for idx in over:
            k = int(internal_branch(net, element, int(idx))[0])
            states.append(State(f"P {names[(element, int(idx))]}", "flow", k))
            ends = ("from_bus", "to_bus") if element == "line" else ("hv_bus", "lv_bus")
            where.append(tuple(int(net[element].at[idx, e]) + 1 for e in ends))
    return states, where


def select_controllers(case: Case, pt: HourPoint, settings: RidSettings) -> list[Controller]:
    """Capacitor Q, battery P and Q, optional taps and controllable generators (RID.md §2)."""
    net, op = pt.net, pt.op

    def ib(bus: int) -> int:
        return int(internal_bus(net, bus - 1)[0])

    out = [Controller(c.name, "q", ib(c.bus), device=c.name) for c in case.capacitors]
    for b in case.batteries:
        out.append(Controller(f"{b.name}:P", "p", ib(b.bus), device=b.name))
        out.append(Controller(f"{b.name}:Q", "q", ib(b.bus), device=b.name))
    if settings.include_taps:
        for o in case.oltcs:
            k = int(internal_branch(net, "trafo", o.trafo_index)[0])
            if k < 0:
                continue  # the transformer is out of service this hour: no tap to move
            out.append(Controller(o.name, "tap", k, step=o.step_percent / 100, device=o.name))
    pq = set(op.pq.tolist())
    for bus in settings.controllable_gens:
        if not ((net.gen.bus == bus - 1) & net.gen.in_service).any():
            continue  # out of service this hour (or none): nothing to control
        dev, k = f"Generator {bus}", ib(bus)
        out.append(Controller(f"{dev}:P", "p", k, device=dev))
        out.append(Controller(f"{dev}:Q" if k in pq else f"{dev}:V",
                              "q" if k in pq else "vset", k, device=dev))  # fmt: skip
    return out


def normalise_by_state_kind(P: PsiMatrix) -> np.ndarray:
    """Ψ with the voltage rows and the flow rows each divided by their own max |entry|.

    The tolerances of RID.md §4 are relative to max|A|; voltage rows (p.u. per MVAr, ~1e-4)
    next to flow rows (MW per MW, ~1) would otherwise fall under ``drop_rtol`` as a whole
    (RID.md §9.8). In the decoupled Ψ each column lives in one block, so this equals running
    RID per block (§2.5): the union of the block roles, CSG unchanged.

    Returns:
        The normalised Ψ, shape (m, n).
    """
    out = np.array(P.psi, dtype=np.float64, copy=True)
    kinds = np.array([s.kind for s in P.states])
    for kind in ("v", "flow"):
        rows = kinds == kind
        scale = float(np.max(np.abs(out[rows]), initial=0.0))
        if scale > 0:
            out[rows] /= scale
    return out


def rid_for_case(
    case: Case | str,
    scenario_name: str = "normal",
    hour: int | None = None,
    *,
    mode: str = "practical",
    include_taps: bool | None = None,
    coupled: bool = False,
    threshold: float = 0.9,
) -> CaseRidResult:
    """RID of ``case`` under ``scenario_name`` at ``hour`` (see the module docstring).

    Args:
        case: a :class:`Case` or a case name / spec path.
        scenario_name: predefined scenario name.
        hour: hour 0–23; default the spec's ``[rid].hour``, else the most severe active hour.
        mode: ``"practical"`` (default, AC voltage block) or ``"exact"``.
        include_taps: override ``[rid].include_taps``.
        coupled: coupled AC Ψ instead of the decoupled default.
        threshold: CSG coupling threshold τ.

    Returns:
        The device-level result.

    Raises:
        InputError: unknown case / scenario, bad hour or mode, a diverged power flow at the
            requested hour, or no hour that converges.
    """
    from gridresponder.rid.case_report import assemble

    c = load_case(case) if isinstance(case, str) else case
    if mode not in MODES:
        raise InputError(f"unknown mode {mode!r}; expected exact or practical")
    if hour is not None and not 0 <= hour <= 23:
        raise InputError(f"hour must be in 0..23, got {hour}")
    resolved = resolve(get_scenario(c.name, scenario_name), c)
    st = RidSettings.from_spec(c.spec.rid.for_scenario(scenario_name), include_taps=include_taps)
    day = DayConditions(c, day_profile(c.spec.profile, st.day, len(c.net.load)), resolved)
    fixed = hour if hour is not None else st.hour
    severity = [float("nan")] * 24
    if fixed is not None:
        pt = solve_hour(c, day, fixed, st)
        if pt is None:
            raise InputError(f"{c.name} / {scenario_name}: the power flow of hour {fixed} diverged")
        severity[fixed] = pt.severity_pu
    else:
        best: HourPoint | None = None
        for h in active_hours(resolved):
            p = solve_hour(c, day, h, st)
            if p is None:
                continue
            severity[h] = p.severity_pu
            if best is None or p.severity_pu > best.severity_pu:
                best = p
        if best is None:
            raise InputError(f"{c.name} / {scenario_name}: no hour's power flow converges")
        pt = best
    states, state_buses = select_states(c, pt, st)
    ctrls = select_controllers(c, pt, st)
    slack = None if st.slack_bus is None else int(internal_bus(pt.net, st.slack_bus - 1)[0])
    P = build_psi(pt.op, ctrls, states, coupled=coupled, flow_model=st.flow_model, slack=slack)
    devices = P.devices
    psi_n = normalise_by_state_kind(P)
    unreachable = tuple(sorted(resolved.unreachable[pt.hour]))
    lost = [d for d in unreachable if d in set(P.devices.values())]
    dos: RidDelta | None = None
    if lost:
        dos = rid_after_loss(
            psi_n, P.controller_names, lost, P.state_names, devices=devices, mode=mode,
            threshold=threshold,
        )  # fmt: skip
        res = dos.after
    else:
        res = rid_analyze(
            psi_n, P.controller_names, P.state_names, devices=devices, mode=mode,
            threshold=threshold,
        )  # fmt: skip
    logger.info("RID %s / %s hour %d: %d states, %d channels", c.name, scenario_name, pt.hour,
                len(states), len(ctrls))  # fmt: skip
    return assemble(
        c, scenario_name, pt.hour, mode, st, P, res, dos, unreachable, severity, state_buses
    )
