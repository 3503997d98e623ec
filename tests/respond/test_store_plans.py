"""Plans, decisions, the command outbox, the engine's journal and run identities in the store."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import pytest

from gridresponder.errors import InputError
from gridresponder.respond.events import (
    DecisionConflictError,
    NotFoundError,
    PlanItem,
    PredictedEffect,
    RunIdentity,
    Why,
)
from gridresponder.respond.store import EventStore

EFFECT = PredictedEffect((0.93, 1.0), (0.97, 1.0), 5.0, 4.5, 1, 0, (1, 2))
WHY = Why("essential", 0.42)


def item(device: str, value: float) -> PlanItem:
    return PlanItem(device, value, f"set {device} to {value:g}", EFFECT, WHY)


@pytest.fixture
def store(tmp_path: Path) -> Iterator[EventStore]:
    s = EventStore.open(tmp_path / "gr.sqlite")
    yield s
    s.close()


def test_plan_is_stored_once_per_hour(store: EventStore) -> None:
    run = store.start_run("wscc9", "dos-battery1")
    plan = store.add_plan(run, 3, [item("tap1", 2.0), item("cap1", 1.0)], EFFECT,
                          offered=True, check="check passed")  # fmt: skip
    assert plan is not None and plan.status == "pending" and plan.effect == EFFECT
    recs = store.plan_recommendations(plan.id)
    assert [(r.device, r.value, r.status, r.plan_id) for r in recs] == [
        ("tap1", 2.0, "pending", plan.id),
        ("cap1", 1.0, "pending", plan.id),
    ]
    # a resumed engine storing the hour's plan again gets the same plan, nothing new
    again = store.add_plan(run, 3, [item("tap1", 2.0)], EFFECT, offered=True, check="x")
    assert again == plan and len(store.recommendations(run)) == 2
    assert [e.kind for e in store.events(run)] == ["plan", "recommendation", "recommendation"]
    assert store.current_plan(run) == plan and [r.id for r in store.pending(run)] == [
        r.id for r in recs
    ]
    with pytest.raises(InputError, match="at most once"):
        store.add_plan(run, 4, [item("tap1", 1.0), item("tap1", 2.0)], EFFECT,
                       offered=True, check="")  # fmt: skip
    with pytest.raises(InputError, match="finite"):
        store.add_plan(run, 5, [item("tap1", math.nan)], EFFECT, offered=True, check="")
    assert store.plan_of_hour(run, 5) is None  # the failed write left nothing


def test_new_hour_supersedes_undecided_and_unsent_plans(store: EventStore) -> None:
    run = store.start_run("wscc9", "dos-battery1")
    p0 = store.add_plan(run, 0, [item("tap1", 1.0)], EFFECT, offered=True, check="ok")
    p1 = store.add_plan(run, 1, [item("tap1", 2.0)], EFFECT, offered=True, check="ok")
    assert p0 is not None and p1 is not None
    assert store.plan(p0.id).status == "superseded"
    assert store.plan_recommendations(p0.id)[0].status == "superseded"
    # an approval that came after the engine's wait, never sent: superseded too
    store.decide_plan(p1.id, True, "alice")
    assert store.add_plan(run, 2, [], EFFECT, offered=True, check="nothing to do") is None
    assert store.plan(p1.id).status == "superseded" and store.current_plan(run) is None
    # a stale decision is refused, naming the newer plan
    with pytest.raises(DecisionConflictError, match="superseded by hour 1's plan"):
        store.decide_plan(p0.id, True, "alice")
    msgs = [
        e.payload["msg"] for e in store.events(run, "plan") if e.payload["status"] == "superseded"
    ]
    assert msgs == [
        "superseded by hour 1's plan (never sent)",
        "superseded by hour 2's plan (never sent)",
    ]


def test_decisions(store: EventStore) -> None:
    run = store.start_run("wscc9", "dos-battery1")
    store.append_event(run, 2, "measurements", {"vm_pu": [0.93, 1.0], "bus_numbers": [1, 2]})
    plan = store.add_plan(run, 2, [item("tap1", 2.0), item("cap1", 1.0)], EFFECT,
                          offered=True, check="ok")  # fmt: skip
    assert plan is not None
    tap, cap = store.plan_recommendations(plan.id)
    with pytest.raises(InputError, match="needs a reason"):
        store.decide_plan(plan.id, False, "bob", "  ")
    with pytest.raises(InputError, match="needs a reason"):
        store.decide_plan(plan.id, True, "bob", drop=[cap.id])
    with pytest.raises(InputError, match="has no command"):
        store.decide_plan(plan.id, True, "bob", "x", drop=[cap.id + 100])
    with pytest.raises(InputError, match="reject it instead"):
        store.decide_plan(plan.id, True, "bob", "x", drop=[tap.id, cap.id])
    with pytest.raises(InputError, match="operator"):
        store.decide_plan(plan.id, True, "")
    with pytest.raises(NotFoundError):
        store.decide_plan(plan.id + 10, True, "bob")
    assert store.plan(plan.id).status == "pending"  # every refusal left it as it was
    d = store.decide_plan(plan.id, True, "bob", "cap1 bank under maintenance", drop=[cap.id])
    assert (d.status, d.operator, d.dropped) == ("approved", "bob", (cap.id,))
    assert [r.status for r in store.plan_recommendations(plan.id)] == ["approved", "dropped"]
    same = store.decide_plan(plan.id, True, "bob", "cap1 bank under maintenance", drop=[cap.id])
    assert same == d  # idempotent
    with pytest.raises(DecisionConflictError, match="already approved"):
        store.decide_plan(plan.id, True, "carol")
    (fb,) = store.feedback_rows()  # the dropped command is feedback for training
    assert fb.rec_id == cap.id and fb.reason == "cap1 bank under maintenance"
    assert fb.state["measurements"]["vm_pu"] == [0.93, 1.0]
    assert fb.action == {"device": "cap1", "value": 1.0, "description": "set cap1 to 1"}
    approval = store.events(run, "approval")
    assert [e.payload["dropped"] for e in approval] == [[cap.id]]


def test_rejection_refuses_every_command(store: EventStore) -> None:
    run = store.start_run("wscc9", "dos-battery1")
    plan = store.add_plan(run, 0, [item("tap1", 2.0), item("cap1", 1.0)], EFFECT,
                          offered=True, check="ok")  # fmt: skip
    assert plan is not None
    store.decide_plan(plan.id, False, "bob", "crew on site")
    assert {r.status for r in store.plan_recommendations(plan.id)} == {"rejected"}
    assert len(store.feedback_rows()) == 2
    with pytest.raises(DecisionConflictError):
        store.command_intents(plan.id, [r.id for r in store.plan_recommendations(plan.id)])


def test_a_diverged_prediction_is_stored(store: EventStore) -> None:
    run = store.start_run("wscc9", "dos-battery1")
    nan = math.nan
    diverged = PredictedEffect((0.93, 1.0), (nan, nan), 5.0, nan, 1, 2, (1, 2))
    plan = store.add_plan(run, 1, [item("tap1", 9.0)], diverged, offered=False,
                          check="the power flow with this plan does not converge")  # fmt: skip
    assert plan is not None
    got = store.plan(plan.id).effect
    assert math.isnan(got.losses_after_mw) and all(math.isnan(v) for v in got.vm_after)
    assert got.vm_before == (0.93, 1.0) and got.losses_before_mw == 5.0


def test_held_plan_is_never_offered(store: EventStore) -> None:
    run = store.start_run("wscc9", "dos-battery1")
    plan = store.add_plan(run, 1, [item("battery1", 5.0)], EFFECT, offered=False,
                          check="predicted to worsen the voltage band (0 → 2)")  # fmt: skip
    assert plan is not None and plan.status == "held" and store.current_plan(run) is None
    with pytest.raises(DecisionConflictError, match="held: predicted to worsen"):
        store.decide_plan(plan.id, True, "alice")


def test_outbox_exactly_once(store: EventStore) -> None:
    run = store.start_run("wscc9", "dos-battery1")
    plan = store.add_plan(run, 4, [item("tap1", 2.0), item("cap1", 1.0)], EFFECT,
                          offered=True, check="ok")  # fmt: skip
    assert plan is not None
    recs = store.plan_recommendations(plan.id)
    with pytest.raises(DecisionConflictError, match="pending"):
        store.command_intents(plan.id, [recs[0].id])  # not approved yet
    store.decide_plan(plan.id, True, "alice")
    assert store.plan_checked(plan.id, True, "re-check passed").check == "re-check passed"
    tap, cap = store.command_intents(plan.id, [r.id for r in recs])
    assert (tap.state, tap.key, tap.attempts) == ("intent", f"{run}:4:tap1", 1)
    assert store.command_intents(plan.id, [r.id for r in recs]) == [tap, cap]  # no second row
    assert store.open_intents(run) == [tap, cap]
    got = store.command_outcome(tap.id, "delivered", 12.5)
    assert got.delivered and got.rtt_ms == 12.5 and store.plan(plan.id).status == "approved"
    assert store.command_outcome(tap.id, "delivered", 99.0) == got  # idempotent
    with pytest.raises(DecisionConflictError, match="already delivered"):
        store.command_outcome(tap.id, "lost", None)
    resent = store.command_outcome(cap.id, "lost", None, resent=True)
    assert (resent.state, resent.attempts, resent.delivered) == ("lost", 2, False)
    assert store.plan(plan.id).status == "applied" and store.open_intents(run) == []
    assert [r.status for r in store.plan_recommendations(plan.id)] == ["applied", "failed"]
    kinds = [e.kind for e in store.events(run)]
    assert kinds.count("command") == 2 and kinds.count("delivery") == 2
    with pytest.raises(InputError, match="outcome"):
        store.command_outcome(cap.id, "exploded", None)  # type: ignore[arg-type]


def test_failed_recheck_holds_the_plan(store: EventStore) -> None:
    run = store.start_run("wscc9", "dos-battery1")
    plan = store.add_plan(run, 4, [item("tap1", 2.0), item("cap1", 1.0)], EFFECT,
                          offered=True, check="ok")  # fmt: skip
    assert plan is not None
    cap = store.plan_recommendations(plan.id)[1]
    store.decide_plan(plan.id, True, "alice", "bank 2 out", drop=[cap.id])
    failed = store.plan_checked(plan.id, False, "predicted to worsen the voltage band (0 → 1)")
    assert failed.status == "check_failed"
    assert [r.status for r in store.plan_recommendations(plan.id)] == ["held", "dropped"]
    (ev,) = [e for e in store.events(run, "plan") if e.payload["status"] == "check_failed"]
    assert ev.payload["msg"].startswith("predicted to worsen")
    with pytest.raises(DecisionConflictError):
        store.command_intents(plan.id, [store.plan_recommendations(plan.id)[0].id])


def test_keyed_events_journal_and_identity(store: EventStore) -> None:
    ident = RunIdentity("wscc9", "dos-battery1", "ab" * 32, 49, 0, "cd" * 32)
    run = store.start_run("wscc9", "dos-battery1", ident)
    assert store.run(run).identity == ident and store.unfinished_runs()[0].id == run
    e1 = store.append_event(run, 0, "alert", {"msg": "a"}, key="0:0")
    assert store.append_event(run, 0, "alert", {"msg": "a again"}, key="0:0") == e1
    assert [e.payload["msg"] for e in store.events(run)] == ["a"]
    store.journal_put(run, 0, "telemetry", {"x": 1})
    store.journal_put(run, 0, "telemetry", {"x": 2})  # first write wins
    assert store.journal_get(run, 0, "telemetry") == {"x": 1}
    assert store.journal_get(run, 1, "telemetry") is None
    store.finish_hour(run, 0, {"h": 0}, last=False)
    assert store.run(run).current_hour == 1 and store.run(run).status == "running"
    store.finish_hour(run, 23, {"h": 23}, last=True)
    assert store.run(run).status == "finished" and store.unfinished_runs() == []
    assert store.journal(run, "carry") == [(0, {"h": 0}), (23, {"h": 23})]
    other = RunIdentity("wscc9", "dos-battery1", "ab" * 32, 200, 7, "cd" * 32)
    assert ident.differences(other) == ["day: 49 given, 200 stored", "seed: 0 given, 7 stored"]


def test_plans_close_when_the_run_ends(store: EventStore) -> None:
    run = store.start_run("wscc9", "dos-battery1")
    plan = store.add_plan(run, 23, [item("tap1", 2.0)], EFFECT, offered=True, check="ok")
    assert plan is not None
    store.finish_hour(run, 23, {}, last=True)
    assert store.plan(plan.id).status == "superseded" and store.current_plan(run) is None
    with pytest.raises(DecisionConflictError, match="superseded"):
        store.decide_plan(plan.id, True, "alice")
    other = store.start_run("wscc9", "normal")
    p2 = store.add_plan(other, 0, [item("tap1", 1.0)], EFFECT, offered=True, check="ok")
    assert p2 is not None
    store.update_run(other, status="aborted")
    msgs = [e.payload["msg"] for e in store.events(other, "plan")]
    assert msgs[-1] == "the run was aborted before it was sent"
