"""``Dnp3Channel``: the ``CommChannel`` over real DNP3 frames on the simulated network.

Per step: ``send`` issues one DIRECT_OPERATE per commanded outstation (all its devices'
commands in one fragment), ``poll`` writes ``truth`` into the outstations' databases and does
a class-0 READ of every outstation. The master's response timeout decides ``timed_out``; the
RTT is measured from the request leaving the master to the matching response arriving.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace

import numpy as np

from gridresponder.cyber.attacks import CommandInjection, DosAttack
from gridresponder.cyber.channel import CommandOutcome, Telemetry
from gridresponder.cyber.dnp3.app import decode_apdu
from gridresponder.cyber.dnp3.errors import Dnp3DecodeError
from gridresponder.cyber.dnp3.link import decode_frame_cached
from gridresponder.cyber.ids import Alert, Ids
from gridresponder.cyber.master import (
    MasterSession,
    Request,
    RequestKind,
    TransactionRecord,
)
from gridresponder.cyber.netsim import (
    Flood,
    SimNetwork,
    build_topology,
)
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import DeviceSpec, PointMap, build_point_map
from gridresponder.cyber.sim_parts import Dnp3ChannelConfig, _point_names, _Station
from gridresponder.errors import InputError

log = logging.getLogger(__name__)

__all__ = ["Dnp3Channel", "Dnp3ChannelConfig"]


class Dnp3Channel:
    """Real DNP3 frames over a simulated SCADA network.

    Args:
        devices: ``(name, kind, outstation)`` tuples or :class:`DeviceSpec`.
        rng: randomness of the network (jitter, loss, floods).
        config: channel settings.
    """

    def __init__(
        self,
        devices: Iterable[DeviceSpec | Sequence[str]],
        rng: np.random.Generator | None = None,
        config: Dnp3ChannelConfig | None = None,
    ) -> None:
        self.config = config or Dnp3ChannelConfig()
        self.point_map: PointMap = build_point_map(devices)
        self.topology = build_topology(self.point_map, wan=self.config.wan, lan=self.config.lan)
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self.network = SimNetwork(self.topology, self._rng)
        self.ids = Ids(self.config.ids)
        self._log: deque[tuple[str, RequestKind, float, float, bool, int, int, int]] = deque(
            maxlen=10_000
        )
        self.rtt_ms: dict[str, float] = {}
        self.now_s = 0.0
        self._attacks: list[DosAttack] = []
        self._injections: list[CommandInjection] = []
        self._attacked_devices: frozenset[str] = frozenset()
        self._stations: dict[str, _Station] = {}
        self._device_station: dict[str, _Station] = {}
        self._master_ip = self.topology.ip_of["scada-master"] + ":50000"
        self._processing_s = self.config.outstation_processing_s
        self._build()

    @classmethod
    def for_devices(
        cls,
        devices: Iterable[DeviceSpec | Sequence[str]],
        seed_or_rng: int | np.random.Generator | None = None,
        config: Dnp3ChannelConfig | None = None,
    ) -> Dnp3Channel:
        """Construct from a device list and a seed or Generator (see class docstring)."""
        rng = (
            seed_or_rng
            if isinstance(seed_or_rng, np.random.Generator)
            else np.random.default_rng(seed_or_rng)
        )
        return cls(devices, rng, config)

    def _build(self) -> None:
        self._stations = {}
        for om in self.point_map.outstations:
            rtu = self.topology.rtu_of[om.name]
            st = _Station(
                om,
                Outstation(om),
                MasterSession(om, self.config.master),
                rtu,
                self.topology.ip_of[rtu] + ":20000",
                tuple(d.name for d in om.devices),
            )
            st.up = self.network.route(self.topology.master, rtu)
            st.down = self.network.route(rtu, self.topology.master)
            self._stations[om.name] = st
        self._station_list = list(self._stations.values())
        self._device_station = {
            d.name: self._stations[d.outstation] for d in self.point_map.devices
        }

    # ---- CommChannel ------------------------------------------------------------------------

    def reset(self, devices: Iterable[str], rng: np.random.Generator) -> None:
        """New episode: fresh outstations, idle network, no attacks; ``devices`` must be known.

        Raises:
            InputError: a device that is not in this channel's device list.
        """
        names = tuple(devices)
        unknown = [d for d in names if d not in self._device_station]
        if unknown:
            raise InputError(f"Dnp3Channel has no device(s) {unknown}")
        self._rng = rng
        self.network.reset(rng)
        self.ids = Ids(self.config.ids)
        self._log.clear()
        self.rtt_ms = {}
        self.now_s = 0.0
        self._attacks = []
        self._injections = []
        self._attacked_devices = frozenset()
        self._build()
        if self.config.startup:
            for st in self._stations.values():
                self._transact(st, st.session.integrity_poll(), self.now_s)
                self._transact(st, st.session.clear_restart(), self.now_s)

    def set_attacked(self, devices: Iterable[str]) -> None:
        """DoS (``config.dos_flood``) on the outstations of ``devices``; empty clears them."""
        names = frozenset(devices)
        unknown = names - self._device_station.keys()
        if unknown:
            raise InputError(f"Dnp3Channel has no device(s) {sorted(unknown)}")
        self._attacked_devices = names
        self._attacks = [a for a in self._attacks if a.outstation is None]
        for om_name in sorted({self._device_station[d].map.name for d in names}):
            self.schedule(
                DosAttack(outstation=om_name, start_s=self.now_s, flood=self.config.dos_flood)
            )
        self._apply_attacks(self.now_s)

    def schedule(self, attack: DosAttack | CommandInjection) -> None:
        """Add an attack to the scenario (applied by simulated time)."""
        if isinstance(attack, DosAttack):
            if attack.outstation is not None and attack.outstation not in self._stations:
                raise InputError(f"no outstation {attack.outstation!r}")
            self._attacks.append(attack)
        else:
            if attack.device not in self._device_station:
                raise InputError(f"no device {attack.device!r}")
            self._injections.append(attack)
            self._injections.sort(key=lambda a: a.at_s)

    def _flood_link(self, attack: DosAttack) -> tuple[str, str]:
        if attack.link is not None:
            return attack.link
        name = attack.outstation or ""
        return (self.topology.switch_of[name], self.topology.rtu_of[name])

    def _apply_attacks(self, t_s: float) -> None:
        wanted: dict[tuple[str, str], Flood] = {}
        for a in self._attacks:
            if a.active(t_s):
                wanted[self._flood_link(a)] = a.flood
        for key in set(self.network.flooded_links()) - wanted.keys():
            self.network.set_flood(*key, None)
        for key, fl in wanted.items():
            self.network.set_flood(*key, fl)

    def _observe_floods(self, t0: float, t1: float) -> None:
        """Report each active flood's SYNs to the IDS (aggregated over [t0, t1))."""
        ip = self.topology.ip_of
        for a in self._attacks:
            lo, hi = max(t0, a.start_s), min(t1, a.end_s)
            if hi > lo or (a.active(t1) and hi == lo):
                span = max(hi - lo, 1e-3)
                dst = ip[self._flood_link(a)[1]] + ":20000"
                self.ids.observe_syn(lo, ip["attacker"] + ":40512", dst, int(a.syn_rate_pps * span))

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:
        """DIRECT_OPERATE every commanded device; outcome per device.

        Raises:
            InputError: unknown device or a device kind that takes no command.
        """
        by_station: dict[str, dict[str, float]] = {}
        stations = self._device_station
        for device, value in commands.items():
            st = stations.get(device)
            if st is None:
                raise InputError(f"Dnp3Channel has no device {device!r}")
            cmds = by_station.get(st.map.name)
            if cmds is None:
                cmds = by_station[st.map.name] = {}
            cmds[device] = float(value)
        out: dict[str, CommandOutcome] = {}
        t0 = self.now_s
        for name, cmds in by_station.items():
            st = self._stations[name]
            req = st.session.direct_operate_commands(cmds)
            frag, rtt_ms, timed_out = self._transact(st, req, t0)
            if frag is None:
                statuses: dict[str, int] = {}
                all_ok = False
            else:
                all_ok = frag[4:] == req.body  # echo identical to the request: all SUCCESS
                statuses = {} if all_ok else st.session.command_statuses(decode_apdu(frag))
            for device, value in cmds.items():
                ok = all_ok or statuses.get(device) == 0
                out[device] = CommandOutcome(device, value, ok, rtt_ms, timed_out)
        return out

    def poll(self, truth: Mapping[str, Mapping[str, float]], dt_s: float) -> dict[str, Telemetry]:
        """Advance ``dt_s``, load ``truth`` into the outstations, class-0 poll each one."""
        t_prev = self.now_s
        self.now_s = t_now = t_prev + dt_s
        if self._attacks:
            self._apply_attacks(t_now)
            self._observe_floods(t_prev, t_now)
        while self._injections and self._injections[0].at_s <= t_now:
            self._inject(self._injections.pop(0))
        stations = self._device_station
        for device, points in truth.items():
            st0 = stations.get(device)
            if st0 is not None:
                st0.outstation.update_device(device, points)
        out: dict[str, Telemetry] = {}
        rtts = self.rtt_ms
        for st in self._station_list:
            frag, rtt_ms, timed_out = self._transact(st, st.session.class0_poll(), t_now)
            if frag is not None:
                groups = st.session.device_values(frag)
                if groups is None:
                    meas = st.session.measurements(decode_apdu(frag))
                    groups = [(d, meas.get(d, {})) for d in st.names]
                st.last = dict(groups)
                st.age_s = age = 0.0
            else:
                st.age_s = age = st.age_s + dt_s
            last = st.last
            for name in st.names:
                rtts[name] = rtt_ms
                vals = last.get(name)
                if vals is None:
                    vals = dict.fromkeys(_point_names(st.map, name), math.nan)
                out[name] = Telemetry(name, vals, age, rtt_ms, timed_out)
        return out

    @property
    def records(self) -> list[TransactionRecord]:
        """The master's transaction log (RTT per request), oldest first (last 10 000)."""
        return [TransactionRecord(*r) for r in self._log]

    # ---- extras -----------------------------------------------------------------------------

    def drain_alerts(self) -> list[Alert]:
        """IDS alerts raised since the previous call."""
        return self.ids.drain()

    def outstation(self, name: str) -> Outstation:
        """The simulated outstation ``name`` (e.g. to hook ``on_command``)."""
        return self._stations[name].outstation

    def _inject(self, inj: CommandInjection) -> None:
        st = self._device_station[inj.device]
        attacker = MasterSession(st.map, replace(self.config.master, address=inj.source_address))
        req = attacker.direct_operate(attacker.command_points({inj.device: inj.value}))
        t = inj.at_s
        for f in req.frames:
            arr = self.network.transmit("attacker", st.rtu, len(f), t)
            if arr is None:
                continue
            self.ids.inspect_frame(arr, self.topology.ip_of["attacker"] + ":40513", st.ip, f)
            st.outstation.handle_bytes(f, arr, peer="attacker")

    def _transact(self, st: _Station, req: Request, t0: float) -> tuple[bytes | None, float, bool]:
        """One request/response over the network with the master's timeout and retries.

        Returns:
            The response fragment (None on timeout), the RTT in ms (the timeout when it timed
            out) and the timed-out flag; the transaction is logged in :attr:`records`.
        """
        cfg = self.config.master
        timeout = cfg.response_timeout_s
        t_send = t0
        for attempt in range(1, cfg.max_retries + 2):
            frag, t_resp = self._attempt(st, req, t_send)
            rtt = t_resp - t_send
            if frag is not None and rtt <= timeout:
                self._log.append(
                    (st.map.name, req.kind, t_send, rtt * 1e3, False, attempt, frag[2], frag[3])
                )
                return frag, rtt * 1e3, False
            t_send += timeout + cfg.retry_period_s
        attempts = cfg.max_retries + 1
        self._log.append((st.map.name, req.kind, t0, timeout * 1e3, True, attempts, 0, 0))
        return None, timeout * 1e3, True

    def _attempt(self, st: _Station, req: Request, t_send: float) -> tuple[bytes | None, float]:
        """Send ``req`` once; the matching response fragment and its arrival time (or inf).

        The outstation hands back each response frame with its user data, so the master
        reassembles what the outstation encoded without decoding its own simulator's frames
        again (frames without known user data are decoded, CRCs checked). A single-frame
        request over lossless, unflooded paths takes a straight-line path.
        """
        net, ids, session = self.network, self.ids, st.session
        up, down = st.up, st.down
        frames = req.frames
        if len(frames) == 1 and up.simple and down.simple:
            f = frames[0]
            arr = net.send_on(up, len(f), t_send)
            assert arr is not None  # a simple path never loses a frame
            ids.inspect_frame(arr, self._master_ip, st.ip, f)
            replies = st.outstation.respond(f, arr)
            if len(replies) == 1:
                rf, ud = replies[0]
                if ud is not None and rf[3] == 0x44:
                    t_resp = net.send_on(down, len(rf), arr + self._processing_s)
                    got = session.feed_user_data(ud)
                    if got is not None and len(got) >= 4 and (got[0] & 0x0F) == req.seq:
                        return got, t_resp  # type: ignore[return-value]
                    return None, math.inf
            return self._replies(st, req, replies, arr + self._processing_s)
        arrived = t_send
        replies = []
        for f in frames:
            arr = net.send_on(up, len(f), t_send)
            if arr is None:
                return None, math.inf
            arrived = arr
            ids.inspect_frame(arr, self._master_ip, st.ip, f)
            replies += st.outstation.respond(f, arr)
        return self._replies(st, req, replies, arrived + self._processing_s)

    def _replies(
        self, st: _Station, req: Request, replies: list[tuple[bytes, bytes | None]], t_out: float
    ) -> tuple[bytes | None, float]:
        """Carry response frames back to the master; the last matching fragment and time."""
        frag, t_resp = None, math.inf
        session = st.session
        for rf, ud in replies:
            arr = self.network.send_on(st.down, len(rf), t_out)
            if arr is None:
                break
            try:
                if ud is not None and rf[3] == 0x44:
                    got = session.feed_user_data(ud)
                else:
                    got = session.feed_frame_raw(decode_frame_cached(rf))
            except Dnp3DecodeError as exc:  # pragma: no cover - our own frames
                log.warning("master: bad response from %s: %s", st.map.name, exc)
                continue
            if got is not None and len(got) >= 4 and (got[0] & 0x0F) == req.seq:
                frag, t_resp = got, arr
        return frag, t_resp
