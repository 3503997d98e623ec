"""``Dnp3Channel``: the ``CommChannel`` over real DNP3 frames on the simulated network.

Per step: ``send`` issues one DIRECT_OPERATE per commanded outstation (all its devices'
commands in one fragment), ``poll`` writes ``truth`` into the outstations' databases and does
a class-0 READ of every outstation. The master's response timeout decides ``timed_out``; the
RTT is measured from the request leaving the master to the matching response arriving.

Served mode (:meth:`Dnp3Channel.serving`): the outstations come from outside (a plant's, whose
``on_command`` changes its physics and which keeps their databases current); the owner moves
the clock (:meth:`Dnp3Channel.advance_to`), delivers the attacker's frames
(:meth:`Dnp3Channel.deliver_injections`) and the master reads with :meth:`Dnp3Channel.read`,
which writes nothing into the outstations.

Scheduled phenomena (:meth:`Dnp3Channel.schedule`, :mod:`gridresponder.cyber.attacks`) are
applied by simulated time in both modes (how: :mod:`gridresponder.cyber.phenomena`); the
network tap's counts come from :meth:`Dnp3Channel.drain_traffic`.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from gridresponder.cyber.attacks import CommandInjection, DosAttack, Phenomenon
from gridresponder.cyber.channel import CommandOutcome, Telemetry
from gridresponder.cyber.dnp3.app import decode_apdu
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.master import (
    MasterSession,
    RequestKind,
    TransactionRecord,
)
from gridresponder.cyber.master_fast import FastMasterSession
from gridresponder.cyber.netsim import (
    Flood,
    SimNetwork,
    build_topology,
)
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.outstation_fast import FastOutstation
from gridresponder.cyber.phenomena import _Phenomena
from gridresponder.cyber.points import DeviceSpec, PointMap, build_point_map
from gridresponder.cyber.sim_fast import _FastTransport
from gridresponder.cyber.sim_parts import (
    Dnp3ChannelConfig,
    InjectionOutcome,
    MasterWire,
    WireTap,
    _point_names,
    _Station,
)
from gridresponder.errors import InputError

log = logging.getLogger(__name__)

__all__ = ["Dnp3Channel", "Dnp3ChannelConfig", "InjectionOutcome", "MasterWire", "WireTap"]


class Dnp3Channel(_FastTransport, _Phenomena):
    """Real DNP3 frames over a simulated SCADA network.

    With ``config.fast`` the exchanges take the fast path of :mod:`gridresponder.cyber.sim_fast`
    (same frames on the wire, same outcomes); :meth:`send_values` and :meth:`poll_values` are
    the per-device-list forms of :meth:`send` and :meth:`poll` (both paths).

    Args:
        devices: ``(name, kind, outstation)`` tuples or :class:`DeviceSpec`.
        rng: randomness of the network (jitter, loss, floods).
        config: channel settings.
        point_map: with ``outstations``: the served outstations' map (see :meth:`serving`).
        outstations: served mode: the outstations behind the network (one per outstation of
            ``point_map``, same order); they are never replaced, not even by :meth:`reset`.
    """

    def __init__(
        self,
        devices: Iterable[DeviceSpec | Sequence[str]],
        rng: np.random.Generator | None = None,
        config: Dnp3ChannelConfig | None = None,
        *,
        point_map: PointMap | None = None,
        outstations: Sequence[Outstation] | None = None,
    ) -> None:
        self.config = config or Dnp3ChannelConfig()
        self.point_map: PointMap = point_map if point_map is not None else build_point_map(devices)
        self._served = tuple(outstations) if outstations is not None else None
        if self._served is not None and [o.map.name for o in self._served] != [
            o.name for o in self.point_map.outstations
        ]:
            raise InputError("Dnp3Channel: served outstations do not match the point map")
        self.topology = build_topology(self.point_map, wan=self.config.wan, lan=self.config.lan,
                                       uplinks=dict(self.config.wan_uplinks))  # fmt: skip
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self.network = SimNetwork(self.topology, self._rng)
        self._init_fast()
        self.ids = self._new_ids()
        self._log: deque[tuple[str, RequestKind, float, float, bool, int, int, int]] = deque(
            maxlen=10_000
        )
        self.rtt_ms: dict[str, float] = {}
        self.now_s = 0.0
        self._attacks: list[DosAttack] = []
        self._syn_until_s = 0.0  # floods' SYNs are reported up to here
        self._injections: list[CommandInjection] = []
        self._attacked_devices: frozenset[str] = frozenset()
        self._stations: dict[str, _Station] = {}
        self._device_station: dict[str, _Station] = {}
        self._master_ip = self.topology.ip_of["scada-master"] + ":50000"
        self._master_node = self.topology.master
        self._processing_s = self.config.outstation_processing_s
        counting = self.config.count_traffic
        if counting is None:
            counting = self._served is not None
        self._init_phenomena(counting)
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

    @classmethod
    def serving(
        cls,
        outstations: Sequence[Outstation],
        rng: np.random.Generator,
        config: Dnp3ChannelConfig | None = None,
    ) -> Dnp3Channel:
        """Served mode: the simulated network in front of ``outstations`` (kept as they are).

        The clock starts at 0 with the start-up sequence (``config.startup``) done; move it
        with :meth:`advance_to`, read with :meth:`read`.

        Raises:
            InputError: two outstations with the same name or address.
        """
        maps = tuple(o.map for o in outstations)
        if len({m.name for m in maps}) != len(maps) or len({m.address for m in maps}) != len(maps):
            raise InputError("Dnp3Channel.serving: outstation names and addresses must be unique")
        order = sorted(range(len(maps)), key=lambda k: maps[k].name)
        pmap = PointMap(
            tuple(d for k in order for d in maps[k].devices), tuple(maps[k] for k in order)
        )
        ch = cls((), rng, config, point_map=pmap, outstations=[outstations[k] for k in order])
        if ch.config.startup:
            ch._startup()
        return ch

    def _build(self) -> None:
        self._stations = {}
        self._send_plans.clear()  # they hold the previous episode's stations
        served = self._served
        fast = self.config.fast
        for i, om in enumerate(self.point_map.outstations):
            rtu = self.topology.rtu_of[om.name]
            mine = served[i] if served is not None else None
            fast_session: FastMasterSession | None = None
            session: MasterSession
            if fast:
                outstation, fast_session = self._fast_parts(om, mine, self.config.master)
                session = fast_session
            else:
                outstation = mine if mine is not None else Outstation(om)
                session = MasterSession(om, self.config.master)
            st = _Station(
                om,
                outstation,
                session,
                rtu,
                self.topology.ip_of[rtu] + ":20000",
                tuple(d.name for d in om.devices),
            )
            st.fast_session = fast_session
            if fast_session is not None and isinstance(outstation, FastOutstation):
                st.respond_fast = outstation.respond_fast
            st.t_read_s = self.now_s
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
        self.ids = self._new_ids()
        self._log.clear()
        self.rtt_ms = {}
        self.now_s = 0.0
        self._syn_until_s = 0.0
        self._attacks = []
        self._injections = []
        self._attacked_devices = frozenset()
        self._init_phenomena(self._counting)
        self._build()
        if self.config.startup:
            self._startup()

    def _startup(self) -> None:
        """The opendnp3 start-up sequence per outstation: integrity poll, clear restart."""
        for st in self._station_list:
            st.clears_restart = True  # such a master also clears a later restart's IIN1.7
            if st.fast_session is not None:
                self._fixed_exchange(st, "integrity", self.now_s)
                self._fixed_exchange(st, "clear_restart", self.now_s)
            else:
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

    def schedule(self, attack: Phenomenon) -> None:
        """Add an attack or another phenomenon to the scenario (applied by simulated time).

        Raises:
            InputError: an outstation, device or link the network does not have.
        """
        if isinstance(attack, DosAttack):
            if attack.outstation is not None and attack.outstation not in self._stations:
                raise InputError(f"no outstation {attack.outstation!r}")
            self._attacks.append(attack)
        elif isinstance(attack, CommandInjection):
            if attack.device not in self._device_station:
                raise InputError(f"no device {attack.device!r}")
            self._injections.append(attack)
            self._injections.sort(key=lambda a: a.at_s)
        else:
            self._schedule_phenomenon(attack)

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
        if self._link_events:
            self._merge_floods(wanted, t_s)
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
                n_syn = int(a.syn_rate_pps * span)
                self.ids.observe_syn(lo, ip["attacker"] + ":40512", dst, n_syn)
                if self.traffic is not None:
                    self.traffic.syn(n_syn)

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
        if self.config.fast:
            for name, cmds in by_station.items():
                names = tuple(cmds)
                vals = list(cmds.values())
                oks, rtt_ms, timed_out = self._operate_fast(self._stations[name], names, vals, t0)
                for device, value, ok in zip(names, vals, oks, strict=True):
                    out[device] = CommandOutcome(device, value, ok, rtt_ms, timed_out)
            return out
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
        self.advance_to(self.now_s + dt_s)
        self.deliver_injections(self.now_s)
        stations = self._device_station
        for device, points in truth.items():
            st0 = stations.get(device)
            if st0 is not None:
                st0.outstation.update_device(device, points)
        return self._read_all(dt_s)

    def send_values(self, devices: Sequence[str], values: Sequence[float]) -> list[bool]:
        """:meth:`send` of ``devices[k]`` → ``values[k]``; delivered per device (same order).

        Raises:
            InputError: an unknown device, a repeated one, or a kind that takes no command.
        """
        names = tuple(devices)
        if len(names) != len(values):
            raise InputError(f"{len(names)} devices but {len(values)} values")
        if self.config.fast:
            return self._send_values_fast(names, values)
        if len(set(names)) != len(names):
            raise InputError(f"repeated device in {names}")
        out = self.send(dict(zip(names, values, strict=True)))
        return [out[d].delivered for d in names]

    def poll_values(
        self, devices: Sequence[str], truth: Sequence[Mapping[str, float]], dt_s: float
    ) -> tuple[list[Mapping[str, float]], list[bool], list[float], list[float]]:
        """:meth:`poll` with ``truth`` per device of ``devices`` (known devices, same order).

        Returns:
            Per device: the values held (point → value; NaN if never received), the poll's
            timed-out flag, its RTT in ms and the values' age in s.

        Raises:
            InputError: an unknown device, or ``truth`` of another length.
        """
        if len(devices) != len(truth):
            raise InputError(f"{len(devices)} devices but {len(truth)} truth entries")
        stations = self._device_station
        if not self.config.fast:
            unknown = [d for d in devices if d not in stations]
            if unknown:
                raise InputError(f"Dnp3Channel has no device(s) {unknown}")
            tel = self.poll(dict(zip(devices, truth, strict=True)), dt_s)
            ts = [tel[d] for d in devices]
            return ([t.values for t in ts], [t.timed_out for t in ts],
                    [t.rtt_ms for t in ts], [t.age_s for t in ts])  # fmt: skip
        sts = [stations.get(d) for d in devices]
        if None in sts:
            raise InputError(
                f"Dnp3Channel has no device(s) {[d for d in devices if d not in stations]}"
            )
        self.advance_to(self.now_s + dt_s)
        self.deliver_injections(self.now_s)
        for st0, device, points in zip(sts, devices, truth, strict=True):
            st0.outstation.update_device(device, points)  # type: ignore[union-attr]
        self._read_all_fast(dt_s)
        return self._values_of(devices)

    def reseed(self, rng: np.random.Generator) -> None:
        """The network draws from ``rng`` from now on (nothing else changes)."""
        self._rng = rng
        self.network.reseed(rng)

    def advance_to(self, t_s: float) -> None:
        """Move the network clock to ``t_s`` (floods start/stop, their SYNs go to the IDS).

        Raises:
            InputError: ``t_s`` before the current time.
        """
        t_prev = self.now_s
        if t_s < t_prev:
            raise InputError(f"Dnp3Channel clock cannot go back ({t_s} s < {t_prev} s)")
        self.now_s = t_s
        if self._attacks or self._timed:
            self._apply_attacks(t_s)
            if t_s > self._syn_until_s:
                self._observe_floods(max(t_prev, self._syn_until_s), t_s)
                self._syn_until_s = t_s
            if self._restarts:
                self._apply_restarts(t_s)

    def report_floods_until(self, t_s: float) -> None:
        """Report the floods' SYNs up to ``t_s`` now (to the IDS and the tap), ahead of the clock.

        The plant calls this as an hour begins, as it delivers the hour's attacker frames:
        the hour's flood traffic is then in that hour's alerts and tap counts, not the next
        hour's. Moving the clock later reports nothing twice.
        """
        if t_s > self._syn_until_s and self._attacks:
            self._observe_floods(max(self.now_s, self._syn_until_s), t_s)
        self._syn_until_s = max(self._syn_until_s, t_s)

    def read(self) -> dict[str, Telemetry]:
        """Class-0 READ of every outstation at the current time; nothing is written to them.

        Telemetry per device: the values as received (stale when the READ timed out, NaN if
        never received), their age, the RTT and the timed-out flag.
        """
        return self._read_all(None)

    def _read_all(self, dt_s: float | None) -> dict[str, Telemetry]:
        t_now = self.now_s
        out: dict[str, Telemetry] = {}
        if self.config.fast:
            self._read_all_fast(dt_s)
            for st in self._station_list:
                for name in st.names:
                    vals = st.last.get(name)
                    if vals is None:
                        vals = dict.fromkeys(_point_names(st.map, name), math.nan)
                    out[name] = Telemetry(name, vals, st.age_s, st.rtt_ms, st.timed_out)
            return out
        rtts = self.rtt_ms
        for st in self._station_list:
            step = (t_now - st.t_read_s) if dt_s is None else dt_s
            st.t_read_s = t_now
            frag, rtt_ms, timed_out = self._transact(st, st.session.class0_poll(), t_now)
            if frag is not None:
                groups = st.session.device_values(frag)
                if groups is None:
                    meas = st.session.measurements(decode_apdu(frag))
                    groups = [(d, meas.get(d, {})) for d in st.names]
                st.last = dict(groups)
                st.age_s = age = 0.0
                if frag[2] & 0x80 and st.clears_restart:  # IIN1.7: the outstation restarted
                    self._transact(st, st.session.clear_restart(), t_now + rtt_ms / 1e3)
            else:
                st.age_s = age = st.age_s + step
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
