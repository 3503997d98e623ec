"""End to end in a real browser: Playwright driving Debian's chromium against uvicorn.

Needs ``apt-get install -y chromium`` and ``pip install playwright`` (no ``playwright
install``: the system chromium is used, nothing is downloaded).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hmi_fakerun import PASSWORD, USER, FakeRun, engine_applies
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

            # the grid heatmap is drawn by the locally served plotly.js
            page.goto(base + "/grid")
            expect(page.locator(".chart .main-svg").first).to_be_visible()
            expect(page.locator('li[data-bus="9"]')).to_have_class("bus low")

            # approve the tap recommendation
            page.goto(base + "/recommendations")
            tap = page.locator(f"#rec-{fake.rec_tap}")
            expect(tap.locator("[data-status]")).to_have_text("pending")
            tap.locator("button.approve").click()
            tap = page.locator(f"#rec-{fake.rec_tap}")
            expect(tap.locator("[data-status]")).to_have_text("approved")
            assert store.recommendation(fake.rec_tap).status == "approved"

            # the (fake) engine delivers it and measures again: the page updates live (SSE)
            expect(page.locator("#live-dot")).to_have_class("dot on")
            engine_applies(store, fake, fake.rec_tap, 3)
            expect(tap.locator("[data-delivered]")).to_contain_text("delivered")
            expect(tap.locator("[data-status]")).to_have_text("applied")
            expect(page.locator("#st-vm")).to_contain_text("all buses within band")
            page.goto(base + "/grid")
            expect(page.locator('li[data-bus="9"]')).to_have_class("bus ok")
            expect(page.locator('li[data-bus="9"] .vm')).to_have_text("0.9650")

            # reject the capacitor with a reason (an empty reason is refused in the page)
            page.goto(base + "/recommendations")
            cap = page.locator(f"#rec-{fake.rec_cap}")
            cap.locator("button.reject").click()
            assert store.recommendation(fake.rec_cap).status == "pending"
            cap.locator("input[name=reason]").fill("cap1 is under maintenance")
            cap.locator("button.reject").click()
            expect(page.locator(f"#rec-{fake.rec_cap} [data-status]")).to_have_text("rejected")
            expect(page.locator(f"#rec-{fake.rec_cap}")).to_contain_text("Rejected by alice")
            (fb,) = store.feedback_rows()
            assert (fb.rec_id, fb.reason, fb.operator) == (
                fake.rec_cap,
                "cap1 is under maintenance",
                USER,
            )

            assert external == []
            assert js_errors == []
            page.close()
        finally:
            browser.close()
