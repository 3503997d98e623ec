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
               "links": [{"src": "master", "dst": "battery1", "up": false}, ...]}}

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

``recommendation``, ``approval`` and ``delivery`` are written by the store itself, in the same
transaction as the row they announce (:meth:`EventStore.add_recommendation` →
``{"rec_id", "device", "value", "status"}``; :meth:`EventStore.decide` →
``{"rec_id", "approved", "operator", "reason"}``; :meth:`EventStore.mark_applied` →
``{"rec_id", "command_id", "device", "value", "delivered", "rtt_ms"}``). ``command`` is the
engine's note that it is sending one (``{"rec_id", "device", "value"}``); ``report`` and
``error`` are free JSON objects (``error`` should carry ``"msg"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from gridresponder.errors import GridResponderError

EventKind = Literal[
    "measurements",
    "alert",
    "assessment",
    "rid",
    "recommendation",
    "approval",
    "command",
    "delivery",
    "report",
    "error",
]
EVENT_KINDS: tuple[str, ...] = get_args(EventKind)
RecStatus = Literal["pending", "approved", "rejected", "applied", "held"]
REC_STATUSES: tuple[str, ...] = get_args(RecStatus)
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
        current_hour: the hour the engine is at (-1 before the first).
    """

    id: int
    case: str
    scenario: str
    started: float
    status: str
    current_hour: int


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
        effect: the predicted effect.
        why: the RID explanation.
        held_back: the engine held it back (not offered for approval).
        held_reason: why it was held back.
        status: ``pending``, ``approved``, ``rejected``, ``applied`` or ``held``.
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
    held_back: bool
    held_reason: str
    status: str
    operator: str | None
    decided_at: float | None
    reason: str
    created: float


@dataclass(frozen=True, slots=True)
class CommandRecord:
    """A command sent through DNP3 for an approved recommendation.

    Attributes:
        id: command id.
        rec_id: the recommendation.
        device: device commanded.
        value: setpoint sent.
        delivered: the outstation confirmed it.
        rtt_ms: round-trip time of the command (None if it timed out).
        ts: UNIX time.
    """

    id: int
    rec_id: int
    device: str
    value: float
    delivered: bool
    rtt_ms: float | None
    ts: float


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
