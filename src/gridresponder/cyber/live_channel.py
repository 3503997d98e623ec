"""``LiveDnp3Channel``: the ``CommChannel`` over real DNP3 on asyncio TCP (loopback only).

The control centre is a DNP3 master with one TCP connection per outstation (each outstation
listens on its own port, see :class:`~gridresponder.cyber.live.OutstationServer`). The master
runs on a background asyncio loop in its own thread; the channel's methods block on it:

* ``send`` — one DIRECT_OPERATE per commanded outstation (all its devices in one fragment),
  the outstations concurrently, each with the master's response timeout; a device is
  delivered when its echoed command status is SUCCESS.
* ``poll`` — a class-0 poll of every outstation (an integrity poll at ``reset``), RTT measured
  from the request written to the matching response read; a failed poll leaves the last
  values, aged.
* ``set_attacked`` — a denial of service on the outstations of those devices: an attacker task
  opens a bounded connection flood (:func:`~gridresponder.cyber.live.flood_connections`,
  loopback only) against each one's port, and from then on the flooded link drops the
  master's requests to it: the master waits ``dos_wait_s`` and reports a timeout (RTT = the
  response timeout), so a command to it is never applied.
* ``drain_alerts`` — the IDS alerts of the outstation side (``alert_source``) plus the
  channel's own: an outstation that stops answering (connection refused or closed) raises one
  alert when it goes down.
* ``drain_traffic`` — the master's own frames (written and read), counted as the simulated
  network tap counts them (:mod:`gridresponder.cyber.traffic`); ``iin`` holds each
  outstation's IIN octets of its latest answer.

Hooks (``clock``) let the owner of the outstations keep its simulated clock in step with the
channel's (reset, each ``send``, each ``poll``); the channel itself knows nothing physical.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Coroutine, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numpy as np

from gridresponder.cyber.channel import CommandOutcome, Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.live import LOOPBACK, LiveMaster, LiveResult, flood_connections
from gridresponder.cyber.master import MasterConfig
from gridresponder.cyber.points import OutstationMap, PointMap
from gridresponder.cyber.traffic import TrafficCounter, TrafficSummary
from gridresponder.errors import InputError

log = logging.getLogger(__name__)

__all__ = ["LiveChannelConfig", "LiveClock", "LiveDnp3Channel"]

T = TypeVar("T")
#: Signature id of the channel's own "outstation not answering" alert.
SID_OUTSTATION_DOWN = 5_000_100


@dataclass(frozen=True, slots=True)
class LiveChannelConfig:
    """Settings of the live channel.

    Attributes:
        response_timeout_s: the master's response timeout per transaction, s.
        connect_timeout_s: TCP connect timeout per outstation, s.
        dos_wait_s: how long the master waits on a flooded outstation before giving up, s.
        flood_connections: connections the attacker opens per flooded outstation (bounded).
        flood_duration_s: the flood's time bound, s.
        call_timeout_s: bound on any one blocking call into the master's loop, s.
        wan_rtt_ms: emulated substation-WAN round trip, ms. Loopback answers in ~0.1 ms, a
            SCADA WAN in ~15 ms (the simulated network's median): like netem in an emulated
            testbed, a transaction that comes back sooner is held to this RTT, so live RTTs
            (an agent's observation, the detector's feature) look like the field's. 0: raw
            loopback.
    """

    response_timeout_s: float = 5.0
    connect_timeout_s: float = 1.0
    dos_wait_s: float = 0.05
    flood_connections: int = 200
    flood_duration_s: float = 1.0
    call_timeout_s: float = 30.0
    wan_rtt_ms: float = 15.0

    def __post_init__(self) -> None:
        if min(self.response_timeout_s, self.connect_timeout_s, self.call_timeout_s) <= 0:
            raise InputError("live channel timeouts must be > 0")
        if self.wan_rtt_ms < 0:
            raise InputError("wan_rtt_ms must be ≥ 0")
        if self.dos_wait_s < 0 or self.flood_connections < 0 or self.flood_duration_s < 0:
            raise InputError("live channel DoS settings must be ≥ 0")


class LiveClock(Protocol):
    """Hooks of whoever serves the outstations (a grid simulator's clock)."""

    def on_reset(self) -> None:
        """A new episode starts (before the first poll)."""
        ...

    def before_send(self) -> None:
        """This step's commands are about to go out."""
        ...

    def before_poll(self, dt_s: float) -> None:
        """``dt_s`` simulated seconds pass before this poll."""
        ...


class LiveDnp3Channel:
    """The DNP3 master over TCP on loopback, as a ``CommChannel``.

    Args:
        point_map: the outstations' point map (the served side's own map: addresses match).
        ports: outstation name → TCP port on 127.0.0.1.
        config: channel settings.
        alert_source: returns the IDS alerts raised on the outstation side since last call.
        clock: hooks of the served side (see :class:`LiveClock`).

    Raises:
        InputError: an outstation of the map without a port.
    """

    def __init__(
        self,
        point_map: PointMap,
        ports: Mapping[str, int],
        *,
        config: LiveChannelConfig | None = None,
        alert_source: Callable[[], list[Alert]] | None = None,
        clock: LiveClock | None = None,
    ) -> None:
        self.config = config or LiveChannelConfig()
        self.point_map = point_map
        missing = [o.name for o in point_map.outstations if o.name not in ports]
        if missing:
            raise InputError(f"no port for outstation(s) {missing}")
        self.ports = {o.name: int(ports[o.name]) for o in point_map.outstations}
        self._maps: dict[str, OutstationMap] = {o.name: o for o in point_map.outstations}
        self._station_of = {d.name: d.outstation for d in point_map.devices}
        self._alert_source = alert_source
        self._clock = clock
        self._mcfg = MasterConfig(response_timeout_s=self.config.response_timeout_s)
        self._masters: dict[str, LiveMaster | None] = dict.fromkeys(self._maps)
        self._down: set[str] = set()
        self._attacked: frozenset[str] = frozenset()
        self._floods: list[concurrent.futures.Future[int]] = []
        self._alerts: list[Alert] = []
        #: device → point → last value received (every outstation of the map, buses too).
        self.values: dict[str, dict[str, float]] = {}
        self._age_s: dict[str, float] = {}
        self._timed_out: dict[str, bool] = {}
        #: outstation → RTT of its latest transaction, ms (the timeout when it timed out).
        self.rtt_ms: dict[str, float] = {}
        #: outstation → (IIN1, IIN2) of its latest answer ((0, 0) before any).
        self.iin: dict[str, tuple[int, int]] = {}
        self._traffic = TrafficCounter()
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(
            target=self._loop.run_forever, name="live-dnp3-master", daemon=True
        )
        self._thread.start()
        self._closed = False

    # ---- plumbing -----------------------------------------------------------------------

    def _call(self, coro: Coroutine[Any, Any, T]) -> T:
        if self._closed:
            raise InputError("the live DNP3 channel is closed")
        fut = asyncio.run_coroutine_threadsafe(coro, self._loop)
        return fut.result(self.config.call_timeout_s)

    async def _master(self, name: str) -> LiveMaster | None:
        m = self._masters[name]
        if m is not None and m.connected:
            return m
        m = LiveMaster(self._maps[name], self.ports[name], self._mcfg, traffic=self._traffic)
        try:
            await asyncio.wait_for(m.connect(), self.config.connect_timeout_s)
        except (OSError, TimeoutError) as exc:
            self._went_down(name, f"connect failed: {exc.__class__.__name__}")
            return None
        self._masters[name] = m
        if name in self._down:
            self._down.discard(name)
            log.info("live DNP3: outstation %s answers again", name)
        return m

    def _went_down(self, name: str, why: str) -> None:
        if name in self._down:
            return
        self._down.add(name)
        log.warning("live DNP3: outstation %s not answering (%s)", name, why)
        port = self.ports[name]
        self._alerts.append(
            Alert(
                time.monotonic(),
                1,
                SID_OUTSTATION_DOWN,
                1,
                f"DNP3 outstation {name} not answering ({why})",
                2,
                f"{LOOPBACK}:0",
                f"{LOOPBACK}:{port}",
                classification="attempted-dos",
            )
        )

    async def _transact(self, name: str, make: Callable[[LiveMaster], object]) -> LiveResult:
        timeout_ms = self.config.response_timeout_s * 1e3
        if name in self._attacked_stations():
            await asyncio.sleep(self.config.dos_wait_s)  # the flooded link drops the request
            return LiveResult(None, timeout_ms, True)
        m = await self._master(name)
        if m is None:
            return LiveResult(None, timeout_ms, True)
        try:
            res = await m.transact(make(m))  # type: ignore[arg-type]
        except (OSError, ConnectionError, asyncio.IncompleteReadError) as exc:
            self._went_down(name, f"connection lost: {exc.__class__.__name__}")
            self._masters[name] = None
            with contextlib.suppress(Exception):
                await m.close()
            return LiveResult(None, timeout_ms, True)
        if res.apdu is not None:
            self.iin[name] = (res.apdu.iin1, res.apdu.iin2)
        wan = self.config.wan_rtt_ms
        if not res.timed_out and res.rtt_ms < wan:
            await asyncio.sleep((wan - res.rtt_ms) / 1e3)
            res = LiveResult(res.apdu, wan, False)
        return res

    def _attacked_stations(self) -> set[str]:
        return {self._station_of[d] for d in self._attacked}

    # ---- CommChannel --------------------------------------------------------------------

    def reset(self, devices: Iterable[str], rng: np.random.Generator) -> None:
        """New episode: no attack, integrity poll of every outstation (``rng`` unused).

        Raises:
            InputError: a device that is not in the point map.
        """
        unknown = [d for d in devices if d not in self._station_of]
        if unknown:
            raise InputError(f"LiveDnp3Channel has no device(s) {unknown}")
        del rng
        self._attacked = frozenset()
        self.values, self._age_s, self.rtt_ms, self._timed_out = {}, {}, {}, {}
        if self._clock is not None:
            self._clock.on_reset()
        self._call(self._poll_all(integrity=True, dt_s=0.0))

    def set_attacked(self, devices: Iterable[str]) -> None:
        """DoS on the outstations of ``devices`` (bounded flood + dropped requests); empty: none.

        Raises:
            InputError: an unknown device.
        """
        names = frozenset(devices)
        unknown = names - self._station_of.keys()
        if unknown:
            raise InputError(f"LiveDnp3Channel has no device(s) {sorted(unknown)}")
        before = self._attacked_stations()
        self._attacked = names
        for st in sorted(self._attacked_stations() - before):
            cfg = self.config
            coro = flood_connections(
                self.ports[st],
                max_connections=cfg.flood_connections,
                max_duration_s=cfg.flood_duration_s,
            )
            self._floods.append(asyncio.run_coroutine_threadsafe(coro, self._loop))
            log.info("live DNP3: attacker floods %s (port %d)", st, self.ports[st])

    @property
    def flood_connections_opened(self) -> int:
        """Connections the attacker's finished floods opened."""
        total = 0
        for f in self._floods:
            if f.done() and not f.cancelled() and f.exception() is None:
                total += f.result()
        return total

    def wait_floods(self, timeout_s: float = 10.0) -> int:
        """Wait for the attacker's floods to end; returns the connections they opened."""
        for f in self._floods:
            with contextlib.suppress(Exception):
                f.result(timeout_s)
        return self.flood_connections_opened

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:
        """DIRECT_OPERATE every commanded device over TCP; outcome per device.

        Raises:
            InputError: an unknown device.
        """
        by_station: dict[str, dict[str, float]] = {}
        for device, value in commands.items():
            st = self._station_of.get(device)
            if st is None:
                raise InputError(f"LiveDnp3Channel has no device {device!r}")
            by_station.setdefault(st, {})[device] = float(value)
        if self._clock is not None:
            self._clock.before_send()
        return self._call(self._send(by_station))

    async def _send(self, by_station: dict[str, dict[str, float]]) -> dict[str, CommandOutcome]:
        names = list(by_station)

        def operate(cmds: dict[str, float]) -> Callable[[LiveMaster], object]:
            return lambda m: m.session.direct_operate_commands(cmds)

        results = await asyncio.gather(*(self._transact(n, operate(by_station[n])) for n in names))
        out: dict[str, CommandOutcome] = {}
        for name, res in zip(names, results, strict=True):
            self.rtt_ms[name] = res.rtt_ms
            statuses: dict[str, int] = {}
            if res.apdu is not None:
                m = self._masters[name]
                statuses = m.session.command_statuses(res.apdu) if m is not None else {}
            for device, value in by_station[name].items():
                ok = statuses.get(device) == 0
                out[device] = CommandOutcome(device, value, ok, res.rtt_ms, res.timed_out)
        return out

    def poll(self, truth: Mapping[str, Mapping[str, float]], dt_s: float) -> dict[str, Telemetry]:
        """Class-0 poll every outstation; Telemetry for each device of ``truth``.

        ``truth`` is only used for its device names and point names (the values come over
        TCP from the outstations); ``dt_s`` ages stale telemetry and goes to the clock hook.
        """
        if self._clock is not None:
            self._clock.before_poll(dt_s)
        self._call(self._poll_all(integrity=False, dt_s=dt_s))
        out: dict[str, Telemetry] = {}
        for device, points in truth.items():
            st = self._station_of.get(device)
            if st is None:
                raise InputError(f"LiveDnp3Channel has no device {device!r}")
            vals = self.values.get(device) or dict.fromkeys(points, math.nan)
            rtt = self.rtt_ms.get(st, self.config.response_timeout_s * 1e3)
            age = self._age_s.get(st, math.inf)
            out[device] = Telemetry(device, dict(vals), age, rtt, self._timed_out.get(st, True))
        return out

    async def _poll_all(self, *, integrity: bool, dt_s: float) -> None:
        names = list(self._maps)

        def request(m: LiveMaster) -> object:
            return m.session.integrity_poll() if integrity else m.session.class0_poll()

        results = await asyncio.gather(*(self._transact(n, request) for n in names))
        for name, res in zip(names, results, strict=True):
            self.rtt_ms[name] = res.rtt_ms
            self._timed_out[name] = res.apdu is None
            m = self._masters[name]
            if res.apdu is not None and m is not None:
                self.values.update(m.session.measurements(res.apdu))
                self._age_s[name] = 0.0
            else:
                self._age_s[name] = self._age_s.get(name, math.inf) + dt_s

    # ---- extras -------------------------------------------------------------------------

    def drain_alerts(self) -> list[Alert]:
        """IDS alerts of the outstation side plus the channel's own, since the last call."""
        out = list(self._alerts)
        self._alerts.clear()
        if self._alert_source is not None:
            out += self._alert_source()
        return out

    def drain_traffic(self, now_s: float) -> TrafficSummary:
        """The master's frames since the previous call, up to the caller's clock ``now_s``."""

        async def drain() -> TrafficSummary:  # on the loop, where the masters count
            return self._traffic.drain(now_s)

        return self._call(drain())

    def down(self) -> frozenset[str]:
        """Outstations that stopped answering (connection refused or lost)."""
        return frozenset(self._down)

    def close(self) -> None:
        """Cancel the floods, close every connection, stop and join the loop thread."""
        if self._closed:
            return
        for f in self._floods:
            f.cancel()

        async def close_all() -> None:
            for m in self._masters.values():
                if m is not None:
                    with contextlib.suppress(Exception):
                        await m.close()

        with contextlib.suppress(Exception):
            asyncio.run_coroutine_threadsafe(close_all(), self._loop).result(5.0)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5.0)
        self._closed = True
        if not self._thread.is_alive():
            self._loop.close()
