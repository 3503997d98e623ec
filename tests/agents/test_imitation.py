"""Behaviour cloning (agents/imitation.py) and the warm start it gives a training run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gridresponder.agents.config import make_config
from gridresponder.agents.imitation import clone, demonstrate, relative_action
from gridresponder.agents.train import LinearSchedule, algo_class, make_model, train
from gridresponder.cases import load_case
from gridresponder.cases.layout import ActionLayout
from gridresponder.policy.transforms import TapDeltaCoding

TINY = {
    "case": "wscc9",
    "scenario": "normal",
    "n_envs": 2,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "net_arch": (32, 32),
    "bc_teacher": "rule",
    "bc_days": 3,
    "algo": "maskable-ppo",
}


def test_relative_action_inverts_the_coding_and_clips_long_tap_moves():
    layout = ActionLayout.of(load_case("wscc9"))
    k = 2
    coding = TapDeltaCoding.of(layout, list(range(layout.size)), k, True)
    rng = np.random.default_rng(0)
    nvec = np.asarray(layout.nvec)
    for _ in range(200):
        hold = rng.integers(0, nvec)
        want = rng.integers(0, nvec)
        rel = relative_action(coding, want, hold)
        back = coding.absolute(rel, hold)
        for i in coding.tap_entries:  # a move of more than k steps is cut to k
            assert back[i] == hold[i] + np.clip(want[i] - hold[i], -k, k)
        others = [i for i in range(layout.size) if i not in coding.tap_entries]
        assert np.array_equal(back[others], want[others])


def test_the_schedule_stops_at_zero_past_the_last_step():
    lr = LinearSchedule(1e-3, anneal=True)
    assert lr(1.0) == 1e-3 and lr(0.5) == pytest.approx(5e-4) and lr(0.0) == 0.0
    assert lr(-2047.0) == 0.0  # total_steps = 1 ends a 2048-step rollout at -2047
    assert LinearSchedule(1e-3, anneal=False)(-1.0) == 1e-3


def test_demonstrations_hold_the_teachers_hours_and_their_returns():
    cfg = make_config(TINY)
    demos = demonstrate(cfg)
    n = len(demos.obs)
    assert n == 3 * 24  # three whole days
    assert demos.actions.shape[0] == demos.masks.shape[0] == demos.returns.shape[0] == n
    # every recorded action is allowed by the hour's mask
    nvec = np.asarray(TapDeltaCoding.of(ActionLayout.of(load_case("wscc9")),
                                        list(range(demos.actions.shape[1])),
                                        cfg.tap_delta_steps, cfg.toggle_caps).nvec)  # fmt: skip
    starts = np.concatenate([[0], np.cumsum(nvec)[:-1]])
    assert demos.masks[np.arange(n)[:, None], starts + demos.actions].all()
    # the returns-to-go are discounted backwards within each day and restart at its end:
    # the hourly rewards they imply add up to the teacher's mean day reward
    day_rewards = []
    for day in range(3):
        g = demos.returns[day * 24 : (day + 1) * 24].astype(np.float64)
        r = np.append(g[:-1] - cfg.gamma * g[1:], g[-1])  # each hour's own scaled reward
        assert np.all(r <= 1e-4)  # the env's reward is a penalty
        day_rewards.append(r.sum() / cfg.reward_scale)
    assert np.mean(day_rewards) == pytest.approx(demos.teacher_reward, rel=1e-4, abs=1e-6)
    assert demos.teacher_violations >= 0


def test_cloning_fits_the_teacher():
    cfg = make_config(TINY)
    demos = demonstrate(cfg)
    from gridresponder.agents.envs import make_vec_env

    model = make_model(cfg, make_vec_env(cfg, None))
    before = clone(model, demos, epochs=1, seed=0)
    after = clone(model, demos, epochs=2000, seed=0)  # 72 hours: one batch an epoch
    assert after["bc_nll"] < before["bc_nll"]
    assert after["bc_accuracy"] >= 0.9  # the rule is a function of the observed voltages


def test_a_one_rollout_run_after_cloning_keeps_the_cloned_policy(tmp_path):
    # total_steps = 1 still runs one PPO update; past the last step its learning rate is 0,
    # so the saved policy is the cloned one (before the schedule fix it was -0.61)
    cfg = make_config({**TINY, "bc_epochs": 50, "total_steps": 1})
    r = train(cfg, tmp_path / "bc")
    meta = json.loads((tmp_path / "bc" / "model.json").read_text())
    model = algo_class(cfg.algo).load(r.model_path, device="cpu")
    demos = demonstrate(cfg)  # the same seeds: the same hours
    pred, _ = model.predict(demos.obs, deterministic=True, action_masks=demos.masks)
    acc = float(np.mean(np.all(pred == demos.actions, axis=1)))
    assert acc == pytest.approx(meta["imitation"]["bc_accuracy"])


class _Constant:
    """A learner that always answers ``action`` (it takes no action masks)."""

    policy = object()

    def __init__(self, action: np.ndarray) -> None:
        self.action = action

    def predict(self, obs, deterministic=True):
        return self.action, None


def test_a_dagger_round_follows_the_learner_and_labels_with_the_teacher():
    from gridresponder.agents.baselines import RulePolicy
    from gridresponder.env.voltvar import VoltVarEnv

    cfg = make_config({**TINY, "bc_days": 2})
    layout = ActionLayout.of(load_case("wscc9"))
    coding = TapDeltaCoding.of(layout, list(range(layout.size)), cfg.tap_delta_steps, False)
    const = np.asarray(coding.nvec) - 1  # every device at its last code
    r = 30  # the teacher's share of the hours, 0.5 ** 30, is nil
    demos = demonstrate(cfg, learner=_Constant(const), round_index=r)
    # replay independently: the learner's actions drive the env, the rule labels each hour
    env = VoltVarEnv("wscc9", "normal", days=cfg.train_days, comms="ideal")
    teacher = RulePolicy()
    rng = np.random.default_rng([cfg.seed + 10_000, r])
    row, acted_viol = 0, 0
    for i in range(2):
        day = cfg.train_days[int(rng.integers(len(cfg.train_days)))]
        rng.integers(1)  # the scenario draw (one scenario)
        obs, _ = env.reset(seed=cfg.seed + 10_000 + r * 2 + i, options={"day": day})
        teacher.reset(env)
        done = False
        while not done:
            hold = env.hold_action()
            label = relative_action(coding, np.asarray(teacher.act(obs, env)), hold)
            assert np.array_equal(demos.obs[row], obs)
            assert np.array_equal(demos.actions[row], label)
            obs, _, term, trunc, info = env.step(coding.absolute(const, hold))
            acted_viol += info["violations"]
            done, row = term or trunc, row + 1
    assert row == len(demos.obs)
    assert demos.teacher_violations == pytest.approx(acted_viol / 2)
    assert not np.all(demos.actions == const)  # the labels are the teacher's, not the learner's


def test_imitate_adds_a_round_of_hours_per_dagger_round():
    from gridresponder.agents.envs import make_vec_env
    from gridresponder.agents.imitation import imitate

    cfg = make_config({**TINY, "bc_days": 1, "bc_epochs": 5, "bc_dagger_rounds": 2})
    model = make_model(cfg, make_vec_env(cfg, None))
    out = imitate(cfg, model)
    assert out["bc_samples"] == 3 * 24
    for r in (1, 2):
        assert 0.0 <= out[f"dagger_accuracy_{r}"] <= 1.0 and out[f"dagger_violations_{r}"] >= 0
    assert out["teacher_violations"] == demonstrate(cfg).teacher_violations  # round 0's
