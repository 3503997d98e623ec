"""What the engine keeps in its journal to resume an hour exactly as it would have run it.

Two records per hour (:meth:`~gridresponder.respond.store.EventStore.journal_put`):

* ``telemetry``: the hour's poll, IDS alerts and the cyber part of its evidence row (the
  master's transactions and the network tap, :mod:`gridresponder.respond.evidence`) as they
  arrived (:func:`telemetry_json`). A
  resumed hour works from these, never from a second poll, so it recomputes the same
  estimate, alerts and plan, and its idempotent writes find them already stored.
* ``carry``: what the engine carries to the next hour (:class:`EngineCarry`): the hour's
  record, the devices it found unreachable, the alert rules' memory and RID's cache.

JSON has no NaN or infinity: a non-finite float is stored as the string ``"nan"``, ``"inf"``
or ``"-inf"`` and read back as the float.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from gridresponder.cyber.channel import Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.errors import InputError
from gridresponder.respond.alerts import RulesMemory
from gridresponder.respond.payloads import finite
from gridresponder.respond.rid_advice import RidAdvice, SituationKey


@dataclass(frozen=True, slots=True)
class HourRecord:
    """What one hour of the engine did (the CLI's live view and the run's totals).

    ``stage_ms``: ``(stage, ms)`` of the decision in order: ``read`` (poll to readings),
    ``estimate`` (WLS), ``assess`` (model, alert rules, detector, state evaluation), ``rid``,
    ``policy`` and ``check`` (the last three only when the estimate converged, and then they
    add up to ``decision_ms``).
    """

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
    stage_ms: tuple[tuple[str, float], ...] = ()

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


@dataclass(frozen=True, slots=True)
class EngineCarry:
    """The engine's state at the end of an hour.

    Attributes:
        record: the hour's record.
        unreachable: devices the master found unreachable (polls and commands).
        rules: the alert rules' memory.
        rid: RID's cached situations.
    """

    record: HourRecord
    unreachable: frozenset[str]
    rules: RulesMemory
    rid: tuple[tuple[SituationKey, RidAdvice], ...]


def num(x: float) -> float | str:
    """A float for JSON: finite as it is, else ``"nan"``, ``"inf"`` or ``"-inf"``."""
    return x if math.isfinite(x) else str(x)


def unnum(x: float | str | None) -> float:
    """The float :func:`num` wrote (None reads as NaN)."""
    return math.nan if x is None else float(x)


def telemetry_json(
    telemetry: Mapping[str, Telemetry], alerts: list[Alert], cyber: list[float]
) -> dict[str, Any]:
    """The hour's poll, IDS alerts and the cyber part of its evidence row as a JSON object."""
    return {
        "cyber": [num(v) for v in cyber],
        "telemetry": {
            name: {
                "values": {k: num(float(v)) for k, v in t.values.items()},
                "age_s": num(float(t.age_s)),
                "rtt_ms": num(float(t.rtt_ms)),
                "timed_out": bool(t.timed_out),
            }
            for name, t in telemetry.items()
        },
        "alerts": [asdict(a) for a in alerts],
    }


def telemetry_of(
    doc: Mapping[str, Any],
) -> tuple[dict[str, Telemetry], list[Alert], list[float]]:
    """The poll, alerts and cyber evidence :func:`telemetry_json` wrote.

    Raises:
        InputError: a journal entry without the cyber evidence (written by an older version:
            that run cannot be resumed by this one).
    """
    if "cyber" not in doc:
        msg = "journaled poll has no cyber evidence: resume it with the version that wrote it"
        raise InputError(msg)
    tel = {
        name: Telemetry(
            name,
            {k: unnum(v) for k, v in t["values"].items()},
            unnum(t["age_s"]),
            unnum(t["rtt_ms"]),
            bool(t["timed_out"]),
        )
        for name, t in doc["telemetry"].items()
    }
    return tel, [Alert(**a) for a in doc["alerts"]], [unnum(v) for v in doc["cyber"]]


def _advice_json(key: SituationKey, advice: RidAdvice) -> dict[str, Any]:
    return {
        "open": sorted([e, int(i)] for e, i in key[0]),
        "unreachable": sorted(key[1]),
        "acting": sorted(advice.acting),
        "roles": dict(advice.roles),
        "sensitivity": {k: num(float(v)) for k, v in advice.sensitivity.items()},
        "report": None if advice.report is None else finite(advice.report),
    }


def _advice_of(doc: Mapping[str, Any]) -> tuple[SituationKey, RidAdvice]:
    key: SituationKey = (
        frozenset((str(e), int(i)) for e, i in doc["open"]),
        frozenset(doc["unreachable"]),
    )
    advice = RidAdvice(
        frozenset(doc["acting"]),
        dict(doc["roles"]),
        {k: unnum(v) for k, v in doc["sensitivity"].items()},
        doc["report"],
        fresh=False,
    )
    return key, advice


def carry_json(carry: EngineCarry) -> dict[str, Any]:
    """``carry`` as a JSON object."""
    rec = asdict(carry.record)
    for k in ("decision_ms", "max_normalized_residual", "median_normalized_residual"):
        rec[k] = num(rec[k])
    rec["stage_ms"] = [[k, num(v)] for k, v in carry.record.stage_ms]
    mem = carry.rules
    return {
        "record": rec,
        "unreachable": sorted(carry.unreachable),
        "rules": {
            "open_branches": [[e, int(i)] for e, i in mem.open_branches],
            "expected": [[d, num(v)] for d, v in mem.expected],
            "bus_p_mw": None if mem.bus_p_mw is None else [num(x) for x in mem.bus_p_mw],
            "load_mw": num(mem.load_mw),
        },
        "rid": [_advice_json(k, a) for k, a in carry.rid],
    }


def carry_of(doc: Mapping[str, Any]) -> EngineCarry:
    """The carry :func:`carry_json` wrote."""
    r = dict(doc["record"])
    for k in ("decision_ms", "max_normalized_residual", "median_normalized_residual"):
        r[k] = unnum(r[k])
    for k in ("commands", "delivered", "unreachable", "flagged"):
        r[k] = tuple(r[k])
    r["stage_ms"] = tuple((str(k), float(unnum(v))) for k, v in r.get("stage_ms", ()))
    m = doc["rules"]
    rules = RulesMemory(
        tuple((str(e), int(i)) for e, i in m["open_branches"]),
        tuple((str(d), unnum(v)) for d, v in m["expected"]),
        None if m["bus_p_mw"] is None else tuple(unnum(x) for x in m["bus_p_mw"]),
        unnum(m["load_mw"]),
    )
    return EngineCarry(
        HourRecord(**r),
        frozenset(doc["unreachable"]),
        rules,
        tuple(_advice_of(a) for a in doc["rid"]),
    )


__all__ = [
    "EngineCarry",
    "HourRecord",
    "carry_json",
    "carry_of",
    "num",
    "telemetry_json",
    "telemetry_of",
    "unnum",
]
