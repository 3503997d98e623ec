"""Response and request models of the HMI's JSON API (one per view)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

VmState = Literal["low", "ok", "high", "unknown"]


class RunOut(BaseModel):
    """A run of the response engine."""

    id: int
    case: str
    scenario: str
    started: float
    status: str
    current_hour: int


class StatusOut(BaseModel):
    """The banner every page shows: where the run is and how the grid is."""

    run: RunOut | None
    hour: int | None = None
    vm_min: float | None = None
    vm_max: float | None = None
    n_violations: int = 0
    losses_mw: float | None = None
    normal: bool | None = None
    disturbance: str | None = None
    pending: int = 0
    n_alerts: int = 0
    last_event_id: int = 0


class BusRow(BaseModel):
    """One bus in the one-line list view."""

    bus: int
    vm_pu: float | None
    state: VmState


class GridView(BaseModel):
    """Bus voltages: heatmap (buses × hours) and the latest hour as a list."""

    run: RunOut | None
    hours: list[int] = []
    bus_numbers: list[int] = []
    vm: list[list[float | None]] = Field(default=[], description="vm[bus_index][hour_index]")
    hour: int | None = None
    latest: list[BusRow] = []
    losses_mw: float | None = None
    devices: dict[str, dict[str, Any]] = {}
    vm_min_pu: float
    vm_max_pu: float


class OutstationRow(BaseModel):
    """One DNP3 outstation in the cyber view."""

    name: str
    rtt_ms: float | None
    timed_out: bool
    reachable: bool
    state: Literal["ok", "slow", "down"]


class CyberView(BaseModel):
    """The SCADA network: outstations, links and RTT per outstation over the hours."""

    run: RunOut | None
    hour: int | None = None
    outstations: list[OutstationRow] = []
    links: list[dict[str, Any]] = []
    hours: list[int] = []
    rtt_history: dict[str, list[float | None]] = {}


class AlertOut(BaseModel):
    """One alert (IDS or state)."""

    id: int
    hour: int
    source: str
    sid: int | str | None = None
    msg: str
    priority: int | None = None
    ts: float


class AlertsView(BaseModel):
    """The run's alerts, newest first."""

    run: RunOut | None
    alerts: list[AlertOut] = []


class AssessmentOut(BaseModel):
    """The state-evaluation verdict of one hour."""

    model_config = ConfigDict(extra="allow")

    normal: bool = True
    disturbance: str = "none"
    violated_buses: list[Any] = []
    overloaded_branches: list[Any] = []
    unreachable: list[str] = []
    controllability_lost: bool = False
    reasons: list[str] = []


class AssessmentView(BaseModel):
    """The current state assessment."""

    run: RunOut | None
    hour: int | None = None
    assessment: AssessmentOut | None = None


class RidView(BaseModel):
    """The latest RID roles and groups."""

    run: RunOut | None
    hour: int | None = None
    essential: list[str] = []
    critical: list[str] = []
    redundant: list[str] = []
    groups: list[list[str]] = []
    extra: dict[str, Any] = {}


class EventOut(BaseModel):
    """One stored event."""

    id: int
    run_id: int
    hour: int
    kind: str
    payload: dict[str, Any]
    ts: float


class LoginIn(BaseModel):
    """JSON login."""

    model_config = ConfigDict(extra="forbid")

    username: str = Field(min_length=1, max_length=64)
    password: str = Field(min_length=1, max_length=1024)


class SessionOut(BaseModel):
    """The logged-in operator and the CSRF token to send with state-changing requests."""

    user: str
    csrf_token: str
    expires: float
