"""LoadedPolicy: the shipped (and freshly built) policies act without the env as they do in it."""

import json
from pathlib import Path

import numpy as np
import pytest
from sb3_contrib import MaskablePPO
from stable_baselines3 import PPO

from gridresponder.agents.envs import RidReduction, TapDelta, agent_view
from gridresponder.agents.policy import (
    held_devices,
    load_pretrained,
)
from gridresponder.cases import load_case
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.policy import LoadedPolicy, ReducedSpace, case_policy_path, load_policy

DAY = 9


def _current(env: VoltVarEnv) -> dict[str, float]:
    """Every device's true setting, by hand from the env's device state."""
    d = env.device_state()
    pmax = [b.p_max_mw for b in env.case.batteries]
    vals = [float(c) for c in d.cap_on] + [float(t) for t in d.tap_pos]
    vals += [f * p for f, p in zip(d.battery_frac, pmax, strict=True)]
    return dict(zip(env.case.devices.names, vals, strict=True))


def _settings_by_hand(env: VoltVarEnv, action) -> dict[str, float]:
    d = env.layout.decode(action)
    pmax = [b.p_max_mw for b in env.case.batteries]
    vals = [float(c) for c in d.cap_on] + [float(t) for t in d.tap_pos]
    vals += [f * p for f, p in zip(d.battery_frac, pmax, strict=True)]
    return dict(zip(env.case.devices.names, vals, strict=True))


def _compare_over_a_day(policy: LoadedPolicy, env: VoltVarEnv) -> int:
    """Step ``env`` a day by the wrapper path; ``policy.act`` must agree every hour."""
    m = policy.meta
    view = agent_view(env, m.rid, m.tap_delta_steps, m.toggle_caps)
    red = view.env if isinstance(view, TapDelta) else view
    red = red if isinstance(red, RidReduction) else None
    obs, _ = env.reset(seed=0, options={"day": DAY})
    held_hours = 0
    for _ in range(24):
        o = red.reduce_observation(obs) if red is not None else obs
        if policy.masked:
            mask = view.get_wrapper_attr("action_masks")()
            a, _ = policy.model.predict(o, deterministic=True, action_masks=mask)
        else:
            a, _ = policy.model.predict(o, deterministic=True)
        full = view.action(a) if isinstance(view, TapDelta) else np.asarray(a)
        if isinstance(view, TapDelta) and not m.toggle_caps:  # the tap arithmetic, by hand
            hold = env.hold_action()
            devs = red.acting_index.tolist() if red is not None else list(range(env.layout.size))
            for i, k in enumerate(devs):
                nc, no = env.layout.n_cap, env.layout.n_oltc
                if nc <= k < nc + no:
                    want = min(max(hold[k] + int(a[i]) - m.tap_delta_steps, 0), 32)
                    assert full[i] == want
        full = red.full_action(full) if red is not None else full
        expected = _settings_by_hand(env, full)
        down = env.unreachable_now()
        reachable = {n: n not in down for n in env.case.devices.names}
        acting = m.rid.acting if m.rid is not None else env.case.devices.names
        got = policy.act(obs, _current(env), reachable)
        assert got == {n: v for n, v in expected.items() if n in acting and reachable[n]}
        held_hours += bool(down)
        obs, _, term, trunc, _ = env.step(full)
        if term or trunc:
            break
    assert env.hour == 24
    return held_hours


@pytest.mark.parametrize(
    ("case", "scenario"), [("wscc9", "dos-battery1"), ("wscc9", "line-outage"), ("ieee24", "uc1")]
)
def test_shipped_case_policies_act_as_in_the_env(case, scenario):
    """One policy per case, on scenarios of its case: the env-free path acts as the env's."""
    policy = load_policy(case_policy_path(case))
    assert policy.meta.case == case and policy.meta.scenario == "mixture"
    env = VoltVarEnv(case, scenario, comms=policy.meta.comms, observe_topology=True)
    assert policy.obs_layout(env.case) == env.obs_layout
    assert policy.observes_comms and policy.observes_topology
    held = _compare_over_a_day(policy, env)
    if scenario == "dos-battery1":
        assert held > 0  # the DoS hours were exercised (Battery 1 absent from the result)


def _save(model, tmp_path: Path, meta: dict) -> Path:
    path = tmp_path / "model.zip"
    model.save(path)
    (tmp_path / "model.json").write_text(json.dumps(meta), encoding="utf-8")
    return path


