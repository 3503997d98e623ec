"""SoC dynamics and projection, by hand."""

import numpy as np
import pytest

from gridresponder.cases.battery import BatteryLimits, feasible_range_mw, next_soc, project_power_mw

LIM = BatteryLimits(
    p_max_mw=10.0, e_max_mwh=40.0, soc_min=0.1, soc_max=0.9, soc_init=0.5, efficiency=0.9
)


def test_next_soc_discharge_and_charge_by_hand():
    assert next_soc(LIM, 0.5, 9.0) == pytest.approx(0.5 - 9.0 / (0.9 * 40.0))  # 0.25
    assert next_soc(LIM, 0.5, -10.0) == pytest.approx(0.5 + 0.9 * 10.0 / 40.0)  # 0.725
    assert next_soc(LIM, 0.5, 0.0) == 0.5


def test_feasible_range_by_hand():
    # SoC 0.2: 0.1 of 40 MWh = 4 MWh above the floor, 3.6 MWh at the grid -> 3.6 MW for 1 h
    lo, hi = feasible_range_mw(LIM, 0.2)
    assert hi == pytest.approx(3.6)
    assert lo == -10.0  # 0.7 * 40 / 0.9 = 31 MW of room: the inverter limits
    lo, hi = feasible_range_mw(LIM, 0.85)
    assert lo == pytest.approx(-0.05 * 40.0 / 0.9)
    assert hi == 10.0


def test_projection_cuts_to_the_limit_and_lands_on_the_bound():
    p = project_power_mw(LIM, 0.2, 8.0)
    assert p == pytest.approx(3.6)
    assert next_soc(LIM, 0.2, p) == pytest.approx(0.1)
    assert project_power_mw(LIM, 0.85, -10.0) == pytest.approx(-2.0 / 0.9)
    assert project_power_mw(LIM, 0.5, 4.0) == 4.0  # feasible: unchanged
    assert project_power_mw(LIM, 0.1, 5.0) == 0.0  # empty: nothing to give
    assert project_power_mw(LIM, 0.5, 50.0) == 10.0  # inverter rating


def test_battery_bank_matches_the_scalar_functions():
    from gridresponder.cases.battery import BatteryBank

    bank = BatteryBank([LIM, LIM, LIM])
    rng = np.random.default_rng(0)
    soc = np.vstack([[0.2, 0.85, 0.5], rng.uniform(0.0, 1.0, (200, 3))])  # (N, n_bat)
    cmd = np.vstack([[8.0, -10.0, 4.0], rng.uniform(-15.0, 15.0, (200, 3))])
    p = bank.project(soc, cmd)
    ref = [
        [project_power_mw(LIM, s, c) for s, c in zip(a, b, strict=True)]
        for a, b in zip(soc, cmd, strict=True)
    ]
    np.testing.assert_allclose(p, ref, rtol=0, atol=1e-12)
    nxt = [
        [next_soc(LIM, s, x) for s, x in zip(a, b, strict=True)]
        for a, b in zip(soc, p, strict=True)
    ]
    np.testing.assert_allclose(bank.advance(soc, p), nxt, rtol=0, atol=1e-12)
    np.testing.assert_allclose(bank.project(soc[0], cmd[0]), ref[0], rtol=0, atol=1e-12)  # one grid
