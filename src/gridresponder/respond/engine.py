"""The response engine: the paper's Algorithm 1, one hour at a time, from what the wire carried.

The engine is the control centre. It knows the case (its grid model and SCADA layout, from the
case spec) and what arrives over DNP3 through its :class:`~gridresponder.respond.reading.
MasterWire`; it never sees the scenario, the true device state or a power flow of the true
grid. Each hour (:meth:`ResponseEngine.step_hour`):

1. **Read real-time data**: a class-0 poll of every outstation (noisy, possibly stale or
   falsified values; RTT and timeouts per outstation) and the IDS alerts of the network tap.
2. **State estimation** (:mod:`gridresponder.respond.estimation`, pandapower WLS) on the
   telemetry, with bad-data detection (chi-squared, largest normalized residual; a flagged
   measurement is an alert and is excluded) and the topology from breaker statuses.
3. **Data fusion**: the hour's evidence row (:mod:`gridresponder.respond.evidence`: the
   estimate, breaker statuses and residuals; poll RTTs, timeouts, retries and IIN bits; IDS
   alerts per rule; the network tap's frames per function code and source) scored by the
   detector, if one was handed in (trained outside the engine, on training days): the
   probability that the hour is abnormal and its four-way cause.
4. **State evaluation** (:func:`gridresponder.assess.assess_step`) on the estimate and the
   master's cyber view: the devices it could not reach are *inferred* from its own timeouts.
5. **Alerts and RID**: the hour's alerts (:mod:`gridresponder.respond.alerts`); if abnormal,
   an alert for a new abnormal state and RID at the estimated operating point without the
   unreachable devices (cached per topology and reachability).
   **Policy**, every hour the estimate converged, over the reachable devices (RID's acting
   ones with ``use_rid``): with ``policy="pretrained"`` the case's trained policy, the greedy
   planner started from its proposal and the greedy planner alone are each predicted on the
   engine's own model and the best is kept; with ``policy="greedy"`` the planner alone
   (:mod:`gridresponder.respond.policy_step`, :mod:`gridresponder.respond.plan`). It
   proposes nothing when nothing improves; the hour's record says which candidate decided.
6. **Plan**: the hour's commands form one plan (one command per device that changes),
   checked as a whole by the model (:mod:`gridresponder.respond.proposal`); a plan predicted
   to worsen the band is ``held``, never offered. It supersedes the previous hour's plan if
   that is still undecided or unsent.
7. **HMI**: the plan waits for the operator's decision (or ``auto_apply``) up to
   ``decision_timeout_s``: approve (possibly dropping commands) or reject, with a reason.
8. **Apply** an approved plan: re-checked (less what was dropped) on the current estimate
   (a failed re-check is a ``plan`` event; nothing is sent), written to the outbox as
   intents, sent over DNP3 (DIRECT_OPERATE with the master's retries), outcomes recorded; a
   command that times out marks its device unreachable until a poll answers again.

Exactly once, across crashes: every event the engine writes is keyed ``hour:seq``; the hour's
poll and what the engine carries from hour to hour are journaled
(:mod:`gridresponder.respond.carry`). An engine built with an existing ``run_id`` reloads the
carried state, redoes the unfinished hour from its journaled poll (so its writes find what was
stored before the crash, and add nothing twice) and reconciles each command intent left
without an outcome by reading the device back over DNP3 before anything is re-sent.

Retry policy: an unreachable device is never commanded; every hour's poll probes it again, and
the first poll it answers makes it commandable again. A command can still be lost when the
DoS began between the hour's poll and the command, or when a flood let that poll through.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from gridresponder.assess import StepEvidence, assess_step
from gridresponder.cases import Case, load_case
from gridresponder.cases.battery import BatteryLimits, project_power_mw
from gridresponder.cases.calendar import HOURS
from gridresponder.cyber.channel import Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.errors import InputError
from gridresponder.policy import LoadedPolicy, load_policy
from gridresponder.respond.alerts import AlertRules, LoadStepRule, alert, state_alert_claims
from gridresponder.respond.carry import (
    EngineCarry,
    HourRecord,
    carry_json,
    carry_of,
    telemetry_json,
    telemetry_of,
)
from gridresponder.respond.estimate_types import StateEstimate
from gridresponder.respond.estimation import StateEstimator
from gridresponder.respond.events import (
    CommandRecord,
    Plan,
    PredictedEffect,
    RunIdentity,
    StoreError,
)
from gridresponder.respond.evidence import (
    DetectorVerdict,
    EvidenceBuilder,
    expected_settings,
    hour_records,
)
from gridresponder.respond.model import GridModel, Prediction
from gridresponder.respond.payloads import (
    AlertPayload,
    BranchPayload,
    DevicePayload,
    MeasurementsPayload,
    OutstationPayload,
    assessment_payload,
    finite,
)
from gridresponder.respond.plan import GreedyPlanner
from gridresponder.respond.policy_step import HourDecider, engine_policy_path
from gridresponder.respond.proposal import check_plan, draft_plan
from gridresponder.respond.reading import (
    CyberReading,
    GridReading,
    MasterWire,
    MeteringAccuracy,
    TelemetryReader,
    settings_of,
)
from gridresponder.respond.rid_advice import RidAdvice, RidAdvisor
from gridresponder.respond.store import EventStore

#: The operator name decisions are recorded under when the engine approves its own plans.
AUTO_OPERATOR = "auto-apply"
logger = logging.getLogger(__name__)


class _Laps:
    """Wall time of the decision's stages: each call closes the stage that ran since the last."""

    def __init__(self, t0: float) -> None:
        self._last = t0
        self._ms: list[tuple[str, float]] = []

    def __call__(self, stage: str) -> None:
        now = time.perf_counter()
        self._ms.append((stage, (now - self._last) * 1e3))
        self._last = now

    def stages(self) -> tuple[tuple[str, float], ...]:
        """``(stage, ms)`` in the order they ran (``rid``, ``policy``, ``check`` may be absent)."""
        return tuple(self._ms)


