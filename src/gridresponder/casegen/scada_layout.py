"""Step 6 of ``cases generate``: the SCADA layout a generated case's devices report through.

* **Substations** (:func:`substations`): the buses a transformer joins are one site; sites are
  gathered, in bus order, breadth-first over lines, into substations of at most
  ``substation_buses`` buses (small leftovers folded into a neighbour).
* **The WAN** (:func:`wan_uplinks`): a tree over the substations, rooted at the slack's.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from gridresponder.cases import Case
from gridresponder.errors import InputError


def substations(case: Case, max_buses: int) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """Buses grouped into substations of at most ``max_buses`` (step 6), named S1, S2, ..."""
    if max_buses < 1:
        raise InputError(f"substation_buses must be >= 1, got {max_buses}")
    net = case.net
    n = case.n_bus
    site = list(range(n))  # union-find over transformer ends

    def root(b: int) -> int:
        while site[b] != b:
            site[b] = site[site[b]]
            b = site[b]
        return b

    for hv, lv in zip(net.trafo.hv_bus, net.trafo.lv_bus, strict=True):
        site[root(int(hv))] = root(int(lv))
    members: dict[int, list[int]] = {}
    for b in range(n):
        members.setdefault(root(b), []).append(b)
    adj: dict[int, set[int]] = {r: set() for r in members}
    for f, t in zip(net.line.from_bus, net.line.to_bus, strict=True):
        a, b = root(int(f)), root(int(t))
        if a != b:
            adj[a].add(b)
            adj[b].add(a)
    done: set[int] = set()
    groups: list[list[int]] = []
    for start in sorted(members, key=lambda r: min(members[r])):
        if start in done:
            continue
        group: list[int] = []
        queue = deque([start])
        while queue:
            r = queue.popleft()
            if r in done:
                continue
            if group and len(group) + len(members[r]) > max_buses:
                continue
            done.add(r)
            group += members[r]
            queue.extend(sorted(adj[r] - done, key=lambda x: min(members[x])))
        groups.append(sorted(group))
    return tuple(
        (f"S{k + 1}", tuple(b + 1 for b in g))
        for k, g in enumerate(_merge_small(groups, adj, root, max_buses))
    )


def wan_uplinks(
    case: Case, subs: tuple[tuple[str, tuple[int, ...]], ...]
) -> tuple[tuple[str, str], ...]:
    """The SCADA WAN as a tree over the grid (step 6): ``(substation, its uplink)`` pairs.

    The control centre's WAN router links to the substation of the slack bus (the first
    substation when no substation holds it); every other substation links to the substation
    it is first reached from in a breadth-first walk over the lines and transformers between
    substations (neighbours in name order), so a message to a substation crosses one WAN hop per
    substation on the way, as a utility's ring or tree of substation links carries it. Buses
    in no substation join the substations they connect (through any run of such buses). A
    substation the walk does not reach (an island) links to the control centre.
    """
    if not subs:
        return ()
    net = case.net
    of_bus = {b: s for s, buses in subs for b in buses}
    order = {s: k for k, (s, _) in enumerate(subs)}
    pos = net.bus.index
    # union-find: a bus in no substation is merged with every bus it connects to, so the
    # substations such a run of buses touches end up in one set with it
    group = list(range(case.n_bus + 1))  # by bus number

    def find(b: int) -> int:
        while group[b] != b:
            group[b] = group[group[b]]
            b = group[b]
        return b

    edges: list[tuple[int, int]] = []
    for table, f, t in (("line", "from_bus", "to_bus"), ("trafo", "hv_bus", "lv_bus")):
        on = net[table].in_service.to_numpy(dtype=bool)
        for a, b in zip(net[table][f][on], net[table][t][on], strict=True):
            ba, bb = pos.get_loc(a) + 1, pos.get_loc(b) + 1
            edges.append((ba, bb))
            if ba not in of_bus or bb not in of_bus:
                group[find(ba)] = find(bb)
    adj: dict[str, set[str]] = {s: set() for s, _ in subs}
    touching: dict[int, set[str]] = {}  # a run of buses in no substation → what it touches
    for ba, bb in edges:
        sa, sb = of_bus.get(ba), of_bus.get(bb)
        if sa is not None and sb is not None:
            if sa != sb:
                adj[sa].add(sb)
                adj[sb].add(sa)
        elif sa is not None:
            touching.setdefault(find(bb), set()).add(sa)
        elif sb is not None:
            touching.setdefault(find(ba), set()).add(sb)
    for ss in touching.values():
        for s in ss:
            adj[s] |= ss - {s}
    slack = [of_bus.get(pos.get_loc(b) + 1) for b in net.ext_grid.bus[net.ext_grid.in_service]]
    root = next((s for s in slack if s is not None), subs[0][0])
    parent: dict[str, str] = {}
    seen, queue = {root}, deque([root])
    while queue:
        s = queue.popleft()
        for nb in sorted(adj[s] - seen, key=order.__getitem__):
            seen.add(nb)
            parent[nb] = s
            queue.append(nb)
    return tuple((s, parent[s]) for s, _ in subs if s in parent)


def _merge_small(
    groups: list[list[int]],
    adj: dict[int, set[int]],
    root: Callable[[int], int],
    max_buses: int,
) -> list[list[int]]:
    """Fold every group under half of ``max_buses`` into its smallest neighbouring group.

    The breadth-first pass leaves a site alone when its neighbours filled up first; an RTU for a
    single bus beside a full one is not how substations are built. A merged group may reach
    1.5 × ``max_buses``.
    """
    of = {root(b): k for k, g in enumerate(groups) for b in g}
    alive = [list(g) for g in groups]
    for k in sorted(range(len(alive)), key=lambda k: len(alive[k])):
        g = alive[k]
        if not g or len(g) * 2 >= max_buses:
            continue
        near = {of[n] for b in g for n in adj[root(b)]} - {k}
        near = {j for j in near if alive[j] and len(alive[j]) + len(g) <= 1.5 * max_buses}
        if not near:
            continue
        j = min(near, key=lambda j: (len(alive[j]), j))
        alive[j] = sorted(alive[j] + g)
        for b in g:
            of[root(b)] = j
        alive[k] = []
    return [g for g in alive if g]
