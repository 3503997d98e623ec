"""simulate_many and CandidateBatch: the same hour as simulate, for many candidates at once."""

import numpy as np
import pytest

from gridresponder.env.batch import GridBatch
from gridresponder.env.candidates import CandidateBatch
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError


def _candidates(env, rng, m):
    """Random caps and battery levels, taps within ±4 of the current ones (the policies' kind)."""
    lay = env.discrete_layout
    nvec = lay.nvec
    hold = env.hold_action()
    a = rng.integers(0, nvec, size=(m, len(nvec)))
    nc, no = lay.n_cap, lay.n_oltc
    taps = hold[nc : nc + no] + rng.integers(-4, 5, size=(m, no))
    a[:, nc : nc + no] = np.clip(taps, 0, nvec[nc : nc + no] - 1)
    a[:5] = hold  # hold among them
    return a


def _violations(env, t):
    if t.vm_pu is None:
        return env.case.n_bus
    return int(((t.vm_pu < env.band.lo_pu) | (t.vm_pu > env.band.hi_pu)).sum())


@pytest.mark.parametrize(
    ("case", "scenario", "day"),
    [
        ("wscc9", "normal", 49),
        ("wscc9", "dos-battery1", 184),
        ("wscc9", "line-outage", 40),
        ("ieee24", "line-outage", 8),
        ("ieee24", "uc1", 300),
    ],
)
def test_simulate_many_matches_simulate_for_every_candidate(case, scenario, day):
    env = VoltVarEnv(case, scenario)
    rng = np.random.default_rng(day)
    env.reset(seed=day, options={"day": day})
    for h in range(24):
        acts = _candidates(env, rng, 270)  # two chunks of the 256-row batch
        if h in (0, 6, 13, 23):
            out = env.simulate_many(acts)
            ref = [env.simulate(a) for a in acts]
            conv = np.array([t.vm_pu is not None for t in ref])
            np.testing.assert_array_equal(out.converged, conv)
            np.testing.assert_allclose(out.reward, [t.terms.reward for t in ref], rtol=0, atol=1e-9)
            np.testing.assert_array_equal(out.violations, [_violations(env, t) for t in ref])
            np.testing.assert_allclose(
                out.losses_mw[conv], [t.losses_mw for t in ref if t.vm_pu is not None], atol=1e-9
            )
            np.testing.assert_allclose(out.soc, [t.soc for t in ref], rtol=0, atol=1e-15)
            np.testing.assert_array_equal(
                out.setting[:, : len(ref[0].cap_on)], [t.cap_on for t in ref]
            )
            if scenario == "dos-battery1" and h >= 6:  # the battery's commands are lost
                held = env.device_state().battery_frac[0] * env.battery_p_max_mw[0]
                assert np.allclose(out.setting[:, -1], held)
        _, _, term, _, _ = env.step(acts[int(rng.integers(len(acts)))])
        assert not term


def test_simulate_many_in_the_continuous_action_space():
    env = VoltVarEnv("wscc9", "dos-battery1", battery="continuous")
    env.reset(seed=1, options={"day": 100})
    env.action_space.seed(1)
    for _ in range(8):
        acts = np.stack([env.action_space.sample() for _ in range(40)])
        out = env.simulate_many(acts)
        ref = [env.simulate(a).terms.reward for a in acts]
        np.testing.assert_allclose(out.reward, ref, rtol=0, atol=1e-9)
        env.step(acts[0])


def test_simulate_many_changes_nothing_of_the_env():
    a, b = VoltVarEnv("ieee24", "uc1"), VoltVarEnv("ieee24", "uc1")
    oa, _ = a.reset(seed=5, options={"day": 30})
    ob, _ = b.reset(seed=5, options={"day": 30})
    rng = np.random.default_rng(0)
    for _ in range(10):
        acts = _candidates(a, rng, 50)
        a.simulate_many(acts)
        ra, rb = a.step(acts[7]), b.step(acts[7])
        np.testing.assert_array_equal(ra[0], rb[0])  # observations, bit for bit
        assert ra[1] == rb[1]
        assert ra[4]["soc"] == rb[4]["soc"] and ra[4]["tap_pos"] == rb[4]["tap_pos"]