class Detector(Protocol):
    """A fitted online detector (trained outside the engine) on the hour's evidence row."""

    def verdict(self, row: npt.NDArray[np.float64]) -> DetectorVerdict:
        """The verdict on one ``(n_features,)`` row in :class:`FeatureLayout` column order."""
        ...


@dataclass(frozen=True, slots=True)
class EngineConfig:
    """Everything the control centre is configured with (no scenario: it must find out).

    Attributes:
        case: case name.
        label: what the run is called in the store and the HMI (e.g. the scenario the
            orchestration layer runs, for the operator's records); the engine never reads it.
        auto_apply: approve every recommendation at once (no operator).
        decision_timeout_s: how long to wait each hour for operator decisions.
        use_rid: restrict the planner to RID's acting devices when RID finds any.
        accuracy: the metering σ the estimator assumes.
        lnr_threshold: a measurement is bad data when its normalized residual exceeds this
            (after the chi-squared test fails).
        chi2_confidence: confidence of the chi-squared test on the estimate's objective.
        load_step_fraction: a bus whose estimated injection moves by more than this fraction
            of its share of the load beyond the system-wide change in one hour is alerted on
            (load loss, feeder trip).
        load_step_min_mw: the smallest such move alerted on, MW.
        policy: ``greedy`` (the planner alone), ``pretrained`` (the trained policy, refined
            by the planner, the best candidate by predicted objective:
            :mod:`gridresponder.respond.policy_step`), ``agent`` (the trained policy's plan
            against holding, no search) or ``auto`` (``pretrained`` where a policy is at
            hand, else ``greedy``).
        model: a trained model (``.zip`` or run folder) instead of the case's shipped policy
            ("": the shipped one).
    """

    case: str = "wscc9"
    label: str = ""
    auto_apply: bool = False
    decision_timeout_s: float = 0.0
    use_rid: bool = False
    accuracy: MeteringAccuracy = field(default_factory=MeteringAccuracy)
    lnr_threshold: float = 4.0
    chi2_confidence: float = 0.999
    load_step_fraction: float = 0.3
    load_step_min_mw: float = 10.0
    policy: str = "auto"
    model: str = ""


def _case_policy(config: EngineConfig) -> LoadedPolicy | None:
    """The trained policy ``config.policy`` asks for (None: the planner alone).

    Raises:
        InputError: as :func:`~gridresponder.respond.policy_step.engine_policy_path`.
    """
    path = engine_policy_path(config.case, config.policy, config.model)
    return None if path is None else load_policy(path)


class EngineStoppedError(Exception):
    """The engine was asked to stop before the day was over."""


