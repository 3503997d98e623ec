"""The operator's screen in Chromium on the real engine (issue 16's "done when").

Each test runs the engine (``sim.run.run_day``, simulated network) into a store and drives the
HMI with Playwright in Debian's chromium at 1280×800: the one-line diagram after an outage,
an unreachable outstation, the Recommendations page after a whole day, a keyboard-only
approval and rejection with live updates.
"""

from __future__ import annotations

import os
import re
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from hmi_engine import ARGS, CHROMIUM, PASSWORD, USER, engine_day, logged_in
from hmi_server import serve

from gridresponder.cases import load_case
from gridresponder.hmi import create_app
from gridresponder.respond.events import Plan
from gridresponder.respond.store import EventStore

pytestmark = pytest.mark.skipif(
    not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} absent (apt-get install -y chromium)"
)


@pytest.fixture(scope="module")
def browser() -> Any:
    sync_api = pytest.importorskip("playwright.sync_api", reason="pip install playwright")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        yield b
        b.close()


def _day(tmp: Path, case: str, scenario: str, **kw: Any) -> Path:
    db = tmp / f"{case}-{scenario}.sqlite"
    store = EventStore.open(db)
    store.add_user(USER, PASSWORD)
    store.close()
    engine_day(db, case, scenario, **kw)
    return db


def _monitored(case: str) -> set[str]:
    """Branch ids whose breaker an RTU reports (the others are drawn unknown)."""
    from gridresponder.cases.scada import ScadaSpec

    rows = ScadaSpec.of(load_case(case)).of_kind("branch")
    return {f"{e}-{i}" for e, i in (r.element for r in rows)}


def _branch_id(case: str, kind: str, a: int, b: int) -> str:
    """The pandapower index of the branch between case buses ``a`` and ``b``."""
    net = load_case(case).net
    table, f, t = (
        (net.line, "from_bus", "to_bus") if kind == "line" else (net.trafo, "hv_bus", "lv_bus")
    )
    hits = [i for i, r in table.iterrows() if {int(r[f]) + 1, int(r[t]) + 1} == {a, b}]
    assert len(hits) == 1
    return f"{kind}-{hits[0]}"


@pytest.mark.parametrize(
    ("case", "scenario", "kind", "buses", "n_bus", "n_branch"),
    [("wscc9", "line-outage", "line", (6, 7), 9, 9), ("ieee24", "uc2", "trafo", (24, 3), 24, 38)],
)
def test_the_diagram_after_an_outage(
    tmp_path: Path,
    browser: Any,
    case: str,
    scenario: str,
    kind: str,
    buses: tuple[int, int],
    n_bus: int,
    n_branch: int,
) -> None:
    from playwright.sync_api import expect

    db = _day(tmp_path, case, scenario, stop_after=8)
    tripped = _branch_id(case, kind, *buses)
    with serve(create_app(db, sse_max_s=20.0)) as base, logged_in(browser, base) as page:
        for hour, state in ((3, "in-service"), (8, "open")):
            page.goto(f"{base}/grid?hour={hour}")
            fig = page.locator("#fig-oneline")
            expect(fig).to_have_attribute("data-hour", str(hour))
            expect(fig.locator("[data-bus]")).to_have_count(n_bus)
            marks = fig.locator("[data-branch]")
            expect(marks).to_have_count(n_branch)
            ids = marks.evaluate_all("els => els.map(e => e.dataset.branch)")
            assert len(set(ids)) == n_branch
            states = dict(
                zip(ids, marks.evaluate_all("els => els.map(e => e.dataset.state)"), strict=True)
            )
            assert states[tripped] == state
            monitored = _monitored(case)  # branches an RTU reports the breaker of
            assert {s for i, s in states.items() if i != tripped and i in monitored} == {
                "in-service"
            }
            assert {s for i, s in states.items() if i not in monitored} <= {"unknown"}
            if state == "open":  # colour and text: the word is drawn on it
                expect(fig.locator(f'[data-branch="{tripped}"] text.state-word')).to_have_text(
                    "open"
                )


def test_an_unreachable_outstation(tmp_path: Path, browser: Any) -> None:
    from playwright.sync_api import expect

    db = _day(tmp_path, "wscc9", "dos-battery1", stop_after=8)
    with serve(create_app(db, sse_max_s=20.0)) as base, logged_in(browser, base) as page:
        page.goto(f"{base}/cyber?hour=3")
        bat = page.locator('[data-outstation="C/Battery 1"]')
        expect(bat).to_have_attribute("data-state", "reachable")
        page.goto(f"{base}/cyber?hour=6")  # the DoS begins: no answer, and its SYN flood
        expect(bat).to_have_attribute("data-poll-state", "timed-out")  # alerts on the tap
        expect(bat).to_contain_text("timed out")
        page.goto(f"{base}/cyber?hour=8")  # the IDS has seen the flood: pinned on it
        expect(bat).to_have_attribute("data-state", "attacked")
        expect(bat).to_have_attribute("data-poll-state", "timed-out")
        expect(bat).to_contain_text("under attack, timed out")
        expect(page.locator('[data-link="C-switch|C/Battery 1-rtu"]')).to_have_attribute(
            "data-attacked", "true"
        )
        others = page.locator("[data-outstation]:not([data-outstation='C/Battery 1'])")
        states = set(others.evaluate_all("els => els.map(e => e.dataset.state)"))
        assert states <= {"reachable", "slow", "unknown"}, states
        # hover text: the state and the RTT (or that there was none)
        assert (
            bat.locator("title")
            .text_content()
            .startswith("C/Battery 1 (10.0.3.10): under attack, timed out, no RTT")
        )
        cap = page.locator('[data-outstation="B/Capacitor 1"] title').text_content() or ""
        assert re.search(r": reachable, RTT \d+ ms", cap), cap


