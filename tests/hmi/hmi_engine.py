"""The real engine for browser tests and screenshots: a day (or part of one) into a store.

:func:`engine_day` runs ``sim.run.run_day`` (simulated network, the case's policy) in a thread,
with an operator that approves the plans of the hours before ``approve_before`` as soon as they
come (the engine waits up to ``decision_timeout_s`` for each), stopping after ``stop_after``
hours or once the caller sets ``stop``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from gridresponder.respond.engine import EngineStoppedError
from gridresponder.respond.events import DecisionConflictError
from gridresponder.respond.store import EventStore
from gridresponder.sim.run import RunConfig, run_day

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
USER, PASSWORD = "alice", "correct horse battery"


def engine_day(
    db: Path,
    case: str,
    scenario: str,
    *,
    stop_after: int | None = None,
    approve_before: int = 0,
    decision_timeout_s: float = 0.0,
    stop: threading.Event | None = None,
) -> None:
    """Run the engine on ``case`` / ``scenario`` into the store at ``db`` (see the module doc)."""
    stop = threading.Event() if stop is None else stop
    done = threading.Event()
    errors: list[BaseException] = []

    def on_hour(rec: Any) -> None:
        if stop_after is not None and rec.hour >= stop_after:
            stop.set()

    def operator() -> None:
        store = EventStore.open(db)
        while not done.is_set():
            run = store.latest_run()
            plan = None if run is None else store.current_plan(run.id)
            if plan is not None and plan.hour < approve_before:
                try:
                    store.decide_plan(plan.id, True, USER)
                except DecisionConflictError:
                    pass
            time.sleep(0.05)
        store.close()

    cfg = RunConfig(case=case, scenario=scenario, decision_timeout_s=decision_timeout_s)
    op = threading.Thread(target=operator, daemon=True)
    op.start()
    try:
        run_day(cfg, EventStore.open(db), stop=stop, on_hour=on_hour)
    except EngineStoppedError:
        pass
    except BaseException as exc:  # noqa: BLE001 - reported below
        errors.append(exc)
    finally:
        done.set()
        op.join(10)
    if errors:
        raise errors[0]


@contextmanager
def logged_in(browser: Any, base: str, width: int = 1280, height: int = 800) -> Iterator[Any]:
    """A page of ``browser`` at ``width`` × ``height``, logged in as :data:`USER`."""
    page = browser.new_page(viewport={"width": width, "height": height})
    page.set_default_timeout(30_000)
    page.goto(base + "/login")
    page.fill("input[name=username]", USER)
    page.fill("input[name=password]", PASSWORD)
    page.click("button[type=submit]")
    page.wait_for_url(base + "/")
    try:
        yield page
    finally:
        page.goto("about:blank")  # closes the event stream before the server stops
        page.close()
