"""The one-line diagram's view of one hour, from what the engine recorded.

Positions come from the case's layout (:mod:`gridresponder.cases.diagram`, cached per case);
everything else from the hour's events: bus voltages, reported device settings and, per branch
(``branches``, keyed by the branch id), the breaker state and the model's loading from its
``measurements`` event; each outstation's answer from its ``cyber`` block. Nothing comes from
the scenario. An older event without ``branches`` falls back to the ``assessment`` event's
``outaged_elements`` and overloads, where a branch name shared by parallel lines that is
reported open cannot say which of them is: both are drawn ``unknown``.
"""

from __future__ import annotations

import logging
from typing import Any

from gridresponder.cases.diagram import DevicePlace, DiagramLayout, layout_for
from gridresponder.errors import InputError
from gridresponder.hmi.config import HmiSettings
from gridresponder.hmi.diagram_models import (
    BranchMark,
    BranchState,
    BusMark,
    DeviceMark,
    DiagramView,
)
from gridresponder.hmi.views import measurements_of_hour, num, run_out, vm_of, vm_state
from gridresponder.respond.events import Event, RunInfo
from gridresponder.respond.store import EventStore

logger = logging.getLogger(__name__)


def case_layout(case: str) -> DiagramLayout | None:
    """The cached layout of a run's case (None for a case this HMI cannot load)."""
    try:
        return layout_for(case)
    except (InputError, OSError) as exc:
        logger.warning("no one-line layout for case %r: %s", case, exc)
        return None


def event_of_hour(store: EventStore, run_id: int, kind: str, hour: int) -> Event | None:
    """The latest event of ``kind`` written for ``hour`` (None if none)."""
    out = None
    for ev in store.events(run_id, kind):
        if ev.hour == hour:
            out = ev
    return out


def device_text(kind: str, setting: float | None, soc: float | None) -> str:
    """A reported setting in words: ``"on"``, ``"tap +3"``, ``"P +2.0 MW (discharging)"``."""
    if setting is None:
        return "" if kind in ("slack", "generator") else "no report"
    if kind == "capacitor":
        return "on" if setting >= 0.5 else "off"
    if kind == "oltc":
        return f"tap {round(setting):+d}"
    if kind == "battery":
        what = "discharging" if setting > 1e-9 else "charging" if setting < -1e-9 else "idle"
        text = f"P {setting:+.1f} MW ({what})"
        return text if soc is None else f"{text}, SoC {100 * soc:.0f} %"
    return ""


def _device(d: DevicePlace, devices: dict[str, Any], stations: dict[str, Any]) -> DeviceMark:
    rep = devices.get(d.name)
    rep = rep if isinstance(rep, dict) else {}
    setting, soc = num(rep.get("setting")), num(rep.get("soc"))
    st = stations.get(d.name)
    reachable = bool(st.get("reachable", True)) if isinstance(st, dict) else None
    return DeviceMark(
        name=d.name,
        kind=d.kind,
        bus=d.bus,
        branch=d.branch,
        setting=setting,
        soc=soc,
        reachable=reachable,
        text=device_text(d.kind, setting, soc),
    )


def branch_states(
    layout: DiagramLayout, assessment: dict[str, Any] | None
) -> dict[str, BranchState]:
    """Branch id → state from an assessment's ``outaged_elements`` (see the module docstring).

    Without an assessment, or one that does not list outaged elements, every branch is
    ``unknown``.
    """
    raw = None if assessment is None else assessment.get("outaged_elements")
    if not isinstance(raw, list):
        return {b.id: "unknown" for b in layout.branches}
    opened = {str(x) for x in raw}
    by_name: dict[str, list[str]] = {}
    for b in layout.branches:
        by_name.setdefault(b.name, []).append(b.id)
    out: dict[str, BranchState] = {b.id: "in-service" for b in layout.branches}
    for name in opened:
        ids = by_name.get(name, [])
        for i in ids:
            out[i] = "open" if len(ids) == 1 else "unknown"
    return out


def _overloads(assessment: dict[str, Any] | None) -> dict[str, float]:
    raw = None if assessment is None else assessment.get("overloaded_branches")
    out: dict[str, float] = {}
    for row in raw if isinstance(raw, list) else []:
        if isinstance(row, list) and len(row) == 2:
            pct = num(row[1])
            if pct is not None:
                out[str(row[0])] = pct
    return out


def diagram_view(
    store: EventStore, run: RunInfo | None, s: HmiSettings, hour: int | None = None
) -> DiagramView:
    """The one-line diagram of ``hour`` (default: the latest hour with measurements)."""
    view = DiagramView(run=run_out(run), vm_min_pu=s.vm_min_pu, vm_max_pu=s.vm_max_pu)
    if run is None:
        return view
    view.case = run.case
    layout = case_layout(run.case)
    if layout is None:
        view.note = f"no one-line layout for case {run.case!r}"
        return view
    view.source = layout.source
    hours = measurements_of_hour(store, run.id)
    view.hours = list(hours)
    if hour is None and hours:
        hour = view.hours[-1]
    meas = hours.get(hour) if hour is not None else None
    payload = meas.payload if meas is not None else {}
    view.hour = hour if meas is not None else None
    if meas is None:
        view.note = "no measurements yet" if not hours else f"no measurements of hour {hour}"
    vm = dict(zip(*vm_of(payload), strict=True))
    view.buses = [
        BusMark(bus=b.bus, x=b.x, y=b.y, vm_pu=vm.get(b.bus), state=vm_state(vm.get(b.bus), s))
        for b in layout.buses
    ]
    assess = None if view.hour is None else event_of_hour(store, run.id, "assessment", view.hour)
    a_payload = None if assess is None else assess.payload
    states = branch_states(layout, a_payload)
    over = _overloads(a_payload)
    measured = payload.get("branches")
    loading: dict[str, float] = {}
    if isinstance(measured, dict):
        for b in layout.branches:
            row = measured.get(b.id)
            if isinstance(row, dict):
                known = row.get("in_service")
                states[b.id] = "unknown" if known is None else "in-service" if known else "open"
                pct = num(row.get("loading_percent"))
                if pct is not None:
                    loading[b.id] = pct
    view.branches = [
        BranchMark(
            id=b.id,
            kind=b.kind,
            name=b.name,
            from_bus=b.from_bus,
            to_bus=b.to_bus,
            parallel=b.parallel,
            n_parallel=b.n_parallel,
            state=states[b.id],
            overloaded=(loading.get(b.id, over.get(b.name, 0.0)) > 100.0)
            and states[b.id] != "open",
            loading_percent=loading.get(b.id, over.get(b.name)) if states[b.id] != "open" else None,
        )
        for b in layout.branches
    ]
    devices = payload.get("devices")
    cyber = payload.get("cyber")
    stations = cyber.get("outstations") if isinstance(cyber, dict) else None
    view.devices = [
        _device(
            d,
            devices if isinstance(devices, dict) else {},
            stations if isinstance(stations, dict) else {},
        )
        for d in layout.devices
    ]
    return view
