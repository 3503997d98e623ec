"""Live mode (DNP3 over TCP on loopback) and the simulated network score a day the same way.

Without a DoS the two modes must give the same summary, key for key. Under a DoS they differ
in one documented way: the simulated flood drops a frame with its tail-drop probability (a
late answer gets through now and then), while the live servers drop every frame of a flooded
link. A battery whose poll leaks through in the simulation reports its state of charge there
and not live, so the engine may set the devices differently (the loss ratio moves); what the
flood cannot change must still agree.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

from gridresponder.cases.calendar import TEST_DAYS
from gridresponder.respond.store import EventStore
from gridresponder.sim.run import RunConfig, run_day

#: Summary keys that are wall-clock or identity, not the day's outcome.
_TIMING = {"decision_ms_median", "run_id"}


def _threads() -> set[str]:
    return {t.name for t in threading.enumerate() if t.name.startswith("live")}


def _both(tmp_path: Path, scenario: str) -> dict[bool, dict[str, Any]]:
    out = {}
    for live in (False, True):
        store = EventStore.open(tmp_path / f"{scenario}-{live}.sqlite")
        cfg = RunConfig(case="wscc9", scenario=scenario, day=TEST_DAYS[0], auto_apply=True,
                        live=live)  # fmt: skip
        summary = run_day(cfg, store).summary.to_dict()
        out[live] = {k: v for k, v in summary.items() if k not in _TIMING}
        store.close()
    return out


def test_live_and_simulated_summaries_agree_on_a_day(tmp_path: Path) -> None:
    out = _both(tmp_path, "normal")
    assert out[True] == out[False]
    assert out[False]["commands_sent"] > 0  # the comparison covers commands, not an idle day
    assert not _threads()


def test_under_a_dos_they_agree_on_all_the_flood_cannot_change(tmp_path: Path) -> None:
    out = _both(tmp_path, "dos-battery1")
    sim, live = out[False], out[True]
    for key in ("violations_with_engine", "violations_without_engine", "loss_ratio_without_engine",
                "commands_to_unreachable", "detection_delays_hours", "false_alerts"):  # fmt: skip
        assert live[key] == sim[key], key
    assert sim["commands_to_unreachable"] == 0 and sim["detection_delays_hours"] == [0]
    assert sim["commands_sent"] > 0
    assert not _threads()
