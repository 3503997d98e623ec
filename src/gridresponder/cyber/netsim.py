"""Discrete-event model of the SCADA network that carries the real DNP3 frames.

The graph (nodes, links, link parameters, the 21-node WSCC-9 layout) is in
:mod:`gridresponder.cyber.topology`, re-exported here.

Links are full duplex with propagation latency, Gaussian jitter, bandwidth (serialisation of
the real frame size) , a FIFO queue limit and Gilbert–Elliott loss. Delivery is computed
analytically per traversal rather than per byte: a path's fixed latency and per-octet time are
pre-summed, jitter is one Gaussian draw per traversal (variances add), queueing is tracked on
the path's bottleneck link (busy-until time), and only lossy or flooded links are visited hop by
hop. A lost segment is retransmitted TCP-style after an RTO of 1 s that doubles (RFC 6298),
which gives the multi-second tails measured under DoS (DNP3.md §C.2). All randomness comes from
one ``np.random.Generator`` (drawn in blocks for speed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gridresponder.cyber.topology import (
    LAN_LINK,
    WAN_LINK,
    GilbertElliott,
    LinkParams,
    Node,
    NodeRole,
    Topology,
    build_topology,
    substation_of_outstation,
)
from gridresponder.errors import InputError

__all__ = [
    "CALIBRATED_FLOOD",
    "CONGESTION_FLOOD",
    "LOSE_ALL_FLOOD",
    "LAN_LINK",
    "SEVERE_FLOOD",
    "WAN_LINK",
    "Flood",
    "GilbertElliott",
    "LinkParams",
    "Node",
    "NodeRole",
    "SimNetwork",
    "Topology",
    "build_topology",
    "substation_of_outstation",
]


@dataclass(frozen=True, slots=True)
class Flood:
    """A flooding (DoS) load on one directed link.

    Attributes:
        flood_multiple: offered flood traffic / link capacity; drop probability at the full
            tail-drop queue is 1 − 1/multiple (≥ 1 means overloaded).
        delay_modes_s: queueing delays of the two buffer-occupancy modes, s.
        mode_weights: probability of each mode.
        delay_sd_s: Gaussian spread around each mode, s.
    """

    flood_multiple: float = 1.0695
    delay_modes_s: tuple[float, float] = (0.113, 0.148)
    mode_weights: tuple[float, float] = (0.64, 0.36)
    delay_sd_s: float = 0.0015

    @property
    def drop_probability(self) -> float:
        """Tail-drop probability of a frame entering the flooded queue."""
        return max(0.0, 1.0 - 1.0 / self.flood_multiple) if self.flood_multiple > 0 else 0.0


class _Link:
    __slots__ = ("busy_until", "flood", "ge_bad", "key", "params", "sec_per_octet")

    def __init__(self, key: tuple[str, str], params: LinkParams) -> None:
        self.key = key
        self.params = params
        self.sec_per_octet = 8.0 / params.bandwidth_bps
        self.busy_until = 0.0
        self.ge_bad = False
        self.flood: Flood | None = None


class _Path:
    __slots__ = (
        "bottleneck",
        "jitter_sd",
        "latency",
        "links",
        "lossless",
        "sec_per_octet",
        "simple",
    )

    def __init__(self, links: list[_Link]) -> None:
        self.links = links
        self.latency = sum(lk.params.latency_s for lk in links)
        self.sec_per_octet = sum(lk.sec_per_octet for lk in links)
        self.jitter_sd = math.sqrt(sum(lk.params.jitter_s**2 for lk in links))
        self.bottleneck = max(links, key=lambda lk: lk.sec_per_octet)
        self.lossless = all(lk.params.loss.lossless for lk in links)  # link params are fixed
        self.simple = True

    def refresh(self) -> None:
        self.simple = self.lossless and all(lk.flood is None for lk in self.links)


#: Igbe et al. DoS calibration (DNP3.md §C.2): RTT modes ≈128 / 163 ms on a 15 ms WAN and
#: 6.5 % of transactions with a retransmission (≈3 s tail).
CALIBRATED_FLOOD = Flood()
#: A saturating flood (50× link rate): 98 % drop, so most transactions time out.
SEVERE_FLOOD = Flood(flood_multiple=50.0)
#: Benign congestion (other traffic sharing a link): 20 / 60 ms queueing modes, 1 % tail drop
#: (a lost frame's TCP retransmission after 3 s still beats the master's 5 s timeout).
CONGESTION_FLOOD = Flood(
    flood_multiple=1.0 / 0.99, delay_modes_s=(0.02, 0.06), mode_weights=(0.7, 0.3), delay_sd_s=0.005
)
#: A dead link: every frame entering it is lost.
LOSE_ALL_FLOOD = Flood(flood_multiple=math.inf)


class _Rand:
    """Block-drawn uniforms and standard normals from one Generator (fast scalar access).

    Blocks of ``n`` values are drawn from the Generator when the previous block is used up
    (uniforms and normals separately; the first of each at construction, uniforms first) and
    turned into Python floats ``_CHUNK`` at a time, as they are needed: an episode that uses a
    few hundred values does not pay for converting thousands. ``normals[j]`` is the next normal
    while ``j < n_chunk`` (:meth:`SimNetwork.send_simple` reads it in place, as
    :meth:`normal` does).
    """

    __slots__ = (
        "_i",
        "_n",
        "_normal_block",
        "_normal_pos",
        "_rng",
        "_uniform_block",
        "_uniform_pos",
        "_uniforms",
        "j",
        "n_chunk",
        "normals",
    )

    def __init__(self, rng: np.random.Generator, n: int = 4096) -> None:
        self._rng = rng
        self._n = n
        self._uniform_block = rng.random(n)
        self._normal_block = rng.standard_normal(n)
        self._uniform_pos = self._normal_pos = 0
        self._uniforms: list[float] = []
        self.normals: list[float] = []
        self._i = 0
        self.j = 0
        self.n_chunk = 0

    def uniform(self) -> float:
        i = self._i
        if i >= len(self._uniforms):
            pos = self._uniform_pos
            if pos >= self._n:
                self._uniform_block = self._rng.random(self._n)
                pos = 0
            self._uniforms = self._uniform_block[pos : pos + _CHUNK].tolist()
            self._uniform_pos = pos + _CHUNK
            i = 0
        self._i = i + 1
        return self._uniforms[i]

    def normal(self) -> float:
        j = self.j
        if j >= self.n_chunk:
            pos = self._normal_pos
            if pos >= self._n:
                self._normal_block = self._rng.standard_normal(self._n)
                pos = 0
            self.normals = self._normal_block[pos : pos + _CHUNK].tolist()
            self.n_chunk = len(self.normals)
            self._normal_pos = pos + _CHUNK
            j = 0
        self.j = j + 1
        return self.normals[j]


_CHUNK = 256


class SimNetwork:
    """Delivery times of frames over a :class:`Topology`.

    Args:
        topology: nodes and links.
        rng: the only source of randomness.
        rto_initial_s: first TCP retransmission timeout, s (doubles per retry). 3 s (RFC 2988
            initial RTO) reproduces the ≈3 s tail cluster of the Igbe DoS data.
        max_tcp_retries: retransmissions before TCP gives up on a segment.
    """

    def __init__(
        self,
        topology: Topology,
        rng: np.random.Generator,
        *,
        rto_initial_s: float = 3.0,
        max_tcp_retries: int = 5,
    ) -> None:
        self.topology = topology
        self.rto_initial_s = rto_initial_s
        self.max_tcp_retries = max_tcp_retries
        self._rand = _Rand(rng)
        self._links: dict[tuple[str, str], _Link] = {}
        for a, b, params in topology.links:
            self._links[(a, b)] = _Link((a, b), params)
            self._links[(b, a)] = _Link((b, a), params)
        self._paths: dict[tuple[str, str], _Path] = {}
        self.frames_sent = 0
        self.frames_lost = 0
        self.octets_sent = 0

    def reseed(self, rng: np.random.Generator) -> None:
        """Draw from ``rng`` from now on (links, floods and paths keep their state)."""
        self._rand = _Rand(rng)

    def reset(self, rng: np.random.Generator) -> None:
        """Idle every link, clear floods and reseed."""
        self._rand = _Rand(rng)
        for lk in self._links.values():
            lk.busy_until = 0.0
            lk.ge_bad = False
            lk.flood = None
        for p in self._paths.values():
            p.refresh()
        self.frames_sent = self.frames_lost = self.octets_sent = 0

    def _path(self, src: str, dst: str) -> _Path:
        p = self._paths.get((src, dst))
        if p is None:
            p = _Path([self._links[h] for h in self.topology.path(src, dst)])
            p.refresh()
            self._paths[(src, dst)] = p
        return p

    def set_flood(self, a: str, b: str, flood: Flood | None) -> None:
        """Put (or with None remove) a flood on the directed link a → b."""
        lk = self._links.get((a, b))
        if lk is None:
            raise InputError(f"no link {a!r} -> {b!r}")
        lk.flood = flood
        for p in self._paths.values():
            p.refresh()

    def flooded_links(self) -> list[tuple[str, str]]:
        """Directed links currently flooded."""
        return [k for k, lk in self._links.items() if lk.flood is not None]

    def route(self, src: str, dst: str) -> _Path:
        """The (cached) path object from ``src`` to ``dst``, for :meth:`send_on`."""
        return self._path(src, dst)

    def transmit(self, src: str, dst: str, size_octets: int, t_s: float) -> float | None:
        """Arrival time at ``dst`` of a frame sent at ``t_s`` (None: TCP gave up).

        Args:
            src: sending node.
            dst: receiving node.
            size_octets: frame size on the wire (from the real encoded bytes).
            t_s: send time, s.
        """
        return self.send_on(self._path(src, dst), size_octets, t_s)

    def send_on(self, path: _Path, size_octets: int, t_s: float) -> float | None:
        """:meth:`transmit` over a path from :meth:`route`."""
        if path.simple:
            return self.send_simple(path, size_octets, t_s)
        self.frames_sent += 1
        self.octets_sent += size_octets
        t = t_s
        rto = self.rto_initial_s
        for _ in range(self.max_tcp_retries + 1):
            arrival = self._hops(path, size_octets, t)
            if arrival is not None:
                return arrival
            self.frames_lost += 1
            t += rto
            rto *= 2.0
        return None

    def send_simple(self, path: _Path, size_octets: int, t_s: float) -> float:
        """:meth:`send_on` over a path known to be simple (``path.simple``).

        One bottleneck queue, latency, serialization and a jitter draw (the normal inlined):
        the only implementation of a simple path's arithmetic.
        """
        self.frames_sent += 1
        self.octets_sent += size_octets
        bn = path.bottleneck
        tx = size_octets * bn.sec_per_octet
        busy = bn.busy_until
        start = t_s if t_s > busy else busy
        if tx > 0 and (start - t_s) / tx > bn.params.queue_limit_pkts:
            start = t_s  # busy_until was set by a later (retransmitted) frame: no FIFO
        else:
            bn.busy_until = start + tx
        delay = path.latency + size_octets * path.sec_per_octet
        r = self._rand
        j = r.j
        if j >= r.n_chunk:
            delay += r.normal() * path.jitter_sd
        else:
            r.j = j + 1
            delay += r.normals[j] * path.jitter_sd
        floor = 0.1 * path.latency
        return start + (delay if delay > floor else floor)

    def _hops(self, path: _Path, size: int, t: float) -> float | None:
        rand = self._rand
        for lk in path.links:
            ge = lk.params.loss
            if not ge.lossless:
                if lk.ge_bad:
                    if rand.uniform() < ge.p_bad_to_good:
                        lk.ge_bad = False
                elif rand.uniform() < ge.p_good_to_bad:
                    lk.ge_bad = True
                if rand.uniform() < (ge.loss_bad if lk.ge_bad else ge.loss_good):
                    return None
            fl = lk.flood
            if fl is not None:
                if rand.uniform() < fl.drop_probability:
                    return None
                mode = 0 if rand.uniform() < fl.mode_weights[0] else 1
                t += max(0.0, fl.delay_modes_s[mode] + fl.delay_sd_s * rand.normal())
            tx = size * lk.sec_per_octet
            start = t if t > lk.busy_until else lk.busy_until
            if tx > 0 and (start - t) / tx > lk.params.queue_limit_pkts:
                start = t  # a later-sent frame moved busy_until: out of FIFO order
            else:
                lk.busy_until = start + tx
            t = start + tx + max(0.0, lk.params.latency_s + lk.params.jitter_s * rand.normal())
        return t
