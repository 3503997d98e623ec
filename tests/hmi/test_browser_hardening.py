"""Hardening in a real browser: lockout message, docs behind login, charts under a strict CSP.

Playwright drives Debian's chromium against uvicorn (see test_browser.py). Every page is
watched for CSP violations (the ``securitypolicyviolation`` event and console errors).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hmi_fakerun import VM_NORMAL, measurements
from hmi_plain import PASSWORD, USER, PlainRun, add_operators, fill_events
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
# records every CSP violation of the page in window.__csp (runs before any page script)
WATCH_CSP = """
window.__csp = [];
document.addEventListener("securitypolicyviolation", (e) => {
  window.__csp.push(e.violatedDirective + " " + (e.blockedURI || "inline"));
});
"""

pytestmark = pytest.mark.skipif(
    not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} absent (apt-get install -y chromium)"
)


@pytest.fixture
def store(tmp_path: Path) -> Iterator[EventStore]:
    s = EventStore.open(tmp_path / "hmi.sqlite")
    add_operators(s)
    yield s
    s.close()


@pytest.fixture
def run(store: EventStore) -> PlainRun:
    return fill_events(store)


@pytest.fixture
def browser_page() -> Iterator[tuple[Any, Any, list[str]]]:
    """(sync_api, page, console errors but failed loads) of a fresh headless chromium."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="pip install playwright")
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            page = browser.new_page()
            page.set_default_timeout(15_000)
            page.add_init_script(WATCH_CSP)
            errors: list[str] = []

            def on_console(m: Any) -> None:  # HTTP statuses are asserted where they matter
                if m.type == "error" and not m.text.startswith("Failed to load resource"):
                    errors.append(m.text)

            page.on("console", on_console)
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            yield sync_api, page, errors
            page.close()
        finally:
            browser.close()


def log_in(page: Any, password: str = PASSWORD) -> None:
    page.fill("input[name=username]", USER)
    page.fill("input[name=password]", password)
    page.click("button[type=submit]")


def test_lockout_shows_a_message(
    store: EventStore, browser_page: tuple[Any, Any, list[str]]
) -> None:
    sync_api, page, _ = browser_page
    expect = sync_api.expect
    n = 3
    app = create_app(store.path, login_max_user_failures=n, login_lockout_s=900)
    with serve(app) as base:
        page.goto(base + "/login")
        for _ in range(n - 1):
            log_in(page, "wrong password")
            expect(page.locator(".error")).to_have_text("invalid user name or password")
        log_in(page, "wrong password")
        alert = page.locator("p.error[role=alert]")
        expect(alert).to_have_text("too many failed logins; try again in 15 minutes")
        log_in(page)  # the right password while locked out
        expect(alert).to_contain_text("too many failed logins")
        expect(page).to_have_url(base + "/login")
    assert [x.key for x in store.lockouts()] == [USER]
    assert page.evaluate("window.__csp") == []


def test_docs_need_login(store: EventStore, browser_page: tuple[Any, Any, list[str]]) -> None:
    sync_api, page, errors = browser_page
    expect = sync_api.expect
    with serve(create_app(store.path)) as base:
        page.goto(base + "/api/docs")
        expect(page).to_have_url(base + "/login?next=/api/docs")
        resp = page.goto(base + "/api/openapi.json")
        assert resp is not None and resp.status == 401
        page.goto(base + "/api/redoc")
        expect(page).to_have_url(base + "/login?next=/api/redoc")
        page.goto(base + "/api/docs")
        log_in(page)
        expect(page).to_have_url(base + "/api/docs")
        expect(page.locator("table.api")).to_contain_text("/api/events/stream")
        assert page.evaluate("window.__csp") == []
        resp = page.goto(base + "/api/openapi.json")
        assert resp is not None and resp.status == 200
    assert errors == []


def test_charts_render_under_strict_csp(
    store: EventStore, run: PlainRun, browser_page: tuple[Any, Any, list[str]]
) -> None:
    sync_api, page, errors = browser_page
    expect = sync_api.expect
    app = create_app(store.path, sse_poll_s=0.05, sse_heartbeat_s=1.0, sse_max_s=30.0)
    with serve(app) as base:
        page.goto(base + "/")
        log_in(page)
        expect(page).to_have_url(base + "/")
        for path, chart, marks in (
            ("/grid", "#fig-heatmap", run.n_buses * run.n_hours),
            ("/cyber", "#fig-rtt", None),
        ):
            resp = page.goto(base + path)
            assert resp is not None
            csp = resp.headers["content-security-policy"]
            assert "unsafe-eval" not in csp and "unsafe-inline" not in csp
            svg = page.locator(f"{chart} svg")
            expect(svg).to_be_visible()
            box = svg.bounding_box()
            assert box is not None and box["width"] > 300 and box["height"] > 100
            if marks is not None:
                expect(page.locator(f"{chart} svg rect[data-bus]")).to_have_count(marks)
            else:
                expect(page.locator(f"{chart} svg circle").first).to_be_visible()
            assert page.evaluate("window.__csp") == [], path
        # a live update redraws the heatmap (the page swaps in fresh server HTML)
        page.goto(base + "/grid")
        expect(page.locator("#live-dot")).to_have_class("dot on")
        store.append_event(run.run_id, 3, "measurements", measurements(VM_NORMAL, dos=False))
        store.update_run(run.run_id, hour=3)
        expect(page.locator("#st-hour")).to_have_text("3")
        n = run.n_buses * (run.n_hours + 1)
        expect(page.locator("#fig-heatmap svg rect[data-bus]")).to_have_count(n)
        assert page.evaluate("window.__csp") == []
        page.goto("about:blank")  # closes the event stream before the server stops
    assert errors == [], errors
