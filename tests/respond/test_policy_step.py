"""The engine's hour decision: candidates predicted on the engine's model, the best kept."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.calendar import TEST_DAYS
from gridresponder.cases.observation import ObservationLayout, branch_keys
from gridresponder.cases.scenarios import get_scenario
from gridresponder.errors import InputError
from gridresponder.plant import Plant
from gridresponder.respond.carry import telemetry_of
from gridresponder.respond.engine import EngineConfig, ResponseEngine
from gridresponder.respond.policy_step import HourDecider
from gridresponder.respond.reading import settings_of, with_settings
from gridresponder.respond.store import EventStore

DAY = TEST_DAYS[3]


class StubPolicy:
    """A policy that proposes fixed settings and records the observation it was given."""

    def __init__(self, case, proposal: dict[str, float], comms: bool, topology: bool) -> None:
        self.case, self.proposal = case, proposal
        self.layout = ObservationLayout.of(case, comms, topology)
        self.seen: list[np.ndarray] = []

    def obs_layout(self, case):
        return self.layout

    def act(self, obs, current, reachable):
        self.seen.append(obs)
        return {n: v for n, v in self.proposal.items() if reachable[n]}


@pytest.fixture
def hour0(tmp_path: Path):
    """An engine (greedy) after hour 0 of wscc9 / line-outage: its model holds hour 0's point."""
    case = load_case("wscc9")
    plant = Plant(case, get_scenario("wscc9", "line-outage"), day=DAY, seed=0)
    store = EventStore.open(tmp_path / "s.sqlite")
    engine = ResponseEngine(EngineConfig(case="wscc9", auto_apply=True), store, plant.wire())
    for h in range(8):  # past the 06:00 outage
        plant.begin_hour(h)
        engine.step_hour(h)
        plant.end_hour()
    doc = store.journal_get(engine.run_id, 7, "telemetry")
    telemetry, alerts, _ = telemetry_of(doc)
    grid = engine.reader.grid(telemetry)
    cyber = engine.reader.cyber(telemetry, alerts)
    est = engine.estimator.estimate(grid.measurements, grid.settings, grid.open_branches)
    engine.model.set_operating_point(est, grid.settings)
    yield case, engine, grid, cyber, est
    store.close()


def test_the_kept_candidate_is_the_cheapest_and_never_worse_than_greedy(hour0):
    case, engine, grid, cyber, est = hour0
    free = list(case.devices.names)
    planner = engine.planner
    greedy = planner.plan(grid.settings, grid.soc, free)
    greedy_cost = planner.cost(grid.settings, with_settings(case, grid.settings, greedy))
    bad = {"OLTC 1-4": 16.0, "OLTC 2-8": -16.0, "Capacitor 1": 1.0, "Capacitor 2": 1.0}
    for proposal in (bad, greedy):
        stub = StubPolicy(case, proposal, comms=True, topology=True)
        d = HourDecider(case, planner, stub).decide(8, est.vm_pu, grid, cyber, free)  # type: ignore[arg-type]
        got = planner.cost(grid.settings, with_settings(case, grid.settings, dict(d.changes)))
        assert got == pytest.approx(d.predicted_cost)
        assert d.predicted_cost <= greedy_cost + 1e-12
        if proposal is greedy:  # a tie keeps the policy's own plan, the first candidate
            assert d.policy == "pretrained"
        base = settings_of(case, grid.settings)
        assert all(v != base[n] for n, v in d.changes.items())
    alone = HourDecider(case, planner, None).decide(8, est.vm_pu, grid, cyber, free)
    assert alone.policy == "greedy" and dict(alone.changes) == greedy


def test_the_policy_sees_what_arrived_topology_and_reachability(hour0):
    case, engine, grid, cyber, est = hour0
    stub = StubPolicy(case, {}, comms=True, topology=True)
    HourDecider(case, engine.planner, stub).decide(8, est.vm_pu, grid, cyber, ["Capacitor 1"])  # type: ignore[arg-type]
    obs = stub.seen[-1]
    sl = stub.layout.slices()
    keys = branch_keys(case)
    closed = obs[sl["closed"]]
    assert grid.open_branches  # the breaker of the outaged line reads open
    for key, c in zip(keys, closed, strict=True):
        assert c == (0.0 if key in grid.open_branches else 1.0)
    reach = obs[sl["reachable"]]
    for name, r in zip(case.devices.names, reach, strict=True):
        assert r == (0.0 if cyber.device_timed_out[name] else 1.0)
    vm = np.clip(est.vm_pu, 0.8, 1.2)
    np.testing.assert_allclose(obs[sl["vm_pu"]], vm, atol=1e-6)
    assert obs[sl["hour"]][0] == pytest.approx(8 / 24)


