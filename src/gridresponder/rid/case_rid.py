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

import pandapower as pp

from gridresponder.cases import Case, load_case
from gridresponder.cases.profiles import day_profile
from gridresponder.cases.scenarios import ResolvedScenario, get_scenario, resolve
from gridresponder.errors import InputError
from gridresponder.grid.operating import DayConditions
from gridresponder.grid.reference import apply_to_net
from gridresponder.grid.setpoints import Setpoints
from gridresponder.rid.from_pandapower import solve_pandapower
from gridresponder.rid.situation import (
    MODES,
    CaseRidResult,
    HourPoint,
    RidSettings,
    normalise_by_state_kind,
    point_of,
    rid_at_point,
    select_controllers,
    select_states,
)

logger = logging.getLogger(__name__)

__all__ = [
    "MODES",
    "CaseRidResult",
    "HourPoint",
    "RidSettings",
    "active_hours",
    "normalise_by_state_kind",
    "rid_for_case",
    "select_controllers",
    "select_states",
    "solve_hour",
]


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
    return point_of(case, hour, net)


def active_hours(resolved: ResolvedScenario) -> range:
    """Hours at which the scenario's events are active (all 24 for an event-free day)."""
    first = resolved.scenario.first_event_hour
    return range(24) if first is None else range(first, 24)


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
    unreachable = tuple(sorted(resolved.unreachable[pt.hour]))
    return rid_at_point(
        c, pt, st, unreachable, label=scenario_name, mode=mode, coupled=coupled,
        threshold=threshold, severity=tuple(severity),
    )  # fmt: skip
