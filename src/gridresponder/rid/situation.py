"""RID at one operating point: the scenario-free half of case-level RID.

The control centre runs RID on *its* view of the grid (the state estimate of the hour, the
branches its breaker telemetry says are open, the devices its master cannot reach); the
offline tables of the paper run it on a scenario hour (:mod:`gridresponder.rid.case_rid`).
Both go through this module: the states (violated PQ buses, overloaded branches), the
controllers (capacitor Q, battery P/Q, optional taps, controllable generators), Ψ, the roles
and the loss analysis for the unreachable devices. Nothing here knows a scenario.
"""

from __future__ import annotations

import logging
from collections.abc import Collection
from dataclasses import dataclass, field

import numpy as np
import pandapower as pp

from gridresponder.cases import Case
from gridresponder.cases.profiles import typical_winter_weekday
from gridresponder.cases.spec import RidSpec
from gridresponder.errors import InputError
from gridresponder.rid.analysis import RidDelta, RidResult, rid_after_loss, rid_analyze
from gridresponder.rid.from_pandapower import (
    internal_branch,
    internal_bus,
    operating_point_from_pandapower,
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


def point_of(case: Case, hour: int, net: pp.pandapowerNet) -> HourPoint:
    """The :class:`HourPoint` of a pandapower net already solved (``net.res_*`` filled)."""
    op = operating_point_from_pandapower(net)
    return HourPoint(hour, net, op, _severity(op, case.spec.vm_min_pu, case.spec.vm_max_pu))


def rid_at_point(
    case: Case,
    pt: HourPoint,
    settings: RidSettings,
    unreachable: Collection[str] = (),
    *,
    label: str = "",
    mode: str = "practical",
    coupled: bool = False,
    threshold: float = 0.9,
    severity: tuple[float, ...] | None = None,
) -> CaseRidResult:
    """RID of ``case`` at the solved operating point ``pt``, without ``unreachable`` devices.

    Args:
        case: the case (its devices and spec).
        pt: the solved hour (a scenario hour, or the control centre's estimate).
        settings: the modelling choices (:meth:`RidSettings.from_spec`).
        unreachable: devices that cannot be commanded (their channels are lost).
        label: what the result is about (a scenario name, ``"estimate"``); reported only.
        mode: ``"practical"`` or ``"exact"``.
        coupled: coupled AC Ψ instead of the decoupled default.
        threshold: CSG coupling threshold τ.
        severity: (24,) severity by hour, if known (default: NaN except ``pt.hour``).

    Raises:
        InputError: unknown mode.
    """
    from gridresponder.rid.case_report import assemble

    if mode not in MODES:
        raise InputError(f"unknown mode {mode!r}; expected exact or practical")
    states, state_buses = select_states(case, pt, settings)
    ctrls = select_controllers(case, pt, settings)
    net = pt.net
    sb = settings.slack_bus
    slack = None if sb is None else int(internal_bus(net, sb - 1)[0])
    P = build_psi(
        pt.op, ctrls, states, coupled=coupled, flow_model=settings.flow_model, slack=slack
    )
    devices = P.devices
    psi_n = normalise_by_state_kind(P)
    down = tuple(sorted(unreachable))
    lost = [d for d in down if d in set(P.devices.values())]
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
    logger.info("RID %s / %s hour %d: %d states, %d channels", case.name, label, pt.hour,
                len(states), len(ctrls))  # fmt: skip
    if severity is None:
        sev = [float("nan")] * 24
        sev[pt.hour] = pt.severity_pu
        severity = tuple(sev)
    return assemble(case, label, pt.hour, mode, settings, P, res, dos, down, severity, state_buses)
