import json
from importlib import resources

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.profiles import (
    N_DAYS,
    day_profile,
    normalized_day,
    season_of_week,
    typical_winter_weekday,
    yearly_load_pct,
)
from gridresponder.cases.scenarios import get_scenario, resolve
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow, Setpoints
from gridresponder.grid.operating import DayConditions


def test_yearly_table_matches_published_figures():
    year = yearly_load_pct()
    assert year.shape == (N_DAYS, 24)
    # annual peak: week 51, Tuesday, winter weekday 17:00-19:00 = 100 % × 100 % × 100 %
    assert year.max() == pytest.approx(100.0)
    assert year[50 * 7 + 1, 17] == pytest.approx(100.0)
    # day 8 (Tuesday, week 2) hour 3: 90 % × 100 % × 59 % = 53.1 %
    assert year[8, 3] == pytest.approx(53.1)
    # a summer Sunday (week 20, day index 7*19+6): 88.0 % × 75 % × 62 % at 06:00
    assert year[19 * 7 + 6, 6] == pytest.approx(88.0 * 75 * 62 / 1e4)
    shipped = json.loads(
        (resources.files("gridresponder.cases") / "data" / "rts79_load_model.json").read_text()
    )
    assert len(shipped["weekly_peak_pct_of_annual"]) == 52


def test_normalization_and_seasons():
    all_days = np.array([normalized_day(d) for d in range(N_DAYS)])
    assert all_days.min() == pytest.approx(0.0) and all_days.max() == pytest.approx(1.0)
    assert [season_of_week(w) for w in (1, 8, 9, 17, 18, 30, 31, 43, 44, 52)] == [
        "winter",
        "winter",
        "spring_fall",
        "spring_fall",
        "summer",
        "summer",
        "spring_fall",
        "spring_fall",
        "winter",
        "winter",
    ]
    with pytest.raises(InputError, match="day must be in 0..363"):
        normalized_day(364)


def test_bus_variation_is_seeded():
    spec = load_case("wscc9").spec.profile
    a = day_profile(spec, 8, 3, np.random.default_rng(5))
    b = day_profile(spec, 8, 3, np.random.default_rng(5))
    c = day_profile(spec, 8, 3, np.random.default_rng(6))
    np.testing.assert_array_equal(a.bus_factors, b.bus_factors)
    assert not np.array_equal(a.bus_factors, c.bus_factors)
    assert np.all(np.abs(a.bus_factors - 1) <= spec.bus_variation)
    expected = spec.load_min + (spec.load_max - spec.load_min) * normalized_day(8)
    np.testing.assert_allclose(a.multiplier, expected)


def test_wscc9_winter_weekday_violates_without_control():
    """With every device at neutral at least 6 of 24 hours leave 0.95–1.05 pu, both ways."""
    case = load_case("wscc9")
    prof = day_profile(case.spec.profile, typical_winter_weekday(), len(case.net.load))
    cond = DayConditions(case, prof, resolve(get_scenario("wscc9", "normal"), case))
    pf, base = PowerFlow(case), Setpoints.neutral(case)
    over = under = hours = 0
    for h in range(24):
        hc = cond[h]
        r = pf.solve(hc.apply(base))
        hours += r.violations(0.95, 1.05) > 0
        over += r.vm_pu.max() > 1.05 + 1e-6
        under += r.vm_pu.min() < 0.95 - 1e-6
    assert hours >= 6
    assert over >= 1 and under >= 1
