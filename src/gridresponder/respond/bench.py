"""Latency of the response engine: per-hour decision time (data in → recommendation out).

The decision time of an hour is what the engine measures itself: from reading the hour's data
(measurements, IDS alerts) through fusion, state evaluation, RID, the policy and the checked
recommendations. No training is timed (the detector is fitted before the day starts). An hour
whose RID misses its cache (a new topology or DoS state: a pandapower solve) is reported
separately as the RID call; the day's median and p95 are over the other hours.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gridresponder.respond.engine import EngineConfig, ResponseEngine
from gridresponder.respond.store import EventStore

#: The latency target of the engine's median decision time, ms.
TARGET_MEDIAN_MS = 50.0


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
        first_rid_ms: duration of the first RID call (cache miss), ms (None: no abnormal hour).
        rid_calls: RID cache misses over the day.
        rid_hours: hours whose decision included a RID cache miss.
        decision_ms_by_hour: every hour's decision time, ms (RID misses included).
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
    target_median_ms: float
    meets_target: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        d = asdict(self)
        d["rid_hours"] = list(self.rid_hours)
        d["decision_ms_by_hour"] = list(self.decision_ms_by_hour)
        return d


class _TimedEngine(ResponseEngine):
    """The engine, recording its per-hour decision times and RID cache misses."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.decision_ms: list[float] = []
        self.rid_ms: list[tuple[int, float]] = []

    def _rid(self, run_id: int, h: int) -> Any:
        n = len(self._rid_cache)
        t0 = time.perf_counter()
        out = super()._rid(run_id, h)
        if len(self._rid_cache) > n:
            self.rid_ms.append((h, (time.perf_counter() - t0) * 1e3))
        return out

    def _finish(self, run_id: int, st: Any, report_dir: Path | None) -> Any:
        self.decision_ms = list(st.decision_ms)
        return super()._finish(run_id, st, report_dir)


def bench_respond(
    case: str = "ieee24", scenario: str = "uc2", *, day: int = 9, seed: int = 0, live: bool = False
) -> RespondBench:
    """Run one day of the engine (auto-apply) and time every hour's decision.

    Args:
        case: case name.
        scenario: scenario name.
        day: day of the year.
        seed: simulator seed.
        live: live mode (DNP3 over loopback TCP) instead of the simulated channel.
    """
    with tempfile.TemporaryDirectory(prefix="gr-bench-") as tmp:
        store = EventStore.open(Path(tmp) / "bench.sqlite")
        cfg = EngineConfig(case=case, scenario=scenario, day=day, seed=seed, auto_apply=True)
        if live:
            cfg = EngineConfig(**{**asdict(cfg), "live": True})
        engine = _TimedEngine(cfg, store)
        try:
            engine.run()
        finally:
            engine.close()
            store.close()
    by_hour = tuple(float(x) for x in engine.decision_ms)
    rid_hours = tuple(h for h, _ in engine.rid_ms)
    rest = np.array([x for h, x in enumerate(by_hour) if h not in rid_hours] or [np.nan])
    median = float(np.median(rest))
    return RespondBench(
        case=case,
        scenario=scenario,
        hours=len(by_hour),
        decision_ms_median=median,
        decision_ms_p95=float(np.percentile(rest, 95)),
        decision_ms_max=float(np.max(rest)),
        first_rid_ms=engine.rid_ms[0][1] if engine.rid_ms else None,
        rid_calls=len(engine.rid_ms),
        rid_hours=rid_hours,
        decision_ms_by_hour=by_hour,
        target_median_ms=TARGET_MEDIAN_MS,
        meets_target=bool(median < TARGET_MEDIAN_MS),
    )
