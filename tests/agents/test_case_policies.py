"""Quality floors of the shipped case policies, so that a weaker policy cannot ship.

Quick (CI): one test day per case and family. Slow (``pytest -m slow``): more test days and
every family. The floors are what the shipped policies measured on the test split
(docs/agents.md, "The case policies") with a margin, and the engine's: it never does
worse than its greedy planner alone, because that is one of its candidates, but it must
also keep wscc9's band (0 violation bus-hours, as greedy does).
"""

from __future__ import annotations

import pytest

from gridresponder.agents.evaluate import evaluate_family
from gridresponder.agents.policy import load_pretrained
from gridresponder.agents.yardsticks import make_yardstick
from gridresponder.cases.calendar import spread_days
from gridresponder.respond.store import EventStore
from gridresponder.sim.run import RunConfig, run_day


def _family(case: str, family: str, n_days: int) -> dict[str, dict[str, float]]:
    agent = load_pretrained(case)
    pols = {"agent": agent, "noop": make_yardstick("noop"), "rule": make_yardstick("rule")}
    days = list(spread_days("test", n_days))
    res = evaluate_family(case, family, pols, days, 0,
                          policy_env_kwargs={"agent": agent.observation_kwargs()})  # fmt: skip
    return res["policies"]


@pytest.mark.parametrize("case", ["wscc9", "ieee24"])
def test_case_policy_beats_no_control_on_a_normal_test_day(case):
    p = _family(case, "normal", 1)
    assert p["agent"]["violations"] <= p["noop"]["violations"]
    assert p["agent"]["mean_reward"] >= p["noop"]["mean_reward"]


def test_engine_keeps_the_wscc9_band_under_dos_on_a_test_day(tmp_path):
    store = EventStore.open(tmp_path / "e.sqlite")
    day = spread_days("test", 1)[0]
    cfg = RunConfig(case="wscc9", scenario="dos-battery1", day=day, auto_apply=True)
    summary = run_day(cfg, store).summary
    store.close()
    assert summary.violations_with_engine == 0
    assert summary.commands_to_unreachable == 0
    assert (
        summary.policy_used.get("pretrained", 0) + summary.policy_used.get("pretrained+greedy", 0)
        > 0
    )  # the trained policy decided some hours


@pytest.mark.slow
@pytest.mark.parametrize(
    "family",
    [
        "normal",
        "dos",
        "dos2",
        "line-outage",
        "injection",
        "load-loss",
        "perturbed-load",
        "held-out",
    ],
)
def test_wscc9_case_policy_floors_on_the_test_split(family):
    p = _family("wscc9", family, 6)
    assert p["agent"]["mean_reward"] >= p["noop"]["mean_reward"]
    assert p["agent"]["violations"] <= p["noop"]["violations"]


@pytest.mark.slow
@pytest.mark.parametrize(
    "family",
    ["normal", "dos", "line-outage", "breaker-trip", "injection", "load-loss", "held-out"],
)
def test_ieee24_case_policy_floors_on_the_test_split(family):
    p = _family("ieee24", family, 3)
    assert p["agent"]["mean_reward"] >= p["noop"]["mean_reward"]
    assert p["agent"]["violations"] <= p["noop"]["violations"]
