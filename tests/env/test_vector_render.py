"""Several envs in one process (and in subprocesses), and rendering."""

import functools

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import gridresponder  # noqa: F401
from gridresponder.env.voltvar import VoltVarEnv


def test_sync_vector_env_runs_independent_copies():
    venv = gym.vector.SyncVectorEnv(
        [functools.partial(VoltVarEnv, "wscc9", "dos-battery1") for _ in range(3)]
    )
    obs, _ = venv.reset(seed=[1, 2, 1])
    assert obs.shape == (3, venv.single_observation_space.shape[0])
    np.testing.assert_array_equal(obs[0], obs[2])
    for _ in range(30):  # crosses the autoreset at the end of the day
        obs, r, term, trunc, info = venv.step(venv.action_space.sample())
    assert np.isfinite(r).all()
    venv.close()


def test_dummy_vec_env_two_cases_in_one_process():
    venv = DummyVecEnv([lambda: VoltVarEnv("ieee24", "uc1"), lambda: VoltVarEnv("ieee24", "uc1")])
    venv.seed(0)
    venv.reset()
    for _ in range(26):
        venv.step(np.stack([venv.action_space.sample() for _ in range(2)]))
    venv.close()


@pytest.mark.slow
def test_subprocess_vector_envs():
    venv = gym.vector.AsyncVectorEnv([functools.partial(VoltVarEnv, "wscc9") for _ in range(2)])
    venv.reset(seed=0)
    venv.step(venv.action_space.sample())
    venv.close()
    sb = SubprocVecEnv([functools.partial(VoltVarEnv, "wscc9") for _ in range(2)])
    sb.reset()
    sb.step(np.stack([sb.action_space.sample() for _ in range(2)]))
    sb.close()


def test_render_returns_an_rgb_array():
    env = gym.make("gridresponder/VoltVar-v0", case="wscc9", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 0  # something was drawn
    env.close()
