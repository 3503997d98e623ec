"""Resuming a run after the engine was killed, and the no-control reference day.

The engine records, at the end of every hour, the full action it applied (a ``report``
event with ``msg = "hour done"``). A restarted engine replays those actions into a fresh
simulator with the same day and seed (the simulator is deterministic), restores its counters
from the store, and carries on at the next hour; commands a killed process had already
delivered in its unfinished hour are re-applied, never re-sent.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.respond.events import Recommendation
from gridresponder.respond.sensing import detects_event, schedule_cyber_trace
from gridresponder.respond.store import EventStore

if TYPE_CHECKING:
    from gridresponder.respond.engine import ResponseEngine

HOURS = 24


@dataclass
class RunState:
    """The running totals of one day (rebuilt from the store on resume)."""

    vm_with: list[npt.NDArray[np.float64]] = field(default_factory=list)
    loss_with: list[float] = field(default_factory=list)
    timeline: list[dict[str, Any]] = field(default_factory=list)
    decision_ms: list[float] = field(default_factory=list)
    first_abnormal: int | None = None
    first_detected: int | None = None
    alerts: int = 0
    sent: int = 0
    delivered: int = 0
    recs: int = 0
    held: int = 0


def redone(store: EventStore, run_id: int, h: int, resume_hour: int) -> list[Recommendation]:
    """Commands a killed process delivered in hour ``h`` before finishing it (resume only)."""
    if h != resume_hour:
        return []
    ids = {int(e.payload["rec_id"]) for e in store.events(run_id, "command") if e.hour == h}
    return [r for r in store.recommendations(run_id, "applied") if r.id in ids]


def replay(
    engine: ResponseEngine, run_id: int, st: RunState
) -> tuple[npt.NDArray[np.float32], int]:
    """Re-apply the hours a previous (killed) process completed; returns (obs, next hour)."""
    env, store, scenario = engine.env, engine.store, engine.scenario
    obs, _ = env.reset(seed=engine.config.seed, options={"day": engine.config.day})
    schedule_cyber_trace(env, scenario)
    done = [e for e in store.events(run_id, "report") if e.payload.get("msg") == "hour done"]
    for e in done:
        obs, _, terminated, _, info = env.step(
            np.asarray(e.payload["action"]).astype(env.action_space.dtype)
        )
        if terminated and env.hour < HOURS:
            env.continue_after_divergence()
        st.vm_with.append(np.asarray(env.last_vm()))
        st.loss_with.append(float(info.get("loss_ratio", np.nan)))
    st.alerts = len(store.events(run_id, "alert"))
    recs = store.recommendations(run_id)
    st.recs, st.held = len(recs), sum(int(r.held_back) for r in recs)
    ids = {r.id for r in recs}
    cmds = [c for c in store.commands() if c.rec_id in ids]
    st.sent, st.delivered = len(cmds), sum(int(c.delivered) for c in cmds)
    for e in store.events(run_id, "assessment"):
        if not e.payload.get("normal", True) and st.first_abnormal is None:
            st.first_abnormal = e.hour
        if st.first_detected is None and detects_event(
            scenario, e.hour, e.payload.get("disturbance", "")
        ):
            st.first_detected = e.hour
    return obs, len(done)


def no_control_day(
    twin: VoltVarEnv, seed: int, day: int
) -> tuple[npt.NDArray[np.float64], list[float]]:
    """(24, n_bus) voltages and hourly loss ratios of the day with every device at neutral."""
    twin.reset(seed=seed, options={"day": day})
    vms: list[Any] = []
    losses: list[float] = []
    for _ in range(HOURS):
        _, _, term, _, info = twin.step(twin.hold_action())
        vms.append(np.asarray(twin.last_vm()))
        losses.append(float(info.get("loss_ratio", np.nan)))
        if term:
            break
    while len(vms) < HOURS:
        vms.append(np.full(twin.case.n_bus, np.nan))
    return np.asarray(vms), losses