def test_engine_policy_names_are_checked(tmp_path):
    case = load_case("wscc9")
    plant = Plant(case, get_scenario("wscc9", "normal"), day=DAY, seed=0)
    store = EventStore.open(tmp_path / "s.sqlite")
    with pytest.raises(InputError, match="unknown engine policy"):
        ResponseEngine(EngineConfig(case="wscc9", policy="search"), store, plant.wire())
    rid_case = load_case("ieee24-rid")
    plant24 = Plant(rid_case, get_scenario("ieee24-rid", "normal"), day=DAY, seed=0)
    with pytest.raises(InputError, match="no trained policy"):
        ResponseEngine(EngineConfig(case="ieee24-rid", policy="pretrained"), store, plant24.wire())
    store.close()


def test_agent_mode_sends_the_policy_plan_or_holds_and_never_searches(hour0):
    case, engine, grid, cyber, est = hour0
    free = list(case.devices.names)
    planner = engine.planner
    hold_cost = planner.cost(grid.settings, grid.settings)
    greedy = planner.plan(grid.settings, grid.soc, free)
    bad = {"OLTC 1-4": 16.0, "OLTC 2-8": -16.0, "Capacitor 1": 1.0, "Capacitor 2": 1.0}
    for proposal, want in ((bad, "hold"), (greedy, "pretrained")):
        stub = StubPolicy(case, proposal, comms=True, topology=True)
        decider = HourDecider(case, planner, stub, search=False)  # type: ignore[arg-type]
        evals = planner.n_evals
        d = decider.decide(8, est.vm_pu, grid, cyber, free)
        # two candidates, one predicted power flow each: the search never ran
        assert planner.n_evals - evals == 2
        mine = planner.cost(grid.settings, with_settings(case, grid.settings, proposal))
        assert d.policy == want
        assert d.predicted_cost == pytest.approx(min(mine, hold_cost))
        if want == "hold":
            assert mine > hold_cost and dict(d.changes) == {}
    with pytest.raises(InputError, match="needs a trained policy"):
        HourDecider(case, planner, None, search=False)


def test_a_model_of_ones_own_is_checked_before_any_run(tmp_path):
    from gridresponder.policy.loaded import case_policy_path
    from gridresponder.respond.policy_step import check_engine_policy, engine_policy_path

    shipped = case_policy_path("ieee24")
    assert shipped is not None
    wscc9 = load_case("wscc9")
    with pytest.raises(InputError, match="greedy never uses"):
        engine_policy_path("wscc9", "greedy", str(shipped))
    with pytest.raises(InputError, match="model file not found"):
        engine_policy_path("wscc9", "agent", str(tmp_path))  # a folder without model.zip
    with pytest.raises(InputError, match="no trained policy is shipped"):
        engine_policy_path("ieee24-rid", "agent")
    assert engine_policy_path("wscc9", "agent", str(shipped)) == shipped
    with pytest.raises(InputError, match="acts on case ieee24's devices"):
        check_engine_policy(wscc9, "agent", str(shipped))
    check_engine_policy(load_case("ieee24"), "agent", str(shipped))  # fits: no error


def test_a_spec_file_named_like_a_shipped_case_uses_none_of_its_policies(tmp_path):
    # wscc9's spec with a reactor added, still named "wscc9": wscc9's shipped policy acts on
    # other devices, and a spec file ships none, so `auto` plans with the search alone
    from pathlib import Path

    import gridresponder
    from gridresponder.respond.policy_step import check_engine_policy, engine_policy_path

    shipped = Path(gridresponder.__file__).parent / "cases" / "data" / "wscc9.toml"
    path = tmp_path / "wscc9-reactor.toml"
    reactor = '\n[[capacitor]]\nname = "Reactor 5"\nbus = 5\nq_mvar = -10.0\n'
    path.write_text(shipped.read_text() + reactor)
    case = load_case(str(path))
    assert case.name == "wscc9" and [c.q_mvar for c in case.capacitors][-1] == -10.0
    assert engine_policy_path(str(path), "auto") is None
    check_engine_policy(case, "auto", given=str(path))  # passes
    with pytest.raises(InputError, match="no trained policy"):
        check_engine_policy(case, "agent", given=str(path))
    with pytest.raises(InputError, match="acts on case"):  # looked up by name: the wrong one
        check_engine_policy(case, "auto")
