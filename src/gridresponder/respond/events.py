"""Typed records of the event store and the payload formats the engine writes.

The response engine (Algorithm 1, ``gridresponder run``) persists everything it does, hour
by hour, as *events* of a *run*; the HMI only reads them (and writes operator decisions).
Records handed between the store and its users are frozen dataclasses.

Payload formats (``Event.payload``, JSON objects; extra keys are allowed and kept):

``measurements`` — what data fusion saw this hour (``payloads.MeasurementsPayload``: the
*estimated* voltages, the settings the devices report, the master's view of each outstation,
and an ``estimator`` block with ``converged``, ``flagged`` and the normalized residuals)::

    {"vm_pu": [1.01, 0.94, ...],          # per bus, same order as bus_numbers
     "bus_numbers": [1, 2, ...],          # 1-based bus numbers
     "losses_mw": 4.3,
     "devices": {"battery1": {"bus": 5, "p_mw": 0.0, "q_mvar": 10.0, ...}, ...},
     "cyber": {"outstations": {"battery1": {"rtt_ms": 150.2, "timed_out": true,
                                            "reachable": false}, ...},
               "links": [{"src": "master", "dst": "battery1", "up": false}, ...]},
     "branches": {"line-4": {"in_service": true, "loading_percent": 61.2}, ...}}

  ``cyber.outstations`` has every device of the SCADA spec (the RTUs' ``Bus 7`` and
  ``Line 4-5`` rows too); ``branches`` is keyed ``line-<index>`` / ``trafo-<index>``
  (pandapower indices; parallel lines differ) with the breaker state the telemetry reports
  (null where no RTU reports that breaker) and the loading of the engine's model at the
  estimate (null when it diverged); ``vm_pu`` is null at a bus the estimate could not solve.

``alert`` — one alert (``payloads.AlertPayload``)::

    {"source": "ids" | "master" | "estimator" | "scada" | "state", "sid": 1000001,
     "msg": "Battery 1 unreachable: its outstation did not answer",
     "priority": 1}                       # 1 = most severe

  ``master``: a device whose outstation stopped answering; ``estimator``: a measurement the
  state estimator rejected as bad data; ``scada``: a breaker that reports open, a device
  setting nobody in the control centre commanded; ``state``: a new abnormal state.

``assessment`` — the state-evaluation verdict (cf. ``assess.StateAssessment``)::

    {"normal": false, "disturbance": "cyber_physical",
     "violated_buses": [[6, 0.93], ...], "overloaded_branches": [["line 4-5", 104.0], ...],
     "unreachable": ["battery1"], "controllability_lost": false,
     "reasons": ["IDS alert 1000001 x12", ...]}

``rid`` — RID roles and control-support groups::

    {"essential": ["tap1"], "critical": ["cap1"], "redundant": ["battery1"],
     "groups": [["tap1", "cap1"], ...], ...}   # e.g. "rank", "sensitivity"

``plan``, ``recommendation``, ``approval``, ``command`` and ``delivery`` are written by the
store itself, in the same transaction as the row they announce:
:meth:`~.store_plans.PlansMixin.add_plan` → ``plan`` ``{"plan_id", "status", "devices",
"msg"}`` and one ``recommendation`` ``{"rec_id", "plan_id", "device", "value", "status"}`` per
command (and ``plan`` ``{"plan_id", "status": "superseded", "msg"}`` for each earlier plan it
supersedes); :meth:`~.store_plans.PlansMixin.decide_plan` → ``approval`` ``{"plan_id",
"approved", "operator", "reason", "dropped"}``; :meth:`~.store_plans.PlansMixin.plan_checked`
→ ``plan`` ``{"plan_id", "status": "check_failed", "msg"}`` when the engine's re-check before
sending fails; :meth:`~.store_outbox.OutboxMixin.command_intents` → ``command`` ``{"rec_id",
"device", "value", "key"}`` (the intent, before the frame is sent);
:meth:`~.store_outbox.OutboxMixin.command_outcome` → ``delivery`` ``{"rec_id",
"command_id", "device", "value", "delivered", "state", "rtt_ms"}``. ``report`` and ``error``
are free JSON objects (``error`` should carry ``"msg"``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from gridresponder.errors import GridResponderError

EventKind = Literal[
    "measurements",
    "alert",
    "assessment",
    "rid",
    "plan",
    "recommendation",
    "approval",
    "command",
    "delivery",
    "report",
    "error",
]
EVENT_KINDS: tuple[str, ...] = get_args(EventKind)
RecStatus = Literal[
    "pending", "approved", "rejected", "dropped", "superseded", "applied", "failed", "held"
]
REC_STATUSES: tuple[str, ...] = get_args(RecStatus)
PlanStatus = Literal[
    "pending", "approved", "rejected", "superseded", "applied", "check_failed", "held"
]
PLAN_STATUSES: tuple[str, ...] = get_args(PlanStatus)
#: States of a command in the outbox: written before the send (``intent``), then its outcome.
CommandState = Literal["intent", "delivered", "lost", "reconciled"]
COMMAND_STATES: tuple[str, ...] = get_args(CommandState)
RUN_STATUSES: tuple[str, ...] = ("running", "finished", "failed", "aborted")


class StoreError(GridResponderError):
    """The event store cannot do what was asked (corrupt file, newer schema...)."""


class NotFoundError(StoreError, LookupError):
    """A run, recommendation or user does not exist."""


class DecisionConflictError(StoreError):
    """A recommendation was already decided differently (or cannot be decided)."""


@dataclass(frozen=True, slots=True)
class RunInfo:
    """One run of the response engine over a day.

    Attributes:
        id: run id.
        case: case name (``wscc9``, ``ieee24``...).
        scenario: scenario name (``normal``, ``dos-battery1``...).
        started: UNIX time the run started.
        status: ``running``, ``finished``, ``failed`` or ``aborted``.
        current_hour: the first hour not finished yet (0 before the first, 24 when done).
        identity: what the run is (None for a run started without one).
    """

    id: int
    case: str
    scenario: str
    started: float
    status: str
    current_hour: int
    identity: RunIdentity | None = None


@dataclass(frozen=True, slots=True)
class Event:
    """One persisted event (see the module docstring for the payloads).

    Attributes:
        id: global, increasing event id (the SSE cursor).
        run_id: run it belongs to.
        hour: hour of the day it refers to.
        kind: one of :data:`EVENT_KINDS`.
        payload: the JSON object.
        ts: UNIX time it was written.
    """

    id: int
    run_id: int
    hour: int
    kind: str
    payload: dict[str, Any]
    ts: float


@dataclass(frozen=True, slots=True)
class PredictedEffect:
    """The power-flow check of a command's predicted effect.

    Attributes:
        vm_before: bus voltages (pu) now, in ``bus_numbers`` order.
        vm_after: bus voltages (pu) predicted after the command.
        losses_before_mw: active losses now.
        losses_after_mw: active losses predicted after the command.
        violations_before: buses outside the voltage band now.
        violations_after: buses outside the band predicted after the command.
        bus_numbers: 1-based bus numbers (empty: 1..n).
    """

    vm_before: tuple[float, ...]
    vm_after: tuple[float, ...]
    losses_before_mw: float
    losses_after_mw: float
    violations_before: int
    violations_after: int
    bus_numbers: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class Why:
    """Why a device was chosen.

    Attributes:
        rid_role: the device's RID role (``essential``, ``critical``, ``redundant``).
        sensitivity: the device's RID sensitivity (e.g. dV/dQ norm).
    """

    rid_role: str
    sensitivity: float


@dataclass(frozen=True, slots=True)
class Recommendation:
    """A recommended command and the operator's decision on it.

    Attributes:
        id: recommendation id.
        run_id: run.
        hour: hour it was recommended.
        device: the device to command.
        value: the setpoint (tap position, shunt step, storage Q...).
        description: one human-readable line.
        effect: the predicted effect of this command alone.
        why: the RID explanation.
        plan_id: the hour's plan it belongs to.
        status: its plan's decision as it applies to this command (:data:`REC_STATUSES`):
            ``pending``; ``approved`` / ``rejected`` with the plan; ``dropped`` by the
            operator from an approved plan; ``superseded`` with the plan; ``applied`` (its
            command was delivered) or ``failed`` (not delivered); ``held`` (its plan failed a
            check and nothing was sent).
        operator: who decided (None while pending).
        decided_at: UNIX time of the decision.
        reason: the operator's reason.
        created: UNIX time it was recommended.
    """

    id: int
    run_id: int
    hour: int
    device: str
    value: float
    description: str
    effect: PredictedEffect
    why: Why
    plan_id: int
    status: str
    operator: str | None
    decided_at: float | None
    reason: str
    created: float


@dataclass(frozen=True, slots=True)
class PlanItem:
    """One command of a plan, as the engine hands it to the store.

    Attributes:
        device: the device to command.
        value: capacitor 0/1, tap position, or battery set-point in MW.
        description: one line for the operator.
        effect: the predicted effect of this command alone.
        why: the RID explanation.
    """

    device: str
    value: float
    description: str
    effect: PredictedEffect
    why: Why


@dataclass(frozen=True, slots=True)
class Plan:
    """One hour's recommendations as a whole: at most one command per device.

    The engine checks the whole plan by a power flow on its estimated state before offering it
    (a plan predicted to worsen the band excess is ``held``, never offered), and re-checks
    what the operator approved (less any dropped commands) on the current state before
    sending it (a failed re-check is ``check_failed`` and nothing is sent). A new hour's plan
    supersedes the previous one if that is still undecided or unsent.

    Attributes:
        id: plan id.
        run_id: run.
        hour: hour it was made.
        status: one of :data:`PLAN_STATUSES`.
        effect: the predicted effect of the whole plan.
        check: the last check's verdict, one line ("" before any).
        operator: who decided (None while pending).
        decided_at: UNIX time of the decision.
        reason: the operator's reason (a rejection or a drop needs one).
        dropped: ids of the recommendations the operator dropped from it.
        created: UNIX time it was made.
    """

    id: int
    run_id: int
    hour: int
    status: str
    effect: PredictedEffect
    check: str
    operator: str | None
    decided_at: float | None
    reason: str
    dropped: tuple[int, ...]
    created: float


@dataclass(frozen=True, slots=True)
class RunIdentity:
    """What makes a run the run it is (a resumed run must have the same).

    Attributes:
        case: case name.
        scenario: the scenario's name (what the operator reads).
        scenario_sha256: hash of the scenario's content (not of its path).
        day: day of the year.
        seed: the plant's seed.
        config_sha256: hash of the engine's and the run's settings.
        settings: those settings as a JSON object (to name the ones that differ).
    """

    case: str
    scenario: str
    scenario_sha256: str
    day: int
    seed: int
    config_sha256: str
    settings: str = "{}"

    def differences(self, stored: RunIdentity) -> list[str]:
        """``"field: given, stored"`` for every field of ``self`` that differs from ``stored``."""
        out = []
        for k in ("case", "scenario", "scenario_sha256", "day", "seed"):
            mine, theirs = getattr(self, k), getattr(stored, k)
            if mine != theirs:
                what = "content" if k == "scenario_sha256" else k
                shown = ("changed", "") if k == "scenario_sha256" else (repr(mine), repr(theirs))
                out.append(
                    f"scenario {what} differs" if k == "scenario_sha256"
                    else f"{what}: {shown[0]} given, {shown[1]} stored"
                )  # fmt: skip
        if self.config_sha256 != stored.config_sha256:
            a, b = json.loads(self.settings), json.loads(stored.settings)
            keys = sorted(k for k in {*a, *b} if a.get(k) != b.get(k))
            out += [f"{k}: {a.get(k)!r} given, {b.get(k)!r} stored" for k in keys] or [
                "settings differ"
            ]
        return out


@dataclass(frozen=True, slots=True)
class CommandRecord:
    """A command in the outbox: written before it is sent, its outcome after.

    Attributes:
        id: command id.
        rec_id: the recommendation.
        plan_id: its plan.
        run_id: run.
        hour: hour it was sent.
        device: device commanded.
        value: setpoint sent.
        key: idempotency key (``run:hour:device``); one command per key, ever.
        state: ``intent`` (written, outcome unknown), ``delivered`` (the outstation
            confirmed it), ``lost`` (not confirmed), ``reconciled`` (after a crash, the
            device's read-back state showed it had been applied; not re-sent).
        rtt_ms: round-trip time of the command (None if it timed out or was reconciled).
        attempts: how many times its frame was sent (1, or 2 when a crash left the device
            not at the value and it was re-sent).
        ts: UNIX time the intent was written.
    """

    id: int
    rec_id: int
    plan_id: int
    run_id: int
    hour: int
    device: str
    value: float
    key: str
    state: str
    rtt_ms: float | None
    attempts: int
    ts: float

    @property
    def delivered(self) -> bool:
        """The device holds the value (confirmed or reconciled)."""
        return self.state in ("delivered", "reconciled")


@dataclass(frozen=True, slots=True)
class FeedbackRow:
    """One rejection, kept to refine the RL policy (paper Section III-E).

    Attributes:
        id: row id.
        rec_id: the rejected recommendation.
        run_id: run.
        hour: hour.
        state: the state vector the policy saw (JSON object).
        action: the recommended action (JSON object).
        reason: the operator's reason.
        operator: who rejected it.
        ts: UNIX time.
    """

    id: int
    rec_id: int
    run_id: int
    hour: int
    state: dict[str, Any]
    action: dict[str, Any]
    reason: str
    operator: str
    ts: float


@dataclass(frozen=True, slots=True)
class SessionInfo:
    """A logged-in operator session.

    Attributes:
        user: user name.
        csrf: the session's CSRF token.
        expires: UNIX time it expires.
    """

    user: str
    csrf: str = field(repr=False)
    expires: float
