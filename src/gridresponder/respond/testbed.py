"""The live testbed: grid simulator + DNP3 outstations on loopback TCP, attacker, IDS, engine, HMI.

:class:`LiveGrid` is the field side of live mode: a
:class:`~gridresponder.env.gridsim.GridSimulator` of the same case, scenario, day and seed as
the engine's model (the same per-load variation, drawn from ``default_rng(seed)`` like the
env's), one :class:`~gridresponder.cyber.live.OutstationServer` per outstation on 127.0.0.1
(ports from ``base_port``, a free port where one is taken), all on one asyncio loop thread.
Its :meth:`LiveGrid.channel` is the engine's
:class:`~gridresponder.cyber.live_channel.LiveDnp3Channel`: commands really cross TCP and the
simulator applies them (a battery's own controller limits its set-point to what its state of
charge allows, as the env's model does); the channel's clock hooks move the simulator's hour
with the engine's, so the model (digital twin) and the simulator see the same conditions and
only delivered commands change either.

:func:`run_testbed` runs the whole testbed until the day is over and ``duration_s`` has
passed, or until ``stop`` is set (the CLI sets it on SIGINT/SIGTERM), then shuts down every
thread it started.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import logging
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from gridresponder.cases.profiles import day_profile
from gridresponder.cases.scenarios import get_scenario, resolve
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.live import OutstationServer
from gridresponder.cyber.live_channel import LiveChannelConfig, LiveDnp3Channel
from gridresponder.env.battery import BatteryLimits, project_power_mw
from gridresponder.env.gridsim import GridSimulator
from gridresponder.errors import InputError
from gridresponder.grid import Setpoints
from gridresponder.grid.operating import DayConditions

log = logging.getLogger(__name__)
T = TypeVar("T")
DEFAULT_BASE_PORT = 20000
DEFAULT_OPERATOR = "operator"


class _Server(OutstationServer):
    """An outstation server that can be killed (listening socket and live connections)."""

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        live: set[asyncio.StreamWriter] = self.__dict__.setdefault("_live", set())
        live.add(writer)
        try:
            await super()._client(reader, writer)
        finally:
            live.discard(writer)

    async def kill(self) -> None:
        """Stop listening and drop every connection."""
        await self.stop()
        for w in list(self.__dict__.get("_live", ())):
            w.close()


class LiveGrid:
    """The grid simulator serving its DNP3 outstations over TCP on loopback.

    Args:
        case: case name.
        scenario: scenario name.
        day: day of the year.
        seed: the seed of the engine's model (its per-load variation).
        base_port: first port (one per outstation; 0: free ports).
    """

    def __init__(
        self, case: str, scenario: str, *, day: int, seed: int, base_port: int = 0
    ) -> None:
        self.sim = GridSimulator(case, scenario=scenario, day=day, hour=0)
        c = self.sim.case
        profile = day_profile(c.spec.profile, day, len(c.net.load), np.random.default_rng(seed))
        # the simulator's own conditions carry no per-load variation; use the model's draw
        self.sim._conditions = DayConditions(c, profile, resolve(get_scenario(c.name, scenario), c))
        self._limits = [BatteryLimits.of(b) for b in c.batteries]
        self._bat = {b.name: k for k, b in enumerate(c.batteries)}
        self._commanded_mw = [0.0] * len(c.batteries)
        for o in self.sim.outstations:
            o.on_command = self._command
        self.hour = 0
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(
            target=self._loop.run_forever, name="live-grid", daemon=True
        )
        self._thread.start()
        self.servers: dict[str, _Server] = {}
        self._channels: list[LiveDnp3Channel] = []
        try:
            self._on_loop_async(self._start_servers(base_port))
            self.reset()
        except BaseException:
            self.stop()
            raise

    # ---- threads ------------------------------------------------------------------------

    def _on_loop(self, fn: Callable[[], T]) -> T:
        """Run ``fn`` on the simulator's loop thread (the outstations' thread) and wait."""
        fut: concurrent.futures.Future[T] = concurrent.futures.Future()

        def run() -> None:
            try:
                fut.set_result(fn())
            except BaseException as exc:  # handed to the caller
                fut.set_exception(exc)

        self._loop.call_soon_threadsafe(run)
        return fut.result(30.0)

    def _on_loop_async(self, coro: Any) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(30.0)

    async def _start_servers(self, base_port: int) -> None:
        for k, o in enumerate(self.sim.outstations):
            port = base_port + k if base_port else 0
            srv = _Server([o], port=port)
            try:
                await srv.start()
            except OSError:
                srv = _Server([o], port=0)
                await srv.start()
            self.servers[o.map.name] = srv
        log.info("live grid: %d outstations on 127.0.0.1 %s", len(self.servers), self.ports)

    @property
    def ports(self) -> dict[str, int]:
        """Outstation name → TCP port."""
        return {n: s.port for n, s in self.servers.items()}

    # ---- the field side -----------------------------------------------------------------

    def _command(self, device: str, point: str, value: float) -> Any:
        k = self._bat.get(device)
        if k is not None and point == "setpoint_mw" and np.isfinite(value):
            self._commanded_mw[k] = float(value)
            if abs(value) <= self._limits[k].p_max_mw + 1e-9:
                value = project_power_mw(self._limits[k], float(self.sim.soc[k]), float(value))
        return self.sim.command(device, point, value)

    def reset(self) -> None:
        """Back to hour 0 with every device neutral and batteries at their initial SoC."""

        def do() -> None:
            c = self.sim.case
            self.sim.setpoints = Setpoints.neutral(c)
            self.sim.soc = np.array([b.soc_init for b in c.batteries], dtype=float)
            self._commanded_mw = [0.0] * len(c.batteries)
            self.sim.history.clear()
            self.hour = 0
            self.sim.set_hour(0)

        self._on_loop(do)

    def begin_hour(self) -> None:
        """Move the simulator to the current hour; batteries re-limit their held set-points."""

        def do() -> None:
            p = self.sim.setpoints.battery_p_mw.copy()
            for k, lim in enumerate(self._limits):
                p[k] = project_power_mw(lim, float(self.sim.soc[k]), self._commanded_mw[k])
            self.sim.setpoints = self.sim.setpoints.with_(battery_p_mw=p)
            self.sim.set_hour(min(self.hour, 23))

        self._on_loop(do)

    def end_hour(self, dt_s: float) -> None:
        """``dt_s`` seconds pass at the hour's set-points (SoC integrates); next hour."""
        if dt_s <= 0:
            return

        def do() -> None:
            self.sim.advance(dt_s / 3600.0)
            self.hour += 1

        self._on_loop(do)

    def state(self) -> tuple[np.ndarray, bool, Setpoints]:
        """(vm_pu copy, converged, setpoints) of the simulator now."""
        return self._on_loop(
            lambda: (self.sim.result.vm_pu.copy(), self.sim.result.converged, self.sim.setpoints)
        )

    def drain_alerts(self) -> list[Alert]:
        """IDS alerts of every outstation server since the last call."""
        return self._on_loop(lambda: [a for s in self.servers.values() for a in s.ids.drain()])

    def kill_outstation(self, name: str) -> None:
        """Kill one outstation's server (a dead RTU): it stops listening and drops its peers.

        Raises:
            InputError: no such outstation.
        """
        if name not in self.servers:
            raise InputError(f"no outstation {name!r} (known: {sorted(self.servers)})")
        self._on_loop_async(self.servers[name].kill())

    def channel(self, config: LiveChannelConfig | None = None) -> LiveDnp3Channel:
        """A live DNP3 master channel to these outstations (closed by :meth:`stop`)."""
        ch = LiveDnp3Channel(
            self.sim.point_map,
            self.ports,
            config=config,
            alert_source=self.drain_alerts,
            clock=_Clock(self),
        )
        self._channels.append(ch)
        return ch

    def stop(self) -> None:
        """Close the channels, the servers and the loop thread."""
        for ch in self._channels:
            ch.close()
        self._channels.clear()
        if self._thread.is_alive():

            async def stop_all() -> None:
                for s in self.servers.values():
                    await s.kill()

            with contextlib.suppress(Exception):
                self._on_loop_async(stop_all())
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5.0)
        if not self._thread.is_alive() and not self._loop.is_closed():
            self._loop.close()


