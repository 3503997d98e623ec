"""The response engine on the simulated grid: a whole day, store contents, approvals, checks."""

import numpy as np
import pytest

from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.respond.engine import EngineConfig, ResponseEngine
from gridresponder.respond.recommend import device_values, propose, with_device
from gridresponder.respond.store import EventStore

KEYS = {
    "violations_with_engine",
    "violations_without_engine",
    "loss_ratio_with_engine",
    "loss_ratio_without_engine",
    "commands_sent",
    "commands_delivered",
    "detection_delay_hours",
    "alerts",
}


@pytest.fixture(scope="module")
def auto_run(tmp_path_factory):
    db = tmp_path_factory.mktemp("eng") / "e.sqlite"
    store = EventStore.open(db)
    cfg = EngineConfig(case="wscc9", scenario="dos-battery1", auto_apply=True, policy="search")
    summary = ResponseEngine(cfg, store).run(report_dir=db.parent / "report")
    return store, summary, db.parent / "report"


def test_day_summary_and_report(auto_run):
    store, s, report = auto_run
    d = s.to_dict()
    assert KEYS <= set(d)
    assert s.violations_without_engine > 0
    assert s.violations_with_engine < s.violations_without_engine
    assert s.commands_sent >= 1 and s.commands_delivered <= s.commands_sent
    # the DoS starts at 06:00 and is seen once the battery's outstation stops answering
    assert s.detection_delay_hours is not None and 0 <= s.detection_delay_hours <= 2
    assert (report / "report.html").is_file() and (report / "voltages.png").stat().st_size > 1000
    assert store.run(s.run_id).status == "finished"


def test_every_hour_is_persisted(auto_run):
    store, s, _ = auto_run
    for kind in ("measurements", "assessment"):
        assert sorted(e.hour for e in store.events(s.run_id, kind)) == list(range(24))
    recs = store.recommendations(s.run_id)
    assert len(recs) == s.recommendations
    applied = [r for r in recs if r.status == "applied"]
    assert len(store.commands()) >= len(applied) >= 1
    for r in recs:
        assert len(r.effect.vm_before) == len(r.effect.vm_after) == 9
        assert r.held_back == (r.status == "held")
    # no command ever reaches the DoS'd battery once the attack has started
    assert not [r for r in applied if r.device == "Battery 1" and r.hour >= 6]


def test_without_approval_nothing_is_applied(tmp_path):
    store = EventStore.open(tmp_path / "n.sqlite")
    cfg = EngineConfig(case="wscc9", scenario="dos-battery1", policy="search", use_detector=False)
    s = ResponseEngine(cfg, store).run()
    assert s.commands_sent == 0
    assert s.violations_with_engine == s.violations_without_engine
    assert all(r.status in ("pending", "held") for r in store.recommendations(s.run_id))


def test_recommendations_are_checked_by_power_flow():
    env = VoltVarEnv("wscc9", "normal", days=[8])
    env.reset(seed=0, options={"day": 8})
    hold = env.hold_action()
    # every OLTC at its highest tap at night raises the already high voltages: worse
    bad = hold
    for o in env.case.oltcs:
        bad = with_device(env, bad, o.name, o.tap_max)
    props = propose(env, bad, acting=None, roles={}, sensitivity={})
    assert {p.device for p in props} == {o.name for o in env.case.oltcs}

    def excess(vm):
        return float(np.sum(np.maximum(vm - 1.05 - 1e-6, 0) + np.maximum(0.95 - 1e-6 - vm, 0)))

    held = 0
    for p in props:
        before = np.array(p.effect.vm_before)
        after = np.array(p.effect.vm_after)
        assert not np.allclose(before, after)  # the tap moved the voltages
        assert p.effect.violations_after == int(
            ((after < 0.95 - 1e-6) | (after > 1.05 + 1e-6)).sum()
        )
        worse = excess(after) > excess(before) + 1e-9
        assert p.held_back == worse
        held += worse
        if worse:
            assert "worsen" in p.held_reason
    assert held >= 1  # at night, maximum taps push some bus further out of the band
    # device_values/with_device round trip
    v = device_values(env, with_device(env, hold, "Capacitor 1", 1.0))
    assert v["Capacitor 1"] == 1.0 and v["OLTC 1-4"] == device_values(env, hold)["OLTC 1-4"]
