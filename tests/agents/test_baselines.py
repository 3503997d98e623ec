"""Baselines and the shared evaluation, on both cases (few days: fast)."""

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from gridresponder.agents.baselines import GreedyPolicy, NoOpPolicy, RulePolicy, make_policy
from gridresponder.agents.evaluate import METRICS, evaluate_policies
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError


@pytest.mark.parametrize(("case", "scenario"), [("wscc9", "dos-battery1"), ("ieee24", "uc1")])
def test_greedy_beats_noop_and_rule_on_the_same_days(case, scenario):
    res = evaluate_policies(case, scenario, ["noop", "rule", "greedy"], 2, seed=3)
    p = res["policies"]
    assert set(p) == {"noop", "rule", "greedy"} and set(p["noop"]) == {*METRICS, "score"}
    assert p["greedy"]["mean_reward"] >= p["noop"]["mean_reward"]
    # the greedy search is myopic: on the test split's winter days (49, 363) the rule baseline
    # scores a better reward on wscc9 (greedy pays the SoC term it creates by charging), so it
    # is no upper bound; it must still hold the band at least as well as the rule
    assert p["greedy"]["violations"] <= p["rule"]["violations"]
    assert p["noop"]["switches"] == 0.0
    assert p["greedy"]["violations"] <= p["noop"]["violations"]


def test_greedy_removes_the_wscc9_violations_with_the_default_weights():
    res = evaluate_policies("wscc9", "normal", ["noop", "greedy"], [4, 184], seed=0)
    assert res["policies"]["noop"]["violations"] > 0
    assert res["policies"]["greedy"]["violations"] == 0


def test_greedy_holds_devices_under_dos():
    env = VoltVarEnv("wscc9", "dos-battery1")
    obs, _ = env.reset(seed=0, options={"day": 4})
    pol = GreedyPolicy()
    for _ in range(7):
        a = pol.act(obs, env)
        assert env.action_masks()[np.cumsum(np.r_[0, env.layout.nvec[:-1]]) + a].all()
        obs, *_ = env.step(a)


def test_policies_work_with_the_continuous_action():
    env = VoltVarEnv("wscc9", battery="continuous")
    obs, _ = env.reset(seed=0)
    for pol in (NoOpPolicy(), RulePolicy(), GreedyPolicy(sweeps=1)):
        a = pol.act(obs, env)
        assert a in env.action_space


def test_unknown_policy_is_an_input_error():
    with pytest.raises(InputError, match="unknown policy"):
        make_policy("ppo")


def test_baseline_cli_json_and_bad_input():
    import json

    from gridresponder.cli import commands_env

    app = typer.Typer()
    commands_env.register(app)

    @app.command("noop")
    def _noop() -> None:  # a second command keeps "baseline" a sub-command
        pass

    r = CliRunner().invoke(
        app, ["baseline", "--case", "wscc9", "--policy", "noop", "--days", "1", "--json"]
    )
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert set(out["policies"]["noop"]) == {*METRICS, "score"}
    r = CliRunner().invoke(app, ["baseline", "--case", "wscc9", "--policy", "ppo"])
    assert isinstance(r.exception, InputError)


@pytest.mark.parametrize("start_on", [False, True])
@pytest.mark.parametrize(("vm_pu", "cap_on", "reactor_on"), [(1.045, 0, 1), (0.955, 1, 0)])
def test_the_rule_switches_a_reactor_the_other_way_round_from_a_capacitor(
    vm_pu, cap_on, reactor_on, start_on
):
    # a capacitor and a reactor at one bus, both off or both on: near the top of the band the
    # capacitor goes (or stays) out and the reactor in; near the bottom the other way round
    from dataclasses import replace

    from gridresponder.cases import load_case
    from gridresponder.cases.registry import case_from_spec
    from gridresponder.cases.spec import CapacitorSpec

    base = load_case("wscc9").spec
    shunts = (CapacitorSpec("C 5", 5, 10.0), CapacitorSpec("R 5", 5, -10.0))
    case = case_from_spec(replace(base, capacitors=shunts))
    env = VoltVarEnv(case, "normal")
    obs, _ = env.reset(seed=0, options={"day": 4})
    if start_on:
        d = env.device_state()
        obs, *_ = env.step(env.discrete_layout.encode([1, 1], d.tap_pos, d.battery_frac))
    assert list(env.device_state().cap_on) == [start_on, start_on]
    k = list(case.bus_numbers).index(5)
    obs[env.obs_layout.slices()["vm_pu"]][k] = vm_pu
    a = env.discrete_layout.decode(RulePolicy(cap_margin_pu=0.01).act(obs, env))
    assert [int(x) for x in a.cap_on] == [cap_on, reactor_on]
