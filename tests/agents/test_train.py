import csv
import json

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

from gridresponder.agents.callbacks import EPISODE_COLUMNS
from gridresponder.agents.config import TrainConfig, load_config, make_config
from gridresponder.agents.train import algo_class, train
from gridresponder.env.day import TEST_DAYS, TRAIN_DAYS
from gridresponder.errors import InputError

TINY = {
    "n_envs": 2,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "a2c_n_steps": 8,
    "checkpoint_every_steps": 64,
    "net_arch": (16, 16),
}


def tiny(**kw: object) -> TrainConfig:
    return make_config({**TINY, "case": "wscc9", "scenario": "dos-battery1", **kw})


def params(path):
    model = algo_class(json.loads((path.parent / "model.json").read_text())["algo"]).load(path)
    return {k: v.detach().numpy() for k, v in model.policy.state_dict().items()}


def test_defaults_split_matches_env():
    cfg = TrainConfig()
    assert cfg.train_days == TRAIN_DAYS and cfg.held_out_days == TEST_DAYS
    assert not set(cfg.train_days) & set(cfg.held_out_days)
    legacy = make_config({"holdout_every": 5, "holdout_offset": 4})  # the shipped sidecars
    assert len(legacy.train_days) == 364 - 364 // 5 - (1 if 364 % 5 > 4 else 0)
    assert not set(legacy.train_days) & set(legacy.held_out_days)
    assert set(legacy.held_out_days) <= set(TEST_DAYS)
    assert all(d % 5 == 4 for d in legacy.held_out_days)


def test_toml_overrides_and_cli_overrides(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('algo = "a2c"\nlearning_rate = 1\nnet_arch = [32, 32]\nseed = 3\n')
    cfg = load_config(p, seed=5, rid=None)
    assert (cfg.algo, cfg.learning_rate, cfg.net_arch, cfg.seed) == ("a2c", 1.0, (32, 32), 5)
    assert load_config(None, **{}) == TrainConfig()
    round_trip = tmp_path / "r.toml"
    round_trip.write_text(cfg.to_toml())
    assert load_config(round_trip) == cfg


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("bogus = 1\n", "unknown key"),
        ('n_envs = "8"\n', "n_envs must be int"),
        ("rid = 1\n", "rid must be bool"),
        ('algo = "dqn"\n', "unknown algo"),
        ("gamma = 2.0\n", "gamma"),
        ("n_envs = [\n", "malformed"),
        ("bc_dagger_rounds = 2\n", "bc_dagger_rounds needs a bc_teacher"),
        ('bc_teacher = "rule"\nbc_dagger_rounds = -1\n', "bc_dagger_rounds must be >= 0"),
    ],
)
def test_bad_config(tmp_path, text, match):
    p = tmp_path / "c.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        load_config(p)


def test_missing_config_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_config(tmp_path / "nope.toml")


