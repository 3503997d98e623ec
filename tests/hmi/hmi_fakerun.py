"""A fake engine: writes a run's events into an EventStore as the response loop would."""

from __future__ import annotations

from dataclasses import dataclass

from gridresponder.respond.events import Plan, PlanItem, PredictedEffect, Why
from gridresponder.respond.store import EventStore

BUSES = list(range(1, 10))
USER, PASSWORD = "alice", "correct horse battery"
VM_NORMAL = [1.04, 1.025, 1.025, 1.02, 1.0, 1.01, 1.02, 1.015, 0.99]
VM_DOS = [1.04, 1.025, 1.025, 0.97, 0.935, 0.96, 0.975, 0.965, 0.93]
VM_RECOVERED = [1.04, 1.025, 1.025, 1.0, 0.975, 0.99, 1.0, 0.99, 0.965]


@dataclass(frozen=True)
class FakeRun:
    """The ids of what :func:`fill` stored.

    Attributes:
        run_id: the run.
        plan_id: hour 2's plan, pending: ``rec_tap`` and ``rec_cap``.
        rec_tap: raise tap1 by 2 steps (its effect alone: 2 -> 0 violations).
        rec_cap: switch in cap1 (its effect alone: 2 -> 2 violations).
        plan_old: hour 0's plan (``rec_old``), superseded by hour 1's.
        rec_old: its one command.
        plan_held: hour 1's plan (``rec_held``), held by the engine's check.
        rec_held: its one command (battery1, unreachable).
    """

    run_id: int
    plan_id: int
    rec_tap: int
    rec_cap: int
    plan_old: int
    rec_old: int
    plan_held: int
    rec_held: int


#: The check line of the current plan, as the engine writes it.
CHECK_OK = "check passed: 2 → 0 buses outside the band, losses 5.20 → 4.70 MW"
CHECK_HELD = "predicted to worsen the voltage band (2 → 3 buses outside the band)"
#: What the engine writes when the approved plan fails its re-check before sending.
CHECK_FAILED = "predicted to worsen the voltage band (0 → 1 buses outside the band)"


def measurements(vm: list[float], *, dos: bool) -> dict:
    bat = {"rtt_ms": None if dos else 14.0, "timed_out": dos, "reachable": not dos}
    return {
        "vm_pu": vm,
        "bus_numbers": BUSES,
        "losses_mw": 5.2 if dos else 4.6,
        "devices": {
            "tap1": {"bus": 4, "tap": 0},
            "cap1": {"bus": 9, "step": 0},
            "battery1": {"bus": 5, "q_mvar": 0.0},
        },
        "cyber": {
            "outstations": {
                "tap1": {"rtt_ms": 12.5, "timed_out": False, "reachable": True},
                "cap1": {"rtt_ms": 15.0, "timed_out": False, "reachable": True},
                "battery1": bat,
            },
            "links": [
                {"src": "master", "dst": "battery1", "up": not dos},
                {"src": "master", "dst": "tap1", "up": True},
            ],
        },
    }


