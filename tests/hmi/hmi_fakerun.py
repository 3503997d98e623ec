"""A fake engine: writes a run's events into an EventStore as the response loop would."""

from __future__ import annotations

from dataclasses import dataclass

from gridresponder.respond.events import PredictedEffect, Why
from gridresponder.respond.store import EventStore

BUSES = list(range(1, 10))
USER, PASSWORD = "alice", "correct horse battery"
VM_NORMAL = [1.04, 1.025, 1.025, 1.02, 1.0, 1.01, 1.02, 1.015, 0.99]
VM_DOS = [1.04, 1.025, 1.025, 0.97, 0.935, 0.96, 0.975, 0.965, 0.93]
VM_RECOVERED = [1.04, 1.025, 1.025, 1.0, 0.975, 0.99, 1.0, 0.99, 0.965]


@dataclass(frozen=True)
class FakeRun:
    run_id: int
    rec_tap: int
    rec_cap: int
    rec_held: int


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
    """A DoS on battery1 from hour ``hours_normal``: alert, assessment, RID, 3 recommendations."""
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
    rec_tap = store.add_recommendation(
        run, h, "tap1", 2.0, "raise tap1 by 2 steps", eff_tap, Why("essential", 0.0312)
    )
    rec_cap = store.add_recommendation(
        run, h, "cap1", 1.0, "switch in cap1 step 1", eff_cap, Why("critical", 0.0121)
    )
    rec_held = store.add_recommendation(
        run,
        h,
        "battery1",
        10.0,
        "battery1 Q +10 Mvar",
        eff_tap,
        Why("redundant", 0.02),
        held_back=True,
        held_reason="battery1 unreachable (DoS)",
    )
    store.update_run(run, hour=h)
    return FakeRun(run, rec_tap, rec_cap, rec_held)


def engine_applies(store: EventStore, fake: FakeRun, rec_id: int, hour: int) -> None:
    """What the engine does next: deliver the approved command, measure the recovered grid."""
    store.mark_applied(rec_id, delivered=True, rtt_ms=13.2)
    store.append_event(fake.run_id, hour, "measurements", measurements(VM_RECOVERED, dos=True))
    store.append_event(
        fake.run_id,
        hour,
        "assessment",
        {"normal": True, "disturbance": "cyber", "unreachable": ["battery1"]},
    )
    store.update_run(fake.run_id, hour=hour)
