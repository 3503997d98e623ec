"""The plant's outstations over asyncio TCP on loopback, and the live master wire.

:class:`LivePlant` serves each of a :class:`~gridresponder.plant.Plant`'s outstations on its
own port on 127.0.0.1 (from ``base_port``, a free port where one is taken), all on one asyncio
loop thread, which is also where the plant's hours run (:meth:`LivePlant.begin_hour`,
:meth:`LivePlant.end_hour`: call these instead of the plant's own while live). A DoS is a
network phenomenon here as on the simulated network: while the scenario floods an
outstation's link, the frames arriving at its server are dropped, so the live master times out
like the simulated one. :meth:`LivePlant.master_wire` is the control centre's
:class:`~gridresponder.cyber.sim_channel.MasterWire` over
:class:`~gridresponder.cyber.live_channel.LiveDnp3Channel` (emulated 15 ms WAN RTT; a 0.5 s
response timeout keeps a day with a DoS'd outstation to seconds of timeouts). Its IDS alerts
are the servers' (real connections and octets) plus the plant's network tap (floods and the
attacker's frames, which the plant delivers through its simulated network); its traffic counts
(:meth:`LiveMasterWire.traffic`) are the live master's own frames plus the plant's simulated
tap (floods, scans, the attacker's and the workstation's frames; and the plant's own simulated
wire's frames, should that be used beside the live one).

The plant's other phenomena, live: a telemetry dropout and an outstation's restart down time
drop the frames arriving at that outstation's server, as a DoS does; a restarted outstation
then answers with IIN1.7 (the plant's outstation itself holds the bit), which the live master
reports in its records and does not clear. Congestion adds no delay to loopback TCP.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import logging
import math
import threading
from collections.abc import Callable, Coroutine, Mapping
from typing import Any, TypeVar

from gridresponder.cyber.attacks import OutstationRestart, TelemetryDropout
from gridresponder.cyber.channel import CommandOutcome, Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.live import OutstationServer
from gridresponder.cyber.live_channel import LiveChannelConfig, LiveDnp3Channel
from gridresponder.cyber.master import TransactionRecord
from gridresponder.cyber.points import PointMap
from gridresponder.cyber.traffic import TrafficSummary
from gridresponder.errors import InputError
from gridresponder.plant.plant import Plant
from gridresponder.plant.records import HourTruth
from gridresponder.plant.wire import CommandTap

log = logging.getLogger(__name__)
T = TypeVar("T")
#: Live master settings: the emulated WAN RTT and a short response timeout.
LIVE_WIRE_CONFIG = LiveChannelConfig(response_timeout_s=0.5, connect_timeout_s=1.0)


class LiveMasterWire:
    """The control centre's master over TCP on loopback (a ``MasterWire``).

    Args:
        channel: the live DNP3 channel to the plant's outstations.
        tap: the plant's command bookkeeping.
        clock_s: the plant's clock, s (stamps the transaction log, ages telemetry).
        traffic_source: the plant's simulated network tap (its counts since the last call),
            added to the live master's own in :meth:`traffic`.
    """

    __slots__ = (
        "__channel", "__clock", "__last_s", "__names", "__records", "__tap", "__traffic_source",
    )  # fmt: skip

    def __init__(
        self,
        channel: LiveDnp3Channel,
        tap: CommandTap,
        clock_s: Callable[[], float],
        traffic_source: Callable[[], TrafficSummary] | None = None,
    ) -> None:
        self.__channel = channel
        self.__tap = tap
        self.__clock = clock_s
        self.__traffic_source = traffic_source
        self.__names = {
            d.name: dict.fromkeys(
                [p.point for p in (*om.ai, *om.bi) if p.device == d.name], math.nan
            )
            for om in channel.point_map.outstations
            for d in om.devices
        }
        self.__records: list[TransactionRecord] = []
        self.__last_s: float | None = None

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:
        """DIRECT_OPERATE per outstation over TCP; outcome per device.

        Raises:
            InputError: an unknown device.
        """
        self.__tap.start()
        out = self.__channel.send(commands)
        self.__tap.master_sent(commands)
        seen: set[str] = set()
        for device, oc in out.items():
            st = self.__channel.point_map.device(device).outstation
            if st not in seen:
                seen.add(st)
                self.__log(st, "direct_operate", oc.rtt_ms, oc.timed_out)
        return out

    def poll(self) -> dict[str, Telemetry]:
        """Class-0 READ of every outstation now (values as received, aged by plant time)."""
        now = self.__clock()
        dt = 0.0 if self.__last_s is None else now - self.__last_s
        self.__last_s = now
        tel = self.__channel.poll(self.__names, dt)
        for om in self.__channel.point_map.outstations:
            t = tel[om.devices[0].name]
            self.__log(om.name, "class0", t.rtt_ms, t.timed_out)
        return tel

    def __log(self, outstation: str, kind: Any, rtt_ms: float, timed_out: bool) -> None:
        iin1, iin2 = (0, 0) if timed_out else self.__channel.iin.get(outstation, (0, 0))
        self.__records.append(
            TransactionRecord(outstation, kind, self.__clock(), rtt_ms, timed_out, 1, iin1, iin2)
        )
        if len(self.__records) > 10_000:
            del self.__records[:5_000]

    def drain_alerts(self) -> list[Alert]:
        """IDS alerts since the previous call (servers, network tap, outstations gone down)."""
        return self.__channel.drain_alerts()

    def traffic(self) -> TrafficSummary:
        """The network tap's counts since the previous call (``span_s``: plant seconds).

        The live master's frames plus the plant's simulated tap (see the module docstring).
        """
        out = self.__channel.drain_traffic(self.__clock())
        if self.__traffic_source is not None:
            out = out.merged(self.__traffic_source())
        return out

    @property
    def records(self) -> list[TransactionRecord]:
        """The master's transaction log, oldest first."""
        return list(self.__records)


