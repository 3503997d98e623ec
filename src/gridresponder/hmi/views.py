"""Build each view's model from the event store (shared by the pages and the JSON API).

Payloads come from the engine (formats in :mod:`gridresponder.respond.events`); a missing
or malformed field shows as unknown, never as an HTTP 500.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Literal

from pydantic import ValidationError

from gridresponder.band import VoltageBand
from gridresponder.hmi.config import HmiSettings
from gridresponder.hmi.models import (
    AlertOut,
    AlertsView,
    AssessmentOut,
    AssessmentView,
    BusRow,
    CyberView,
    GridView,
    OutstationRow,
    RidView,
    RunOut,
    StatusOut,
    VmState,
)
from gridresponder.respond.events import Event, RunInfo
from gridresponder.respond.store import EventStore

logger = logging.getLogger(__name__)


def run_out(run: RunInfo | None) -> RunOut | None:
    """API model of a run."""
    if run is None:
        return None
    return RunOut(
        id=run.id, case=run.case, scenario=run.scenario, started=run.started,
        status=run.status, current_hour=run.current_hour,
    )  # fmt: skip


def num(x: Any) -> float | None:
    """``x`` as a finite float, or None (a missing or malformed payload value)."""
    return float(x) if isinstance(x, int | float) and math.isfinite(float(x)) else None


def band_of(s: HmiSettings) -> VoltageBand:
    """The settings' normal voltage band (limits and tolerance)."""
    return VoltageBand(s.vm_min_pu, s.vm_max_pu, s.vm_tol_pu)


def vm_state(vm: float | None, s: HmiSettings) -> VmState:
    """Colour class of a bus voltage (``"unknown"`` when there is none)."""
    if vm is None:
        return "unknown"
    band = band_of(s)
    if vm < band.lo_pu:
        return "low"
    return "high" if vm > band.hi_pu else "ok"


def vm_of(payload: dict[str, Any]) -> tuple[list[int], list[float | None]]:
    """(bus numbers, voltages in pu or None) of a ``measurements`` payload."""
    raw = payload.get("vm_pu")
    vm = [num(v) for v in raw] if isinstance(raw, list) else []
    buses = payload.get("bus_numbers")
    if not (isinstance(buses, list) and len(buses) == len(vm)):
        buses = list(range(1, len(vm) + 1))
    return [int(b) for b in buses], vm


def _by_hour(events: list[Event]) -> dict[int, Event]:
    out: dict[int, Event] = {}
    for ev in events:  # oldest first: the latest event of an hour wins
        out[ev.hour] = ev
    return dict(sorted(out.items()))


def measurements_of_hour(store: EventStore, run_id: int) -> dict[int, Event]:
    """Hour → the run's latest ``measurements`` event of that hour, hours ascending."""
    return _by_hour(store.events(run_id, "measurements"))


def status_view(store: EventStore, run: RunInfo | None, s: HmiSettings) -> StatusOut:
    """The banner: latest hour, voltage extremes, violations, assessment, pending count."""
    out = StatusOut(run=run_out(run), last_event_id=store.last_event_id())
    if run is None:
        return out
    meas = store.latest(run.id, "measurements")
    if meas is not None:
        vm = [v for v in vm_of(meas.payload)[1] if v is not None]
        out.hour = meas.hour
        out.vm_min, out.vm_max = (min(vm), max(vm)) if vm else (None, None)
        out.n_violations = sum(vm_state(v, s) != "ok" for v in vm)
        out.losses_mw = num(meas.payload.get("losses_mw"))
    assess = store.latest(run.id, "assessment")
    if assess is not None:
        out.normal = bool(assess.payload.get("normal", True))
        out.disturbance = str(assess.payload.get("disturbance", "none"))
    out.pending = len(store.pending(run.id))
    out.n_alerts = len(store.events(run.id, "alert"))
    return out


def grid_view(store: EventStore, run: RunInfo | None, s: HmiSettings) -> GridView:
    """Heatmap of bus voltages over the hours and the latest hour's list."""
    view = GridView(run=run_out(run), vm_min_pu=s.vm_min_pu, vm_max_pu=s.vm_max_pu)
    if run is None:
        return view
    hours = _by_hour(store.events(run.id, "measurements"))
    if not hours:
        return view
    last = list(hours.values())[-1]
    buses, vm_last = vm_of(last.payload)
    index = {b: i for i, b in enumerate(buses)}
    matrix: list[list[float | None]] = [[None] * len(hours) for _ in buses]
    for j, ev in enumerate(hours.values()):
        for b, v in zip(*vm_of(ev.payload), strict=True):
            if b in index:
                matrix[index[b]][j] = v
    devices = last.payload.get("devices")
    view.hours, view.bus_numbers, view.vm, view.hour = list(hours), buses, matrix, last.hour
    view.latest = [
        BusRow(bus=b, vm_pu=v, state=vm_state(v, s)) for b, v in zip(buses, vm_last, strict=True)
    ]
    view.losses_mw = num(last.payload.get("losses_mw"))
    if isinstance(devices, dict):
        view.devices = {str(k): v for k, v in devices.items() if isinstance(v, dict)}
    return view