def test_rid_masked_toggle_policy(tmp_path):
    """A RID-reduced MaskablePPO with capacitor toggles and tap deltas (untrained weights)."""
    env = VoltVarEnv("wscc9", "dos-battery1")
    oltc = env.case.oltcs[0].name
    rid = ReducedSpace(("Capacitor 1", oltc, "Battery 1"), (5, 9), 50.0, 50.0, "rid")
    view = agent_view(env, rid, 2, True)
    model = MaskablePPO("MlpPolicy", view, seed=1, device="cpu")
    meta = {"algo": "maskable-ppo", "case": "wscc9", "scenario": "dos-battery1",
            "comms": "auto", "rid": rid.to_dict(),
            "config": {"tap_delta_steps": 2, "toggle_caps": True}}  # fmt: skip
    policy = load_policy(_save(model, tmp_path, meta))
    assert policy.masked and policy.reduction.acting == rid.acting
    assert _compare_over_a_day(policy, VoltVarEnv("wscc9", "dos-battery1")) > 0


def test_continuous_policy_without_comms(tmp_path):
    env = VoltVarEnv("wscc9", "normal", battery="continuous")
    model = PPO("MlpPolicy", env, seed=2, device="cpu")
    meta = {"algo": "ppo", "case": "wscc9", "scenario": "normal", "comms": "ideal", "rid": None}
    policy = load_policy(_save(model, tmp_path, meta))
    assert policy.action_layout.continuous and not policy.observes_comms
    _compare_over_a_day(policy, VoltVarEnv("wscc9", "normal", battery="continuous"))


def test_bad_input(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_policy(tmp_path / "none.zip")
    env = VoltVarEnv("wscc9", "normal")
    model = PPO("MlpPolicy", env, seed=0, device="cpu")
    path = tmp_path / "m.zip"
    model.save(path)
    with pytest.raises(InputError, match="no sidecar"):
        load_policy(path)
    (tmp_path / "m.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(InputError, match="cannot read sidecar"):
        load_policy(path)
    (tmp_path / "m.json").write_text(json.dumps({"algo": "ppo"}), encoding="utf-8")
    with pytest.raises(InputError, match="no 'case'"):
        load_policy(path)
    meta = {"algo": "ppo", "case": "ieee24", "scenario": "normal", "comms": "ideal"}
    (tmp_path / "m.json").write_text(json.dumps(meta), encoding="utf-8")
    with pytest.raises(InputError, match="expects observations of shape") as err:
        load_policy(path)
    assert "\n" not in str(err.value)
    meta["case"] = "wscc9"
    (tmp_path / "m.json").write_text(json.dumps(meta), encoding="utf-8")
    policy = load_policy(path)
    obs, _ = env.reset(seed=0, options={"day": DAY})
    reachable = dict.fromkeys(env.case.devices.names, True)
    with pytest.raises(InputError, match="missing"):
        policy.act(obs, _current(env), {"Capacitor 1": True})
    with pytest.raises(InputError, match="miss"):
        policy.act(obs, {"Capacitor 1": 0.0}, reachable)
    with pytest.raises(InputError, match="shape"):
        policy.act(obs[:-1], _current(env), reachable)
    with pytest.raises(InputError, match="wscc9"):
        policy.obs_layout(load_case("ieee24"))


def test_case_policy_path():
    assert case_policy_path("wscc9").name == "wscc9.zip"
    assert case_policy_path("ieee24").name == "ieee24.zip"
    assert case_policy_path("ieee24-rid") is None
    with pytest.raises(InputError, match="not a case name"):
        case_policy_path("../wscc9")


def test_agent_policy_is_the_loaded_policy_on_the_env():
    agent = load_pretrained("wscc9")
    env = VoltVarEnv("wscc9", "dos-battery1", **agent.env_kwargs())
    obs, _ = env.reset(seed=0, options={"day": DAY})
    for _ in range(8):
        a = agent.act(obs, env)
        want = agent.policy.full_action(obs, env.hold_action(), held_devices(obs, env))
        assert env.action_space.contains(a) and np.array_equal(a, want)
        obs, *_ = env.step(a)
    with pytest.raises(InputError, match="expects observations"):
        agent.reset(VoltVarEnv("wscc9", "normal"))  # no comms blocks
