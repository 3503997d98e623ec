"""RidReduction: the RID-reduced VoltVarEnv (agents layer)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from gridresponder.agents.reduction import RidReduction, monitored_buses_of
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.rid.case_rid import CaseRidResult, rid_for_case


@pytest.fixture(scope="module")
def rid_wscc9() -> CaseRidResult:
    return rid_for_case("wscc9", "dos-battery1")


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_check_env_discrete_and_continuous(rid_wscc9: CaseRidResult) -> None:
    check_env(RidReduction.from_rid(VoltVarEnv("wscc9", "dos-battery1"), rid_wscc9),
              skip_render_check=True)  # fmt: skip
    env = VoltVarEnv("wscc9", "dos-battery1", battery="continuous")
    check_env(RidReduction(env, ["Capacitor 1", "Battery 1"], [5, 9]), skip_render_check=True)


def test_hand_count(rid_wscc9: CaseRidResult) -> None:
    env = VoltVarEnv("wscc9", "dos-battery1")  # comms observed (DoS channel)
    w = RidReduction.from_rid(env, rid_wscc9)
    assert w.acting == ("Capacitor 1", "Capacitor 2")
    # V bus 5, V bus 9, P OLTC 1-4 (buses 4, 1), P OLTC 2-8 (buses 8, 2)
    assert w.monitored_buses == monitored_buses_of(rid_wscc9) == (1, 2, 4, 5, 8, 9)
    # full: 6 devices; obs 9 vm + 6 device states + 1 hour + 3 × 6 comms = 34
    assert env.layout.size == 6 and env.obs_layout.size == 34
    assert w.action_space.shape == (2,)
    # reduced obs: 6 vm + 2 cap states + hour + 3 × 2 comms = 15
    assert w.observation_space.shape == (15,)
    assert math.isclose(w.action_space_reduction_percent, 100 * (1 - 2 / 6))
    assert math.isclose(w.state_space_reduction_percent, 100 * (1 - 15 / 34))
    w.reset(seed=0)
    np.testing.assert_array_equal(w.action_masks(), np.ones(4, dtype=bool))


def test_non_acting_devices_never_change() -> None:
    env = VoltVarEnv("wscc9", "normal")
    w = RidReduction(env, ["Capacitor 2", "Battery 1"], [9])
    obs, _ = w.reset(seed=0)
    start = env.device_state()
    seen_battery = set()
    for _ in range(24):
        a = w.action_space.sample()
        obs, _, term, trunc, info = w.step(a)
        assert obs in w.observation_space
        d = env.device_state()
        assert d.cap_on[0] == start.cap_on[0]  # Capacitor 1 holds
        assert d.tap_pos == start.tap_pos  # every OLTC holds
        seen_battery.add(round(d.battery_frac[0], 4))
        if term or trunc:
            break
    assert len(seen_battery) > 1  # the acting battery does act


def test_reduced_observation_is_a_slice_of_the_full_one() -> None:
    env = VoltVarEnv("ieee24", "normal")
    w = RidReduction(env, ["Capacitor 6", "OLTC 11-9"], [3, 6])
    obs, _ = w.reset(seed=2)
    full = env._obs()  # the same state seen unreduced
    np.testing.assert_array_equal(obs, full[w.obs_index])
    sl = env.obs_layout.slices()
    assert list(w.obs_index[:2]) == [sl["vm_pu"].start + 2, sl["vm_pu"].start + 5]


def test_bad_input() -> None:
    env = VoltVarEnv("wscc9", "normal")
    with pytest.raises(InputError):
        RidReduction(env, ["Capacitor 9"], [5])
    with pytest.raises(InputError):
        RidReduction(env, ["Capacitor 1"], [10])
    w = RidReduction(env, ["Capacitor 1"], [5])
    w.reset(seed=0)
    with pytest.raises(InputError):
        w.step(np.array([1, 0]))
    with pytest.raises(InputError):
        RidReduction.from_rid(VoltVarEnv("ieee24", "normal"), rid_for_case("wscc9", "normal"))


def test_wrapper_and_loader_share_the_reduction() -> None:
    from gridresponder.policy.transforms import Reduction

    env = VoltVarEnv("wscc9", "dos-battery1")
    w = RidReduction(env, ["Battery 1", "Capacitor 1"], [9, 4])
    assert w.reduction == Reduction.of(
        env.layout, env.obs_layout, ["Capacitor 1", "Battery 1"], [4, 9]
    )
    assert w.acting == ("Capacitor 1", "Battery 1") and w.monitored_buses == (4, 9)
