"""A run with events only (no recommendations), operators and a settable clock.

The hardening tests use it instead of ``hmi_fakerun.fill`` so they do not depend on how
recommendations and plans are stored.
"""

from __future__ import annotations

from dataclasses import dataclass

from hmi_fakerun import BUSES, VM_DOS, VM_NORMAL, measurements

from gridresponder.respond.store import EventStore

USER, PASSWORD = "alice", "correct horse battery"
OTHER, OTHER_PASSWORD = "bob", "tangerine submarine 42"
#: An outstation whose name needs escaping in HTML and SVG.
ODD_NAME = 'rtu<7>&"x"'


@dataclass
class Clock:
    """A clock the test moves by hand (UNIX seconds)."""

    now_s: float = 1_000_000.0

    def __call__(self) -> float:
        return self.now_s

    def advance(self, dt_s: float) -> None:
        self.now_s += dt_s


@dataclass(frozen=True)
class PlainRun:
    run_id: int
    n_hours: int
    n_buses: int


def add_operators(store: EventStore) -> None:
    store.add_user(USER, PASSWORD)
    store.add_user(OTHER, OTHER_PASSWORD)


def fill_events(store: EventStore) -> PlainRun:
    """Two normal hours, then a DoS hour: measurements, an alert, an assessment, RID."""
    run = store.start_run("wscc9", "dos-battery1")
    for h, vm in enumerate((VM_NORMAL, VM_NORMAL, VM_DOS)):
        m = measurements(vm, dos=h == 2)
        m["cyber"]["outstations"][ODD_NAME] = {"rtt_ms": 20.0 + h, "timed_out": False}
        store.append_event(run, h, "measurements", m)
        store.append_event(run, h, "assessment", {"normal": h < 2, "disturbance": "cyber"})
        store.update_run(run, hour=h)
    store.append_event(run, 2, "alert", {"source": "ids", "sid": 7, "msg": "DoS", "priority": 1})
    store.append_event(run, 2, "rid", {"essential": ["tap1"], "critical": [], "redundant": []})
    return PlainRun(run, 3, len(BUSES))