class LivePlant:
    """A plant's outstations served over TCP on 127.0.0.1.

    Args:
        plant: the plant (its outstations are served as they are).
        base_port: first port, one per outstation in order (0: free ports).
    """

    def __init__(self, plant: Plant, base_port: int = 0) -> None:
        self.plant = plant
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(
            target=self._loop.run_forever, name="live-plant", daemon=True
        )
        self._thread.start()
        self.servers: dict[str, OutstationServer] = {}
        self._channels: list[LiveDnp3Channel] = []
        self._closed = False
        try:
            self._await(self._start(base_port))
        except BaseException:
            self.close()
            raise

    def _await(self, coro: Coroutine[Any, Any, T]) -> T:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(30.0)

    def _on_loop(self, fn: Callable[[], T]) -> T:
        """Run ``fn`` on the servers' loop thread (where the outstations run) and wait."""
        fut: concurrent.futures.Future[T] = concurrent.futures.Future()

        def run() -> None:
            try:
                fut.set_result(fn())
            except BaseException as exc:  # handed to the caller
                fut.set_exception(exc)

        self._loop.call_soon_threadsafe(run)
        return fut.result(30.0)

    async def _start(self, base_port: int) -> None:
        for k, o in enumerate(self.plant.outstations):
            name = o.map.name
            blocked = self._blocker(name)
            srv = OutstationServer([o], port=base_port + k if base_port else 0, blocked=blocked)
            try:
                await srv.start()
            except OSError:
                srv = OutstationServer([o], port=0, blocked=blocked)
                await srv.start()
            self.servers[name] = srv
        log.info("live plant: %d outstations on 127.0.0.1 %s", len(self.servers), self.ports)

    def _blocker(self, name: str) -> Callable[[], bool]:
        silent = [
            a
            for a in self.plant.attacks
            if isinstance(a, TelemetryDropout | OutstationRestart) and a.outstation == name
        ]

        def blocked() -> bool:
            if self.plant.flooded(name):
                return True
            t = self.plant.now_s
            return any(
                a.active(t) if isinstance(a, TelemetryDropout) else a.down(t) for a in silent
            )

        return blocked

    @property
    def ports(self) -> dict[str, int]:
        """Outstation name → TCP port."""
        return {n: s.port for n, s in self.servers.items()}

    def begin_hour(self, hour: int) -> None:
        """:meth:`Plant.begin_hour` on the servers' thread."""
        self._on_loop(lambda: self.plant.begin_hour(hour))

    def end_hour(self) -> HourTruth:
        """:meth:`Plant.end_hour` on the servers' thread."""
        return self._on_loop(self.plant.end_hour)

    def _alerts(self) -> list[Alert]:
        def drain() -> list[Alert]:
            out = [a for s in self.servers.values() for a in s.ids.drain()]
            return out + self.plant.wire().drain_alerts()

        return self._on_loop(drain)

    def _traffic(self) -> TrafficSummary:
        return self._on_loop(self.plant.wire().traffic)

    def kill_outstation(self, name: str) -> None:
        """Kill one outstation's server (a dead RTU): it stops listening and drops its peers.

        Raises:
            InputError: no such outstation.
        """
        if name not in self.servers:
            raise InputError(f"no outstation {name!r} (known: {sorted(self.servers)})")
        self._await(self.servers[name].kill())

    def master_wire(self, config: LiveChannelConfig | None = None) -> LiveMasterWire:
        """The control centre's live master wire to these outstations (closed by :meth:`close`)."""
        maps = tuple(o.map for o in self.plant.outstations)
        pmap = PointMap(tuple(d for m in maps for d in m.devices), maps)
        ch = LiveDnp3Channel(
            pmap, self.ports, config=config or LIVE_WIRE_CONFIG, alert_source=self._alerts
        )
        self._channels.append(ch)
        return LiveMasterWire(ch, self.plant.tap, lambda: self.plant.now_s, self._traffic)

    def close(self) -> None:
        """Close the master channels, the servers and the loop thread."""
        if self._closed:
            return
        self._closed = True
        for ch in self._channels:
            ch.close()
        self._channels.clear()
        if self._thread.is_alive():

            async def stop_all() -> None:
                for s in self.servers.values():
                    await s.kill()

            with contextlib.suppress(Exception):
                self._await(stop_all())
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5.0)
        if not self._thread.is_alive() and not self._loop.is_closed():
            self._loop.close()
