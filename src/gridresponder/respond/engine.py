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
3. **Data fusion**: the fused row (estimated state + RTT) scored by the detector, if one was
   handed in (it is trained outside the engine, on training days).
4. **State evaluation** (:func:`gridresponder.assess.assess_step`) on the estimate and the
   master's cyber view: the devices it could not reach are *inferred* from its own timeouts.
5. **Alerts and RID**: the hour's alerts (:mod:`gridresponder.respond.alerts`); if abnormal,
   an alert for a new abnormal state and RID at the estimated operating point without the
   unreachable devices (cached per topology and reachability).
   **Policy**, every hour the estimate converged: the greedy planner on the engine's own model
   (:mod:`gridresponder.respond.plan`), over the reachable devices (RID's acting ones with
   ``use_rid``); it proposes nothing when nothing improves.
6. **Recommend**: one command per device that changes, each checked by the model; a command
   predicted to worsen the violations is held back.
7. **HMI**: recommendations wait for approval (or ``auto_apply``); every event is stored.
8. **Apply** the approved commands over DNP3 (DIRECT_OPERATE with the master's retries); a
   command that times out marks its device unreachable until a poll answers again.

Retry policy: an unreachable device is never commanded; every hour's poll probes it again, and
the first poll it answers makes it commandable again. A command can still be lost when the
DoS began between the hour's poll and the command, or when a flood let that poll through.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from gridresponder.assess import StepEvidence, assess_step
from gridresponder.cases import Case, load_case
from gridresponder.cases.calendar import HOURS
from gridresponder.respond.alerts import AlertRules, LoadStepRule, alert, state_alert_claims
from gridresponder.respond.estimation import StateEstimate, StateEstimator
from gridresponder.respond.model import GridModel, Prediction
from gridresponder.respond.payloads import (
    AlertPayload,
    CommandPayload,
    DevicePayload,
    MeasurementsPayload,
    OutstationPayload,
    assessment_payload,
    finite,
)
from gridresponder.respond.plan import GreedyPlanner, Proposal, propose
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

logger = logging.getLogger(__name__)


class Detector(Protocol):
    """A fitted online detector (trained outside the engine)."""

    def probability(
        self,
        vm_pu: npt.NDArray[np.float64],
        va_degree: npt.NDArray[np.float64],
        i_ka: npt.NDArray[np.float64],
        rtt_ms: float,
        timed_out: bool,
    ) -> float:
        """Probability that the hour is abnormal, from the fused row."""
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


class EngineStoppedError(Exception):
    """The engine was asked to stop before the day was over."""


@dataclass(frozen=True, slots=True)
class HourRecord:
    """What one hour of the engine did (the CLI's live view and the run's totals)."""

    hour: int
    status: str
    disturbance: str
    alerts: int
    recommendations: int
    commands: tuple[str, ...]
    delivered: tuple[str, ...]
    unreachable: tuple[str, ...]
    policy: str
    decision_ms: float
    estimate_converged: bool
    flagged: tuple[str, ...]
    max_normalized_residual: float
    median_normalized_residual: float

    def entry(self) -> dict[str, Any]:
        """The timeline row of the report and the CLI."""
        return {
            "hour": self.hour,
            "status": self.status,
            "disturbance": self.disturbance,
            "alerts": self.alerts,
            "commands": ", ".join(self.delivered) or "-",
            "recommendations": self.recommendations,
        }


class ResponseEngine:
    """The control centre over one day.

    Args:
        config: the engine's settings.
        store: the event store (shared with the HMI).
        wire: the DNP3 master's side of the SCADA network.
        detector: a fitted online detector, or None.
        stop: when set, the engine stops at the next hour (:class:`EngineStoppedError`).
    """

    def __init__(
        self,
        config: EngineConfig,
        store: EventStore,
        wire: MasterWire,
        *,
        detector: Detector | None = None,
        stop: threading.Event | None = None,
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
        self.planner = GreedyPlanner(self.case, self.model)
        self.rid = RidAdvisor(self.case)
        self.rules = AlertRules(
            self.case,
            self.model.branch_names,
            LoadStepRule(config.load_step_fraction, config.load_step_min_mw),
        )
        self.run_id = store.start_run(config.case, config.label)
        self.unreachable: frozenset[str] = frozenset()
        self.hours: list[HourRecord] = []

    # -- one hour ------------------------------------------------------------------------
    def step_hour(self, h: int) -> HourRecord:
        """Run hour ``h`` of Algorithm 1 (see the module docstring); returns its record.

        Raises:
            EngineStoppedError: ``stop`` was set.
        """
        if self.stop.is_set():
            raise EngineStoppedError(f"stopped before hour {h}")
        store, run_id, case = self.store, self.run_id, self.case
        t0 = time.perf_counter()
        telemetry = self.wire.poll()
        cyber = self.reader.cyber(telemetry, self.wire.drain_alerts())
        grid = self.reader.grid(telemetry)
        est = self.estimator.estimate(grid.measurements, grid.settings, grid.open_branches)
        self.model.set_operating_point(est, grid.settings)
        now = self.model.predict(grid.settings)
        alerts = self.rules.hour(cyber, grid, est, now.load_mw, self.unreachable)
        self.unreachable = cyber.unreachable
        n_alerts = self._store_alerts(h, alerts)
        loading, i_ka = self.model.branch_loading(grid.settings)
        payload = self._measurement_payload(grid, cyber, est, now)
        store.append_event(run_id, h, "measurements", finite(payload))
        prob = None
        if self.detector is not None and est.converged:
            prob = self.detector.probability(
                est.vm_pu, est.va_degree, i_ka, cyber.rtt_ms, cyber.timed_out
            )
        assessment = assess_step(self._evidence(h, est, grid, cyber, loading, prob))
        store.append_event(run_id, h, "assessment", assessment_payload(assessment))
        proposals: list[Proposal] = []
        policy = "none"
        if not est.converged:
            msg = f"state estimation failed at hour {h}: no recommendation can be checked"
            n_alerts += self._store_alerts(h, [alert("estimator", msg)])
        else:
            prev = self.hours[-1].disturbance if self.hours else "none"
            if assessment.is_abnormal and assessment.disturbance != prev:
                reasons = "; ".join(assessment.reasons)
                msg = f"abnormal state: {assessment.disturbance} ({reasons})"
                state = alert("state", msg, claims=state_alert_claims(assessment))
                n_alerts += self._store_alerts(h, [state])
            advice = self._rid(h, grid) if assessment.is_abnormal else RidAdvice(frozenset())
            free = [n for n in case.devices.names if n not in self.unreachable]
            if self.config.use_rid and advice.acting:
                free = [n for n in free if n in advice.acting]
            policy = self.planner.name
            changes = self.planner.plan(grid.settings, grid.soc, free)
            proposals = propose(
                case,
                self.model,
                grid.settings,
                changes,
                roles=advice.roles,
                sensitivity=advice.sensitivity,
            )
        decision_ms = (time.perf_counter() - t0) * 1e3
        self._record(h, proposals)
        self._wait_for_decisions()
        sent, delivered = self._apply(h)
        rec = HourRecord(
            hour=h,
            status=assessment.status,
            disturbance=assessment.disturbance,
            alerts=n_alerts,
            recommendations=len(proposals),
            commands=sent,
            delivered=delivered,
            unreachable=tuple(sorted(self.unreachable)),
            policy=policy,
            decision_ms=decision_ms,
            estimate_converged=est.converged,
            flagged=est.flagged,
            max_normalized_residual=est.max_normalized_residual,
            median_normalized_residual=est.median_normalized_residual,
        )
        self.hours.append(rec)
        store.update_run(run_id, hour=h + 1)
        if h == HOURS - 1:
            store.update_run(run_id, status="finished", hour=HOURS)
        return rec

    # -- pieces ----------------------------------------------------------------------------
    def _store_alerts(self, h: int, alerts: list[AlertPayload]) -> int:
        for payload in alerts:
            self.store.append_event(self.run_id, h, "alert", payload)
        return len(alerts)

    def _evidence(
        self,
        h: int,
        est: StateEstimate,
        grid: GridReading,
        cyber: CyberReading,
        loading: npt.NDArray[np.float64],
        prob: float | None,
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
            detector_probability=prob,
        )

    def _rid(self, h: int, grid: GridReading) -> RidAdvice:
        advice = self.rid.advise(self.model, grid.settings, grid.open_branches, self.unreachable)
        if advice.fresh and advice.report is not None:
            self.store.append_event(self.run_id, h, "rid", finite(advice.report))
        return advice

    def _measurement_payload(
        self, grid: GridReading, cyber: CyberReading, est: StateEstimate, now: Prediction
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
        vm = est.vm_pu
        return {
            "vm_pu": [float(v) if np.isfinite(v) else 0.0 for v in vm],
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
        }

    def _record(self, h: int, proposals: list[Proposal]) -> None:
        for p in proposals:
            rid = self.store.add_recommendation(
                self.run_id,
                h,
                p.device,
                p.value,
                p.description,
                p.effect,
                p.why,
                held_back=p.held_back,
                held_reason=p.held_reason,
            )
            if self.config.auto_apply and not p.held_back:
                self.store.decide(rid, True, "auto-apply", "")

    def _wait_for_decisions(self) -> None:
        deadline = time.monotonic() + self.config.decision_timeout_s
        while (
            self.store.pending(self.run_id)
            and time.monotonic() < deadline
            and not self.stop.is_set()
        ):
            time.sleep(0.2)

    def _apply(self, h: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
        approved = [
            r
            for r in self.store.approved_unapplied(self.run_id)
            if r.device not in self.unreachable
        ]
        if not approved:
            return (), ()
        for r in approved:
            cmd: CommandPayload = {"rec_id": r.id, "device": r.device, "value": r.value}
            self.store.append_event(self.run_id, h, "command", cmd)
        outcomes = self.wire.send({r.device: r.value for r in approved})
        delivered = []
        lost = set()
        for r in approved:
            o = outcomes.get(r.device)
            ok = bool(o is not None and o.delivered)
            rtt = float(o.rtt_ms) if o is not None else None
            self.store.mark_applied(r.id, ok, rtt)
            if ok:
                delivered.append(r.device)
                self.rules.commanded(r.device, r.value)
            elif o is None or o.timed_out:
                lost.add(r.device)
        self.unreachable = self.unreachable | frozenset(lost)
        return tuple(r.device for r in approved), tuple(delivered)


__all__ = ["Detector", "EngineConfig", "EngineStoppedError", "HourRecord", "ResponseEngine"]
