"""The response engine: the paper's Algorithm 1, hour by hour over a day.

Each hour:

1. **Read real-time data** through the DNP3 master (bus voltages and angles, branch currents,
   device telemetry, RTT per outstation) and drain the IDS alerts.
2. **Data fusion**: the fused feature row (physical + RTT) scored by the online detector.
3. **State evaluation** (:func:`gridresponder.assess.assess_step`): normal or abnormal;
   cyber, physical or cyber-physical; consequences.
4. **If abnormal**: raise an alert, run **RID** for the hour (cached per topology and DoS
   set) and ask the **policy** for the hour's action: a shipped pretrained agent (a
   RID-trained one acts only on the essential and critical controllers, the reduced space),
   else the search optimum. RID's roles and sensitivities are shown with each command.
5. **Recommend**: one command per device that changes, each checked by a power flow of its
   predicted effect (:mod:`gridresponder.respond.recommend`); a command predicted to worsen
   the violations is held back.
6. **HMI**: recommendations wait for an operator's approval (or are approved at once with
   ``auto_apply``); every event is persisted in the SQLite store.
7. **Apply** the approved commands through DNP3 (undelivered ones are retried next hour),
   then the next hour.

The grid and its SCADA network are simulated by :class:`~gridresponder.env.VoltVarEnv` with
the DNP3 channel (the same simulator the agents train in); a second copy with no control runs
the same day for the "without engine" figures.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.assess import assess_step
from gridresponder.cases.scenarios import get_scenario
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.respond.events import PredictedEffect, Why
from gridresponder.respond.payloads import assessment_payload, finite
from gridresponder.respond.recommend import Proposal, apply_values, propose
from gridresponder.respond.resume import RunState, no_control_day, redone, replay
from gridresponder.respond.sensing import (
    detects_event,
    measurement_payload,
    read_cyber,
    schedule_cyber_trace,
    step_evidence,
)
from gridresponder.respond.store import EventStore
from gridresponder.respond.summary import DaySummary, write_report

logger = logging.getLogger(__name__)

HOURS = 24


@dataclass(frozen=True, slots=True)
class EngineConfig:
    """Everything a run needs.

    Attributes:
        case: case name.
        scenario: scenario name.
        day: day of the year (default: 9, a winter Wednesday, one of the held-out days the
            agents never train on: day % 5 == 4).
        seed: seeds the simulator's load variation and network.
        comms: the simulated channel: ``"dnp3"`` (default) or ``"dos"``.
        auto_apply: approve every recommendation at once (no operator).
        decision_timeout_s: how long to wait each hour for operator decisions.
        use_detector: fit and use the online detector (a few seconds at start).
        policy: ``"pretrained"`` (the shipped agent, falling back to search), ``"search"``.
        live: live mode: the grid simulator serves its DNP3 outstations over TCP on
            127.0.0.1 and the engine is their master (:mod:`gridresponder.respond.testbed`);
            the env stays the engine's model (digital twin).
        live_base_port: first outstation port in live mode (0: free ports).
    """

    case: str = "wscc9"
    scenario: str = "dos-battery1"
    day: int = 9
    seed: int = 0
    comms: str = "dnp3"
    auto_apply: bool = False
    decision_timeout_s: float = 0.0
    use_detector: bool = True
    policy: str = "pretrained"
    live: bool = False
    live_base_port: int = 0


class EngineStoppedError(Exception):
    """The engine was asked to stop before the day was over (the run stays resumable)."""


class ResponseEngine:
    """Run a day of the response pipeline against the simulated grid.

    Args:
        config: the run's settings.
        store: the event store (shared with the HMI).
        policy: optional policy override (``Policy`` of :mod:`gridresponder.agents.baselines`).
        stop: when set, the run stops at the next hour boundary (:class:`EngineStoppedError`).
    """

    def __init__(
        self,
        config: EngineConfig,
        store: EventStore,
        policy: Any | None = None,
        *,
        stop: threading.Event | None = None,
    ) -> None:
        self.config = config
        self.store = store
        self.stop = stop or threading.Event()
        if config.comms not in ("dnp3", "dos"):
            msg = f"comms must be 'dnp3' or 'dos', got '{config.comms}'"
            raise InputError(msg)
        self.scenario = get_scenario(config.case, config.scenario)
        comms: Any = config.comms
        self.live: Any = None
        if config.live:
            from gridresponder.respond.testbed import LiveGrid

            self.live = LiveGrid(
                config.case,
                config.scenario,
                day=config.day,
                seed=config.seed,
                base_port=config.live_base_port,
            )
            comms = self.live.channel()
        self.policy = policy if policy is not None else _make_policy(config)
        self.env = VoltVarEnv(
            config.case,
            config.scenario,
            days=[config.day],
            comms=comms,
            observe_comms=_observes_comms(self.policy, config),
        )
        self.twin = VoltVarEnv(config.case, config.scenario, days=[config.day], comms="dos")
        self.detector = None
        if config.use_detector:
            from gridresponder.respond.detector import fit_engine_detector

            self.detector = fit_engine_detector(config.case, config.scenario, seed=config.seed)
        self._rid_cache: dict[tuple[Any, ...], Any] = {}
        self._resume_hour = 0

    # -- one day ---------------------------------------------------------------------------
    def run(
        self,
        *,
        run_id: int | None = None,
        report_dir: Path | None = None,
        on_hour: Callable[[dict[str, Any]], None] | None = None,
    ) -> DaySummary:
        """Run (or resume) the day; returns its summary and writes the report.

        Args:
            run_id: resume this run (its hours already done are replayed, not redone).
            report_dir: where the HTML + PNG report goes (None: no report).
            on_hour: called with each hour's timeline entry (the CLI's live view).
        """
        c = self.config
        obs, _ = self.env.reset(seed=c.seed, options={"day": c.day})
        schedule_cyber_trace(self.env, self.scenario)
        self.policy.reset(self.env)
        state = RunState()
        start_hour = 0
        if run_id is None:
            run_id = self.store.start_run(c.case, c.scenario)
        else:
            obs, start_hour = replay(self, run_id, state)
        self._resume_hour = start_hour
        for h in range(start_hour, HOURS):
            if self.stop.is_set():
                raise EngineStoppedError(f"stopped before hour {h}")
            entry = self._hour(run_id, h, obs, state)
            obs = entry.pop("_obs")
            self.store.update_run(run_id, hour=h + 1)
            state.timeline.append(entry)
            if on_hour is not None:
                on_hour(entry)
        self.store.update_run(run_id, status="finished", hour=HOURS)
        return self._finish(run_id, state, report_dir)

    def _hour(
        self, run_id: int, h: int, obs: npt.NDArray[np.float32], st: RunState
    ) -> dict[str, Any]:
        env, store = self.env, self.store
        t0 = time.perf_counter()
        measured = env.measure()
        cyber = read_cyber(env)
        store.append_event(run_id, h, "measurements", measurement_payload(env, measured, cyber))
        for a in cyber["alerts"]:
            store.append_event(run_id, h, "alert", a)
        st.alerts += len(cyber["alerts"])
        prob = None
        if self.detector is not None and measured.converged:
            prob = self.detector.probability(
                measured.vm_pu,
                measured.va_degree,
                measured.i_ka,
                cyber["rtt_ms"],
                cyber["timed_out"],
            )
        ev = step_evidence(env, h, measured, cyber, prob)
        assessment = assess_step(ev)
        store.append_event(run_id, h, "assessment", assessment_payload(assessment))
        abnormal = assessment.is_abnormal
        if st.first_detected is None and detects_event(self.scenario, h, assessment.disturbance):
            st.first_detected = h
        proposals: list[Proposal] = []
        if not measured.converged:  # data, not an exception: alert, nothing to check against
            msg = f"power flow diverged at hour {h}: no recommendation can be checked"
            store.append_event(
                run_id, h, "alert", {"source": "physics", "sid": 0, "msg": msg, "priority": 1}
            )
            st.alerts += 1
        elif abnormal:
            if st.first_abnormal is None:
                st.first_abnormal = h
                msg = f"abnormal state: {assessment.disturbance} ({'; '.join(assessment.reasons)})"
                store.append_event(
                    run_id, h, "alert", {"source": "state", "sid": 0, "msg": msg, "priority": 1}
                )
                st.alerts += 1
            acting, roles, sens = self._rid(run_id, h)
            action = self.policy.act(obs, env)
            # A RID-trained agent acts on its reduced space by construction; a full-space
            # policy's action is coordinated, so it is not cut down after the fact.
            reduced = acting if getattr(self.policy, "rid", None) is not None else None
            proposals = propose(env, action, acting=reduced, roles=roles, sensitivity=sens)
        st.decision_ms.append((time.perf_counter() - t0) * 1e3)
        rec_ids = []
        for p in proposals:
            rid = store.add_recommendation(
                run_id,
                h,
                p.device,
                p.value,
                p.description,
                p.effect,
                p.why,
                held_back=p.held_back,
                held_reason=p.held_reason,
            )
            rec_ids.append(rid)
            st.recs += 1
            st.held += int(p.held_back)
            if self.config.auto_apply and not p.held_back:
                store.decide(rid, True, "auto-apply", "")
        self._wait_for_decisions(run_id)
        obs, info, applied = self._apply(run_id, h, st)
        vm = np.asarray(info.get("vm_pu_after", np.full(env.case.n_bus, np.nan)))
        st.vm_with.append(vm)
        st.loss_with.append(float(info.get("loss_ratio", np.nan)))
        return {
            "hour": h,
            "status": assessment.status,
            "disturbance": assessment.disturbance,
            "alerts": len(cyber["alerts"]),
            "commands": ", ".join(applied) or "-",
            "recommendations": len(proposals),
            "_obs": obs,
        }

    # -- pieces ----------------------------------------------------------------------------
    def _rid(
        self, run_id: int, h: int
    ) -> tuple[frozenset[str] | None, dict[str, str], dict[str, float]]:
        from gridresponder.rid.case_report import case_rid_report
        from gridresponder.rid.case_rid import rid_for_case

        key = (frozenset(self.env.outaged_now()), self.env.unreachable_now())
        if key not in self._rid_cache:
            try:
                res = rid_for_case(self.env.case, self.config.scenario, h)
                self._rid_cache[key] = finite(case_rid_report(res))
            except Exception as exc:  # RID is advisory: the engine keeps every device then
                logger.warning("RID failed at hour %d: %s", h, exc)
                self._rid_cache[key] = None
            if self._rid_cache[key] is not None:
                self.store.append_event(run_id, h, "rid", self._rid_cache[key])
        rep = self._rid_cache[key]
        if rep is None:
            return None, {}, {}
        roles: dict[str, str] = {}
        for role in ("redundant", "ineffective", "essential", "critical"):
            for n in rep.get(role, []):
                roles[n] = role
        acting = frozenset(
            rep.get("acting") or (set(rep.get("essential", [])) | set(rep.get("critical", [])))
        )
        sens = {k: float(v) for k, v in (rep.get("sensitivity") or {}).items()}
        return (acting or None), roles, sens

    def _wait_for_decisions(self, run_id: int) -> None:
        deadline = time.monotonic() + self.config.decision_timeout_s
        while self.store.pending(run_id) and time.monotonic() < deadline and not self.stop.is_set():
            time.sleep(0.2)

    def _apply(
        self, run_id: int, h: int, st: RunState
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any], list[str]]:
        env, store = self.env, self.store
        approved = store.approved_unapplied(run_id)
        values = {
            r.device: r.value
            for r in [*redone(self.store, run_id, h, self._resume_hour), *approved]
        }
        action = apply_values(env, values)
        obs, _, terminated, _, info = env.step(action)
        if terminated and env.hour < HOURS:
            env.continue_after_divergence()  # a diverged hour ends an episode, not the day
        delivered = set(info.get("delivered", ()))
        applied = []
        for r in approved:
            ok = r.device in delivered
            rtt = float(env.link.rtt_ms[env.case.devices.names.index(r.device)])
            store.append_event(
                run_id, h, "command", {"rec_id": r.id, "device": r.device, "value": r.value}
            )
            store.mark_applied(r.id, ok, rtt)
            st.sent += 1
            st.delivered += int(ok)
            if ok:
                applied.append(r.device)
        store.append_event(
            run_id,
            h,
            "report",
            {"msg": "hour done", "action": [float(x) for x in np.ravel(action)]},
        )
        info = dict(info)
        info["vm_pu_after"] = env.last_vm()
        return obs, info, applied

    def close(self) -> None:
        """Stop the live grid and its channel (live mode); nothing to do otherwise."""
        if self.live is not None:
            self.live.stop()
            self.live = None

    def _finish(self, run_id: int, st: RunState, report_dir: Path | None) -> DaySummary:
        case = self.env.case
        lo, hi = case.spec.vm_min_pu, case.spec.vm_max_pu
        vm_with = np.asarray(st.vm_with)
        vm_without, loss_without = no_control_day(self.twin, self.config.seed, self.config.day)

        def viol(vm: npt.NDArray[np.float64]) -> int:
            bad = ~np.isfinite(vm) | (vm < lo - 1e-6) | (vm > hi + 1e-6)
            return int(bad.sum())

        first_event = self.scenario.first_event_hour
        delay = None
        if first_event is not None and st.first_detected is not None:
            delay = st.first_detected - first_event
        rejected = len(self.store.recommendations(run_id, status="rejected"))
        summary = DaySummary(
            run_id=run_id,
            case=case.name,
            scenario=self.config.scenario,
            day=self.config.day,
            violations_with_engine=viol(vm_with),
            violations_without_engine=viol(vm_without),
            loss_ratio_with_engine=float(np.nanmean(st.loss_with)),
            loss_ratio_without_engine=float(np.nanmean(loss_without)),
            commands_sent=st.sent,
            commands_delivered=st.delivered,
            detection_delay_hours=delay,
            alerts=st.alerts,
            recommendations=st.recs,
            held_back=st.held,
            rejected=rejected,
            decision_ms_median=float(np.median(st.decision_ms)) if st.decision_ms else 0.0,
        )
        self.store.append_event(
            run_id, HOURS - 1, "report", {"msg": "day summary", **summary.to_dict()}
        )
        if report_dir is not None:
            write_report(
                report_dir, summary, case.bus_numbers, vm_with, vm_without, (lo, hi), st.timeline
            )
        return summary


def _observes_comms(policy: Any, config: EngineConfig) -> bool | None:
    """Whether the policy was trained with the cyber blocks in its observation (None: any)."""
    kwargs = getattr(policy, "env_kwargs", None)
    if not callable(kwargs):
        return None
    probe = VoltVarEnv(config.case, config.scenario, days=[config.day], **kwargs())
    return bool(probe.obs_layout.comms)


def _make_policy(config: EngineConfig) -> Any:
    if config.policy not in ("pretrained", "search"):
        msg = f"policy must be 'pretrained' or 'search', got '{config.policy}'"
        raise InputError(msg)
    if config.policy == "pretrained":
        try:
            from gridresponder.agents.policy import load_pretrained

            return load_pretrained(config.case, config.scenario)
        except (ImportError, InputError, FileNotFoundError) as exc:
            logger.info(
                "no pretrained policy for %s/%s (%s): using the search optimum",
                config.case,
                config.scenario,
                exc,
            )
    from gridresponder.agents.baselines import SearchPolicy

    return SearchPolicy()


__all__ = ["EngineConfig", "PredictedEffect", "ResponseEngine", "Why"]