@dataclass(frozen=True, slots=True)
class _Clock:
    grid: LiveGrid

    def on_reset(self) -> None:
        self.grid.reset()

    def before_send(self) -> None:
        self.grid.begin_hour()

    def before_poll(self, dt_s: float) -> None:
        self.grid.end_hour(dt_s)


@dataclass(frozen=True, slots=True)
class TestbedConfig:
    """Settings of :func:`run_testbed`.

    Attributes:
        case: case name.
        scenario: scenario name.
        db: the SQLite event store (shared with the HMI).
        speed_s_per_hour: wall seconds per simulated hour (also the decision timeout).
        duration_s: stop after this many seconds (None: when stopped, after the day).
        port: HMI port on 127.0.0.1 (0: a free one).
        base_port: first DNP3 outstation port (0: free ports).
        day: day of the year.
        seed: simulator seed.
        policy: ``pretrained`` or ``search``.
        use_detector: fit the online detector at start.
    """

    __test__ = False

    case: str = "wscc9"
    scenario: str = "dos-battery1"
    db: Path = Path("gridresponder.sqlite")
    speed_s_per_hour: float = 10.0
    duration_s: float | None = None
    port: int = 8000
    base_port: int = DEFAULT_BASE_PORT
    day: int = 9
    seed: int = 0
    policy: str = "pretrained"
    use_detector: bool = True


