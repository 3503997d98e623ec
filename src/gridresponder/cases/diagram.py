"""The one-line diagram layout of a case: where each bus, branch and device is drawn.

:func:`diagram_layout` places every bus of a case on the unit square, from the case's
geodata (pandapower's ``bus.geo`` GeoJSON points) when every bus has a point, else by a
Kamada–Kawai layout of the bus graph (networkx; deterministic: it starts from a circle and
draws no random numbers). The layout is computed once per case name and cached
(:func:`layout_for`). Coordinates are normalised to ``[0, 1]`` on the longer side, aspect
kept, ``y`` growing downwards (screen convention).

Branches are every line, then every transformer, with ids unique per branch: ``"line-<i>"``
and ``"trafo-<i>"`` (pandapower index), so the parallel lines of a case (four pairs on
ieee24) stay apart; ``parallel`` / ``n_parallel`` say which of a bus pair's branches it is,
for the drawing to bend them apart. Names follow :func:`gridresponder.cases.scada.
branch_names` (``"Line 4-5"``, an OLTC's own name for its transformer).

Devices (generators, the slack, capacitors, OLTCs, batteries) are listed with the bus they
sit on (an OLTC with its transformer's branch id).
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import networkx as nx

from gridresponder.cases.registry import Case, load_case
from gridresponder.cases.scada import branch_names

logger = logging.getLogger(__name__)

LayoutSource = Literal["geodata", "graph"]
DeviceKind = Literal["slack", "generator", "capacitor", "oltc", "battery"]


@dataclass(frozen=True, slots=True)
class BusPlace:
    """Where a bus is drawn.

    Attributes:
        bus: case bus number (1-based).
        x: horizontal position in ``[0, 1]``.
        y: vertical position in ``[0, 1]`` (downwards).
    """

    bus: int
    x: float
    y: float


@dataclass(frozen=True, slots=True)
class BranchPlace:
    """A branch between two drawn buses.

    Attributes:
        id: unique id, ``"line-<pandapower index>"`` or ``"trafo-<pandapower index>"``.
        kind: ``"line"`` or ``"trafo"``.
        index: pandapower index in its table.
        name: the branch's name (``"Line 4-5"``, ``"OLTC 1-4"``); parallel lines share it.
        from_bus: a line's from bus, a transformer's HV bus (case bus number).
        to_bus: a line's to bus, a transformer's LV bus.
        parallel: which of the branches between the same two buses this is (0-based).
        n_parallel: how many branches join the same two buses.
    """

    id: str
    kind: Literal["line", "trafo"]
    index: int
    name: str
    from_bus: int
    to_bus: int
    parallel: int
    n_parallel: int


@dataclass(frozen=True, slots=True)
class DevicePlace:
    """A device drawn at a bus.

    Attributes:
        name: device name (``"Battery 1"``, ``"Generator 2"``, ``"Slack 1"``).
        kind: see :data:`DeviceKind`.
        bus: the bus it sits on (an OLTC: its HV bus).
        branch: an OLTC's transformer branch id (``""`` for the others).
    """

    name: str
    kind: DeviceKind
    bus: int
    branch: str = ""


@dataclass(frozen=True, slots=True)
class DiagramLayout:
    """A case's one-line diagram layout (see the module docstring).

    Attributes:
        case: case name.
        source: ``"geodata"`` or ``"graph"``: where the bus positions came from.
        buses: one place per bus, in case bus order.
        branches: every line, then every transformer.
        devices: slack and generators, then capacitors, OLTCs, batteries (case order).
    """

    case: str
    source: LayoutSource
    buses: tuple[BusPlace, ...]
    branches: tuple[BranchPlace, ...]
    devices: tuple[DevicePlace, ...]

    def place(self, bus: int) -> BusPlace:
        """The place of ``bus`` (KeyError when the case has no such bus)."""
        for b in self.buses:
            if b.bus == bus:
                return b
        raise KeyError(bus)


def _geodata(case: Case) -> dict[int, tuple[float, float]] | None:
    """Bus number → (x, y) from ``net.bus.geo``; None unless every bus has a point."""
    net = case.net
    if "geo" not in net.bus.columns:
        return None
    out: dict[int, tuple[float, float]] = {}
    for idx, raw in net.bus["geo"].items():
        if not isinstance(raw, str):
            return None
        try:
            geo = json.loads(raw)
            x, y = (float(v) for v in geo["coordinates"][:2])
        except (ValueError, KeyError, TypeError):
            return None
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        out[int(idx) + 1] = (x, y)  # type: ignore[call-overload]
    if len(set(out.values())) < len(out):  # two buses on one point: not a drawing
        return None
    return out


def _graph_positions(case: Case) -> dict[int, tuple[float, float]]:
    """Bus number → (x, y) by Kamada–Kawai on the bus graph (deterministic)."""
    g = nx.Graph()
    g.add_nodes_from(int(b) for b in case.bus_numbers)
    for _, _, _, fb in branch_names(case):
        g.add_node(fb)
    net = case.net
    for table, a, b in (("line", "from_bus", "to_bus"), ("trafo", "hv_bus", "lv_bus")):
        t = net[table]
        for u, v in zip(t[a].to_numpy().tolist(), t[b].to_numpy().tolist(), strict=True):
            g.add_edge(int(u) + 1, int(v) + 1)
    start = nx.circular_layout(sorted(g.nodes))
    pos = nx.kamada_kawai_layout(g, pos=start)
    return {int(n): (float(p[0]), float(p[1])) for n, p in pos.items()}


def _normalise(raw: dict[int, tuple[float, float]], flip_y: bool) -> dict[int, tuple[float, float]]:
    xs, ys = [p[0] for p in raw.values()], [p[1] for p in raw.values()]
    span = max(max(xs) - min(xs), max(ys) - min(ys)) or 1.0
    w, h = (max(xs) - min(xs)) / span, (max(ys) - min(ys)) / span
    out = {}
    for bus, (x, y) in raw.items():
        nx_ = (x - min(xs)) / span + (1.0 - w) / 2
        ny_ = (y - min(ys)) / span + (1.0 - h) / 2
        out[bus] = (nx_, 1.0 - ny_ if flip_y else ny_)
    return out


def _branches(case: Case) -> tuple[BranchPlace, ...]:
    net = case.net
    rows = []
    for kind, idx, name, fb in branch_names(case):
        table = net.line if kind == "line" else net.trafo
        col = "to_bus" if kind == "line" else "lv_bus"
        tb = int(table.at[idx, col]) + 1
        rows.append((kind, idx, name, fb, tb))
    pair_count: dict[frozenset[int], int] = {}
    for *_, fb, tb in rows:
        key = frozenset((fb, tb))
        pair_count[key] = pair_count.get(key, 0) + 1
    seen: dict[frozenset[int], int] = {}
    out = []
    for kind, idx, name, fb, tb in rows:
        key = frozenset((fb, tb))
        k = seen.get(key, 0)
        seen[key] = k + 1
        out.append(BranchPlace(f"{kind}-{idx}", kind, idx, name, fb, tb, k, pair_count[key]))  # type: ignore[arg-type]
    return tuple(out)


def _devices(case: Case, branches: tuple[BranchPlace, ...]) -> tuple[DevicePlace, ...]:
    net = case.net
    out = [DevicePlace(f"Slack {int(b) + 1}", "slack", int(b) + 1) for b in net.ext_grid.bus]
    gen_buses = sorted({int(b) + 1 for b in net.gen.bus})  # one mark per bus
    out += [DevicePlace(f"Generator {b}", "generator", b) for b in gen_buses]
    out += [DevicePlace(c.name, "capacitor", c.bus) for c in case.capacitors]
    trafo_id = {b.index: b.id for b in branches if b.kind == "trafo"}
    out += [
        DevicePlace(o.name, "oltc", o.hv_bus, trafo_id.get(o.trafo_index, "")) for o in case.oltcs
    ]
    out += [DevicePlace(b.name, "battery", b.bus) for b in case.batteries]
    return tuple(out)


def diagram_layout(case: Case) -> DiagramLayout:
    """The one-line layout of ``case`` (see the module docstring; not cached)."""
    geo = _geodata(case)
    source: LayoutSource = "geodata" if geo is not None else "graph"
    raw = geo if geo is not None else _graph_positions(case)
    pos = _normalise(raw, flip_y=True)
    buses = tuple(BusPlace(int(b), *pos[int(b)]) for b in case.bus_numbers)
    branches = _branches(case)
    logger.debug("diagram layout of %s from %s: %d buses", case.name, source, len(buses))
    return DiagramLayout(case.name, source, buses, branches, _devices(case, branches))


@lru_cache(maxsize=32)
def layout_for(case_name: str) -> DiagramLayout:
    """The layout of the named case, computed once per case name and cached.

    Raises:
        InputError: an unknown case name.
    """
    return diagram_layout(load_case(case_name))


__all__ = [
    "BranchPlace",
    "BusPlace",
    "DevicePlace",
    "DiagramLayout",
    "diagram_layout",
    "layout_for",
]