def test_simulate_many_refuses_bad_calls():
    env = VoltVarEnv("wscc9")
    with pytest.raises(InputError, match="reset"):
        env.simulate_many(np.zeros((1, env.layout.size), dtype=np.int64))
    env.reset(seed=0, options={"day": 3})
    with pytest.raises(InputError, match="actions"):
        env.simulate_many(np.zeros(env.layout.size, dtype=np.int64))
    with pytest.raises(InputError, match="outside"):
        env.simulate_many(np.full((2, env.layout.size), 99, dtype=np.int64))
    assert len(env.simulate_many(np.zeros((0, env.layout.size), dtype=np.int64)).reward) == 0
    for _ in range(24):
        env.step(env.hold_action())
    with pytest.raises(InputError, match="reset"):
        env.simulate_many(np.zeros((1, env.layout.size), dtype=np.int64))


def test_per_candidate_start_states_and_chunk_sizes():
    """Rows with their own SoC, held settings and hour; any chunk size gives the same numbers."""
    env = VoltVarEnv("ieee24", "line-outage")
    env.reset(seed=2, options={"day": 200})
    core = GridBatch(env.case, 1, env.weights)
    core.days.copy_row(env._core.days, 0)
    rng = np.random.default_rng(3)
    m = 40
    cmd = env.layout.settings_batch(_candidates(env, rng, m))
    prev = env.layout.settings_batch(_candidates(env, rng, m))
    soc = rng.uniform(0.1, 0.9, size=(m, env.layout.n_bat))
    hour = rng.integers(0, 24, size=m)
    delivered = rng.random((m, env.layout.size)) > 0.2
    big = CandidateBatch(env.case, env.weights, size=256)
    small = CandidateBatch(env.case, env.weights, size=7)
    for cb in (big, small):
        cb.load_day(core.days, 0)
    out_big = big.evaluate(cmd, delivered, prev, soc, hour)
    out_small = small.evaluate(cmd, delivered, prev, soc, hour)
    np.testing.assert_allclose(out_big.reward, out_small.reward, rtol=0, atol=1e-9)
    for i in (0, 13, 39):  # one candidate alone, through the env's own batch
        core.setting[0], core.soc[0], core.hour[0] = prev[i], soc[i], hour[i]
        st = core.transition(None, cmd[i : i + 1], delivered[i : i + 1])
        assert abs(st.reward[0] - out_big.reward[i]) <= 1e-9
        np.testing.assert_array_equal(st.soc[0], out_big.soc[i])
    with pytest.raises(InputError, match="hours"):
        big.evaluate(cmd, delivered, prev, soc, 24)
    with pytest.raises(InputError, match="fit"):
        big.evaluate(cmd, delivered[:3], prev, soc, 0)
    with pytest.raises(InputError):
        CandidateBatch(env.case, env.weights, size=0)


def test_day_rows_are_copied_only_when_they_change():
    env = VoltVarEnv("wscc9", "line-outage")
    env.reset(seed=0, options={"day": 10})
    cb = CandidateBatch(env.case, env.weights, size=4)
    src = env._core.days
    assert not cb.days.same_row(src, 0)
    cb.load_day(src, 0)
    for r in range(4):
        assert cb.days.same_row(src, 0, r)
    assert cb.days.outages[3] == src.outages[0]
    env.reset(seed=1, options={"day": 11})
    assert not cb.days.same_row(src, 0)
    cb.load_day(src, 0)
    assert cb.days.same_row(src, 0, 2)


def test_alike_candidates_are_solved_once_with_the_same_outcome():
    """Duplicates, and charge commands a full battery cannot take, share one solve."""
    env = VoltVarEnv("wscc9", "normal")
    env.reset(seed=0, options={"day": 49})
    full = env.hold_action()
    full[-1] = 0  # charge at full power until the battery is full
    for _ in range(6):
        env.step(full)
    assert env.soc_now()[0] == pytest.approx(0.9)
    rng = np.random.default_rng(1)
    base = _candidates(env, rng, 40)
    base[:, -1] = rng.choice([0, 4, 8, 12, 16, 24], size=40)
    acts = np.vstack([base, base[::-1], base[:10]])  # 90 candidates, 40 distinct at most
    batch = env.simulate_many(acts)
    alone = env.simulate_many(base)  # below the size from which duplicates are merged
    np.testing.assert_allclose(batch.reward[:40], alone.reward, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(batch.reward[40:80], batch.reward[:40][::-1])
    ref = [env.simulate(a).terms.reward for a in acts[::7]]
    np.testing.assert_allclose(batch.reward[::7], ref, rtol=0, atol=1e-9)
    # the set-points kept are the ones commanded, whatever the battery could take
    np.testing.assert_array_equal(batch.setting[:, -1], env.layout.settings_batch(acts)[:, -1])
    assert (batch.battery_p_mw[acts[:, -1] < 16] == 0.0).all()
