"""The yardsticks: exhaustive-local against brute force, mpc's DP against enumeration."""

import itertools

import numpy as np
import pytest

from gridresponder.agents.baselines import NoOpPolicy
from gridresponder.agents.evaluate import evaluate_policies
from gridresponder.agents.exhaustive import ExhaustiveLocalPolicy
from gridresponder.agents.mpc import MpcPolicy, level_between, levels_between, soc_dp
from gridresponder.agents.search_space import Neighbourhood, battery_level_grid
from gridresponder.agents.yardsticks import YARDSTICK_NAMES, make_yardstick
from gridresponder.cases.battery import BatteryLimits, next_soc
from gridresponder.env.candidates import CandidateBatch
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

TINY = Neighbourhood(tap_radius=1, battery_levels=3, cap_hamming=1)


def _brute_force(env, hamming, radius, levels):
    """Best env.simulate reward over the neighbourhood, enumerated independently."""
    lay = env.discrete_layout
    hold = env.hold_action()
    down = {env.case.devices.position(n) for n in env.unreachable_now()}
    nc, no = lay.n_cap, lay.n_oltc
    caps = []
    for flips in itertools.product((0, 1), repeat=nc):
        c = [
            int(h) ^ f if k not in down else int(h)
            for k, (h, f) in enumerate(zip(hold[:nc], flips, strict=True))
        ]
        if sum(flips) <= hamming and c not in caps:
            caps.append(c)
    per_dev = []
    for k in range(nc, len(hold)):
        if k in down:
            per_dev.append([int(hold[k])])
        elif k < nc + no:
            per_dev.append(
                [v for v in range(hold[k] - radius, hold[k] + radius + 1) if 0 <= v < lay.nvec[k]]
            )
        else:
            per_dev.append(sorted(set(levels) | {int(hold[k])}))
    cands = [np.array(c + list(rest)) for c in caps for rest in itertools.product(*per_dev)]
    for k in range(len(hold)):  # and every single-device move over the whole range
        for v in range(lay.nvec[k]):
            if k not in down:
                a = np.array(hold)
                a[k] = v
                cands.append(a)
    return max(env.simulate(a).terms.reward for a in cands)


@pytest.mark.parametrize(("scenario", "hours"), [("normal", (0, 12)), ("dos-battery1", (7,))])
def test_exhaustive_local_equals_brute_force_over_the_same_neighbourhood(scenario, hours):
    env = VoltVarEnv("wscc9", scenario)
    obs, _ = env.reset(seed=0, options={"day": 49})
    pol = ExhaustiveLocalPolicy(TINY)
    pol.reset(env)
    for h in range(max(hours) + 1):
        a = pol.act(obs, env)
        if h in hours:
            best = _brute_force(env, 1, 1, (0, 16, 32))
            assert pol.last_reward == pytest.approx(best, abs=1e-9)
            assert env.simulate(a).terms.reward == pytest.approx(best, abs=1e-9)
            assert best >= env.simulate(env.hold_action()).terms.reward - 1e-12
        obs, *_ = env.step(a)


def test_exhaustive_local_holds_devices_under_dos_and_never_loses_to_holding():
    env = VoltVarEnv("wscc9", "dos-battery1")
    obs, _ = env.reset(seed=1, options={"day": 184})
    pol = ExhaustiveLocalPolicy(Neighbourhood(tap_radius=2, battery_levels=5))
    pol.reset(env)
    bat = env.case.devices.position("Battery 1")
    for h in range(10):
        hold = env.hold_action()
        a = pol.act(obs, env)
        if h >= 6:
            assert a[bat] == hold[bat]
        assert env.simulate(a).terms.reward >= env.simulate(hold).terms.reward - 1e-12
        obs, *_ = env.step(a)


def test_block_search_on_ieee24_is_bounded_and_never_loses_to_holding():
    env = VoltVarEnv("ieee24", "uc1")
    obs, _ = env.reset(seed=0, options={"day": 8})
    pol = ExhaustiveLocalPolicy(blocks=TINY)
    pol.reset(env)
    hold = env.discrete_layout.encode(*env.device_state())
    assert pol.joint_size(env, hold, range(env.layout.size)) > pol.max_joint  # block mode
    for h in range(7):
        hold = env.hold_action()
        if h not in (0, 6):  # 06:00: the transformer trips
            obs, *_ = env.step(hold)
            continue
        n0 = pol.n_evals
        a = pol.act(obs, env)
        # (s) 299 single moves, (a) 11 capacitor patterns x 3^5 taps, (b) at most 4^4
        # battery levels; 2 rounds
        assert pol.n_evals - n0 <= 1 + 2 * (299 + 11 * 3**5 + 4**4)
        assert env.simulate(a).terms.reward >= env.simulate(hold).terms.reward - 1e-12
        obs, *_ = env.step(a)


