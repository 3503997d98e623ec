import json

import pytest
import typer
from typer.testing import CliRunner

from gridresponder.agents.config import make_config
from gridresponder.agents.evaluate import METRICS
from gridresponder.agents.evaluate_agent import evaluate_agent, evaluation_days
from gridresponder.agents.policy import AgentPolicy, load_agent, load_pretrained
from gridresponder.agents.train import train
from gridresponder.cases.calendar import TEST_DAYS, TRAIN_DAYS
from gridresponder.cli import commands_agents
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

TINY = {
    "n_envs": 2,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "net_arch": (16, 16),
    "total_steps": 64,
    "case": "wscc9",
    "scenario": "dos-battery1",
}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "tiny"
    train(make_config(TINY), out)
    return out


@pytest.fixture(scope="module")
def tiny_rid_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "tiny_rid"
    train(make_config({**TINY, "rid": True, "algo": "maskable-ppo"}), out)
    return out


def test_evaluate_returns_baseline_keys(tiny_run):
    r = evaluate_agent(tiny_run / "model.zip", "wscc9", scenario="dos-battery1", days=2,
                       yardsticks=("noop", "rule", "greedy"))  # fmt: skip
    assert set(r["policies"]) == {"agent", "noop", "rule", "greedy"}
    for m in r["policies"].values():
        assert set(m) == {*METRICS, "score"}
        assert m["score"] is None  # no mpc run: nothing to normalise by
    assert set(r["days"]) <= set(make_config({}).held_out_days)
    assert r["split"] == "test"


def test_rid_masked_agent_acts_on_full_env(tiny_rid_run):
    agent = load_agent(tiny_rid_run)
    env = VoltVarEnv("wscc9", "dos-battery1")
    obs, _ = env.reset(seed=0, options={"day": 4})
    agent.reset(env)
    a = agent.act(obs, env)
    assert env.action_space.contains(a)
    r = evaluate_agent(agent, "wscc9", scenario="dos-battery1", days=list(TEST_DAYS[:2]),
                       yardsticks=("noop",))  # fmt: skip
    assert set(r["policies"]) == {"agent", "noop"}


def test_evaluate_errors(tiny_run, tmp_path):
    with pytest.raises(InputError, match="not found"):
        evaluate_agent(tmp_path / "missing.zip", "wscc9", scenario="normal", days=1)
    with pytest.raises(InputError, match="trained on case wscc9"):
        evaluate_agent(tiny_run, "ieee24", scenario="uc1", days=1)
    with pytest.raises(InputError, match="--days"):
        evaluation_days("test", 1000, load_agent(tiny_run))
    with pytest.raises(InputError, match="days-split"):
        evaluation_days("train", 2, None)
    with pytest.raises(InputError, match="not a test day"):
        evaluation_days("test", [TRAIN_DAYS[0]], None)
    legacy = {**TINY, "holdout_every": 5}  # trains on every test day with d % 5 != 4
    legacy_run = tmp_path / "legacy"
    train(make_config(legacy), legacy_run)
    trained_test_day = next(d for d in TEST_DAYS if d % 5 != 4)
    with pytest.raises(InputError, match="training day"):
        evaluation_days("test", [trained_test_day], load_agent(legacy_run))
    with pytest.raises(InputError, match="not both"):
        evaluate_agent(None, "wscc9", scenario="normal", families=("dos",), days=1)
    with pytest.raises(InputError, match="unknown yardstick"):
        evaluate_agent(None, "wscc9", scenario="normal", days=1, yardsticks=("search",))
    with pytest.raises(InputError, match="no pretrained policy"):
        load_pretrained("ieee24-rid")


def test_pretrained_wscc9_dos():
    agent = load_pretrained("wscc9")
    assert isinstance(agent, AgentPolicy)
    env = VoltVarEnv("wscc9", "dos-battery1", **agent.env_kwargs())
    obs, _ = env.reset(seed=0, options={"day": 4})
    assert env.action_space.contains(agent.act(obs, env))


def _app() -> typer.Typer:
    app = typer.Typer()
    commands_agents.register(app)
    return app


def test_cli_evaluate_json(tiny_run):
    res = CliRunner().invoke(
        _app(),
        [
            "evaluate",
            "--model",
            str(tiny_run),
            "--case",
            "wscc9",
            "--scenario",
            "dos-battery1",
            "--days",
            "1",
            "--policies",
            "noop,rule,greedy",
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    assert set(json.loads(res.stdout)["policies"]) == {"agent", "noop", "rule", "greedy"}


def test_cli_train_and_bad_input(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("n_envs = 2\nn_steps = 16\nbatch_size = 16\nn_epochs = 1\n")
    out = tmp_path / "run"
    args = [
        "train",
        "--case",
        "wscc9",
        "--scenario",
        "normal",
        "--algo",
        "a2c",
        "--config",
        str(cfg),
        "--total-steps",
        "48",
        "--out",
        str(out),
        "--json",
    ]
    res = CliRunner().invoke(_app(), args)
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["num_timesteps"] == 48
    res = CliRunner().invoke(
        _app(), ["train", "--out", str(out), "--resume", "--total-steps", "96", "--json"]
    )
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["resumed_from_steps"] == 48
    for bad in (["--algo", "dqn"], ["--config", str(tmp_path / "none.toml")]):
        res = CliRunner().invoke(_app(), ["train", "--out", str(tmp_path / "x"), *bad])
        assert isinstance(res.exception, InputError)
    res = CliRunner().invoke(
        _app(), ["evaluate", "--model", str(tmp_path / "none.zip"), "--case", "wscc9"]
    )
    assert isinstance(res.exception, InputError)


def test_evaluate_in_the_plant_mode_runs_every_policy_on_the_plant():
    from gridresponder.agents.baselines import NoOpPolicy

    days = list(TEST_DAYS[:2])
    r = evaluate_agent(None, "wscc9", scenario="dos-battery1", days=days, yardsticks=("noop",),
                       comms="plant")  # fmt: skip
    assert r["comms"] == "plant"
    env = VoltVarEnv("wscc9", "dos-battery1", comms="plant")
    noop, total = NoOpPolicy(), 0
    for i, day in enumerate(days):  # day i reset with seed + i (seed 0), as evaluate does
        obs, _ = env.reset(seed=i, options={"day": day})
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(noop.act(obs, env))
            total += info["violations"]
            done = term or trunc
    assert r["policies"]["noop"]["violations"] == pytest.approx(total / len(days))
    with pytest.raises(InputError, match="comms must be one of dos, plant"):
        evaluate_agent(None, "wscc9", scenario="normal", days=1, yardsticks=("noop",),
                       comms="ideal")  # fmt: skip
    res = CliRunner().invoke(_app(), ["evaluate", "--case", "wscc9", "--model", "none",
                                      "--comms", "ideal", "--days", "1"])  # fmt: skip
    assert isinstance(res.exception, InputError) and "--comms must be dos or plant" in str(
        res.exception
    )
