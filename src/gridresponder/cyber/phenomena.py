"""The scheduled network phenomena of :class:`~gridresponder.cyber.sim_channel.Dnp3Channel`.

(With the delivery of the attacker's injected commands, whose frames go out in time order with
the other scheduled senders' in ``deliver_injections``.)

How each phenomenon of :mod:`gridresponder.cyber.attacks` (besides ``DosAttack`` and
``CommandInjection``, which the channel handles itself) is applied by simulated time:

* ``Congestion`` and ``TelemetryDropout`` put a flood on links while active, set at each
  ``advance_to`` as the DoS floods are (a dropout: :data:`~.netsim.LOSE_ALL_FLOOD` on both
  directions of the access link). Where several floods fall on one link the worst holds (by
  drop probability, then mean delay; a DoS scheduled there keeps it unless a worse one comes).
  No SYN is reported for either, so no IDS rule fires.
* ``OutstationRestart``: at ``advance_to`` past ``at_s`` the outstation's DEVICE_RESTART bit
  is set; while ``at_s <= now < at_s + down_s`` the outstation takes the master's frames and
  answers nothing. A master that ran the start-up sequence (``Dnp3ChannelConfig.startup``)
  clears the bit (WRITE g80v1) on the first class-0 response that shows it, as opendnp3's
  master does; without the start-up sequence it leaves the bit alone.
* ``UnsolicitedSpoof`` frames, ``MaintenanceTraffic`` reads and ``PortScan`` probes go out
  with the attacker's injections (``deliver_injections(until_s)``), each at its own time up
  to ``until_s``, in time order with the injections. The spoof frames and the reads cross the
  simulated network; the probes are counted (IDS, network tap) without taking queue space.

The engineering workstation's frames enter the network at the control centre's switch
(:data:`WORKSTATION_NODE`) with the workstation's IP (:data:`WORKSTATION_IP`).
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

from gridresponder.cyber.attacks import (
    CommandInjection,
    Congestion,
    MaintenanceTraffic,
    OutstationRestart,
    PortScan,
    TelemetryDropout,
    UnsolicitedSpoof,
)
from gridresponder.cyber.dnp3.link import encode_frame
from gridresponder.cyber.dnp3.transport import segment_apdu
from gridresponder.cyber.ids import Ids
from gridresponder.cyber.master import MasterSession
from gridresponder.cyber.netsim import LOSE_ALL_FLOOD, Flood, SimNetwork, Topology
from gridresponder.cyber.sim_parts import Dnp3ChannelConfig, InjectionOutcome, WireTap, _Station
from gridresponder.cyber.traffic import TrafficCounter, TrafficSummary
from gridresponder.errors import InputError

log = logging.getLogger("gridresponder.cyber.sim_channel")

#: Ports a :class:`~gridresponder.cyber.attacks.PortScan` sweeps on every RTU.
SCAN_PORTS = tuple(range(1, 1025))
#: Where the engineering workstation's frames enter the network (it sits on the CC LAN).
WORKSTATION_NODE = "cc-switch"
#: The engineering workstation's IP (IDS alerts, network tap).
WORKSTATION_IP = "10.0.0.20"
_CTRL_UNSOLICITED = 0x44  # PRM | UNCONFIRMED_USER_DATA, DIR = 0 (from an outstation)
LinkEvent = Congestion | TelemetryDropout
#: A send due by ``until_s``: (time, its order of scheduling, what sends it).
_Due = tuple[float, int, Callable[[], None]]


class _Run:
    """A scheduled spoof, read series or scan and how far it has gone (its next index)."""

    __slots__ = ("event", "next_k", "session", "station")

    def __init__(self, event: Any, station: _Station | None = None) -> None:
        self.event = event
        self.station = station
        self.next_k = 0
        self.session: MasterSession | None = None


def _worse(a: Flood, b: Flood) -> bool:
    """``a`` delays or drops more than ``b``."""
    mean_a = sum(d * w for d, w in zip(a.delay_modes_s, a.mode_weights, strict=True))
    mean_b = sum(d * w for d, w in zip(b.delay_modes_s, b.mode_weights, strict=True))
    return (a.drop_probability, mean_a) > (b.drop_probability, mean_b)


class _Phenomena:
    """The phenomena part of the channel (see the module docstring)."""

    config: Dnp3ChannelConfig
    network: SimNetwork
    topology: Topology
    ids: Ids
    now_s: float
    traffic: TrafficCounter | None
    _stations: dict[str, _Station]
    _device_station: dict[str, _Station]
    _injections: list[CommandInjection]
    _wire_tap: WireTap | None
    _processing_s: float
    _master_node: str
    _master_ip: str

    _compose_tap: Callable[[], None]  # from _Transport

    def _init_phenomena(self, counting: bool) -> None:
        """Nothing scheduled; a traffic counter when ``counting``."""
        self._counting = counting
        self._link_events: list[LinkEvent] = []
        self._restarts: list[OutstationRestart] = []
        self._restarted: set[int] = set()
        self._spoofs: list[_Run] = []
        self._reads: list[_Run] = []
        self._scans: list[_Run] = []
        self._timed = False
        cc = (self._master_node, WORKSTATION_NODE, "attacker")
        self.traffic = TrafficCounter(cc, self.now_s) if counting else None
        self._compose_tap()

    def _schedule_phenomenon(
        self,
        p: PortScan
        | UnsolicitedSpoof
        | OutstationRestart
        | Congestion
        | MaintenanceTraffic
        | TelemetryDropout,
    ) -> None:
        """Add one phenomenon other than a DoS or an injection (see the module docstring).

        Raises:
            InputError: an outstation or link the network does not have.
        """
        if isinstance(p, PortScan):
            self._scans.append(_Run(p))
        elif isinstance(p, Congestion) and p.link is not None:
            if p.link[0] not in self.topology.ip_of or p.link[1] not in self.topology.ip_of:
                raise InputError(f"Congestion: no link {p.link[0]!r} -> {p.link[1]!r}")
            self._link_events.append(p)
        else:
            name = p.outstation or ""
            st = self._stations.get(name)
            if st is None:
                raise InputError(f"{type(p).__name__}: no outstation {name!r}")
            if isinstance(p, Congestion | TelemetryDropout):
                self._link_events.append(p)
            elif isinstance(p, OutstationRestart):
                self._restarts.append(p)
            elif isinstance(p, UnsolicitedSpoof):
                self._spoofs.append(_Run(p, st))
            else:
                run = _Run(p, st)
                cfg = replace(self.config.master, address=p.source_address)
                run.session = MasterSession(st.map, cfg)
                self._reads.append(run)
        self._timed = True

    # ---- by time ----------------------------------------------------------------------------

    def _link_floods(self, t_s: float) -> list[tuple[tuple[str, str], Flood]]:
        """The links congested or dead at ``t_s`` and their floods."""
        out: list[tuple[tuple[str, str], Flood]] = []
        top = self.topology
        for e in self._link_events:
            if not e.active(t_s):
                continue
            if isinstance(e, TelemetryDropout):
                sw, rtu = top.switch_of[e.outstation], top.rtu_of[e.outstation]
                out += [((sw, rtu), LOSE_ALL_FLOOD), ((rtu, sw), LOSE_ALL_FLOOD)]
            elif e.link is not None:
                out.append((e.link, e.flood))
            else:
                name = e.outstation or ""
                out.append(((top.switch_of[name], top.rtu_of[name]), e.flood))
        return out

    def _merge_floods(self, wanted: dict[tuple[str, str], Flood], t_s: float) -> None:
        """Add the congested and dead links of ``t_s`` to ``wanted`` (the worst flood holds)."""
        for key, fl in self._link_floods(t_s):
            have = wanted.get(key)
            if have is None or _worse(fl, have):
                wanted[key] = fl

    def _apply_restarts(self, t_s: float) -> None:
        """Set DEVICE_RESTART of the outstations restarted by ``t_s``; who is offline now."""
        touched: set[str] = set()
        for k, r in enumerate(self._restarts):
            touched.add(r.outstation)
            if k not in self._restarted and r.at_s <= t_s:
                self._restarted.add(k)
                self._stations[r.outstation].outstation.restart = True
                log.info("outstation %s restarts at %.1f s (down %.0f s)", r.outstation, r.at_s,
                         r.down_s)  # fmt: skip
        for name in touched:
            self._stations[name].offline = self._offline_at(name, t_s)

    def _offline_at(self, outstation: str, t_s: float) -> bool:
        """The outstation is restarting at ``t_s`` (answers nothing)."""
        return any(r.outstation == outstation and r.down(t_s) for r in self._restarts)

    # ---- sends ------------------------------------------------------------------------------

    def deliver_injections(self, until_s: float) -> tuple[InjectionOutcome, ...]:
        """Send the frames scheduled at or before ``until_s``, each at its own time.

        The attacker's injected commands (their outcomes are returned, in time order) and, in
        time order with them, the spoofed unsolicited responses, the maintenance reads and the
        scan probes (see :mod:`gridresponder.cyber.phenomena`).
        """
        out: list[InjectionOutcome] = []
        if not self._timed:
            while self._injections and self._injections[0].at_s <= until_s:
                out.append(self._inject(self._injections.pop(0)))
            return tuple(out)
        due: list[tuple[float, int, Callable[[], None]]] = []
        while self._injections and self._injections[0].at_s <= until_s:
            inj = self._injections.pop(0)
            due.append((inj.at_s, len(due), functools.partial(self._deliver_one, inj, out)))
        due += self._due_sends(until_s, len(due))
        for _, _, send in sorted(due, key=lambda d: (d[0], d[1])):
            send()
        self._deliver_scans(until_s)
        return tuple(out)

    def _deliver_one(self, inj: CommandInjection, out: list[InjectionOutcome]) -> None:
        out.append(self._inject(inj))

    def _inject(self, inj: CommandInjection) -> InjectionOutcome:
        st = self._device_station[inj.device]
        attacker = MasterSession(st.map, replace(self.config.master, address=inj.source_address))
        req = attacker.direct_operate(attacker.command_points({inj.device: inj.value}))
        t = inj.at_s
        arrived: float | None = None
        for f in req.frames:
            arr = self.network.transmit("attacker", st.rtu, len(f), t)
            if self._wire_tap is not None:
                self._wire_tap("attacker", st.rtu, t, arr, f)
            if arr is None:
                arrived = None
                continue
            self.ids.inspect_frame(arr, self.topology.ip_of["attacker"] + ":40513", st.ip, f)
            if self._restarts and self._offline_at(st.map.name, arr):
                arrived = None  # restarting: the frame reaches no running outstation
                continue
            st.outstation.handle_bytes(f, arr, peer="attacker")
            arrived = arr
        return InjectionOutcome(inj, st.map.name, arrived)

    def _due_sends(self, until_s: float, order: int) -> list[_Due]:
        """The spoof frames and maintenance reads due by ``until_s`` (their runs move on)."""
        out: list[_Due] = []
        for run in self._spoofs:
            sp: UnsolicitedSpoof = run.event
            while run.next_k < sp.count:
                t = sp.at_s + run.next_k * sp.interval_s
                if t > until_s:
                    break
                out.append((t, order, self._spoof_sender(run, run.next_k, t)))
                order += 1
                run.next_k += 1
        for run in self._reads:
            mt: MaintenanceTraffic = run.event
            while True:
                t = mt.start_s + run.next_k / mt.reads_per_s
                if t > until_s or t >= mt.end_s:
                    break
                out.append((t, order, self._read_sender(run, t)))
                order += 1
                run.next_k += 1
        return out

    def _spoof_sender(self, run: _Run, k: int, t_s: float) -> Callable[[], None]:
        st = run.station
        assert st is not None
        apdu = bytes((0xD0 | (k & 0x0F), 0x82, 0, 0))  # FIR FIN UNS, SEQ; fc 0x82; IIN 0
        (chunk,) = segment_apdu(apdu, k & 0x3F)
        frame = encode_frame(_CTRL_UNSOLICITED, self.config.master.address, st.map.address, chunk)

        def send() -> None:
            arr = self.network.transmit("attacker", self._master_node, len(frame), t_s)
            tap = self._wire_tap
            if tap is not None:
                tap("attacker", self._master_node, t_s, arr, frame)
            if arr is not None:
                src = self.topology.ip_of["attacker"] + ":20000"
                self.ids.inspect_frame(arr, src, self._master_ip, frame)
                log.debug("master: unsolicited response 'from' %s ignored", st.map.name)

        return send

    def _read_sender(self, run: _Run, t_s: float) -> Callable[[], None]:
        def send() -> None:
            st, session = run.station, run.session
            assert st is not None and session is not None
            net, tap = self.network, self._wire_tap
            req = session.class0_poll()
            replies: list[tuple[bytes, bytes | None]] = []
            arr: float | None = t_s
            for f in req.frames:
                arr = net.transmit(WORKSTATION_NODE, st.rtu, len(f), t_s)
                if tap is not None:
                    tap(WORKSTATION_NODE, st.rtu, t_s, arr, f)
                if arr is None:
                    return
                self.ids.inspect_frame(arr, WORKSTATION_IP + ":50001", st.ip, f)
                if not self._offline_at(st.map.name, arr):
                    replies += st.outstation.respond(f, arr)
            t_out = (arr or t_s) + self._processing_s
            for rf, _ in replies:
                back = net.transmit(st.rtu, WORKSTATION_NODE, len(rf), t_out)
                if tap is not None:
                    tap(st.rtu, WORKSTATION_NODE, t_out, back, rf)
                if back is None:
                    break

        return send

    def _deliver_scans(self, until_s: float) -> None:
        """The scans' probes up to ``until_s``: to the IDS per portscan window, and counted."""
        if not self._scans:
            return
        rtus = [self.topology.ip_of[st.rtu] for st in self._stations.values()]
        src = self.topology.ip_of["attacker"] + ":40515"
        window_s = self.config.ids.scan_window_s
        for run in self._scans:
            sc: PortScan = run.event
            if until_s < sc.start_s:
                continue
            k_hi = math.floor((until_s - sc.start_s) * sc.rate_pps) + 1
            if math.isfinite(sc.end_s):
                k_hi = min(k_hi, math.ceil((sc.end_s - sc.start_s) * sc.rate_pps))
            k = run.next_k
            while k < k_hi:
                t = sc.start_s + k / sc.rate_pps
                j = math.floor((t - sc.start_s) / window_s)
                k_end = min(k_hi, max(k + 1, math.ceil((j + 1) * window_s * sc.rate_pps)))
                self.ids.observe_probes(t, src, _sweep(rtus, k, k_end))
                if self.traffic is not None:
                    self.traffic.syn(k_end - k)
                k = k_end
            run.next_k = max(run.next_k, k)

    # ---- the tap ----------------------------------------------------------------------------

    def drain_traffic(self) -> TrafficSummary:
        """What the network tap counted since the previous call (or the episode's start).

        Counting is on in served mode; on a channel that serves no outstations (the env's)
        it is off unless ``Dnp3ChannelConfig.count_traffic`` turns it on.

        Raises:
            InputError: counting is off on this channel.
        """
        if self.traffic is None:
            raise InputError(
                "Dnp3Channel: traffic counting is off (not served; set count_traffic=True)"
            )
        return self.traffic.drain(self.now_s)


def _sweep(rtu_ips: list[str], k0: int, k1: int) -> Iterator[str]:
    """``ip:port`` of probes ``k0 .. k1 - 1``: every RTU on port 1, then port 2, ..."""
    n = len(rtu_ips)
    ports = SCAN_PORTS
    for k in range(k0, k1):
        yield f"{rtu_ips[k % n]}:{ports[(k // n) % len(ports)]}"
