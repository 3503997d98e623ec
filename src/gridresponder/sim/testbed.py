"""The live testbed: the plant's outstations on loopback TCP, the engine as their master, the HMI.

:func:`run_testbed` runs one day of :func:`gridresponder.sim.run.run_day` in live mode, paced
at ``speed_s_per_hour`` wall seconds per simulated hour (also the engine's decision timeout, so
an operator has that long to approve), with the HMI serving the same event store, until the day
is over and ``duration_s`` has passed, or until ``stop`` is set (the CLI sets it on
SIGINT/SIGTERM); then it shuts down every thread it started.
"""

from __future__ import annotations

import logging
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gridresponder.cases.calendar import TEST_DAYS
from gridresponder.errors import InputError
from gridresponder.respond.engine import EngineStoppedError, HourRecord
from gridresponder.respond.store import EventStore
from gridresponder.sim.run import RunConfig, run_day

log = logging.getLogger(__name__)
DEFAULT_BASE_PORT = 20000
DEFAULT_OPERATOR = "operator"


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
        new_run: abort an unfinished run of the store and start afresh (else one of the same
            settings is resumed, and one of other settings is an error).
    """

    __test__ = False

    case: str = "wscc9"
    scenario: str = "dos-battery1"
    db: Path = Path("gridresponder.sqlite")
    speed_s_per_hour: float = 10.0
    duration_s: float | None = None
    port: int = 8000
    base_port: int = DEFAULT_BASE_PORT
    day: int = TEST_DAYS[0]
    seed: int = 0
    new_run: bool = False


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
    if cfg.speed_s_per_hour < 0 or (cfg.duration_s is not None and cfg.duration_s <= 0):
        raise InputError("--speed must be ≥ 0 and --duration > 0")
    t_start = time.monotonic()
    timer = threading.Timer(cfg.duration_s, stop.set) if cfg.duration_s else None
    if timer is not None:
        timer.daemon = True
        timer.start()
    store = EventStore.open(cfg.db)
    stop_hmi: Callable[[], None] | None = None
    out: dict[str, Any] = {"url": "", "hours_done": 0, "finished": False, "summary": None}
    try:
        password = ensure_operator(store)
        if serve_hmi is not None:
            out["url"], stop_hmi = serve_hmi(cfg.db, cfg.port)
        if on_ready is not None:
            on_ready(out["url"], password)
        t_hour = [time.monotonic()]

        def paced(rec: HourRecord) -> None:
            out["hours_done"] = rec.hour + 1
            if on_hour is not None:
                on_hour(rec.entry())
            stop.wait(max(0.0, cfg.speed_s_per_hour - (time.monotonic() - t_hour[0])))
            t_hour[0] = time.monotonic()

        try:
            run = RunConfig(
                case=cfg.case,
                scenario=cfg.scenario,
                day=cfg.day,
                seed=cfg.seed,
                live=True,
                decision_timeout_s=cfg.speed_s_per_hour,
                base_port=cfg.base_port,
            )
            result = run_day(run, store, on_hour=paced, stop=stop, new_run=cfg.new_run)
            out["finished"], out["summary"] = True, result.summary.to_dict()
        except EngineStoppedError:
            log.info("testbed: stopped after %d hours", out["hours_done"])
        if cfg.duration_s is not None:
            stop.wait(max(0.0, cfg.duration_s - (time.monotonic() - t_start)))
        else:
            stop.wait()
    finally:
        if timer is not None:
            timer.cancel()
        if stop_hmi is not None:
            stop_hmi()
        store.close()
    return out
