"""Reward terms against hand-computed values, alone and inside the env on the tiny case."""

import math

import numpy as np
import pytest

from gridresponder.env import reward as rw
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError


def test_f_volt_by_hand():
    # 1.07 is 0.02 over, 0.93 is 0.02 under, 0.96 and 1.05 are inside
    assert rw.f_volt([1.07, 0.93, 0.96, 1.05], 0.95, 1.05) == pytest.approx(0.04, abs=1e-15)
    assert rw.f_volt([1.0, 1.0], 0.95, 1.05) == 0.0


def test_f_ctrl_by_hand():
    w = rw.RewardWeights(w_cap=0.1, w_reg=0.01, w_dis=0.2, w_soc=0.5)
    cap, reg, dis, soc = rw.f_ctrl(
        w, [0, 1, 1], [1, 1, 0], [0, 2], [3, -1], [5.0, -4.0], [10.0, 8.0], [0.6, 0.5], [0.5, 0.5]
    )
    assert cap == pytest.approx(0.1 * 2)  # two capacitors switched
    assert reg == pytest.approx(0.01 * (3 + 3))  # |3-0| + |-1-2|
    assert dis == pytest.approx(0.2 * 5.0 / 10.0)  # charging is not a discharge cost
    assert soc == pytest.approx(0.5 * 0.1)


def test_f_power_and_diverge_by_hand():
    w = rw.RewardWeights(w_power=0.5)
    assert rw.f_power(w, 3.0, 300.0) == pytest.approx(0.005)
    assert rw.f_power(w, 3.0, 0.0) == 0.0
    assert rw.f_diverge(rw.RewardWeights(w_diverge=0.25), 9, 4) == pytest.approx(9.0)


def test_weights_are_validated():
    with pytest.raises(InputError, match="w_cap must be in"):
        rw.RewardWeights(w_cap=2.0)


def test_env_reward_terms_by_hand(tiny_case):
    w = rw.RewardWeights(w_cap=0.1, w_reg=0.01, w_dis=0.2, w_soc=0.3, w_power=0.4)
    env = VoltVarEnv(tiny_case, weights=w)
    env.reset(seed=0, options={"day": 8})
    # capacitor on, tap +3 (index 19), battery level 24 = +0.5 -> 5 MW discharge
    obs, r, term, trunc, info = env.step(np.array([1, 19, 24]))
    assert info["converged"] and not term and not trunc
    res = env.grid_result()  # an independent PowerFlow.solve of the same setpoints
    vm = res.vm_pu
    f_volt = sum(max(v - 1.05, 0.0) for v in vm) + sum(max(0.95 - v, 0.0) for v in vm)
    soc1 = 0.5 - 5.0 * 1.0 / (0.9 * 40.0)
    f_ctrl = 0.1 * 1 + 0.01 * 3 + 0.2 * (5.0 / 10.0) + 0.3 * abs(soc1 - 0.5)
    f_power = 0.4 * res.losses_mw / (res.load_mw + res.losses_mw)  # no charging
    assert info["f_volt"] == pytest.approx(f_volt, abs=1e-9)
    assert info["f_ctrl_cap"] == pytest.approx(0.1)
    assert info["f_ctrl_reg"] == pytest.approx(0.03)
    assert info["f_ctrl_dis"] == pytest.approx(0.1)
    assert info["soc"][0] == pytest.approx(soc1)
    assert info["f_ctrl"] == pytest.approx(f_ctrl)
    assert info["f_power"] == pytest.approx(f_power, rel=1e-9)
    assert r == pytest.approx(-(f_volt + f_ctrl + f_power), abs=1e-9)
    assert info["switches"] == 1 + 3
    # holding everything the next hour costs no switching, only SoC and losses
    _, r2, *_, info2 = env.step(env.hold_action())
    assert info2["f_ctrl_cap"] == 0.0 and info2["f_ctrl_reg"] == 0.0
    assert math.isfinite(r2)


def test_soc_at_current_is_the_papers_literal_form(tiny_case):
    w = rw.RewardWeights(w_soc=1.0, soc_at="current")
    env = VoltVarEnv(tiny_case, weights=w)
    env.reset(seed=0)
    *_, info = env.step(np.array([0, 16, 32]))  # first step: SoC(s) = SoC0 -> no cost
    assert info["f_ctrl_soc"] == 0.0
    *_, info = env.step(np.array([0, 16, 16]))
    assert info["f_ctrl_soc"] == pytest.approx(10.0 / (0.9 * 40.0))


def test_day_return_of_a_hand_made_plant_log():
    from gridresponder.cases import load_case
    from gridresponder.env.transition import day_return
    from gridresponder.plant import HourTruth

    case = load_case("wscc9")
    w = rw.RewardWeights()
    names = case.devices.names
    base = {n: 0.0 for n in names}
    cap0, oltc0, bat0 = case.capacitors[0].name, case.oltcs[0].name, case.batteries[0]
    vm_ok = np.ones(case.n_bus)
    vm_high = vm_ok.copy()
    vm_high[3] = 1.07  # 0.02 pu over the band's 1.05
    soc0 = bat0.soc_init
    hours = [
        # hour 0: capacitor 1 on, tap 2 steps up, battery discharging at full power
        HourTruth(0, True, vm_high, 2.0, 100.0,
                  {**base, cap0: 1.0, oltc0: 2.0, bat0.name: bat0.p_max_mw},
                  np.array([soc0 - 0.1]), ()),
        # hour 1: everything back at neutral, battery idle at the same SoC
        HourTruth(1, True, vm_ok, 1.0, 100.0, dict(base), np.array([soc0 - 0.1]), ()),
        # hour 2 diverges: the penalty covers 22 hours and the day ends there
        HourTruth(2, False, np.full(case.n_bus, np.nan), math.nan, 0.0, dict(base),
                  np.array([soc0 - 0.1]), ()),
        HourTruth(3, True, vm_high, 1.0, 100.0, dict(base), np.array([soc0 - 0.1]), ()),
    ]  # fmt: skip
    r0 = -(0.02 + w.w_cap + 2 * w.w_reg + w.w_dis * 1.0 + w.w_soc * 0.1
           + w.w_power * 2.0 / 102.0)  # fmt: skip
    r1 = -(w.w_cap + 2 * w.w_reg + w.w_soc * 0.1 + w.w_power * 1.0 / 101.0)
    r2 = -(w.w_soc * 0.1 + w.w_diverge * case.n_bus * 22)
    assert day_return(case, hours, w) == pytest.approx(r0 + r1 + r2, rel=1e-12)
