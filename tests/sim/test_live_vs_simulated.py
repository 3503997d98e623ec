"""Live mode (DNP3 over TCP on loopback) and the simulated network score a day the same way."""

from __future__ import annotations

import threading
from pathlib import Path

from gridresponder.cases.calendar import TEST_DAYS
from gridresponder.respond.store import EventStore
from gridresponder.sim.run import RunConfig, run_day


def _threads() -> set[str]:
    return {t.name for t in threading.enumerate() if t.name.startswith("live")}


def test_live_and_simulated_summaries_agree_on_a_day(tmp_path: Path) -> None:
    day = TEST_DAYS[0]
    out = {}
    for live in (False, True):
        store = EventStore.open(tmp_path / f"{live}.sqlite")
        cfg = RunConfig(case="wscc9", scenario="dos-battery1", day=day, auto_apply=True, live=live)
        out[live] = run_day(cfg, store).summary.to_dict()
        store.close()
    timing = {"decision_ms_median", "run_id"}
    sim = {k: v for k, v in out[False].items() if k not in timing}
    live = {k: v for k, v in out[True].items() if k not in timing}
    assert live == sim
    assert sim["commands_sent"] > 0  # the comparison covers commands, not an idle day
    assert not _threads()
