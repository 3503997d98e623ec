"""The observation's topology block and per-day load perturbation, in the single and the
batched env (expected values computed from the case's tables, not the env's helpers)."""

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.observation import ObservationLayout
from gridresponder.cases.profiles import LoadPerturbation, day_profile
from gridresponder.cases.scenarios import Outage, Scenario
from gridresponder.env.families import generate
from gridresponder.env.vector import VoltVarVecEnv
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError


def _branch_row(case, buses):
    """Position of the line or trafo joining ``buses`` in lines-then-trafos index order."""
    net = case.net
    num = dict(zip(net.bus.index, case.bus_numbers, strict=True))
    lines = [{num[a], num[b]} for a, b in zip(net.line.from_bus, net.line.to_bus, strict=True)]
    trafos = [{num[a], num[b]} for a, b in zip(net.trafo.hv_bus, net.trafo.lv_bus, strict=True)]
    return (lines + trafos).index(set(buses))


def test_closed_block_reads_the_outaged_branch_from_the_hour_after_onset():
    case = load_case("wscc9")
    scen = Scenario("cut", "Line 6-7 out from 05:00", (Outage("line", (6, 7), 5, 24),))
    env = VoltVarEnv(case, scen, observe_topology=True)
    sl = env.obs_layout.slices()["closed"]
    n_branch = len(case.net.line) + len(case.net.trafo)
    assert sl.stop - sl.start == n_branch and sl.stop == env.obs_layout.size
    k = _branch_row(case, (6, 7))
    obs, _ = env.reset(seed=0, options={"day": 50})
    seen = [obs[sl].copy()]
    for _ in range(8):
        obs, *_ = env.step(env.hold_action())
        seen.append(obs[sl].copy())
    # observation t carries the voltages solved in hour t - 1 (hour 0 for the first one)
    for t, closed in enumerate(seen):
        solved = max(t - 1, 0)
        expect = np.ones(n_branch)
        if solved >= 5:
            expect[k] = 0.0
        np.testing.assert_array_equal(closed, expect, err_msg=f"observation {t}")


def test_batched_env_matches_single_envs_with_topology_and_perturbation():
    """Env i of the batch seeded 7 + i is the single env reset with seed 7 + i, bit for bit."""
    case = load_case("wscc9")
    scen = generate(case, "line-outage", 1, seed=1, split="eval")[0]
    pert = LoadPerturbation()
    kw = {"comms": "dos", "observe_topology": True, "load_perturbation": pert}
    venv = VoltVarVecEnv(case, [scen], 2, seed=7, **kw)
    obs, _ = venv.reset()
    singles = [VoltVarEnv(case, scen, **kw) for _ in range(2)]
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=7 + i)
        np.testing.assert_array_equal(obs[i], o)
    for _ in range(30):  # past the first day's end: the autoreset draws a new perturbation
        a = np.stack([venv.single_action_space.sample() for _ in range(2)])
        obs, rew, term, trunc, _ = venv.step(a)
        for i, env in enumerate(singles):
            o, r, te, tr, _ = env.step(a[i])
            assert r == rew[i]
            if te or tr:
                o, _ = env.reset()
            np.testing.assert_array_equal(obs[i], o)


def test_perturbation_scales_peak_and_valley_hours_and_keeps_streams_otherwise():
    spec = load_case("wscc9").spec.profile
    plain = day_profile(spec, 30, 3, None)
    pert = LoadPerturbation(peak=(1.08, 1.08), valley=(0.93, 0.93), bus_variation=(0.0, 0.0))
    got = day_profile(spec, 30, 3, np.random.default_rng(0), pert)
    peak_h, valley_h = int(np.argmax(plain.system)), int(np.argmin(plain.system))
    assert got.multiplier[peak_h] == pytest.approx(1.08 * plain.multiplier[peak_h])
    assert got.multiplier[valley_h] == pytest.approx(0.93 * plain.multiplier[valley_h])
    np.testing.assert_array_equal(got.bus_factors, np.ones((24, 3)))
    # no perturbation: the generator's stream is the old one (per-load factors only)
    a = day_profile(spec, 30, 3, np.random.default_rng(5))
    b = np.random.default_rng(5).uniform(1 - spec.bus_variation, 1 + spec.bus_variation, (24, 3))
    np.testing.assert_array_equal(a.bus_factors, b)


def test_bad_perturbation_is_a_one_line_error():
    with pytest.raises(InputError, match="peak"):
        LoadPerturbation(peak=(1.2, 1.1))
    with pytest.raises(InputError, match="generator"):
        day_profile(load_case("wscc9").spec.profile, 3, 3, None, LoadPerturbation())


def test_layout_build_takes_the_topology_block_exactly_when_it_has_one():
    case = load_case("wscc9")
    lay = ObservationLayout.of(case, comms=False, topology=True)
    args = ([1.0] * 9, [0, 0], [0, 0, 0], [-16] * 3, [16] * 3, [0.5], 3)
    open_ = {("line", 1)}
    v = lay.build(*args, open_branches=open_, case=case)
    closed = v[lay.slices()["closed"]]
    assert closed[0] == 0.0 and closed[1:].all()
    with pytest.raises(InputError, match="topology"):
        lay.build(*args)
    with pytest.raises(InputError, match="no topology"):
        ObservationLayout.of(case, comms=False).build(*args, open_branches=open_, case=case)
    with pytest.raises(InputError, match="not a line or trafo"):
        lay.build(*args, open_branches={("line", 0)}, case=case)
