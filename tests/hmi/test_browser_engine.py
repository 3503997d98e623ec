"""End to end with the real engine: Playwright + Debian chromium against uvicorn + engine thread."""

from __future__ import annotations

import json
import os
import re
import threading
import time
from pathlib import Path

import pytest
from hmi_server import serve

from gridresponder.hmi import create_app
from gridresponder.respond.engine import EngineStoppedError
from gridresponder.respond.events import DecisionConflictError, Plan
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

pytestmark = pytest.mark.skipif(
    not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} absent (apt-get install -y chromium)"
)


def _wait_plan(store: EventStore, seen: set[int], timeout_s: float = 60.0) -> Plan | None:
    """The newest run's plan waiting for a decision, other than ``seen`` (None if none came)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        run = store.latest_run()
        if run is not None:
            plan = store.current_plan(run.id)
            if plan is not None and plan.id not in seen:
                return plan
            if run.status != "running":
                return None
        time.sleep(0.1)
    return None


def test_operator_flow_with_the_real_engine(tmp_path: Path) -> None:
    sync_api = pytest.importorskip("playwright.sync_api", reason="pip install playwright")
    expect = sync_api.expect
    db = tmp_path / "engine.sqlite"
    store = EventStore.open(db)
    store.add_user(USER, PASSWORD)
    stop = threading.Event()
    cfg = RunConfig(case="wscc9", scenario="dos-battery1", decision_timeout_s=30.0)
    errors: list[BaseException] = []

    def work() -> None:
        try:
            run_day(cfg, EventStore.open(db), stop=stop)
        except EngineStoppedError:
            pass
        except BaseException as exc:  # reported by the test
            errors.append(exc)

    worker = threading.Thread(target=work, name="engine", daemon=True)
    app = create_app(db, sse_poll_s=0.05, sse_heartbeat_s=1.0, sse_max_s=60.0)
    with serve(app) as base, sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        worker.start()
        try:
            page = browser.new_page()
            page.set_default_timeout(30_000)
            page.goto(base + "/")
            page.fill("input[name=username]", USER)
            page.fill("input[name=password]", PASSWORD)
            page.click("button[type=submit]")
            expect(page).to_have_url(base + "/")

            first = _wait_plan(store, set())
            assert first is not None, "no plan in time"
            page.reload()
            expect(page.locator("main")).to_contain_text(re.compile("flood|abnormal state"))

            # approve the whole plan: the engine re-checks it and sends it
            page.goto(base + "/recommendations")
            form = page.locator(f"#decide-{first.id}")
            expect(form.locator("tr[data-rec]")).to_have_count(
                len(store.plan_recommendations(first.id))
            )
            form.locator("button.approve").click()
            done = page.locator(f"#plan-{first.id}")
            expect(done.locator("header [data-status]")).to_have_text(
                re.compile("approved|applied")
            )
            expect(done.locator("header [data-status]")).to_have_text("applied")
            expect(done.locator("[data-delivered]").first).to_contain_text("delivered")
            assert store.plan(first.id).operator == USER

            # the next hour's plan, if the grid still needs one: reject it with a reason
            nxt = _wait_plan(store, {first.id})
            refused: list[int] = []
            if nxt is not None:
                page.reload()
                form = page.locator(f"#decide-{nxt.id}")
                form.locator("input[name=reason]").fill("cap1 is under maintenance")
                form.locator("button.reject").click()
                expect(page.locator(f"#plan-{nxt.id} header [data-status]")).to_have_text(
                    "rejected"
                )
                refused = [r.id for r in store.plan_recommendations(nxt.id)]
            fb = {f.rec_id: f.reason for f in store.feedback_rows()}
            assert all(fb.get(r) == "cap1 is under maintenance" for r in refused), fb

            approved_hour = first.hour
            recovered = None
            deadline = time.monotonic() + 60
            while recovered is None and time.monotonic() < deadline:
                last = store.latest_run()
                assert last is not None
                m = store.latest(last.id, "assessment")
                if (
                    m is not None
                    and m.payload.get("violated_buses") == []
                    and m.hour > approved_hour
                ):
                    recovered = m.hour
                    break
                plan = store.current_plan(last.id)
                if plan is not None:
                    try:
                        store.decide_plan(plan.id, True, USER)
                    except DecisionConflictError:  # superseded meanwhile: the next one
                        pass
                time.sleep(0.1)
            assert recovered is not None, "the voltages did not recover"
            stop.set()  # hold the engine still so the page and the store agree
            worker.join(60)
            # the grid view shows the recovered hour inside the band
            page.goto(base + "/api/grid")
            grid = json.loads(page.locator("body").inner_text())
            col = grid["hours"].index(recovered)
            vms = [row[col] for row in grid["vm"]]
            assert all(0.95 - 1e-6 <= v <= 1.05 + 1e-6 for v in vms), vms
            # and the banner says what the latest measurement says
            last = store.latest_run()
            assert last is not None
            meas = store.latest(last.id, "measurements")
            assert meas is not None
            ok = all(0.95 - 1e-6 <= v <= 1.05 + 1e-6 for v in meas.payload["vm_pu"])
            page.goto(base + "/")
            banner = "all buses within band" if ok else "out of band"
            expect(page.locator("#st-vm")).to_contain_text(banner)
            page.close()
        finally:
            stop.set()
            worker.join(30)
            browser.close()
    assert not errors, errors