def _cyber(payload: dict[str, Any]) -> dict[str, Any]:
    cyber = payload.get("cyber")
    return cyber if isinstance(cyber, dict) else {}


def cyber_view(store: EventStore, run: RunInfo | None, s: HmiSettings) -> CyberView:
    """Outstations (latest state), links and RTT history per outstation."""
    view = CyberView(run=run_out(run))
    if run is None:
        return view
    hours = _by_hour(store.events(run.id, "measurements"))
    if not hours:
        return view
    last = list(hours.values())[-1]
    cyber = _cyber(last.payload)
    stations = cyber.get("outstations")
    for name, st in (stations if isinstance(stations, dict) else {}).items():
        st = st if isinstance(st, dict) else {}
        rtt, timed_out = num(st.get("rtt_ms")), bool(st.get("timed_out", False))
        reachable = bool(st.get("reachable", not timed_out))
        slow = rtt is not None and rtt >= s.rtt_slow_ms
        state: Literal["ok", "slow", "down"] = (
            "down" if not reachable or timed_out else "slow" if slow else "ok"
        )
        view.outstations.append(
            OutstationRow(name=str(name), rtt_ms=rtt, timed_out=timed_out,
                          reachable=reachable, state=state)
        )  # fmt: skip
    links = cyber.get("links")
    view.links = [ln for ln in links if isinstance(ln, dict)] if isinstance(links, list) else []
    view.hour, view.hours = last.hour, list(hours)
    names = [o.name for o in view.outstations]
    for name in names:
        series: list[float | None] = []
        for ev in hours.values():
            st = _cyber(ev.payload).get("outstations", {})
            one = st.get(name) if isinstance(st, dict) else None
            series.append(num(one.get("rtt_ms")) if isinstance(one, dict) else None)
        view.rtt_history[name] = series
    return view


def alerts_view(store: EventStore, run: RunInfo | None, limit: int = 500) -> AlertsView:
    """The run's alerts, newest first."""
    view = AlertsView(run=run_out(run))
    if run is None:
        return view
    for ev in reversed(store.events(run.id, "alert")[-limit:]):
        p = ev.payload
        sid = p.get("sid")
        view.alerts.append(
            AlertOut(id=ev.id, hour=ev.hour, source=str(p.get("source", "?")),
                     sid=sid if isinstance(sid, int | str) else None, msg=str(p.get("msg", "")),
                     priority=p.get("priority") if isinstance(p.get("priority"), int) else None,
                     ts=ev.ts)
        )  # fmt: skip
    return view


def assessment_view(store: EventStore, run: RunInfo | None) -> AssessmentView:
    """The latest state assessment."""
    view = AssessmentView(run=run_out(run))
    ev = None if run is None else store.latest(run.id, "assessment")
    if ev is not None:
        view.hour = ev.hour
        try:
            view.assessment = AssessmentOut.model_validate(ev.payload)
        except ValidationError as exc:
            logger.warning("malformed assessment event %d: %s", ev.id, exc)
            view.assessment = AssessmentOut(normal=False, reasons=["malformed assessment event"])
    return view


def _names(x: Any) -> list[str]:
    return [str(v) for v in x] if isinstance(x, list | tuple) else []


def rid_view(store: EventStore, run: RunInfo | None) -> RidView:
    """The latest RID result."""
    view = RidView(run=run_out(run))
    ev = None if run is None else store.latest(run.id, "rid")
    if ev is None:
        return view
    p = ev.payload
    view.hour = ev.hour
    view.essential, view.critical = _names(p.get("essential")), _names(p.get("critical"))
    view.redundant = _names(p.get("redundant"))
    groups = p.get("groups")
    view.groups = [_names(g) for g in groups] if isinstance(groups, list) else []
    keys = ("essential", "critical", "redundant", "groups")
    view.extra = {k: v for k, v in p.items() if k not in keys}
    return view