class ResponseEngine:
    """The control centre over one day.

    Args:
        config: the engine's settings.
        store: the event store (shared with the HMI).
        wire: the DNP3 master's side of the SCADA network.
        detector: a fitted online detector, or None.
        stop: when set, the engine stops at the next hour (:class:`EngineStoppedError`).
        identity: what the run is (stored with a new run, to resume it).
        run_id: an existing run to continue where its journal ends (see the module
            docstring); None starts a new run.

    Raises:
        StoreError: ``resume`` names a run whose journal has a gap.
    """

    def __init__(
        self,
        config: EngineConfig,
        store: EventStore,
        wire: MasterWire,
        *,
        detector: Detector | None = None,
        stop: threading.Event | None = None,
        identity: RunIdentity | None = None,
        run_id: int | None = None,
    ) -> None:
        self.config = config
        self.case: Case = load_case(config.case)
        self.store = store
        self.wire = wire
        self.detector = detector
        self.stop = stop or threading.Event()
        self.reader = TelemetryReader(self.case, config.accuracy)
        self.estimator = StateEstimator(
            self.case, lnr_threshold=config.lnr_threshold, confidence=config.chi2_confidence
        )
        self.model = GridModel(self.case)
        self.evidence = EvidenceBuilder(self.case)
        self._cyber_parts: list[npt.NDArray[np.float64]] = []  # the day's, hour by hour
        self._readings: list[GridReading] = []  # the day's grid readings, hour by hour
        self.planner = GreedyPlanner(self.case, self.model)
        self.decider = HourDecider(
            self.case, self.planner, _case_policy(config), search=config.policy != "agent"
        )
        self.rid = RidAdvisor(self.case)
        self.rules = AlertRules(
            self.case,
            self.model.branch_names,
            LoadStepRule(config.load_step_fraction, config.load_step_min_mw),
        )
        self._limits = {b.name: BatteryLimits.of(b) for b in self.case.batteries}
        self.unreachable: frozenset[str] = frozenset()
        self.hours: list[HourRecord] = []
        self._hour, self._seq = -1, 0
        if run_id is None:
            self.run_id = store.start_run(config.case, config.label, identity)
        else:
            self.run_id = run_id
            self._reload()

    @property
    def next_hour(self) -> int:
        """The first hour this engine has not finished."""
        return len(self.hours)

    def _reload(self) -> None:
        carries = self.store.journal(self.run_id, "carry")
        for k, (h, doc) in enumerate(carries):
            if h != k:
                raise StoreError(f"run {self.run_id}: its journal has no record of hour {k}")
            carry = carry_of(doc)
            self.hours.append(carry.record)
        for h in range(len(self.hours)):
            polled = self.store.journal_get(self.run_id, h, "telemetry")
            if polled is None:
                raise StoreError(f"run {self.run_id}: its journal has no poll of hour {h}")
            tel, _, part = telemetry_of(polled)
            self._cyber_parts.append(np.asarray(part, dtype=np.float64))
            self._readings.append(self.reader.grid(tel))
        if self.hours:
            self.unreachable = carry.unreachable
            self.rules.recall(carry.rules)
            self.rid.restore(carry.rid)

    # -- one hour ------------------------------------------------------------------------
    def step_hour(self, h: int) -> HourRecord:
        """Run hour ``h`` of Algorithm 1 (see the module docstring); returns its record.

        Raises:
            EngineStoppedError: ``stop`` was set.
            InputError: ``h`` is not the engine's next hour.
        """
        if self.stop.is_set():
            raise EngineStoppedError(f"stopped before hour {h}")
        if h != self.next_hour:
            raise InputError(f"step_hour({h}): the engine's next hour is {self.next_hour}")
        store, run_id, case = self.store, self.run_id, self.case
        self._hour, self._seq = h, 0
        t0 = time.perf_counter()
        lap = _Laps(t0)
        telemetry, ids_alerts, cyber_part = self._read(h)
        parts = [*self._cyber_parts, cyber_part]
        cyber = self.reader.cyber(telemetry, ids_alerts)
        grid = self.reader.grid(telemetry)
        lap("read")
        est = self.estimator.estimate(grid.measurements, grid.settings, grid.open_branches)
        lap("estimate")
        self.model.set_operating_point(est, grid.settings)
        now = self.model.predict(grid.settings)
        alerts = self.rules.hour(cyber, grid, est, now.load_mw, self.unreachable)
        self.unreachable = cyber.unreachable
        n_alerts = self._store_alerts(alerts)
        loading, i_ka = self.model.branch_loading(grid.settings)
        payload = self._measurement_payload(grid, cyber, telemetry, est, now, loading)
        self._emit("measurements", finite(payload))
        verdict = None
        if self.detector is not None:
            sent_before: list[dict[str, float]] = [{} for _ in range(h)]
            for cmd in store.commands(run_id=run_id):
                if cmd.delivered and cmd.hour < h:
                    sent_before[cmd.hour][cmd.device] = cmd.value
            commanded = expected_settings(case, [*self._readings, grid], sent_before)
            row = self.evidence.row(
                estimate=est, i_ka=i_ka, grid=grid, cyber=parts, commanded=commanded
            )
            verdict = self.detector.verdict(row)
        assessment = assess_step(self._evidence(h, est, grid, cyber, loading, verdict))
        self._emit("assessment", assessment_payload(assessment))
        lap("assess")
        plan: Plan | None = None
        policy = "none"
        if not est.converged:
            msg = f"state estimation failed at hour {h}: no recommendation can be checked"
            n_alerts += self._store_alerts([alert("estimator", msg)])
            store.add_plan(run_id, h, (), _NO_EFFECT, offered=False, check=msg)  # supersedes
        else:
            prev = self.hours[-1].disturbance if self.hours else "none"
            if assessment.is_abnormal and assessment.disturbance != prev:
                reasons = "; ".join(assessment.reasons)
                msg = f"abnormal state: {assessment.disturbance} ({reasons})"
                state = alert("state", msg, claims=state_alert_claims(assessment))
                n_alerts += self._store_alerts([state])
            advice = self._rid(grid) if assessment.is_abnormal else RidAdvice(frozenset())
            lap("rid")
            free = [n for n in case.devices.names if n not in self.unreachable]
            if self.config.use_rid and advice.acting:
                free = [n for n in free if n in advice.acting]
            history = [r.unreachable for r in self.hours]
            decision = self.decider.decide(h, est.vm_pu, grid, cyber, free, history)
            lap("policy")
            policy, changes = decision.policy, dict(decision.changes)
            draft = draft_plan(
                case,
                self.model,
                grid.settings,
                changes,
                roles=advice.roles,
                sensitivity=advice.sensitivity,
            )
            c = draft.check
            plan = store.add_plan(run_id, h, draft.items, c.effect, offered=c.ok, check=c.msg)
            lap("check")
        decision_ms = (time.perf_counter() - t0) * 1e3
        if plan is not None and plan.status == "pending" and self.config.auto_apply:
            plan = store.decide_plan(plan.id, True, AUTO_OPERATOR)
        if plan is not None:
            self._wait_for_decision(plan.id)
        sent, delivered = self._apply(plan, grid)
        rec = HourRecord(
            hour=h,
            status=assessment.status,
            disturbance=assessment.disturbance,
            alerts=n_alerts,
            recommendations=0 if plan is None else len(store.plan_recommendations(plan.id)),
            commands=sent,
            delivered=delivered,
            unreachable=tuple(sorted(self.unreachable)),
            policy=policy,
            decision_ms=decision_ms,
            stage_ms=lap.stages(),
            estimate_converged=est.converged,
            flagged=est.flagged,
            max_normalized_residual=est.max_normalized_residual,
            median_normalized_residual=est.median_normalized_residual,
        )
        carry = EngineCarry(rec, self.unreachable, self.rules.memory(), self.rid.entries())
        store.finish_hour(run_id, h, carry_json(carry), last=h == HOURS - 1)
        self.hours.append(rec)
        self._cyber_parts.append(cyber_part)
        self._readings.append(grid)
        return rec

    def _read(self, h: int) -> tuple[dict[str, Telemetry], list[Alert], npt.NDArray[np.float64]]:
        """The hour's poll, IDS alerts and the cyber part of its evidence row.

        The cyber part sums up the master's transactions of the hour and the network tap's
        counts. All three come from the journal when resuming, else from the wire.
        """
        doc = self.store.journal_get(self.run_id, h, "telemetry")
        if doc is not None:
            telemetry, alerts, journaled = telemetry_of(doc)
            return telemetry, alerts, np.asarray(journaled, dtype=np.float64)
        telemetry, alerts = dict(self.wire.poll()), self.wire.drain_alerts()
        records = hour_records(self.wire.records, h)
        cyber = self.evidence.cyber_part(telemetry, records, alerts, self.wire.traffic())
        doc = telemetry_json(telemetry, alerts, [float(v) for v in cyber])
        self.store.journal_put(self.run_id, h, "telemetry", doc)
        return telemetry, alerts, cyber

    def _emit(self, kind: str, payload: Mapping[str, object]) -> None:
        """Write one of the hour's events, keyed so that a resumed hour writes it once."""
        self.store.append_event(
            self.run_id, self._hour, kind, payload, key=f"{self._hour}:{self._seq}"
        )
        self._seq += 1

    # -- pieces ----------------------------------------------------------------------------
    def _store_alerts(self, alerts: list[AlertPayload]) -> int:
        for payload in alerts:
            self._emit("alert", payload)
        return len(alerts)

    def _evidence(
        self,
        h: int,
        est: StateEstimate,
        grid: GridReading,
        cyber: CyberReading,
        loading: npt.NDArray[np.float64],
        verdict: DetectorVerdict | None,
    ) -> StepEvidence:
        names = self.model.branch_names
        opened = tuple(sorted(names[k] for k in grid.open_branches if k in names))
        return StepEvidence(
            hour=h,
            bus_numbers=tuple(int(b) for b in self.case.bus_numbers),
            vm_pu=np.asarray(est.vm_pu, dtype=float),
            branch_names=tuple(names.values()),
            loading_percent=np.nan_to_num(loading),
            converged=est.converged,
            ids_alerts=tuple((a.sid, a.msg) for a in cyber.alerts),
            device_timed_out=cyber.device_timed_out,
            device_rtt_ms=cyber.device_rtt_ms,
            unreachable_controllers=tuple(sorted(cyber.unreachable)),
            outaged_elements=opened,
            detector_probability=None if verdict is None else verdict.p_abnormal,
            detector_cause=None if verdict is None else verdict.cause,
        )

    def _rid(self, grid: GridReading) -> RidAdvice:
        advice = self.rid.advise(self.model, grid.settings, grid.open_branches, self.unreachable)
        if advice.fresh and advice.report is not None:
            self._emit("rid", finite(advice.report))
        return advice

    def _measurement_payload(
        self,
        grid: GridReading,
        cyber: CyberReading,
        telemetry: Mapping[str, Telemetry],
        est: StateEstimate,
        now: Prediction,
        loading: npt.NDArray[np.float64],
    ) -> MeasurementsPayload:
        c = self.case
        values = settings_of(c, grid.settings)
        devices: dict[str, DevicePayload] = {n: {"setting": values[n]} for n in values}
        for b, soc in zip(c.batteries, grid.soc, strict=True):
            devices[b.name]["soc"] = float(soc)
        outstations: dict[str, OutstationPayload] = {
            n: {
                "rtt_ms": float(cyber.device_rtt_ms[n])
                if np.isfinite(cyber.device_rtt_ms[n])
                else 0.0,
                "timed_out": bool(cyber.device_timed_out[n]),
                "reachable": not cyber.device_timed_out[n],
            }
            for n in c.devices.names
        }
        for n, t in telemetry.items():  # the RTUs' bus and branch rows
            if n not in outstations:
                rtt = float(t.rtt_ms) if np.isfinite(t.rtt_ms) else 0.0
                outstations[n] = {"rtt_ms": rtt, "timed_out": bool(t.timed_out),
                                  "reachable": not t.timed_out}  # fmt: skip
        branches: dict[str, BranchPayload] = {}
        monitored = {r.element for r in self.reader.scada.of_kind("branch")}
        for k, key in enumerate(self.model.branch_names):
            pct = float(loading[k]) if k < loading.size and np.isfinite(loading[k]) else None
            branches[f"{key[0]}-{key[1]}"] = {
                "in_service": (key not in grid.open_branches) if key in monitored else None,
                "loading_percent": pct,
            }
        vm = est.vm_pu
        return {
            "vm_pu": [float(v) if np.isfinite(v) else None for v in vm],
            "bus_numbers": [int(b) for b in c.bus_numbers],
            "losses_mw": float(now.losses_mw) if now.converged else 0.0,
            "devices": devices,
            "cyber": {"outstations": outstations, "links": []},
            "estimator": {
                "converged": est.converged,
                "flagged": list(est.flagged),
                "max_normalized_residual": finite(est.max_normalized_residual),
                "median_normalized_residual": finite(est.median_normalized_residual),
            },
            "branches": branches,
        }

    def _wait_for_decision(self, plan_id: int) -> None:
        deadline = time.monotonic() + self.config.decision_timeout_s
        while (
            self.store.plan(plan_id).status == "pending"
            and time.monotonic() < deadline
            and not self.stop.is_set()
        ):
            time.sleep(0.2)

    def _apply(
        self, plan: Plan | None, grid: GridReading
    ) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Send an approved plan exactly once (see the module docstring); (sent, delivered)."""
        if plan is None:
            return (), ()
        store = self.store
        plan = store.plan(plan.id)
        leftover = [c for c in store.open_intents(self.run_id) if c.plan_id == plan.id]
        if plan.status == "approved" and not leftover:
            recs = [r for r in store.plan_recommendations(plan.id) if r.status == "approved"]
            check = check_plan(
                self.case, self.model, grid.settings, {r.device: r.value for r in recs}
            )
            if not store.plan_checked(plan.id, check.ok, check.msg).status == "approved":
                return (), ()
            store.command_intents(plan.id, [r.id for r in recs])
        cmds = [c for c in store.commands(run_id=self.run_id) if c.plan_id == plan.id]
        fresh = [c for c in cmds if c.state == "intent" and c not in leftover]
        resend = self._reconcile(leftover)
        outcomes = (
            self.wire.send({c.device: c.value for c in fresh + resend}) if fresh or resend else {}
        )
        for c in fresh + resend:
            o = outcomes.get(c.device)
            ok = bool(o is not None and o.delivered)
            timed_out = o is None or o.timed_out
            rtt = None if timed_out or o is None else float(o.rtt_ms)
            store.command_outcome(c.id, "delivered" if ok else "lost", rtt, resent=c in resend)
        return self._outcomes(plan.id)

    def _reconcile(self, intents: list[CommandRecord]) -> list[CommandRecord]:
        """Read back the devices of intents left without an outcome; return those to re-send."""
        if not intents:
            return []
        logger.warning(
            "run %d hour %d: %d command(s) of unknown outcome; reading the devices back",
            self.run_id,
            self._hour,
            len(intents),
        )
        grid = self.reader.grid(self.wire.poll())
        reported = settings_of(self.case, grid.settings)
        soc = dict(zip((b.name for b in self.case.batteries), grid.soc, strict=True))
        resend = []
        for c in intents:
            if c.device in grid.stale:
                resend.append(c)
                continue
            want = [c.value]
            if c.device in self._limits:  # the battery's own controller limits it by SoC
                want.append(project_power_mw(self._limits[c.device], soc[c.device], c.value))
            if any(_same_setting(reported[c.device], w) for w in want):
                self.store.command_outcome(c.id, "reconciled", None)
            else:
                resend.append(c)
        return resend

    def _outcomes(self, plan_id: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """The plan's commands as sent: (devices, delivered); lost ones mark unreachable."""
        cmds = [c for c in self.store.commands(run_id=self.run_id) if c.plan_id == plan_id]
        lost = set()
        for c in cmds:
            if c.delivered:
                self.rules.commanded(c.device, c.value)
            elif c.state == "lost" and c.rtt_ms is None:
                lost.add(c.device)
        self.unreachable = self.unreachable | frozenset(lost)
        return tuple(c.device for c in cmds), tuple(c.device for c in cmds if c.delivered)


def _same_setting(reported: float, value: float) -> bool:
    """Whether a read-back setting is ``value``.

    DNP3 carries analogs as 32-bit floats (about 7 digits), and a battery set-point is
    settled to 0.1 kW (:data:`_READBACK_TOL_MW`).
    """
    return abs(reported - value) <= max(_READBACK_TOL_MW, 1e-6 * abs(value))


#: A battery set-point read back within this of the commanded one holds it, MW (far below
#: any step the planner takes; above what a 32-bit float or a full battery's 0 can blur).
_READBACK_TOL_MW = 1e-4
#: The effect recorded with an hour that had no plan to check.
_NO_EFFECT = PredictedEffect((), (), math.nan, math.nan, 0, 0)

__all__ = [
    "AUTO_OPERATOR",
    "Detector",
    "EngineConfig",
    "EngineStoppedError",
    "HourRecord",
    "ResponseEngine",
]
