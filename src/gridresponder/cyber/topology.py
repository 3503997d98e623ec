"""The SCADA network graph: nodes, links and their parameters, and the route tree.

Topology (per :func:`build_topology`): control centre = SCADA master + CC switch + WAN router
(3 nodes); per substation = router, firewall, switch (3 nodes); behind each substation switch
its outstations (RTU nodes). With one outstation per device plus one bus-measurement outstation
per substation (``gridresponder.cases.scada``), WSCC-9 (3 substations, 6 devices) has
3 + 3·3 + 6 + 3 = **21 nodes**. A legacy whole-substation outstation (name without ``/``) is
one RTU with an IED node per device behind it: the demo list gives 3 + 3·4 + 6 = 21 as well.
An attacker node, when an attack needs one, hangs off the WAN router (node 22).

The WAN: each substation router has one WAN link (:data:`WAN_LINK`, ~5 ms one way), to the
control centre's WAN router (a star, the default) or, with ``uplinks``, to another
substation's router, so the WAN is a tree and a message to a substation crosses one WAN link
per substation on the way (the generated cases: ``[wan_uplinks]``, ``docs/cases.md``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from gridresponder.cyber.points import OutstationMap, PointMap
from gridresponder.errors import InputError

NodeRole = Literal["master", "switch", "router", "firewall", "rtu", "ied", "attacker"]


@dataclass(frozen=True, slots=True)
class GilbertElliott:
    """Two-state bursty loss (netem ``gemodel p r 1-h 1-k``).

    Attributes:
        p_good_to_bad: per-packet probability of entering the bad state.
        p_bad_to_good: per-packet probability of leaving it.
        loss_good: loss probability in the good state.
        loss_bad: loss probability in the bad state.
    """

    p_good_to_bad: float = 0.0
    p_bad_to_good: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0

    @property
    def lossless(self) -> bool:
        """True when no packet can ever be lost."""
        return self.loss_good == 0.0 and (self.p_good_to_bad == 0.0 or self.loss_bad == 0.0)


@dataclass(frozen=True, slots=True)
class LinkParams:
    """One full-duplex link.

    Attributes:
        latency_s: one-way propagation + processing delay, s.
        jitter_s: standard deviation of a Gaussian jitter, s (delay clipped at ≥ 0).
        bandwidth_bps: bit rate, bit/s.
        queue_limit_pkts: FIFO length; a frame arriving to a full queue is dropped.
        loss: Gilbert–Elliott loss model.
    """

    latency_s: float = 0.0005
    jitter_s: float = 0.0001
    bandwidth_bps: float = 100e6
    queue_limit_pkts: int = 256
    loss: GilbertElliott = field(default_factory=GilbertElliott)


#: Substation WAN access link: ~5 ms one way, 10 Mbit/s (DNP3.md §C.5, RTT ~15 ms).
WAN_LINK = LinkParams(latency_s=0.005, jitter_s=0.0015, bandwidth_bps=10e6, queue_limit_pkts=200)
#: LAN hop inside a substation or the control centre.
LAN_LINK = LinkParams()


@dataclass(frozen=True, slots=True)
class Node:
    """A network node; ``ip`` is used in IDS alerts."""

    name: str
    role: NodeRole
    ip: str
    substation: str | None = None


@dataclass(frozen=True)
class Topology:
    """Nodes, links and the route tree of the SCADA network."""

    nodes: tuple[Node, ...]
    links: tuple[tuple[str, str, LinkParams], ...]
    master: str
    rtu_of: dict[str, str]  # outstation name → RTU node name
    ip_of: dict[str, str] = field(default_factory=dict)
    switch_of: dict[str, str] = field(default_factory=dict)  # outstation → substation switch

    def __post_init__(self) -> None:
        self.ip_of.update({n.name: n.ip for n in self.nodes})

    def path(self, src: str, dst: str) -> list[tuple[str, str]]:
        """Directed hops from ``src`` to ``dst`` (BFS over the link graph)."""
        adj: dict[str, list[str]] = {n.name: [] for n in self.nodes}
        for a, b, _ in self.links:
            adj[a].append(b)
            adj[b].append(a)
        if src not in adj or dst not in adj:
            raise InputError(f"no node {src!r} or {dst!r} in the topology")
        prev: dict[str, str | None] = {src: None}
        todo = deque([src])
        while todo:
            u = todo.popleft()
            for v in adj[u]:
                if v not in prev:
                    prev[v] = u
                    todo.append(v)
        if dst not in prev:
            raise InputError(f"no route from {src!r} to {dst!r}")
        hops = []
        node = dst
        back = prev[node]
        while back is not None:
            hops.append((back, node))
            node, back = back, prev[back]
        return hops[::-1]


def substation_of_outstation(name: str) -> str:
    """The substation of an outstation: the part before ``/`` (``"C/Battery 1"`` → ``"C"``).

    An outstation name without ``/`` is a whole-substation RTU (the substation itself).
    """
    return name.split("/", 1)[0]


def build_topology(
    pmap: PointMap,
    *,
    wan: LinkParams = WAN_LINK,
    lan: LinkParams = LAN_LINK,
    attacker: bool = True,
    uplinks: Mapping[str, str] | None = None,
) -> Topology:
    """The control-centre / WAN / substation network for a point map (see module docstring).

    Outstations named ``SUB/NAME`` (one per device, as ``gridresponder.cases.scada`` names
    them) are grouped per substation: router, firewall and switch per substation, and each
    outstation an RTU node behind its substation's switch. An outstation named without ``/``
    is a whole-substation RTU with one IED node per field device behind it.

    ``uplinks``: substation → the substation whose router its WAN link goes to (a tree of
    WAN hops, each a ``wan`` link, so latency adds up per hop); a substation not in it links
    to the control centre's WAN router (None: every one does, a star).

    Raises:
        InputError: an uplink to a substation without outstations, or a loop of uplinks.
    """
    nodes = [
        Node("scada-master", "master", "10.0.0.10"),
        Node("cc-switch", "switch", "10.0.0.2"),
        Node("wan-router", "router", "10.0.0.1"),
    ]
    links: list[tuple[str, str, LinkParams]] = [
        ("scada-master", "cc-switch", lan),
        ("cc-switch", "wan-router", lan),
    ]
    rtu_of: dict[str, str] = {}
    switch_of: dict[str, str] = {}
    subs: dict[str, list[OutstationMap]] = {}
    for om in pmap.outstations:
        subs.setdefault(substation_of_outstation(om.name), []).append(om)
    up = dict(uplinks or {})
    for child, parent in up.items():
        if child in subs and parent not in subs:
            raise InputError(f"WAN uplink of {child!r}: substation {parent!r} has no outstations")
        seen = {child}
        while parent in up:
            if parent in seen:
                raise InputError(f"WAN uplinks loop through {parent!r}")
            seen.add(parent)
            parent = up[parent]
    for k, (s, members) in enumerate(subs.items(), start=1):
        net = f"10.0.{k}"
        names = (f"{s}-router", f"{s}-firewall", f"{s}-switch")
        roles: tuple[NodeRole, ...] = ("router", "firewall", "switch")
        for j, (name, role) in enumerate(zip(names, roles, strict=True), start=1):
            nodes.append(Node(name, role, f"{net}.{j}", s))
        links += [
            (f"{up[s]}-router" if s in up else "wan-router", names[0], wan),
            (names[0], names[1], lan),
            (names[1], names[2], lan),
        ]
        for j, om in enumerate(members):
            whole = om.name == s
            rtu = f"{s}-rtu" if whole else f"{om.name}-rtu"
            nodes.append(Node(rtu, "rtu", f"{net}.{10 + j}", s))
            links.append((names[2], rtu, lan))
            rtu_of[om.name] = rtu
            switch_of[om.name] = names[2]
            if whole:
                for i, dev in enumerate(om.devices, start=1):
                    ied = f"{s}-ied-{dev.name}"
                    nodes.append(Node(ied, "ied", f"{net}.{100 + i}", s))
                    links.append((rtu, ied, lan))
    if attacker:
        nodes.append(Node("attacker", "attacker", "10.0.0.66"))
        links.append(("attacker", "wan-router", lan))
    return Topology(tuple(nodes), tuple(links), "scada-master", rtu_of, switch_of=switch_of)
