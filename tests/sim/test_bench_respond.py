"""The decision's stage times: journaled per hour, adding up, reported by ``bench respond``."""

from __future__ import annotations

import pytest

from gridresponder.cases.calendar import TEST_DAYS
from gridresponder.sim.bench import bench_respond

STAGES = ("read", "estimate", "assess", "rid", "policy", "check")


def test_stages_add_up_to_the_decision_and_are_reported() -> None:
    res = bench_respond("wscc9", "dos-battery1", day=TEST_DAYS[0], policy="greedy")
    assert res.hours == 24 and res.policy_used == {"greedy": 24}
    assert tuple(res.stage_ms_median) == STAGES
    assert all(v >= 0 for v in res.stage_ms_median.values())
    # the medians of the parts are no more than the median of the whole's upper tail
    assert sum(res.stage_ms_median.values()) <= res.decision_ms_max + 1e-6
    # a hour with a RID cache miss spends its extra time in the rid stage
    assert res.first_rid_ms is not None and res.rid_calls >= 1


def test_each_hour_s_stages_sum_to_its_decision_time(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from gridresponder.respond.store import EventStore
    from gridresponder.sim.run import RunConfig, run_day

    store = EventStore.open(tmp_path / "s.sqlite")
    try:
        cfg = RunConfig(case="wscc9", scenario="line-outage", day=TEST_DAYS[2], auto_apply=True,
                        policy="greedy")  # fmt: skip
        result = run_day(cfg, store)
    finally:
        store.close()
    for r in result.hours:
        names = [k for k, _ in r.stage_ms]
        assert names == list(STAGES) if r.estimate_converged else names[:3] == list(STAGES[:3])
        if r.estimate_converged:
            assert sum(ms for _, ms in r.stage_ms) == pytest.approx(r.decision_ms, abs=0.5)