@pytest.mark.parametrize("algo", ["ppo", "a2c", "maskable-ppo"])
def test_tiny_training_writes_logs(tmp_path, algo):
    out = tmp_path / algo
    r = train(tiny(algo=algo, total_steps=192), out)
    assert r.num_timesteps >= 192 and r.model_path.is_file()
    for name in ("config.toml", "model.json", "episodes.csv", "voltages.csv", "progress.csv"):
        assert (out / name).is_file(), name
    with (out / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and tuple(rows[0]) == EPISODE_COLUMNS
    row = rows[0]
    terms = sum(float(row[k]) for k in ("f_volt", "f_ctrl", "f_power", "f_diverge"))
    assert float(row["reward"]) == pytest.approx(-terms)
    assert "train/" in (out / "progress.csv").read_text()
    meta = json.loads((out / "model.json").read_text())
    assert meta["algo"] == algo and meta["config"]["total_steps"] == 192


def test_rid_training(tmp_path):
    r = train(tiny(rid=True, total_steps=64), tmp_path / "rid")
    meta = json.loads((tmp_path / "rid" / "model.json").read_text())
    assert meta["rid"]["acting"] and r.num_timesteps == 64


def test_same_seed_same_weights(tmp_path):
    a = train(tiny(total_steps=128, seed=7), tmp_path / "a")
    b = train(tiny(total_steps=128, seed=7), tmp_path / "b")
    c = train(tiny(total_steps=128, seed=8), tmp_path / "c")
    pa, pb, pc = params(a.model_path), params(b.model_path), params(c.model_path)
    assert all(np.array_equal(pa[k], pb[k]) for k in pa)
    assert not all(np.array_equal(pa[k], pc[k]) for k in pa)


class _Interrupt(BaseCallback):
    def __init__(self, at_steps: int) -> None:
        super().__init__()
        self.at_steps = at_steps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at_steps:
            raise KeyboardInterrupt
        return True


def test_resume_after_interruption(tmp_path):
    cfg = tiny(total_steps=256)
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(cfg, out, callbacks=[_Interrupt(150)])
    saved = json.loads((out / "checkpoints" / "latest.json").read_text())["num_timesteps"]
    assert 0 < saved < 256
    with pytest.raises(InputError, match="already holds a run"):
        train(cfg, out)
    r = train(cfg, out, resume=True)
    assert r.resumed_from_steps == saved
    assert r.num_timesteps == train(cfg, tmp_path / "straight").num_timesteps == 256
    with (out / "episodes.csv").open() as f:
        steps = [int(row["timesteps"]) for row in csv.DictReader(f)]
    assert steps == sorted(steps) and steps[-1] <= 256


def test_resume_errors(tmp_path):
    with pytest.raises(InputError, match="nothing to resume"):
        train(tiny(total_steps=64), tmp_path / "none", resume=True)
    train(tiny(total_steps=64), tmp_path / "run")
    with pytest.raises(InputError, match="config differs"):
        train(tiny(total_steps=128, seed=9), tmp_path / "run", resume=True)


def test_init_from_starts_from_the_given_models_weights(tmp_path):
    from gridresponder.agents.envs import make_vec_env
    from gridresponder.agents.train import init_weights_path, make_model, warm_start

    a = train(tiny(total_steps=128, seed=7), tmp_path / "a")
    cfg = tiny(total_steps=64, seed=8, init_from=str(tmp_path / "a"))
    assert init_weights_path(cfg) == a.model_path
    fresh = make_model(cfg, make_vec_env(cfg, None))
    before = {k: v.detach().numpy().copy() for k, v in fresh.policy.state_dict().items()}
    warm_start(fresh, init_weights_path(cfg))
    got = {k: v.detach().numpy() for k, v in fresh.policy.state_dict().items()}
    want = params(a.model_path)
    assert all(np.array_equal(got[k], want[k]) for k in want)
    assert not all(np.array_equal(before[k], want[k]) for k in want)
    b = train(cfg, tmp_path / "b")  # and a run from it trains on, recording where it began
    meta = json.loads((b.out_dir / "model.json").read_text())
    assert meta["config"]["init_from"] == str(tmp_path / "a")
    assert meta["warm_start"]["model"] == str(a.model_path)
    assert meta["warm_start"]["num_timesteps"] == a.num_timesteps


def test_init_from_errors(tmp_path):
    from gridresponder.agents.envs import make_vec_env
    from gridresponder.agents.train import init_weights_path, make_model, warm_start

    with pytest.raises(InputError, match="model file not found"):
        train(tiny(init_from=str(tmp_path / "nope")), tmp_path / "x")
    assert not (tmp_path / "x").exists()  # checked before the run folder is made
    with pytest.raises(InputError, match="choose one"):
        tiny(init_from="pretrained", bc_teacher="greedy")
    a = train(tiny(total_steps=64), tmp_path / "a")
    other = tiny(net_arch=(8, 8), init_from=str(a.model_path))
    model = make_model(other, make_vec_env(other, None))
    with pytest.raises(InputError, match="does not fit"):
        warm_start(model, init_weights_path(other))