def test_more_starts_never_score_worse_and_bad_starts_are_refused():
    env = VoltVarEnv("wscc9", "normal")
    obs, _ = env.reset(seed=2, options={"day": 300})
    for _ in range(5):
        obs, *_ = env.step(env.hold_action())
    one = ExhaustiveLocalPolicy(TINY)
    many = ExhaustiveLocalPolicy(TINY, starts=("current", "neutral", "rule", "greedy"))
    one.act(obs, env)
    many.act(obs, env)
    assert many.last_reward >= one.last_reward - 1e-12
    with pytest.raises(InputError):
        ExhaustiveLocalPolicy(starts=("random",))
    with pytest.raises(InputError):
        Neighbourhood(tap_radius=-1)
    assert battery_level_grid(9) == tuple(range(0, 33, 4))
    assert battery_level_grid(5) == (0, 8, 16, 24, 32)


def test_make_yardstick_builds_every_name():
    assert YARDSTICK_NAMES == ("noop", "rule", "greedy", "exhaustive-local", "mpc")
    for name in YARDSTICK_NAMES:
        assert make_yardstick(name).name == name
    with pytest.raises(InputError, match="unknown"):
        make_yardstick("oracle")


def test_soc_dp_equals_brute_force_with_a_hand_computable_cost():
    s, T = 4, 4
    target = [3, 0, 2, 1]
    first = np.array([(j - target[0]) ** 2 + 0.5 * abs(j - 1) for j in range(s)], dtype=float)
    stages = np.array(
        [
            [[(j - target[t]) ** 2 + 0.5 * abs(i - j) for j in range(s)] for i in range(s)]
            for t in range(1, T)
        ],
        dtype=float,
    )
    stages[0, :, 3] = np.inf  # grid point 3 unreachable in the second hour
    brute = min(
        (first[p[0]] + sum(stages[t, p[t], p[t + 1]] for t in range(T - 1)), p)
        for p in itertools.product(range(s), repeat=T)
    )
    path, cost = soc_dp(first, stages)
    assert cost == pytest.approx(brute[0]) and tuple(path) == brute[1]
    assert path[1] != 3
    # the horizon of one hour
    assert soc_dp(first, np.zeros((0, s, s))) == ([3], first[3])


def test_levels_map_the_soc_grid_within_half_a_level():
    lim = BatteryLimits(85.0, 340.0, 0.1, 0.9, 0.5, 0.95)  # wscc9's battery
    grid = np.linspace(0.1, 0.9, 11)
    for a, b in itertools.product(grid, grid):
        k = level_between(lim, a, b)
        if k is None:
            assert abs(a - b) > 0.2  # at least three grid steps at full power
            continue
        reached = next_soc(lim, a, (k / 16 - 1) * 85.0)
        assert abs(reached - b) <= 0.5 * 85.0 / 16 / (0.95 * 340.0) / 0.95 + 1e-12
    vec = levels_between(lim, grid, grid)
    scalar = [[level_between(lim, a, b) for b in grid] for a in grid]
    assert vec.tolist() == [[-1 if k is None else k for k in row] for row in scalar]
    assert level_between(lim, 0.5, 0.5) == 16
    assert level_between(lim, 0.9, 0.1) is None