def ensure_operator(store: Any) -> str | None:
    """Create the operator ``operator`` with a random password when the store has no users.

    Returns:
        The generated password (shown once), or None when an operator already exists.
    """
    if store.users():
        return None
    password = secrets.token_urlsafe(12)
    store.add_user(DEFAULT_OPERATOR, password)
    return password


def run_testbed(
    cfg: TestbedConfig,
    stop: threading.Event,
    serve_hmi: Callable[[Path, int], tuple[str, Callable[[], None]]] | None = None,
    on_ready: Callable[[str, str | None], None] | None = None,
    on_hour: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run the live testbed until the day is over (and ``duration_s`` passed) or ``stop``.

    The day over and no ``duration_s``, the HMI stays up until ``stop`` is set.

    Args:
        cfg: the settings.
        stop: set it to shut everything down (SIGINT/SIGTERM in the CLI).
        serve_hmi: starts the HMI on ``(db, port)`` and returns ``(url, stop_it)`` (the CLI's
            uvicorn server; the HMI sits above this layer). None: no HMI.
        on_ready: called with the HMI URL and the generated operator password (or None).
        on_hour: called after each hour with its timeline entry.

    Returns:
        ``{"url", "hours_done", "finished", "summary"}`` (summary None when stopped early).

    Raises:
        InputError: a negative speed or a non-positive duration.
    """
    from gridresponder.respond.engine import EngineConfig, EngineStoppedError, ResponseEngine
    from gridresponder.respond.store import EventStore

    if cfg.speed_s_per_hour < 0 or (cfg.duration_s is not None and cfg.duration_s <= 0):
        raise InputError("--speed must be ≥ 0 and --duration > 0")
    t_start = time.monotonic()
    timer = threading.Timer(cfg.duration_s, stop.set) if cfg.duration_s else None
    if timer is not None:
        timer.daemon = True
        timer.start()
    store = EventStore.open(cfg.db)
    engine: ResponseEngine | None = None
    stop_hmi: Callable[[], None] | None = None
    out: dict[str, Any] = {"url": "", "hours_done": 0, "finished": False, "summary": None}
    try:
        password = ensure_operator(store)
        if serve_hmi is not None:
            out["url"], stop_hmi = serve_hmi(cfg.db, cfg.port)
        if on_ready is not None:
            on_ready(out["url"], password)
        engine = ResponseEngine(
            EngineConfig(
                case=cfg.case,
                scenario=cfg.scenario,
                day=cfg.day,
                seed=cfg.seed,
                decision_timeout_s=cfg.speed_s_per_hour,
                policy=cfg.policy,
                use_detector=cfg.use_detector,
                live=True,
                live_base_port=cfg.base_port,
            ),
            store,
            stop=stop,
        )
        t_hour = [time.monotonic()]

        def paced(entry: dict[str, Any]) -> None:
            out["hours_done"] = entry["hour"] + 1
            if on_hour is not None:
                on_hour(entry)
            stop.wait(max(0.0, cfg.speed_s_per_hour - (time.monotonic() - t_hour[0])))
            t_hour[0] = time.monotonic()

        try:
            summary = engine.run(on_hour=paced)
            out["finished"], out["summary"] = True, summary.to_dict()
        except EngineStoppedError:
            log.info("testbed: stopped after %d hours", out["hours_done"])
        if cfg.duration_s is not None:
            stop.wait(max(0.0, cfg.duration_s - (time.monotonic() - t_start)))
        else:
            stop.wait()
    finally:
        if timer is not None:
            timer.cancel()
        if engine is not None:
            engine.close()
        if stop_hmi is not None:
            stop_hmi()
        store.close()
    return out
