"""``comms="dnp3-fast"``: the env on the DNP3 fast path steps exactly as on ``"dnp3"``."""

from __future__ import annotations

import numpy as np
import pytest

from gridresponder.agents.config import COMMS
from gridresponder.cases import load_case
from gridresponder.cyber.sim_channel import Dnp3Channel
from gridresponder.env.bench_comms import NoopChannel, env_us_per_step
from gridresponder.env.comms import COMMS_NAMES, make_channel
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError


def test_dnp3_fast_is_a_name_everywhere() -> None:
    assert "dnp3-fast" in COMMS_NAMES and "dnp3-fast" in COMMS
    case = load_case("wscc9")
    fast, codec = make_channel("dnp3-fast", case), make_channel("dnp3", case)
    assert isinstance(fast, Dnp3Channel) and fast.config.fast
    assert isinstance(codec, Dnp3Channel) and not codec.config.fast
    assert fast.point_map == codec.point_map


@pytest.mark.parametrize("scenario", ["dos-battery1", "normal"])
def test_env_steps_the_same_on_the_fast_path(scenario: str) -> None:
    envs = [VoltVarEnv("wscc9", scenario, comms=c) for c in ("dnp3", "dnp3-fast")]
    rng = np.random.default_rng(0)
    nvec = envs[0].layout.nvec
    wires: list[list[object]] = [[], []]
    for env, wire in zip(envs, wires, strict=True):
        env.link.channel.tap = lambda *f, w=wire: w.append(f)  # type: ignore[union-attr]
    unreachable = 0
    for episode in range(3):
        first = [env.reset(seed=episode) for env in envs]
        np.testing.assert_array_equal(first[0][0], first[1][0])
        done = False
        while not done:
            a = rng.integers(0, nvec)
            (o0, r0, t0, u0, i0), (o1, r1, t1, u1, i1) = (env.step(a) for env in envs)
            np.testing.assert_array_equal(o0, o1)  # the comms blocks (reachable, RTT, age) too
            assert (r0, t0, u0) == (r1, t1, u1)
            assert repr(i0) == repr(i1)
            assert envs[0].link.reachable == envs[1].link.reachable
            unreachable += envs[0].link.reachable.count(0.0)
            done = t0 or u0
    assert len(wires[0]) > 1000 and wires[1] == wires[0]
    assert (unreachable > 0) == (scenario == "dos-battery1")


def test_bench_reports_the_channels_cost_over_ideal() -> None:
    out = env_us_per_step("wscc9", n_steps=30, repeats=1)
    assert out["outstations"] == 6 and out["n_steps"] == 30
    for key in ("codec", "fast", "noop", "plant"):
        assert out[f"{key}_added_us"] == pytest.approx(out[key] - out["ideal"])
        assert out[key] > 0
    with pytest.raises(InputError, match="n_steps"):
        env_us_per_step("wscc9", n_steps=0)
    with pytest.raises(InputError, match="unknown"):
        env_us_per_step("wscc9", comms=("ideal", "nope"))


def test_noop_channel_is_served_through_the_general_path() -> None:
    env = VoltVarEnv("wscc9", "normal", comms=NoopChannel(), observe_comms=True)
    ref = VoltVarEnv("wscc9", "normal", comms="ideal", observe_comms=True)
    o, _ = env.reset(seed=1)
    o_ref, _ = ref.reset(seed=1)
    np.testing.assert_allclose(o, o_ref)
    a = np.zeros(len(env.layout.nvec), dtype=np.int64)
    np.testing.assert_allclose(env.step(a)[0], ref.step(a)[0])