def test_mpc_dp_equals_brute_force_over_battery_schedules():
    """Hours 21-23 on a coarse grid: the DP's schedule is the cheapest of all 5^3."""
    env = VoltVarEnv("wscc9", "normal")
    obs, _ = env.reset(seed=0, options={"day": 49})
    for h in range(21):
        a = env.hold_action()
        a[-1] = 12 if h < 10 else 20  # move the SoC off its initial value
        obs, *_ = env.step(a)
    pol = MpcPolicy(soc_levels=5, rounds=1)
    pol.reset(env)
    pol.plan(obs, env)
    h0 = env.hour
    first, stages, first_lv, stage_lv = pol.stage_costs(0, h0)
    path, cost = soc_dp(first, stages)
    # every schedule evaluated hour by hour on a batch of its own (the planner's day)
    cb = CandidateBatch(env.case, env.weights, size=16)
    cb.load_day(pol._table, 0)
    grid = np.linspace(0.1, 0.9, 5)
    lim = BatteryLimits.of(env.case.batteries[0])
    cur = env.layout.settings_batch(env.hold_action()[None])[0]
    s0 = env.soc_now()[0]
    costs = {}
    for p in itertools.product(range(5), repeat=3):
        socs = [s0, *grid[list(p)]]
        total, ok = 0.0, True
        for t in range(3):
            k = level_between(lim, socs[t], socs[t + 1])
            if k is None:
                ok = False
                break
            cmd = cur.copy()
            cmd[:5] = pol.plan_switched[h0 + t]
            cmd[5] = (k / 16 - 1) * 85.0
            prev = cur.copy()
            if t:
                prev[:5] = pol.plan_switched[h0 + t - 1]
            out = cb.evaluate(cmd[None], np.ones(6, bool), prev, [socs[t]], h0 + t)
            total -= out.reward[0]
        if ok:
            costs[p] = total
    best = min(costs, key=costs.__getitem__)
    assert cost == pytest.approx(costs[best], abs=1e-9)
    assert tuple(path) == best
    assert first_lv[path[0]] >= 0 and (stage_lv[0, path[0], path[1]] >= 0)


def test_mpc_knows_only_what_the_control_centre_knows():
    """Before the DoS (06:00) the plan is the one of a day without it; then it holds the battery."""
    attacked = VoltVarEnv("wscc9", "dos-battery1")
    clean = VoltVarEnv("wscc9", "normal", comms="dos")  # same observation layout, no attack

    def no_truth(*args, **kwargs):
        raise AssertionError("mpc must not read the scenario's DoS set")

    attacked.unreachable_now = no_truth
    attacked.action_masks = no_truth
    oa, _ = attacked.reset(seed=4, options={"day": 184})
    ob, _ = clean.reset(seed=4, options={"day": 184})
    pa, pb = MpcPolicy(rounds=1), MpcPolicy(rounds=1)
    pa.reset(attacked)
    pb.reset(clean)
    bat = attacked.case.devices.position("Battery 1")
    for h in range(8):
        aa, ab = pa.act(oa, attacked), pb.act(ob, clean)
        if h <= 6:  # the 06:00 DoS shows in the poll after hour 6
            np.testing.assert_array_equal(aa, ab)
            np.testing.assert_array_equal(pa.plan_levels, pb.plan_levels)
            np.testing.assert_array_equal(pa.plan_switched, pb.plan_switched)
            assert pa.known_down == frozenset()
        else:
            assert pa.known_down == {bat}
            assert aa[bat] == attacked.hold_action()[bat]
            assert (pa.plan_levels[h:, 0] == pa.plan_levels[h, 0]).all()  # held: not planned
        oa, *_ = attacked.step(aa)
        ob, *_ = clean.step(ab)


@pytest.mark.parametrize("battery", ["discrete", "continuous"])
def test_yardsticks_are_deterministic_and_act_in_the_action_space(battery):
    runs = []
    for _ in range(2):
        env = VoltVarEnv("wscc9", "dos-battery1", battery=battery)
        obs, _ = env.reset(seed=3, options={"day": 12})
        acts = []
        for pol in (ExhaustiveLocalPolicy(TINY), MpcPolicy(rounds=1)):
            pol.reset(env)
            for _ in range(2):
                a = pol.act(obs, env)
                assert env.action_space.contains(a)
                acts.append(np.asarray(a).tolist())
                obs, *_ = env.step(a)
        runs.append(acts)
    assert runs[0] == runs[1]


@pytest.mark.slow
def test_yardsticks_beat_noop_on_a_day():
    res = evaluate_policies(
        "wscc9",
        "dos-battery1",
        {"noop": NoOpPolicy(), "exhaustive-local": ExhaustiveLocalPolicy(), "mpc": MpcPolicy()},
        [49],
    )
    p = res["policies"]
    assert p["exhaustive-local"]["mean_reward"] > p["noop"]["mean_reward"]
    assert p["mpc"]["mean_reward"] > p["noop"]["mean_reward"]
    assert p["mpc"]["violations"] <= p["noop"]["violations"]
