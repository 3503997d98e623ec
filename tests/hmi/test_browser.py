"""End to end in a real browser: Playwright driving Debian's chromium against uvicorn.

Needs ``apt-get install -y chromium`` and ``pip install playwright`` (no ``playwright
install``: the system chromium is used, nothing is downloaded).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
from hmi_fakerun import (
    CHECK_FAILED,
    CHECK_OK,
    PASSWORD,
    USER,
    FakeRun,
    engine_applies,
    engine_check_fails,
    engine_plans,
)
from hmi_server import serve

from gridresponder.hmi import create_app
from gridresponder.respond.store import EventStore

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

pytestmark = pytest.mark.skipif(
    not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} absent (apt-get install -y chromium)"
)


def test_operator_flow_in_browser(db: Path, store: EventStore, fake: FakeRun) -> None:
    sync_api = pytest.importorskip("playwright.sync_api", reason="pip install playwright")
    expect = sync_api.expect
    app = create_app(db, sse_poll_s=0.05, sse_heartbeat_s=1.0, sse_max_s=30.0)
    with serve(app) as base, sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            page = browser.new_page()
            page.set_default_timeout(15_000)
            external: list[str] = []
            js_errors: list[str] = []
            page.on("pageerror", lambda exc: js_errors.append(str(exc)))

            def only_local(route):  # noqa: ANN001, ANN202 - no CDN, nothing leaves loopback
                if route.request.url.startswith(base):
                    return route.continue_()
                external.append(route.request.url)
                return route.abort()

            page.route("**/*", only_local)

            # log in (the overview redirects to the login form first)
            page.goto(base + "/")
            expect(page).to_have_url(base + "/login?next=/")
            page.fill("input[name=username]", USER)
            page.fill("input[name=password]", PASSWORD)
            page.click("button[type=submit]")
            expect(page).to_have_url(base + "/")
            expect(page.locator("main")).to_contain_text("DoS flood detected on battery1")
            expect(page.locator("#status")).to_contain_text("ABNORMAL")

            # the grid heatmap is server-side SVG
            page.goto(base + "/grid")
            expect(page.locator(".chart svg").first).to_be_visible()
            expect(page.locator('li[data-bus="9"]')).to_have_class("bus low")

            # the current plan: drop cap1 from it; a drop needs a reason (refused in the page)
            page.goto(base + "/recommendations")
            plan = page.locator(f"#plan-{fake.plan_id}")
            expect(plan.locator("header [data-status]")).to_have_text("pending")
            expect(plan.locator("[data-check]")).to_have_text(CHECK_OK)
            expect(plan.locator("[data-effect]")).to_contain_text("violations 2 → 0")
            plan.locator(f"#drop-{fake.rec_cap}").check()
            approve = plan.locator("button.approve")
            expect(approve).to_have_text("Approve without 1 dropped")
            approve.click()
            assert store.plan(fake.plan_id).status == "pending"
            # a live refresh (any new event) keeps the ticked box and the typed reason
            expect(page.locator("#live-dot")).to_have_class("dot on")
            plan.locator("input[name=reason]").fill("cap1 is under maintenance")
            store.append_event(fake.run_id, 2, "alert", {"source": "state", "msg": "late"})
            expect(page.locator("#status")).to_contain_text("2 alerts")
            expect(plan.locator(f"#drop-{fake.rec_cap}")).to_be_checked()
            expect(plan.locator("input[name=reason]")).to_have_value("cap1 is under maintenance")
            approve.click()
            expect(page).to_have_url(re.compile(f"#plan-{fake.plan_id}$"))
            plan = page.locator(f"#plan-{fake.plan_id}")
            expect(plan.locator("header [data-status]")).to_have_text("approved")
            expect(plan.locator(f"#rec-{fake.rec_cap} [data-status]")).to_have_text("dropped")
            expect(plan.locator("[data-decided]")).to_contain_text("less 1 dropped command")
            assert store.plan(fake.plan_id).dropped == (fake.rec_cap,)

            # the (fake) engine sends it and measures again: the page updates live (SSE)
            expect(page.locator("#live-dot")).to_have_class("dot on")
            engine_applies(store, fake, 3)
            tap = plan.locator(f"#rec-{fake.rec_tap}")
            expect(tap.locator("[data-delivered]")).to_contain_text("delivered (13.2 ms)")
            expect(tap.locator("[data-status]")).to_have_text("applied")
            expect(plan.locator("header [data-status]")).to_have_text("applied")
            expect(page.locator("#st-vm")).to_contain_text("all buses within band")
            page.goto(base + "/grid")
            expect(page.locator('li[data-bus="9"]')).to_have_class("bus ok")
            expect(page.locator('li[data-bus="9"] .vm')).to_have_text("0.9650")

            # the engine's next plan appears while the page is open; reject it with a reason
            page.goto(base + "/recommendations")
            expect(page.locator("[data-no-plan]")).to_be_visible()
            nxt = engine_plans(store, fake, 4)
            form = page.locator(f"#decide-{nxt.id}")
            expect(form).to_be_visible()
            form.locator("button.reject").click()  # an empty reason is refused in the page
            assert store.plan(nxt.id).status == "pending"
            form.locator("input[name=reason]").fill("crew on site")
            form.locator("button.reject").click()
            done = page.locator(f"#plan-{nxt.id}")
            expect(done.locator("header [data-status]")).to_have_text("rejected")
            expect(done).to_contain_text("Rejected by alice: “crew on site”")
            fb = sorted((f.rec_id, f.reason) for f in store.feedback_rows())
            tap_n, cap_n = (r.id for r in store.plan_recommendations(nxt.id))
            assert fb == [
                (fake.rec_cap, "cap1 is under maintenance"),
                (tap_n, "crew on site"),
                (cap_n, "crew on site"),
            ]

            # an approved plan fails its re-check: a banner appears live, the history says why
            last = engine_plans(store, fake, 5)
            last_form = page.locator(f"#decide-{last.id}")
            last_form.locator("button.approve").click()
            expect(page.locator(f"#plan-{last.id} header [data-status]")).to_have_text("approved")
            engine_check_fails(store, fake, last.id)
            banner = page.locator(f'[data-check-failed="{last.id}"]')
            expect(banner).to_contain_text("not sent")
            expect(banner).to_contain_text(CHECK_FAILED)
            expect(banner).to_have_class(re.compile("fresh"))
            expect(page).to_have_title(re.compile("plan not sent"))
            row = page.locator(f"#plan-{last.id}")
            expect(row.locator("header [data-status]")).to_have_text("check failed")
            expect(row.locator("[data-note]")).to_contain_text(CHECK_FAILED)
            page.goto(base + "/")
            expect(page.locator(f'[data-check-failed="{last.id}"]')).to_be_visible()

            assert external == []
            assert js_errors == []
            page.close()
        finally:
            browser.close()
