"""The SCADA network's view of one hour: nodes and links coloured by what the master saw.

The network's shape is configuration the control centre holds: the case's SCADA spec
(:class:`~gridresponder.cases.scada.ScadaSpec`: outstations and what each serves) laid out by
:func:`gridresponder.cyber.topology.build_topology` (control centre, WAN router, per
substation router/firewall/switch, one RTU node per outstation; no attacker node). The state
of each outstation comes from the engine's records only:

* the hour's ``measurements`` event (``cyber.outstations``: per device RTT, timeout,
  reachability): ``timed-out`` if a device it serves timed out, ``slow`` if one answered at
  or above ``rtt_slow_ms`` or over a link the engine judged degraded, else ``reachable``;
  ``unknown`` when the engine recorded no poll of it (the bus RTUs: the measurements block
  lists controllable devices only);
* the hour's IDS ``alert`` events: an alert whose Snort line names an outstation's address as
  its destination pins it there (``attacked``), and marks every link from the WAN router (or
  the source node, when it is a known one) to it as carrying attack traffic.

A link takes the best state of the outstations behind it (traffic still flows if any of them
answers) and the best RTT through it.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from gridresponder.cases import load_case
from gridresponder.cases.scada import ScadaSpec
from gridresponder.cyber.points import build_point_map
from gridresponder.cyber.topology import Topology, build_topology
from gridresponder.errors import InputError
from gridresponder.hmi.config import HmiSettings
from gridresponder.hmi.diagram_models import NetLink, NetNode, NetworkView, OutstationState
from gridresponder.hmi.views import measurements_of_hour, num, run_out
from gridresponder.respond.events import Event, RunInfo
from gridresponder.respond.store import EventStore

_ARROW = re.compile(r"(\d{1,3}(?:\.\d{1,3}){3})(?::\d+)?\s*->\s*(\d{1,3}(?:\.\d{1,3}){3})")
#: Best first: a link takes the best state behind it.
_ORDER: tuple[OutstationState, ...] = ("reachable", "slow", "timed-out", "unknown")


@dataclass(frozen=True, slots=True)
class ScadaNetwork:
    """A case's configured SCADA network.

    Attributes:
        topology: nodes and links (no attacker node).
        served: outstation name → the devices it serves (spec order).
    """

    topology: Topology
    served: Mapping[str, tuple[str, ...]]


@lru_cache(maxsize=32)
def scada_network(case_name: str) -> ScadaNetwork:
    """The configured SCADA network of a case (cached per case name).

    Raises:
        InputError: an unknown case.
    """
    spec = ScadaSpec.of(load_case(case_name))
    topo = build_topology(
        build_point_map(spec.device_rows()), attacker=False, uplinks=dict(spec.wan_uplinks)
    )
    served: dict[str, list[str]] = {}
    for row in spec.rows:
        served.setdefault(row.outstation, []).append(row.device)
    return ScadaNetwork(topo, {k: tuple(v) for k, v in served.items()})


def poll_state(
    records: list[dict[str, Any]], rtt_slow_ms: float
) -> tuple[OutstationState, float | None]:
    """An outstation's state and RTT (ms) from its devices' poll records, attacks aside.

    ``timed-out`` if any device timed out, ``slow`` if one answered at or above
    ``rtt_slow_ms`` or was judged unreachable over a degraded link, ``reachable`` otherwise,
    ``unknown`` without records. The RTT is the largest answered one (None if none answered).
    """
    answered = [
        v for r in records if not r.get("timed_out") and (v := num(r.get("rtt_ms"))) is not None
    ]
    rtt = max(answered) if answered else None
    if not records:
        return "unknown", rtt
    if any(bool(r.get("timed_out")) for r in records):
        return "timed-out", rtt
    slow = rtt is not None and rtt >= rtt_slow_ms
    degraded = any(not bool(r.get("reachable", True)) for r in records)
    return ("slow" if slow or degraded else "reachable"), rtt


def ids_targets(
    alerts: list[Event], ip_node: Mapping[str, str]
) -> tuple[dict[str, list[str]], list[tuple[str, str]], list[str]]:
    """Pin IDS alerts to nodes by the destination address of their Snort line.

    Returns:
        (node → alert texts, (source node or "", target node) pairs, texts not pinned).
    """
    pinned: dict[str, list[str]] = {}
    flows: list[tuple[str, str]] = []
    loose: list[str] = []
    for ev in alerts:
        p = ev.payload
        if p.get("source") != "ids":
            continue
        m = _ARROW.search(str(p.get("line", "")))
        src, dst = (m.group(1), m.group(2)) if m else ("", "")
        text = f"[{p.get('sid', '?')}] {p.get('msg', '')}" + (f" from {src}" if src else "")
        node = ip_node.get(dst)
        if node is None:
            loose.append(text)
            continue
        pinned.setdefault(node, []).append(text)
        flows.append((ip_node.get(src, ""), node))
    return pinned, flows, loose


def network_view(
    store: EventStore, run: RunInfo | None, s: HmiSettings, hour: int | None = None
) -> NetworkView:
    """The SCADA network of ``hour`` (default: the latest hour with measurements)."""
    view = NetworkView(run=run_out(run))
    if run is None:
        return view
    try:
        net = scada_network(run.case)
    except InputError as exc:
        view.note = f"no SCADA layout for case {run.case!r}: {exc}"
        return view
    topo = net.topology
    hours = measurements_of_hour(store, run.id)
    if hour is None and hours:
        hour = list(hours)[-1]
    meas = hours.get(hour) if hour is not None else None
    view.hour = hour if meas is not None else None
    cyber = meas.payload.get("cyber") if meas is not None else None
    polled = cyber.get("outstations") if isinstance(cyber, dict) else None
    polled = polled if isinstance(polled, dict) else {}
    alerts = [ev for ev in store.events(run.id, "alert") if ev.hour == view.hour]
    ip_node = {n.ip: n.name for n in topo.nodes}
    pinned, flows, view.unpinned = ids_targets(alerts, ip_node)
    station_of = {rtu: name for name, rtu in topo.rtu_of.items()}
    states: dict[str, tuple[OutstationState, float | None]] = {}
    for node in topo.nodes:
        name = station_of.get(node.name, "")
        served = net.served.get(name, ())
        state: OutstationState | None = None
        if node.role == "rtu":
            recs = [polled[d] for d in served if isinstance(polled.get(d), dict)]
            states[node.name] = poll_state(recs, s.rtt_slow_ms)
            state = "attacked" if node.name in pinned else states[node.name][0]
        view.nodes.append(
            NetNode(
                name=node.name,
                role=node.role,
                ip=node.ip,
                substation=node.substation,
                outstation=name,
                devices=list(served),
                state=state,
                poll_state=states[node.name][0] if node.name in states else None,
                rtt_ms=states[node.name][1] if node.name in states else None,
                alerts=pinned.get(node.name, []),
            )
        )
    attacked_links = set()
    for src, dst in flows:
        start = src if src and src != dst else "wan-router"
        try:
            hops = topo.path(start, dst)
        except InputError:
            continue
        attacked_links |= {frozenset(h) for h in hops}
    behind = _behind(topo)
    for a, b, params in topo.links:
        below = [states[r] for r in behind.get(frozenset((a, b)), []) if r in states]
        unknown: OutstationState = "unknown"
        best = min((st for st, _ in below), key=_ORDER.index, default=unknown)
        rtts = [r for _, r in below if r is not None]
        view.links.append(
            NetLink(
                a=a,
                b=b,
                wan=params.latency_s > 0.001,
                state=best,
                attacked=frozenset((a, b)) in attacked_links,
                rtt_ms=min(rtts) if rtts else None,
            )
        )
    return view


def _behind(topo: Topology) -> dict[frozenset[str], list[str]]:
    """Link → the RTU nodes whose route from the master crosses it."""
    out: dict[frozenset[str], list[str]] = {}
    for rtu in topo.rtu_of.values():
        for hop in topo.path(topo.master, rtu):
            out.setdefault(frozenset(hop), []).append(rtu)
    return out
