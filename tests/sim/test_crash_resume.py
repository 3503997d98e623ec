"""Exactly once across crashes: SIGKILL the engine right after an event, resume, compare.

Each crash test runs ``crash_runner.py`` in a subprocess that kills itself (SIGKILL) right
after the transaction that wrote a chosen event, then resumes the same run in a new process,
again and again on one store, and compares what the day did with an uninterrupted run of the
same day: the summary, the commands in the outbox per device, the command frames the plant
received from the master, and the alert count.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from gridresponder.cases.calendar import TEST_DAYS
from gridresponder.errors import InputError
from gridresponder.respond.store import EventStore
from gridresponder.sim.field import FieldJournal, journal_path
from gridresponder.sim.run import RunConfig, run_day

RUNNER = Path(__file__).with_name("crash_runner.py")
DAY = TEST_DAYS[0]
#: Every kind the engine or the store writes during a day, each in a transaction of its own
#: but ``recommendation``: a plan's recommendations are written in the plan's transaction,
#: so killing right after the plan event is killing right after them.
KINDS = (
    "measurements",
    "alert",
    "assessment",
    "rid",
    "plan",
    "approval",
    "command",
    "delivery",
    "report",
)
#: Wall-clock figures, which no two runs share.
TIMING = ("run_id", "decision_ms_median")


def _runner(
    db: Path,
    kills: list[str],
    *,
    live: bool = False,
    auto: bool = True,
    finish: bool = True,
    case: str = "wscc9",
    scenario: str = "dos-battery1",
) -> Any:
    """Kill a run of the day after each of ``kills`` in turn, then finish it; its output."""
    args = [sys.executable, str(RUNNER), str(db), case, scenario, str(DAY)]
    args += ["1" if live else "0", "1" if auto else "0", *kills] + ([] if finish else ["--stop"])
    proc = subprocess.run(args, capture_output=True, text=True, timeout=1800, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1]) if finish else None


def _outbox(db: Path) -> tuple[Counter[tuple[str, float, bool]], int, list[tuple[str, int]]]:
    """Commands per (device, value, delivered), the alert count and (kind, hour) of each event."""
    store = EventStore.open(db)
    try:
        run = store.runs()[0]
        cmds = Counter((c.device, c.value, c.delivered) for c in store.commands(run_id=run.id))
        events = store.events(run.id)
        n_alerts = sum(1 for e in events if e.kind == "alert")
        return cmds, n_alerts, [(e.kind, e.hour) for e in events]
    finally:
        store.close()


def _same_summary(got: dict[str, Any], want: dict[str, Any]) -> None:
    for k, v in want.items():
        if k in TIMING:
            continue
        if isinstance(v, dict):
            for kk, vv in v.items():
                assert math.isclose(got[k][kk], vv, rel_tol=1e-9, abs_tol=1e-9), (k, kk)
        elif isinstance(v, float):
            assert math.isclose(got[k], v, rel_tol=1e-9, abs_tol=1e-12), k
        else:
            assert got[k] == v, k


def _frames(out: Any) -> Counter[tuple[int, str, float, bool]]:
    return Counter(tuple(f) for f in out["frames"])


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Path]:
    """The uninterrupted day (simulated, auto-apply) and its store."""
    db = tmp_path_factory.mktemp("ref") / "ref.sqlite"
    return _runner(db, []), db


def _kill_points(events: list[tuple[str, int]], per_kind: int) -> list[str]:
    """``kind@hour`` for up to ``per_kind`` distinct hours of each kind, in the day's order."""
    hours: dict[str, list[int]] = {}
    for kind, hour in events:
        if kind not in KINDS:
            continue
        if hour not in hours.setdefault(kind, []):
            hours[kind].append(hour)
    chosen: set[tuple[str, int]] = set()
    for kind, hs in hours.items():
        picks = {hs[0], hs[len(hs) // 2], hs[-1]} if per_kind >= 3 else set(hs[:per_kind])
        chosen |= {(kind, h) for h in picks}
    order: list[str] = []
    for kind, hour in events:  # first event of each chosen (kind, hour), in the day's order
        spec = f"{kind}@{hour}"
        if (kind, hour) in chosen and spec not in order:
            order.append(spec)
    return order


def _assert_same_day(out: Any, db: Path, reference: tuple[Any, Path]) -> None:
    ref_out, ref_db = reference
    _same_summary(out["summary"], ref_out["summary"])
    cmds, n_alerts, _ = _outbox(db)
    ref_cmds, ref_alerts, _ = _outbox(ref_db)
    assert cmds == ref_cmds  # the outbox: one command per device and hour, as uninterrupted
    assert n_alerts == ref_alerts == out["summary"]["alerts"]
    assert _frames(out) == _frames(ref_out)  # the plant got each command frame once
    assert not journal_path(db, 1).exists()  # a finished run leaves no field journal


@pytest.mark.parametrize("per_kind", [1, pytest.param(3, marks=pytest.mark.slow)])
def test_sigkill_after_each_kind_of_event_in_three_hours(
    reference: tuple[Any, Path], tmp_path: Path, per_kind: int
) -> None:
    _, _, events = _outbox(reference[1])
    kills = _kill_points(events, per_kind=per_kind)
    kinds = {k.split("@")[0] for k in kills}
    assert kinds == set(KINDS)  # the reference day writes every kind
    assert {k for k, _ in events} == {*KINDS, "recommendation"}
    for kind in kinds:  # per_kind hours of each (RID runs when the situation changes: fewer)
        n_hours = len({h for k, h in events if k == kind})
        assert n_hours
        assert sum(k.startswith(f"{kind}@") for k in kills) == min(per_kind, n_hours)
    assert len({h for k, h in events if k == "rid"}) >= 2
    # and right after the first delivery of the biggest plan: the frames of its other commands
    # had left (the plant applied them) but their outcomes were never recorded
    plan_sizes = Counter(h for k, h in events if k == "command")
    big = max(plan_sizes, key=lambda h: (plan_sizes[h], -h))
    assert plan_sizes[big] >= 2
    kills = [k for k in kills if not k.startswith("report@")]
    kills = sorted({*kills, f"delivery@{big}"}, key=lambda k: _first_event(events, k))
    db = tmp_path / "crash.sqlite"
    out = _runner(db, kills)
    _assert_same_day(out, db, reference)
    store = EventStore.open(db)
    cmds = store.commands(run_id=1)
    store.close()
    # killed after a "command" event (intents written, no frame sent): read back, sent again
    assert any(c.attempts == 2 and c.state == "delivered" for c in cmds)
    # killed after the first delivery of the big plan: the rest read back, not re-sent
    assert [c.state for c in cmds if c.hour == big][1:] == ["reconciled"] * (plan_sizes[big] - 1)
    assert all(c.attempts == 1 for c in cmds if c.state == "reconciled")


def _first_event(events: list[tuple[str, int]], spec: str) -> int:
    kind, hour = spec.split("@")
    return events.index((kind, int(hour)))


def test_sigkill_after_the_report(reference: tuple[Any, Path], tmp_path: Path) -> None:
    """The report is written after the last hour: the run is finished, nothing to resume."""
    db = tmp_path / "report.sqlite"
    _runner(db, ["report@23"], finish=False)
    store = EventStore.open(db)
    try:
        (run,) = store.runs()
        reports = store.events(run.id, "report")
        assert run.status == "finished" and len(reports) == 1
        _same_summary(reports[0].payload, reference[0]["summary"])
        assert journal_path(db, run.id).exists()  # killed before it was removed...
        cfg = RunConfig(case="wscc9", scenario="dos-battery1", day=DAY, auto_apply=True)
        run_day(cfg, store)  # ...the next run removes it, and starts afresh
        assert not journal_path(db, run.id).exists() and len(store.runs()) == 2
    finally:
        store.close()


def test_sigkill_between_the_last_hour_and_the_report(
    reference: tuple[Any, Path], tmp_path: Path
) -> None:
    """The day was over but not scored: the same command scores it, nothing is run again."""
    db = tmp_path / "unscored.sqlite"
    out = _runner(db, ["finish"])
    _assert_same_day(out, db, reference)
    store = EventStore.open(db)
    try:
        assert [r.id for r in store.runs()] == [1] and len(store.events(1, "report")) == 1
    finally:
        store.close()


def test_a_field_journal_that_does_not_reach_the_engine_is_refused(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite"
    _runner(db, ["measurements@3"], finish=False)
    journal_path(db, 1).write_text("")  # emptied: the plant would restart at midnight
    store = EventStore.open(db)
    try:
        cfg = RunConfig(case="wscc9", scenario="dos-battery1", day=DAY, auto_apply=True)
        with pytest.raises(InputError, match="holds 0 ended hours, the engine finished 3"):
            run_day(cfg, store)
    finally:
        store.close()


def test_ieee24_battery_read_back_through_float32_is_not_resent(tmp_path: Path) -> None:
    """Battery set-points come back as 32-bit floats: a sent one is reconciled, not re-sent."""
    ref_db = tmp_path / "ref.sqlite"
    ref = _runner(ref_db, [], case="ieee24", scenario="uc1")
    store = EventStore.open(ref_db)
    cmds = store.commands(run_id=1)
    store.close()
    by_hour: dict[int, list[str]] = {}
    for c in cmds:
        by_hour.setdefault(c.hour, []).append(c.device)
    hours = [h for h, d in by_hour.items() if any(x.startswith("Battery") for x in d[1:])]
    assert hours  # a plan whose battery command follows another one
    db = tmp_path / "crash.sqlite"
    out = _runner(db, [f"delivery@{h}" for h in hours[:2]], case="ieee24", scenario="uc1")
    assert _frames(out) == _frames(ref)
    _same_summary(out["summary"], ref["summary"])
    store = EventStore.open(db)
    got = store.commands(run_id=1)
    store.close()
    batteries = [c for c in got if c.hour in hours[:2] and c.device.startswith("Battery")]
    assert batteries and all(c.state == "reconciled" and c.attempts == 1 for c in batteries)


def test_sigkill_with_pending_plans(tmp_path: Path) -> None:
    """No operator: every plan stays pending and is superseded; a crash changes none of it."""
    ref_db, db = tmp_path / "ref.sqlite", tmp_path / "crash.sqlite"
    want = _runner(ref_db, [], auto=False)
    _, _, events = _outbox(ref_db)
    kills = [k for k in _kill_points(events, per_kind=3) if k.split("@")[0] == "plan"]
    assert len(kills) == 3
    got = _runner(db, kills, auto=False)
    _same_summary(got["summary"], want["summary"])
    assert got["summary"]["commands_sent"] == 0
    store = EventStore.open(db)
    statuses = Counter(p.status for p in store.plans(store.runs()[0].id))
    store.close()
    assert set(statuses) == {"superseded"}  # the last one too: the run ended before it was sent


def test_resume_with_another_identity_or_without_its_journal_is_refused(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite"
    _runner(db, ["assessment@2"], finish=False)
    store = EventStore.open(db)
    try:
        cfg = RunConfig(case="wscc9", scenario="dos-battery1", day=200, seed=7, auto_apply=True)
        with pytest.raises(
            InputError,
            match=r"unfinished run 1 .*day: 200 given, 49 stored; seed: 7 given, 0 stored",
        ):
            run_day(cfg, store)
        other = RunConfig(case="wscc9", scenario="normal", day=DAY, auto_apply=True)
        with pytest.raises(InputError, match="scenario: 'normal' given, 'dos-battery1' stored"):
            run_day(other, store)
        assert store.run(1).status == "running"  # refused: nothing changed
        os.remove(journal_path(db, 1))
        same = RunConfig(case="wscc9", scenario="dos-battery1", day=DAY, auto_apply=True)
        with pytest.raises(InputError, match="field journal .* is missing.*--new-run"):
            run_day(same, store)
        result = run_day(other, store, new_run=True)
        assert store.run(1).status == "aborted" and result.summary.run_id == 2
    finally:
        store.close()


def test_one_process_per_run(tmp_path: Path) -> None:
    path = tmp_path / "run1.field.jsonl"
    first = FieldJournal(path)
    try:
        with pytest.raises(InputError, match="another process is running this run"):
            FieldJournal(path)
    finally:
        first.close()
    FieldJournal(path).close()  # free again once the holder is gone


@pytest.mark.slow
def test_sigkill_at_every_event_boundary_of_a_day(
    reference: tuple[Any, Path], tmp_path: Path
) -> None:
    _, _, events = _outbox(reference[1])
    db = tmp_path / "every.sqlite"
    out = _runner(db, [f"#{n}" for n in range(1, len(events))])
    _assert_same_day(out, db, reference)


@pytest.mark.slow
def test_sigkill_live(tmp_path: Path) -> None:
    ref_db = tmp_path / "ref.sqlite"
    ref = _runner(ref_db, [], live=True)
    _, _, events = _outbox(ref_db)
    kills = [
        k
        for k in _kill_points(events, per_kind=1)
        if k.split("@")[0] in ("measurements", "plan", "command", "delivery", "alert")
    ]
    assert len(kills) >= 3
    db = tmp_path / "live.sqlite"
    out = _runner(db, kills, live=True)
    _assert_same_day(out, db, (ref, ref_db))
