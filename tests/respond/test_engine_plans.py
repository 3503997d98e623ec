"""The engine's hour plans: superseded when undecided, re-checked before sending, sent once."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.calendar import TEST_DAYS
from gridresponder.cases.scenarios import get_scenario
from gridresponder.errors import InputError
from gridresponder.plant import Plant
from gridresponder.respond.carry import telemetry_of
from gridresponder.respond.engine import EngineConfig, ResponseEngine
from gridresponder.respond.events import DecisionConflictError
from gridresponder.respond.reading import with_settings
from gridresponder.respond.store import EventStore

DAY = TEST_DAYS[0]


@pytest.fixture
def store(tmp_path: Path) -> Iterator[EventStore]:
    s = EventStore.open(tmp_path / "s.sqlite")
    yield s
    s.close()


def _setup(
    store: EventStore, *, timeout_s: float, scenario: str = "dos-battery1"
) -> tuple[Plant, ResponseEngine]:
    case = load_case("wscc9")
    plant = Plant(case, get_scenario("wscc9", scenario), day=DAY, seed=0)
    cfg = EngineConfig(case="wscc9", decision_timeout_s=timeout_s)
    return plant, ResponseEngine(cfg, store, plant.wire())


def test_an_approval_after_the_hour_is_superseded_never_sent(store: EventStore) -> None:
    plant, engine = _setup(store, timeout_s=0.0)
    plant.begin_hour(0)
    engine.step_hour(0)
    plant.end_hour()
    plan = store.plan_of_hour(engine.run_id, 0)
    assert plan is not None and plan.status == "pending"  # nobody decided within the hour
    store.decide_plan(plan.id, True, "alice")  # too late: the engine has moved on
    plant.begin_hour(1)
    engine.step_hour(1)
    assert store.plan(plan.id).status == "superseded"
    assert store.commands(run_id=engine.run_id) == []
    assert not [c for c in plant.log.commands if c.source == "master"]
    newer = store.plan_of_hour(engine.run_id, 1)
    assert newer is not None and newer.status == "pending"
    with pytest.raises(DecisionConflictError, match="superseded by hour 1's plan"):
        store.decide_plan(plan.id, False, "bob", "too late")
    with pytest.raises(InputError, match="next hour is 2"):
        engine.step_hour(5)


def test_a_drop_that_fails_the_recheck_sends_nothing(store: EventStore) -> None:
    """An operator drops commands so that the rest would worsen the band: nothing is sent.

    (On this day, the line outage's plans pair a tap change with a capacitor; the capacitor
    alone overshoots.)
    """
    plant, engine = _setup(store, timeout_s=5.0, scenario="line-outage")
    decided: dict[int, tuple[int, ...]] = {}
    failing: list[int] = []
    stop = threading.Event()

    def operator() -> None:  # decides each plan while the engine waits for it
        while not stop.is_set():
            plan = store.current_plan(engine.run_id)
            if plan is None or plan.id in decided:
                stop.wait(0.02)
                continue
            recs = store.plan_recommendations(plan.id)
            before = sum(
                max(engine.case.spec.vm_min_pu - v, 0) + max(v - engine.case.spec.vm_max_pu, 0)
                for v in plan.effect.vm_before
            )
            drop: tuple[int, ...] = ()
            for r in recs if len(recs) > 1 else ():
                rest = {x.device: x.value for x in recs if x.id != r.id}
                if _predicted_excess(engine, rest) > before + 1e-6:
                    drop = (r.id,)
                    failing.append(plan.id)
                    break
            decided[plan.id] = drop
            if drop:
                store.decide_plan(plan.id, True, "alice", "crew at that device", drop=drop)
            elif failing:  # after the test's plan: approve the rest of the day as it comes
                store.decide_plan(plan.id, True, "alice")
            else:  # before it: keep the grid as the engine found it
                store.decide_plan(plan.id, False, "alice", "not yet")

    t = threading.Thread(target=operator, daemon=True)
    t.start()
    try:
        for h in range(24):
            plant.begin_hour(h)
            engine.step_hour(h)
            plant.end_hour()
    finally:
        stop.set()
        t.join(5)
    assert failing, "no plan of the day had a drop that worsens the band"
    for plan_id in failing:
        plan = store.plan(plan_id)
        assert plan.status == "check_failed" and "worsen" in plan.check
        assert not [c for c in store.commands(run_id=engine.run_id) if c.plan_id == plan_id]
        events = [e for e in store.events(engine.run_id, "plan") if e.payload["plan_id"] == plan_id]
        assert events[-1].payload["status"] == "check_failed"
    sent = [p for p in store.plans(engine.run_id) if p.status == "applied"]
    assert sent  # the other plans went out, each command once
    master = [(c.hour, c.device) for c in plant.log.commands if c.source == "master"]
    assert len(master) == len(set(master)) == len(store.commands(run_id=engine.run_id))


def _predicted_excess(engine: ResponseEngine, values: dict[str, float]) -> float:
    """Band excess predicted by the engine's model for this hour's reported settings + values."""
    case = engine.case
    doc = engine.store.journal_get(engine.run_id, engine.next_hour, "telemetry")
    assert doc is not None
    grid = engine.reader.grid(telemetry_of(doc)[0])
    p = engine.model.predict(with_settings(case, grid.settings, values))
    vm = np.asarray(p.vm_pu, dtype=float)
    lo, hi = case.spec.vm_min_pu, case.spec.vm_max_pu
    return float(np.sum(np.clip(lo - vm, 0, None) + np.clip(vm - hi, 0, None)))
