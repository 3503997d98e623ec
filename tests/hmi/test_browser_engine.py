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


def _wait_pending(store: EventStore, n: int, timeout_s: float = 60.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        run = store.latest_run()
        if run is not None:
            ids = [r.id for r in store.pending(run.id)]
            if len(ids) >= n:
                return ids
        time.sleep(0.1)
    raise AssertionError("no pending recommendation in time")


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

            pending = _wait_pending(store, 1)
            page.reload()
            expect(page.locator("main")).to_contain_text(re.compile("flood|abnormal state"))

            page.goto(base + "/recommendations")
            first = page.locator(f"#rec-{pending[0]}")
            expect(first.locator("[data-status]")).to_have_text("pending")
            first.locator("button.approve").click()
            expect(first.locator("[data-status]")).to_have_text(re.compile("approved|applied"))
            for rid in pending[1:]:  # the same hour's others: reject with a reason
                rec = page.locator(f"#rec-{rid}")
                rec.locator("input[name=reason]").fill("crew on site")
                rec.locator("button.reject").click()
                expect(rec.locator("[data-status]")).to_have_text("rejected")
            expect(first.locator("[data-delivered]")).to_contain_text("delivered")
            expect(first.locator("[data-status]")).to_have_text("applied")

            nxt = [r for r in _wait_pending(store, 1) if r not in pending][:1]
            if nxt:
                page.reload()
                rec = page.locator(f"#rec-{nxt[0]}")
                rec.locator("input[name=reason]").fill("cap1 is under maintenance")
                rec.locator("button.reject").click()
                expect(rec.locator("[data-status]")).to_have_text("rejected")
                pending.append(nxt[0])
            fb = {f.rec_id: f.reason for f in store.feedback_rows()}
            assert all(fb.get(r) for r in pending[1:]), fb

            approved_hour = store.recommendation(pending[0]).hour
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
                _ = [store.decide(r.id, True, USER) for r in store.pending(last.id)]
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
