"""Latency of the response engine: per-hour decision time (data in → recommendation out).

The decision time of an hour is what the engine measures itself: from reading the hour's data
(measurements, IDS alerts) through fusion, state evaluation, RID, the policy and the checked
recommendations. No training is timed (the detector is fitted before the day starts). An hour
whose RID misses its cache (a new topology or reachability: a pandapower solve) is reported
separately; the day's median and p95 are over the other hours. The state estimator runs
every hour and is included.

``decide_ms_median`` is the part after the state is known (assess + RID + policy + check,
summed per hour): what the policy choice changes, reported apart from reading the wire and
estimating the state.
"""

from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gridresponder.respond.store import EventStore
from gridresponder.sim.run import RunConfig, run_day
from gridresponder.sim.score import policy_counts

#: The latency target of the engine's median decision time, ms.
TARGET_MEDIAN_MS = 50.0

#: The stages after the state estimate (``decide_ms_median``).
DECIDE_STAGES = ("assess", "rid", "policy", "check")


@dataclass(frozen=True, slots=True)
class RespondBench:
    """Decision-time figures of one day.

    Attributes:
        case: case name.
        scenario: scenario name.
        hours: hours timed.
        decision_ms_median: median decision time over the hours without a RID cache miss, ms.
        decision_ms_p95: 95th percentile of the same, ms.
        decision_ms_max: maximum of the same, ms.
        first_rid_ms: decision time of the first hour with a RID call (cache miss), ms.
        rid_calls: RID cache misses over the day.
        rid_hours: hours whose decision included a RID cache miss.
        decision_ms_by_hour: every hour's decision time, ms (RID misses included).
        stage_ms_median: per stage of the decision (``read``, ``estimate``, ``assess``, ``rid``,
            ``policy``, ``check``), its median over the hours without a RID cache miss that
            ran it, ms.
        decide_ms_median: median over the same hours of assess + RID + policy + check, ms.
        policy_used: hours decided by each policy (as ``run``'s summary counts them).
        target_median_ms: the target for the median, ms.
        meets_target: median below the target.
    """

    case: str
    scenario: str
    hours: int
    decision_ms_median: float
    decision_ms_p95: float
    decision_ms_max: float
    first_rid_ms: float | None
    rid_calls: int
    rid_hours: tuple[int, ...]
    decision_ms_by_hour: tuple[float, ...]
    stage_ms_median: dict[str, float]
    decide_ms_median: float
    policy_used: dict[str, int]
    target_median_ms: float
    meets_target: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        d = asdict(self)
        d["rid_hours"] = list(self.rid_hours)
        d["decision_ms_by_hour"] = list(self.decision_ms_by_hour)
        return d


def bench_respond(
    case: str = "ieee24",
    scenario: str = "uc2",
    *,
    day: int = 0,
    seed: int = 0,
    live: bool = False,
    policy: str = "auto",
    use_rid: bool = False,
    model: str = "",
) -> RespondBench:
    """Run one day of the engine (auto-apply) and time every hour's decision.

    Args:
        case: case name.
        scenario: scenario name.
        day: day of the year.
        seed: simulator seed.
        live: live mode (DNP3 over loopback TCP) instead of the simulated channel.
        policy: the engine's policy (:class:`~gridresponder.sim.run.RunConfig`).
        use_rid: restrict the planner to RID's acting devices.
        model: a trained model instead of the case's shipped policy (:class:`RunConfig`).
    """
    with tempfile.TemporaryDirectory(prefix="gr-bench-") as tmp:
        store = EventStore.open(Path(tmp) / "bench.sqlite")
        try:
            cfg = RunConfig(case=case, scenario=scenario, day=day, seed=seed, live=live,
                            auto_apply=True, policy=policy, use_rid=use_rid,
                            model=model)  # fmt: skip
            result = run_day(cfg, store)
            rid_hours = tuple(sorted({e.hour for e in store.events(result.summary.run_id, "rid")}))
        finally:
            store.close()
    by_hour = tuple(float(r.decision_ms) for r in result.hours)
    rest = np.array([x for h, x in enumerate(by_hour) if h not in rid_hours] or [np.nan])
    median = float(np.median(rest))
    stages: dict[str, list[float]] = {}
    decide: list[float] = []
    for h, r in enumerate(result.hours):
        if h not in rid_hours:
            for stage, ms in r.stage_ms:
                stages.setdefault(stage, []).append(ms)
            decide.append(sum(ms for stage, ms in r.stage_ms if stage in DECIDE_STAGES))
    first = by_hour[rid_hours[0]] if rid_hours else None
    return RespondBench(
        case=case,
        scenario=scenario,
        hours=len(by_hour),
        decision_ms_median=median,
        decision_ms_p95=float(np.percentile(rest, 95)),
        decision_ms_max=float(np.max(rest)),
        first_rid_ms=first,
        rid_calls=len(rid_hours),
        rid_hours=rid_hours,
        decision_ms_by_hour=by_hour,
        stage_ms_median={k: float(np.median(v)) for k, v in stages.items()},
        decide_ms_median=float(np.median(decide or [np.nan])),
        policy_used=policy_counts(result.hours),
        target_median_ms=TARGET_MEDIAN_MS,
        meets_target=bool(median < TARGET_MEDIAN_MS),
    )
