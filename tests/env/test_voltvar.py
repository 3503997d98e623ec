"""VoltVarEnv: both env checkers, determinism, episode end, DoS, injections, UC1."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gridresponder  # noqa: F401  (registers the id)
from gridresponder.cases import load_case
from gridresponder.cases.profiles import day_profile
from gridresponder.cases.scenarios import get_scenario, resolve
from gridresponder.env.day import TEST_DAYS, TRAIN_DAYS, day_arrays
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow
from gridresponder.grid.operating import DayConditions, DayInjections

CASES = [("wscc9", s) for s in ("normal", "dos-battery1", "line-outage", "load-loss")] + [
    ("ieee24", s) for s in ("normal", "uc1", "uc2", "line-outage", "load-loss")
]


@pytest.mark.parametrize(("case", "scenario"), CASES)
def test_both_env_checkers_pass(case, scenario):
    with warnings.catch_warnings():
        warnings.simplefilter("error", category=UserWarning)
        check_env(VoltVarEnv(case, scenario), skip_render_check=True)
    sb3_check_env(VoltVarEnv(case, scenario), warn=False)


def test_checkers_pass_with_continuous_battery():
    check_env(VoltVarEnv("wscc9", battery="continuous"), skip_render_check=True)
    sb3_check_env(VoltVarEnv("wscc9", battery="continuous"), warn=False)


def test_gym_make_after_import_gridresponder():
    env = gym.make("gridresponder/VoltVar-v0", case="wscc9", scenario="dos-battery1")
    obs, _ = env.reset(seed=3)
    assert obs in env.observation_space
    env.close()


def _rollout(env, seed, n_days=2):
    rng = np.random.default_rng(seed)
    out = []
    for d in range(n_days):
        obs, _ = env.reset(seed=seed + d)
        out.append(obs)
        done = False
        while not done:
            a = rng.integers(0, env.action_space.nvec)
            obs, r, term, trunc, info = env.step(a)
            out += [obs, np.float64(r), info["f_volt"]]
            done = term or trunc
    return out


@pytest.mark.parametrize(("case", "scenario"), [("wscc9", "dos-battery1"), ("ieee24", "uc2")])
def test_same_seed_same_trajectory(case, scenario):
    a, b = _rollout(VoltVarEnv(case, scenario), 11), _rollout(VoltVarEnv(case, scenario), 11)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    c = _rollout(VoltVarEnv(case, scenario), 12)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_episode_is_24_steps_then_truncation_and_obs_stay_in_space():
    env = VoltVarEnv("ieee24", "uc2")
    obs, info = env.reset(seed=0)
    assert info["day"] in TRAIN_DAYS
    for h in range(24):
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        assert obs.dtype == np.float32 and obs in env.observation_space
        assert not term and trunc == (h == 23) and info["hour"] == h
    with pytest.raises(InputError, match="call reset"):
        env.step(env.action_space.sample())


def test_held_out_day_through_options_and_day_conditions_match():
    case = load_case("wscc9")
    env = VoltVarEnv(case, days=TEST_DAYS[:3])
    _, info = env.reset(seed=0, options={"day": 4, "scenario": "load-loss"})
    assert info["day"] == 4 and info["scenario"] == "load-loss"
    prof = day_profile(case.spec.profile, 4, len(case.net.load), np.random.default_rng(5))
    res = resolve(get_scenario("wscc9", "load-loss"), case)
    arr, ref = day_arrays(4, DayInjections.of(case, prof, res), res), DayConditions(case, prof, res)
    for h in range(24):
        assert arr.load_p_mw[h] == ref[h].load_p_mw.tolist()
        assert arr.load_q_mvar[h] == ref[h].load_q_mvar.tolist()
        assert arr.gen_p_mw[h] == ref[h].gen_p_mw.tolist()


def test_diverged_power_flow_terminates_with_the_documented_penalty(monkeypatch):
    env = VoltVarEnv("wscc9")
    env.reset(seed=0)
    env.step(env.hold_action())
    monkeypatch.setattr(PowerFlow, "newton_raw", lambda self: None)  # every solve diverges
    obs, r, term, trunc, info = env.step(env.hold_action())
    assert term and not trunc and not info["converged"]
    assert info["f_diverge"] == pytest.approx(0.25 * 9 * 23)  # 23 hours left, this one included
    assert r == pytest.approx(-(info["f_diverge"] + info["f_ctrl"]))
    assert obs in env.observation_space and np.all(obs[:9] == np.float32(0.8))


def test_dos_battery_holds_its_setpoint_and_its_telemetry_goes_stale():
    env = VoltVarEnv("wscc9", "dos-battery1")  # Battery 1 unreachable from 06:00
    sl = env.obs_layout.slices()
    env.reset(seed=0)
    for _ in range(6):  # hours 0-5: discharge at level 18 (10.625 MW), delivered
        obs, *_, info = env.step(np.array([0, 0, 16, 16, 16, 18]))
        assert info["delivered"][-1] == "Battery 1" and info["battery_p_mw"] == [10.625]
    seen_soc = obs[sl["soc"]][0]
    assert obs[sl["reachable"]][-1] == 1.0
    assert env.hour == 6
    mask = env.action_masks()
    nvec = env.layout.nvec
    bat = mask[-nvec[-1] :]
    assert bat.sum() == 1 and bat[18]  # only "hold" (level 18) is valid under DoS
    assert mask[: -nvec[-1]].all()  # the other devices are free
    obs, *_, info = env.step(np.array([0, 0, 16, 16, 16, 0]))  # ask for full charge
    assert info["failed"] == ("Battery 1",) and info["unreachable"] == ("Battery 1",)
    assert info["battery_p_mw"] == [10.625]  # held: still discharging
    assert obs[sl["soc"]][0] == seen_soc  # stale
    assert info["soc"][0] < seen_soc  # while the true SoC keeps falling
    assert obs[sl["reachable"]][-1] == 0.0 and obs[sl["age"]][-1] > 0.0


def test_injection_forces_the_device(tmp_path):
    path = tmp_path / "inject.toml"
    path.write_text(
        'name = "inject"\ndescription = "forced at hour 0"\n'
        '[[event]]\nkind = "setpoint_injection"\ndevice = "Capacitor 1"\nvalue = 1.0\n'
        "start_hour = 0\nend_hour = 1\n"
        '[[event]]\nkind = "setpoint_injection"\ndevice = "OLTC 1-4"\nvalue = 5.4\n'
        "start_hour = 0\nend_hour = 1\n",
        encoding="utf-8",
    )
    env = VoltVarEnv("wscc9", str(path))
    env.reset(seed=0)
    *_, info = env.step(env.hold_action())
    assert info["cap_on"][0] == 1 and info["tap_pos"][0] == 5  # 5.4 rounds to a tap position
    assert info["injected"] == {"Capacitor 1": 1.0, "OLTC 1-4": 5.4}
    assert info["switches"] == 1 + 5


def test_uc1_removes_transformer_24_3_after_hour_6():
    env = VoltVarEnv("ieee24", "uc1")
    env.reset(seed=0)
    k = env.grid_result().branches.names.index("OLTC 24-3")
    for h in range(9):
        env.step(env.hold_action())
        i_ka = env.grid_result().i_ka[k]
        assert (i_ka == 0.0) if h >= 6 else (i_ka > 0.01)


def test_bad_arguments_raise_input_error():
    with pytest.raises(InputError, match="unknown case"):
        VoltVarEnv("nope")
    with pytest.raises(InputError, match="battery must be"):
        VoltVarEnv("wscc9", battery="analog")
    with pytest.raises(InputError, match="use comms='dos'"):
        VoltVarEnv("wscc9", comms="ideal").reset(seed=0, options={"scenario": "dos-battery1"})
    env = VoltVarEnv("wscc9")
    env.reset(seed=0)
    with pytest.raises(InputError, match="outside MultiDiscrete"):
        env.step(np.array([0, 0, 16, 16, 16, 40]))


def test_dnp3_channel_carries_the_dos():
    pytest.importorskip("gridresponder.cyber.sim_channel")
    env = VoltVarEnv("wscc9", "dos-battery1", comms="dnp3")
    check_env(VoltVarEnv("wscc9", "dos-battery1", comms="dnp3"), skip_render_check=True)
    sl = env.obs_layout.slices()
    env.reset(seed=0)
    for h in range(8):
        obs, *_, info = env.step(np.array([0, 0, 16, 16, 16, 18 if h < 6 else 0]))
    assert info["failed"] == ("Battery 1",) and info["battery_p_mw"] == [10.625]
    assert obs[sl["reachable"]][-1] == 0.0 and obs[sl["reachable"]][:-1].all()
