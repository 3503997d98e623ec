import numpy as np

from gridresponder.agents.config import make_config
from gridresponder.agents.curves import Curve, read_curve, steps_to_fraction, trailing_mean
from gridresponder.agents.figures import (
    plot_bus_voltages,
    plot_heatmap,
    plot_reward_curves,
    rollout_day,
)
from gridresponder.agents.policy import load_agent
from gridresponder.agents.train import train
from gridresponder.env.voltvar import VoltVarEnv


def test_trailing_mean_oracle():
    assert trailing_mean(np.array([1.0, 3.0, 5.0, 7.0]), 2).tolist() == [1.0, 2.0, 4.0, 6.0]


def test_steps_to_fraction_oracle():
    # reward rises linearly from -1 to 0 over 100 episodes, then stays at 0 for 900
    r = np.concatenate([np.linspace(-1, 0, 101)[:-1], np.zeros(900)])
    c = Curve(np.arange(1, 1001) * 24, r, np.zeros(1000))
    # start = mean of first 1 episodes (window 1) = -1; final = 0; 95 % -> reward >= -0.05
    assert steps_to_fraction(c, 0.95, window=1) == 96 * 24
    flat = Curve(np.arange(1, 11), -np.ones(10), np.zeros(10))
    assert steps_to_fraction(flat) is None


def test_figures_from_a_tiny_run(tmp_path):
    cfg = make_config(
        {
            "n_envs": 2,
            "n_steps": 24,
            "batch_size": 24,
            "n_epochs": 1,
            "total_steps": 96,
            "case": "wscc9",
            "scenario": "dos-battery1",
        }
    )
    run = tmp_path / "run"
    train(cfg, run)
    curve = read_curve(run)
    p1 = plot_reward_curves(
        {"dos": {"PPO": curve}}, tmp_path / "c.png", "t", 2, {"dos": {"greedy": -0.01}}
    )
    agent = load_agent(run)
    trace = rollout_day(VoltVarEnv("wscc9", "dos-battery1"), agent, 4)
    assert trace.vm_pu.shape == (24, 9) and trace.tap_pos.shape == (24, 3)
    p2 = plot_heatmap(trace, tmp_path / "h.png", "t")
    p3 = plot_bus_voltages({"PPO": run}, tmp_path / "v.png", "t")
    for p in (p1, p2, p3):
        assert p.stat().st_size > 1000


def test_reproduce_quick(tmp_path):
    from gridresponder.agents.reproduce import reproduce

    r = reproduce(tmp_path, quick=True)
    assert len(r["figures"]) == 5 and (tmp_path / "summary.md").is_file()
    assert "uc2-ppo" in r["rid_savings"]