@pytest.mark.parametrize(("case", "scenario"), [("wscc9", "dos-battery1"), ("ieee24", "uc2")])
def test_recommendations_after_a_whole_day(
    tmp_path: Path, browser: Any, case: str, scenario: str
) -> None:
    from playwright.sync_api import expect

    db = _day(tmp_path, case, scenario)  # nobody decides: every plan but the last superseded
    store = EventStore.open(db)
    run = store.latest_run()
    assert run is not None and run.current_hour == 24
    plans = store.plans(run.id)
    superseded = [p for p in plans if p.status == "superseded"]
    assert len(superseded) >= 5
    with serve(create_app(db, sse_max_s=20.0)) as base, logged_in(browser, base) as page:
        page.goto(base + "/recommendations")
        height = page.evaluate("document.documentElement.scrollHeight")
        assert height <= 1600, height
        expect(page.locator("form.plan-decide")).to_have_count(
            1 if store.current_plan(run.id) else 0
        )
        hist = page.locator("#plan-history [data-plan]")
        expect(hist).to_have_count(len(plans) - (1 if store.current_plan(run.id) else 0))
        for p in superseded:  # not actionable: no form, no button, and the API refuses it
            card = page.locator(f"#plan-{p.id}")
            expect(card).to_have_attribute("data-actionable", "false")
            expect(card.locator("button, input, form")).to_have_count(0)
        status = page.evaluate(
            """async (id) => {
                const me = await (await fetch('/api/auth/me')).json();
                const r = await fetch(`/api/plans/${id}/decision`, {method: 'POST',
                  headers: {'Content-Type': 'application/json', 'X-CSRF-Token': me.csrf_token},
                  body: JSON.stringify({approve: true})});
                return r.status; }""",
            superseded[0].id,
        )
        assert status == 409
        for path in ("/grid", "/cyber", "/rid", "/timeline", "/"):
            page.goto(base + path)
            width = page.evaluate("document.documentElement.scrollWidth")
            assert width <= 1280, (path, width)  # works at 1280 wide: no sideways scrolling
    store.close()


def _tab_to(page: Any, selector: str, limit: int = 80) -> None:
    """Press Tab until ``selector`` has the focus."""
    for _ in range(limit):
        page.keyboard.press("Tab")
        if page.evaluate("(s) => document.activeElement.matches(s)", selector):
            return
    raise AssertionError(f"Tab never reached {selector}")


def _wait_plan(store: EventStore, seen: set[int], timeout_s: float = 60.0) -> Plan | None:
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


def test_keyboard_only_decisions_with_live_updates(tmp_path: Path, browser: Any) -> None:
    from playwright.sync_api import expect

    db = tmp_path / "live.sqlite"
    store = EventStore.open(db)
    store.add_user(USER, PASSWORD)
    stop = threading.Event()  # set once the checks are done: no waiting out the decision windows
    errors: list[BaseException] = []

    def engine() -> None:
        try:
            engine_day(db, "wscc9", "dos-battery1", stop_after=8, decision_timeout_s=15.0,
                       stop=stop)  # fmt: skip
        except BaseException as exc:  # noqa: BLE001 - re-raised in the test's thread
            errors.append(exc)

    worker = threading.Thread(target=engine, daemon=True)
    app = create_app(db, sse_poll_s=0.05, sse_heartbeat_s=1.0, sse_max_s=60.0)
    with serve(app) as base, logged_in(browser, base) as page:
        try:
            page.goto(base + "/recommendations")
            worker.start()
            first = _wait_plan(store, set())
            assert first is not None, "no plan in time"
            card = page.locator(f"#current-plan #plan-{first.id}")
            expect(card).to_be_visible()  # arrived over the event stream: no reload
            _tab_to(page, f"#decide-{first.id} button.approve")
            outline = page.evaluate("getComputedStyle(document.activeElement).outlineStyle")
            assert outline != "none"  # visible focus
            page.keyboard.press("Enter")
            done = page.locator(f"#plan-history #plan-{first.id}")
            expect(done.locator("[data-status]").first).to_have_text("applied")
            sent = store.commands(run_id=first.run_id)
            assert {c.rec_id for c in sent} == {r.id for r in store.plan_recommendations(first.id)}
            assert all(c.delivered for c in sent)
            assert store.plan(first.id).operator == USER
            nxt = _wait_plan(store, {first.id})
            assert nxt is not None, "no second plan in time"  # rejected by keyboard, with a reason
            expect(page.locator(f"#current-plan #plan-{nxt.id}")).to_be_visible()
            _tab_to(page, f"#reason-{nxt.id}")
            page.keyboard.type("crew on site")
            _tab_to(page, f"#decide-{nxt.id} button.reject")
            page.keyboard.press("Space")
            expect(page.locator(f"#plan-history #plan-{nxt.id} [data-status]").first).to_have_text(
                "rejected"
            )
            assert store.plan(nxt.id).reason == "crew on site"
            # the diagram follows the engine hour by hour without a reload
            page.goto(base + "/grid")
            fig = page.locator("#fig-oneline")
            before = int(fig.get_attribute("data-hour") or 0)
            expect(fig).not_to_have_attribute("data-hour", str(before), timeout=60_000)
            assert re.fullmatch(r"\d+", fig.get_attribute("data-hour") or "")
        finally:
            stop.set()
    worker.join(120)
    assert not worker.is_alive()
    if errors:
        raise errors[0]
    store.close()
