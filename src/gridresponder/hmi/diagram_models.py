"""Response models of the operator's pictures: the one-line diagram and the SCADA network."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from gridresponder.hmi.models import RunOut, VmState

#: A branch as its breaker telemetry shows it (``unknown``: the hour's record does not say).
BranchState = Literal["in-service", "open", "unknown"]
#: An outstation as the master saw it this hour (``unknown``: the engine records no poll of it).
OutstationState = Literal["reachable", "slow", "timed-out", "attacked", "unknown"]
NodeRole = Literal["master", "switch", "router", "firewall", "rtu", "ied", "attacker"]


class BusMark(BaseModel):
    """A bus on the diagram."""

    bus: int
    x: float = Field(description="position in [0, 1], left to right")
    y: float = Field(description="position in [0, 1], top to bottom")
    vm_pu: float | None = Field(description="estimated voltage magnitude, pu")
    state: VmState


class BranchMark(BaseModel):
    """A line or transformer on the diagram."""

    id: str = Field(description="unique: line-<pandapower index> or trafo-<pandapower index>")
    kind: Literal["line", "trafo"]
    name: str
    from_bus: int
    to_bus: int
    parallel: int = Field(description="which of the branches between the same buses (0-based)")
    n_parallel: int
    state: BranchState
    overloaded: bool = Field(description="above 100 % of its rating in the hour's assessment")
    loading_percent: float | None = Field(
        description="loading, % (the engine model's at the estimate)"
    )


class DeviceMark(BaseModel):
    """A device drawn at its bus, with the setting it reports."""

    name: str
    kind: Literal["slack", "generator", "capacitor", "oltc", "battery"]
    bus: int
    branch: str = Field(description="an OLTC's transformer branch id")
    setting: float | None = Field(description="reported: 0/1, tap position or battery MW")
    soc: float | None = Field(description="a battery's reported state of charge, 0..1")
    reachable: bool | None = Field(description="its outstation answered this hour")
    text: str = Field(description="the setting in words, e.g. 'tap +3', 'on', 'P +2.0 MW'")


class DiagramView(BaseModel):
    """The one-line diagram of one hour."""

    run: RunOut | None
    case: str = ""
    source: str = Field(default="", description="geodata or graph: where the layout came from")
    hour: int | None = None
    hours: list[int] = Field(default=[], description="the hours with measurements")
    buses: list[BusMark] = []
    branches: list[BranchMark] = []
    devices: list[DeviceMark] = []
    vm_min_pu: float
    vm_max_pu: float
    note: str = Field(default="", description="why something is missing, one line")


class NetNode(BaseModel):
    """A node of the SCADA network."""

    name: str
    role: NodeRole
    ip: str
    substation: str | None
    outstation: str = Field(default="", description="the outstation an RTU node fronts")
    devices: list[str] = Field(default=[], description="what the outstation serves")
    state: OutstationState | None = Field(description="outstations only")
    poll_state: OutstationState | None = Field(
        default=None, description="what its poll showed, attacks aside (outstations only)"
    )
    rtt_ms: float | None = None
    alerts: list[str] = Field(default=[], description="IDS alerts pinned here this hour")


class NetLink(BaseModel):
    """A link of the SCADA network."""

    a: str
    b: str
    wan: bool = Field(description="a WAN access link (else a LAN hop)")
    state: OutstationState = Field(
        description="the best poll state of the outstations behind it (attacks aside)"
    )
    attacked: bool = Field(description="IDS-alerted traffic crossed it this hour")
    rtt_ms: float | None = Field(description="the best RTT through it this hour, ms")


class NetworkView(BaseModel):
    """The SCADA network of one hour: control centre, WAN, substation LANs, outstations."""

    run: RunOut | None
    hour: int | None = None
    nodes: list[NetNode] = []
    links: list[NetLink] = []
    unpinned: list[str] = Field(default=[], description="IDS alerts naming no known node")
    note: str = ""
