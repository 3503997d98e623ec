"""Screenshots of every HMI page at hour 12 of the wscc9 DoS day and the ieee24 UC2 day.

Usage: ``.venv/bin/python tests/hmi/make_screenshots.py [OUT_DIR]`` (default
``docs/figures/hmi``). Each day runs the real engine (simulated network) with an operator who
approves every plan until a few hours into the event and then stops deciding (so hour 12
has a pending plan and superseded ones in its history); the engine stops after hour
12. Pages are shot full length at 1280 px wide, logged in, in Debian's chromium.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from hmi_engine import ARGS, CHROMIUM, PASSWORD, USER, engine_day, logged_in
from hmi_server import serve
from playwright.sync_api import sync_playwright

from gridresponder.hmi import create_app
from gridresponder.respond.store import EventStore

#: (case, scenario, the operator approves the plans of the hours before this one)
DAYS = (("wscc9", "dos-battery1", 6), ("ieee24", "uc2", 7))
PAGES = ("/", "/grid", "/cyber", "/recommendations", "/rid", "/timeline", "/alerts")
HOUR = 12


def shoot(out: Path) -> list[Path]:
    """Write the screenshots into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        for case, scenario, approve_before in DAYS:
            db = Path(tmp) / f"{case}.sqlite"
            store = EventStore.open(db)
            store.add_user(USER, PASSWORD)
            engine_day(
                db,
                case,
                scenario,
                stop_after=HOUR,
                approve_before=approve_before,
                decision_timeout_s=3.0,
            )
            app = create_app(db, sse_max_s=30.0)
            with serve(app) as base, logged_in(browser, base) as page:
                for path in PAGES:
                    page.goto(base + path)
                    name = "overview" if path == "/" else path.strip("/")
                    target = out / f"{case}-{name}.png"
                    page.screenshot(path=str(target), full_page=True)
                    written.append(target)
            store.close()
        browser.close()
    return written


if __name__ == "__main__":
    for path in shoot(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/figures/hmi")):
        print(path)  # noqa: T201 - a script's output
