"""VoltVarEnv(comms="plant"): the env trains on the one true plant, through its master wire."""

import warnings
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from gridresponder.cases.scenarios import SetpointInjection, get_scenario
from gridresponder.env import reward as rw
from gridresponder.env.comms import make_channel
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

INJECTION_TOML = Path(__file__).parents[2] / "examples" / "scenarios" / "ieee24-injection.toml"
#: wscc9 actions: capacitors off, taps 0, battery level 18 (+10.625 MW) or 0 (full charge).
HOLD_18 = np.array([0, 0, 16, 16, 16, 18])
CHARGE = np.array([0, 0, 16, 16, 16, 0])


def _rollout(seed: int, n_days: int = 2) -> list[np.ndarray]:
    env = VoltVarEnv("wscc9", "dos-battery1", comms="plant")
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    for d in range(n_days):
        obs, _ = env.reset(seed=seed + d)
        out.append(obs)
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(rng.integers(0, env.action_space.nvec))
            out += [obs, np.float64(r), np.array(info["soc"])]
            done = term or trunc
    return out


def test_same_seed_same_episode_other_seed_other_episode():
    a, b, c = _rollout(5), _rollout(5), _rollout(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_check_env_passes_for_the_plant_mode():
    with warnings.catch_warnings():
        warnings.simplefilter("error", category=UserWarning)
        check_env(VoltVarEnv("wscc9", "dos-battery1", comms="plant"), skip_render_check=True)
    env = VoltVarEnv("wscc9", "dos-battery1", comms="plant")
    assert env.obs_layout.comms  # comms observed by default


def _day(env: VoltVarEnv, seed: int, actions) -> list[dict]:
    env.reset(seed=seed, options={"day": 49})
    return [env.step(a)[-1] for a in actions]


def test_dos_battery_commands_are_lost_and_its_true_soc_holds():
    # Seed 5: the plant's flood (98 % of frames dropped) loses every command to Battery 1
    # after 06:00 (asserted from the plant's own log below).
    env = VoltVarEnv("wscc9", "dos-battery1", comms="plant")
    charge = _day(env, 5, [HOLD_18] * 6 + [CHARGE] * 18)
    log = env.link.plant.log
    bat = [c for c in log.commands if c.device == "Battery 1" and c.source == "master"]
    assert len(bat) == 24 and all(c.reached for c in bat[:6])
    assert not any(c.reached or c.applied for c in bat[6:])
    for info in charge[6:]:
        assert "Battery 1" in info["failed"] and info["unreachable"] == ("Battery 1",)
    held = _day(VoltVarEnv("wscc9", "dos-battery1", comms="plant"), 5, [HOLD_18] * 24)
    # the true trajectory is the one of a battery that kept its 10.625 MW setpoint
    assert [i["soc"] for i in charge] == [i["soc"] for i in held]
    assert [i["battery_p_mw"] for i in charge] == [i["battery_p_mw"] for i in held]
    assert charge[6]["battery_p_mw"] == [10.625]  # discharging, though full charge was asked
    assert charge[23]["soc"][0] < charge[5]["soc"][0]


def test_a_dos_battery_changes_only_through_commands_its_outstation_decoded():
    for seed in range(3):
        env = VoltVarEnv("wscc9", "dos-battery1", comms="plant")
        charge = _day(env, seed, [HOLD_18] * 6 + [CHARGE] * 18)
        held = _day(VoltVarEnv("wscc9", "dos-battery1", comms="plant"), seed, [HOLD_18] * 24)
        applied = sorted(
            c.hour
            for c in env.link.plant.log.commands
            if c.device == "Battery 1" and c.hour >= 6 and c.applied
        )
        differ = [h for h in range(24) if charge[h]["soc"] != held[h]["soc"]]
        if not applied:
            assert not differ
        else:
            assert min(differ) >= applied[0]


def test_masks_follow_the_last_polls_timeouts_not_the_scenario():
    env = VoltVarEnv("wscc9", "dos-battery1", comms="plant")
    env.reset(seed=5, options={"day": 49})
    sl = env.obs_layout.slices()
    nb = env.layout.nvec[-1]
    seen = []
    for h in range(24):
        obs = env.step(HOLD_18 if h < 6 else CHARGE)[0]
        if h == 23:
            break
        reached = obs[sl["reachable"]][-1] == 1.0
        bat = env.action_masks()[-nb:]
        assert env.action_masks()[:-nb].all()
        if reached:
            assert bat.all()
        else:  # only "hold" at the last acknowledged setpoint (level 18, 10.625 MW)
            assert bat.sum() == 1 and bat[18]
        seen.append(reached)
    assert all(seen[:5]) and not all(seen[5:])


def test_observed_voltages_are_noisy_telemetry_but_rewards_use_the_truth():
    env = VoltVarEnv("ieee24", "normal", comms="plant")
    obs, _ = env.reset(seed=1, options={"day": 49})
    case, w = env.case, env.weights
    hold = env.hold_action()
    n_bus, sl = case.n_bus, env.obs_layout.slices()
    resid, prev_cap, prev_tap = [], [0] * len(case.capacitors), [0] * len(case.oltcs)
    for h in range(24):
        obs, r, term, trunc, info = env.step(hold)
        truth = env.link.plant.log.hours[h]
        assert truth.hour == h and not term
        st = truth.settings
        cap = [int(st[x.name]) for x in case.capacitors]
        tap = [int(st[x.name]) for x in case.oltcs]
        p = [st[x.name] for x in case.batteries]
        vm = truth.vm_pu.tolist()
        f_volt = rw.f_volt(vm, case.spec.vm_min_pu, case.spec.vm_max_pu)
        c = rw.f_ctrl(w, prev_cap, cap, prev_tap, tap, p,
                      [b.p_max_mw for b in case.batteries], list(truth.soc),
                      [b.soc_init for b in case.batteries])  # fmt: skip
        total = truth.load_mw + truth.losses_mw + sum(-x for x in p if x < 0)
        f_power = rw.f_power(w, truth.losses_mw, total)
        assert r == pytest.approx(-(f_volt + sum(c) + f_power), abs=1e-12)
        assert info["f_volt"] == pytest.approx(f_volt, abs=1e-12)
        lo, hi = case.spec.vm_min_pu - 1e-6, case.spec.vm_max_pu + 1e-6
        assert info["violations"] == sum(1 for v in vm if v < lo or v > hi)
        assert info["losses_mw"] == truth.losses_mw and info["soc"] == list(truth.soc)
        prev_cap, prev_tap = cap, tap
        if h + 1 < 24:  # the poll at the start of hour h+1, devices as in that hour's truth
            resid.append((h + 1, obs[sl["vm_pu"]].astype(float)))
    hours = env.link.plant.log.hours
    diffs = np.concatenate([o - hours[h].vm_pu for h, o in resid])  # an RTU measures every bus
    assert diffs.size == 23 * n_bus
    assert 0.0015 < float(np.std(diffs)) < 0.0027  # σ 0.002 p.u. (+ deadband, float32)
    assert abs(float(np.mean(diffs))) < 0.0005
    assert np.all(diffs != 0.0)


def test_setpoint_injection_moves_the_device_through_the_attacker_frame():
    scen = get_scenario("ieee24", str(INJECTION_TOML))
    (event,) = scen.events
    assert isinstance(event, SetpointInjection) and event.device == "OLTC 11-9"
    env = VoltVarEnv("ieee24", str(INJECTION_TOML), comms="plant")
    env.reset(seed=0, options={"day": 49})
    k = [o.name for o in env.case.oltcs].index("OLTC 11-9")
    sl = env.obs_layout.slices()
    hold = env.hold_action()  # taps 0
    for _ in range(8):
        obs, *_, info = env.step(hold)
        assert info["tap_pos"][k] == 0
    # the poll at the start of hour 8 already reports the attacker's tap +16 (normalized 1.0)
    assert obs[sl["tap"]][k] == 1.0
    assert env.device_state().tap_pos[k] == 16
    frames = [c for c in env.link.plant.log.commands if c.source == "attacker"]
    got = [(c.device, c.value, c.hour, c.applied) for c in frames]
    assert got == [("OLTC 11-9", 16.0, 8, True)]
    assert not [c for c in env.link.plant.log.commands if c.source == "master" and c.value == 16]
    *_, info = env.step(env.hold_action())  # the operator keeps what it sees
    assert info["tap_pos"][k] == 16 and info["injected"] == {"OLTC 11-9": 16.0}
    assert info["f_ctrl_reg"] == pytest.approx(env.weights.w_reg * 16)  # 0 → 16 this hour
    assert env.link.plant.log.hours[8].settings["OLTC 11-9"] == 16.0


def test_plant_is_no_channel_name():
    env = VoltVarEnv("wscc9", comms="plant")
    with pytest.raises(InputError, match="no channel"):
        make_channel("plant", env.case)
    with pytest.raises(InputError, match="call reset"):
        env.step(HOLD_18)


def test_observed_topology_is_the_breaker_status_the_branch_rtus_report():
    # wscc9 line-outage: Line 6-7 trips at 06:00; its RTU reports the breaker open from then on.
    from gridresponder.cases.observation import branch_keys

    env = VoltVarEnv("wscc9", "line-outage", comms="plant", observe_topology=True)
    bare = VoltVarEnv("wscc9", "line-outage", comms="plant")
    keys = branch_keys(env.case)
    net = env.case.net
    numbers = list(env.case.bus_numbers)
    b6, b7 = (int(net.bus.index[numbers.index(n)]) for n in (6, 7))
    line = next(
        k
        for k in keys
        if k[0] == "line" and {int(net.line.from_bus[k[1]]), int(net.line.to_bus[k[1]])} == {b6, b7}
    )
    col = env.obs_layout.slices()["closed"].start + keys.index(line)
    obs, _ = env.reset(seed=3, options={"day": 49})
    ref, _ = bare.reset(seed=3, options={"day": 49})
    rows = [(obs, ref)]
    for _ in range(12):
        obs = env.step(HOLD_18)[0]
        ref = bare.step(HOLD_18)[0]
        rows.append((obs, ref))
    n = bare.observation_space.shape[0]
    closed = env.obs_layout.slices()["closed"]
    for h, (o, r) in enumerate(rows):  # row h: polled once hour h began (the trip's frames)
        np.testing.assert_array_equal(o[:n], r)  # the rest is the plain observation
        others = np.delete(o[closed], keys.index(line))
        assert np.all(others == 1.0)
        assert o[col] == (0.0 if h >= 6 else 1.0), h


def test_a_load_perturbation_shapes_the_plants_true_day():
    from gridresponder.cases.profiles import LoadPerturbation

    heavy = LoadPerturbation(peak=(1.1, 1.1), valley=(1.1, 1.1), bus_variation=(0.0, 0.0))
    loads = {}
    for name, perturb in (("plain", None), ("heavy", heavy)):
        env = VoltVarEnv("wscc9", "normal", comms="plant", load_perturbation=perturb)
        env.reset(seed=2, options={"day": 49})
        loads[name] = env.step(HOLD_18)[-1]["load_mw"]
    # hour 0's true load is 10 % heavier (per-load variation 0 in the perturbed day)
    assert loads["heavy"] > 1.05 * loads["plain"]


def test_a_plant_seed_makes_the_episode_the_runs_plant_day():
    from gridresponder.agents.yardsticks import make_yardstick
    from gridresponder.cases import load_case
    from gridresponder.env.transition import day_return
    from gridresponder.sim.run import no_control_day

    case = load_case("wscc9")
    scen = get_scenario("wscc9", "dos-battery1")
    env = VoltVarEnv(case, scen, comms="plant")
    noop = make_yardstick("noop")  # every device at neutral: the day without control
    obs, _ = env.reset(seed=123, options={"day": 49, "plant_seed": 7})
    noop.reset(env)
    total, losses, done = 0.0, [], False
    while not done:
        obs, r, term, trunc, info = env.step(noop.act(obs, env))
        total += float(r)
        losses.append(info["losses_mw"])
        done = term or trunc
    twin = no_control_day(case, scen, 49, 7)
    np.testing.assert_allclose(losses, [t.losses_mw for t in twin.log.hours], rtol=1e-12)
    assert total == pytest.approx(day_return(case, twin.log.hours), rel=1e-12)
    other = no_control_day(case, scen, 49, 8)  # another seed draws another day
    assert [t.losses_mw for t in other.log.hours] != [t.losses_mw for t in twin.log.hours]
    with pytest.raises(InputError, match="plant_seed"):
        env.reset(options={"plant_seed": -1})
    with pytest.raises(InputError, match="plant_seed"):
        VoltVarEnv("wscc9", "normal", comms="dos").reset(options={"plant_seed": 3})
