"""The optional ``[rid]`` table of a case spec (cases/spec.py RidSpec)."""

from __future__ import annotations

import pytest

from gridresponder.cases import load_case
from gridresponder.cases.spec import RidSpec, parse_rid, parse_spec
from gridresponder.errors import InputError


def test_shipped_tables() -> None:
    r = load_case("ieee24-rid").spec.rid
    assert r.slack_bus == 19 and r.flow_model == "dc" and r.day == 8
    assert (1, -999.0, 999.0) in r.q_limit_overrides
    u2 = r.for_scenario("uc2")
    assert u2.monitored_buses == (3, 6, 10, 15) and u2.slack_bus == 19
    assert (16, -50.0, 50.0) in u2.q_limit_overrides and len(u2.q_limit_overrides) == 5
    assert r.for_scenario("uc1").monitored_buses == ()
    assert r.for_scenario("normal").monitored_buses is None
    assert load_case("wscc9").spec.rid.for_scenario("dos-battery1").load_scale == 1.05


def test_parse_full_table() -> None:
    r = parse_rid(
        {
            "day": 3,
            "hour": 12,
            "load_scale": 1.1,
            "flow_model": "ac",
            "slack_bus": 2,
            "q_limit_overrides": {"4": [-1.0, 2.0]},
            "include_taps": True,
            "controllable_gens": [2],
            "monitored_buses": [5, 9],
            "scenario": {"x": {"hour": 5, "q_limit_overrides": {"4": [0.0, 1.0]}}},
        },
        "t",
    )
    assert r.q_limit_overrides == ((4, -1.0, 2.0),)
    x = r.for_scenario("x")
    assert x.hour == 5 and x.day == 3 and x.q_limit_overrides == ((4, 0.0, 1.0),)
    assert x.scenarios == ()


@pytest.mark.parametrize(
    "raw",
    [
        {"bogus": 1},
        {"day": 400},
        {"hour": -1},
        {"load_scale": 0},
        {"flow_model": "hvdc"},
        {"slack_bus": 0},
        {"include_taps": "yes"},
        {"q_limit_overrides": {"1": [5.0, 1.0]}},
        {"q_limit_overrides": {"1": 3}},
        {"q_limit_overrides": [1, 2]},
        {"monitored_buses": "3"},
        {"controllable_gens": [1.5]},
        {"scenario": {"uc1": {"scenario": {}}}},
        {"scenarios": []},
        {"scenario": 3},
    ],
)
def test_bad_tables(raw: dict[str, object]) -> None:
    with pytest.raises(InputError):
        parse_spec({"name": "x", "base": "case9", "rid": raw})


def test_default_is_empty() -> None:
    assert parse_spec({"name": "x", "base": "case9"}).rid == RidSpec()