def fill(store: EventStore, hours_normal: int = 2) -> FakeRun:
    """A DoS on battery1 from hour ``hours_normal``: alert, assessment, RID and three plans.

    Hour 0's plan was superseded by hour 1's (never decided); hour 1's was held by the
    engine's check; hour ``hours_normal``'s (tap1 and cap1) is pending.
    """
    run = store.start_run("wscc9", "dos-battery1")
    for h in range(hours_normal):
        store.append_event(run, h, "measurements", measurements(VM_NORMAL, dos=False))
        store.append_event(run, h, "assessment", {"normal": True, "disturbance": "none"})
        store.update_run(run, hour=h)
    h = hours_normal
    store.append_event(run, h, "measurements", measurements(VM_DOS, dos=True))
    store.append_event(
        run,
        h,
        "alert",
        {"source": "ids", "sid": 1000001, "msg": "DoS flood detected on battery1", "priority": 1},
    )
    store.append_event(
        run,
        h,
        "assessment",
        {
            "normal": False,
            "disturbance": "cyber_physical",
            "violated_buses": [[5, 0.935], [9, 0.93]],
            "overloaded_branches": [],
            "unreachable": ["battery1"],
            "controllability_lost": False,
            "reasons": ["IDS alert 1000001", "battery1 timed out", "2 buses below 0.95 pu"],
        },
    )
    store.append_event(
        run,
        h,
        "rid",
        {
            "essential": ["tap1"],
            "critical": ["cap1"],
            "redundant": ["battery1"],
            "groups": [["tap1", "cap1"]],
            "rank": 2,
        },
    )
    eff_tap = PredictedEffect(tuple(VM_DOS), tuple(VM_RECOVERED), 5.2, 4.8, 2, 0, tuple(BUSES))
    eff_cap = PredictedEffect(tuple(VM_DOS), tuple(VM_DOS), 5.2, 5.1, 2, 2, tuple(BUSES))
    eff_plan = PredictedEffect(tuple(VM_DOS), tuple(VM_RECOVERED), 5.2, 4.7, 2, 0, tuple(BUSES))
    eff_bad = PredictedEffect(tuple(VM_DOS), tuple(VM_DOS), 5.2, 5.3, 2, 3, tuple(BUSES))
    old = store.add_plan(
        run,
        0,
        [PlanItem("tap1", 1.0, "raise tap1 by 1 step", eff_tap, Why("essential", 0.03))],
        eff_tap,
        offered=True,
        check="check passed: 2 → 0 buses outside the band, losses 5.20 → 4.80 MW",
    )
    held = store.add_plan(  # supersedes hour 0's plan, which nobody decided
        run,
        1,
        [PlanItem("battery1", 10.0, "battery1 Q +10 Mvar", eff_bad, Why("redundant", 0.02))],
        eff_bad,
        offered=False,
        check=CHECK_HELD,
    )
    plan = store.add_plan(
        run,
        h,
        [
            PlanItem("tap1", 2.0, "raise tap1 by 2 steps", eff_tap, Why("essential", 0.0312)),
            PlanItem("cap1", 1.0, "switch in cap1 step 1", eff_cap, Why("critical", 0.0121)),
        ],
        eff_plan,
        offered=True,
        check=CHECK_OK,
    )
    assert old is not None and held is not None and plan is not None
    (rec_old,) = store.plan_recommendations(old.id)
    (rec_held,) = store.plan_recommendations(held.id)
    rec_tap, rec_cap = store.plan_recommendations(plan.id)
    store.update_run(run, hour=h)
    return FakeRun(run, plan.id, rec_tap.id, rec_cap.id, old.id, rec_old.id, held.id, rec_held.id)


def engine_plans(store: EventStore, fake: FakeRun, hour: int) -> Plan:
    """The engine's next hour: a new plan (tap1 and cap1), which supersedes any open one."""
    eff = PredictedEffect(tuple(VM_RECOVERED), tuple(VM_NORMAL), 4.8, 4.6, 0, 0, tuple(BUSES))
    plan = store.add_plan(
        fake.run_id,
        hour,
        [
            PlanItem("tap1", 3.0, "raise tap1 to step 3", eff, Why("essential", 0.03)),
            PlanItem("cap1", 0.0, "switch cap1 off", eff, Why("critical", 0.01)),
        ],
        eff,
        offered=True,
        check="check passed: 0 → 0 buses outside the band, losses 4.80 → 4.60 MW",
    )
    assert plan is not None
    store.update_run(fake.run_id, hour=hour)
    return plan


def engine_applies(
    store: EventStore,
    fake: FakeRun,
    hour: int,
    *,
    plan_id: int | None = None,
    lost: tuple[str, ...] = (),
    rtt_ms: float = 13.2,
) -> None:
    """What the engine does next: send the approved plan, measure the recovered grid.

    Args:
        store: the store.
        fake: the run.
        hour: the hour the engine measures next.
        plan_id: the approved plan (default: hour 2's).
        lost: devices whose command is not confirmed (``lost``).
        rtt_ms: round-trip time of each delivered command.
    """
    plan = store.plan(fake.plan_id if plan_id is None else plan_id)
    recs = [r for r in store.plan_recommendations(plan.id) if r.status == "approved"]
    store.plan_checked(plan.id, True, "re-check passed: 2 → 0 buses outside the band")
    for cmd in store.command_intents(plan.id, [r.id for r in recs]):
        if cmd.device in lost:
            store.command_outcome(cmd.id, "lost", None)
        else:
            store.command_outcome(cmd.id, "delivered", rtt_ms)
    store.append_event(fake.run_id, hour, "measurements", measurements(VM_RECOVERED, dos=True))
    store.append_event(
        fake.run_id,
        hour,
        "assessment",
        {"normal": True, "disturbance": "cyber", "unreachable": ["battery1"]},
    )
    store.update_run(fake.run_id, hour=hour)


def engine_check_fails(store: EventStore, fake: FakeRun, plan_id: int | None = None) -> None:
    """The engine's re-check of an approved plan (default: hour 2's) fails: nothing is sent."""
    store.plan_checked(fake.plan_id if plan_id is None else plan_id, False, CHECK_FAILED)
