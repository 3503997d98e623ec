"""The scenario-day drawer: independent processes, every kind, events that resolve."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scenarios import resolve
from gridresponder.datasets.draw import (
    BENIGN_KINDS,
    CP_KINDS,
    CYBER_KINDS,
    PHYSICAL_KINDS,
    DrawConfig,
    ScenarioDrawer,
)
from gridresponder.errors import InputError

N = 600


@pytest.fixture(scope="module", params=["wscc9", "ieee24"])
def drawn(request: pytest.FixtureRequest) -> tuple[str, list]:
    case = load_case(request.param)
    d = ScenarioDrawer(case)
    return request.param, [d.draw(np.random.default_rng([3, k]), k) for k in range(N)]


def _tags(scenarios: list) -> list[set[str]]:
    return [
        set() if s.description == "normal" else set(s.description.split("+")) for s in scenarios
    ]


def test_every_kind_is_drawn(drawn: tuple[str, list]) -> None:
    _, scen = drawn
    seen = Counter(t for tags in _tags(scen) for t in tags)
    for process, kinds in (
        ("cyber", CYBER_KINDS),
        ("physical", PHYSICAL_KINDS),
        ("cp", CP_KINDS),
        ("benign", BENIGN_KINDS),
    ):
        for k in kinds:
            assert seen[f"{process}:{k}"] > 0, f"{process}:{k} never drawn"
    assert any(s.description == "normal" for s in scen)


def test_processes_are_independent(drawn: tuple[str, list]) -> None:
    """P(cyber and physical) is close to P(cyber)·P(physical): neither predicts the other."""
    _, scen = drawn
    tags = _tags(scen)
    cy = np.array([any(t.startswith("cyber:") for t in ts) for ts in tags])
    ph = np.array([any(t.startswith("physical:") for t in ts) for ts in tags])
    cfg = DrawConfig()
    assert abs(cy.mean() - cfg.p_cyber) < 0.06 and abs(ph.mean() - cfg.p_physical) < 0.06
    assert abs((cy & ph).mean() - cy.mean() * ph.mean()) < 0.04


def test_events_resolve_and_first_hour_is_quiet(drawn: tuple[str, list]) -> None:
    name, scen = drawn
    case = load_case(name)
    for s in scen[:80]:
        resolve(s, case)
        assert all(e.start_hour >= 1 for e in s.events)
        assert len(s.events) == len(_tags([s])[0])


def test_draw_is_seeded() -> None:
    d = ScenarioDrawer(load_case("wscc9"))
    a = [d.draw(np.random.default_rng([1, k]), k) for k in range(20)]
    b = [d.draw(np.random.default_rng([1, k]), k) for k in range(20)]
    assert a == b


def test_bad_probability() -> None:
    with pytest.raises(InputError, match="p_cyber"):
        DrawConfig(p_cyber=1.5)
