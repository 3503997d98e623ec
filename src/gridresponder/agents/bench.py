"""PPO training throughput: what ``gridresponder train`` pays per env step, end to end.

:func:`bench_train` trains a fresh PPO for a fixed budget (rollouts, minibatch updates,
checkpoints and episode logs included, into a temporary folder) and reports env steps per
second of wall time, for the training config it is given and for the learner alone (the
same PPO on a do-nothing env with the same spaces, :class:`NullVecEnv`): the gap between
the two is what the env costs.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
import torch
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from gridresponder.agents.config import TrainConfig
from gridresponder.agents.envs import make_vec_env
from gridresponder.agents.train import make_model, train, unchecked_distributions


class NullVecEnv(VecEnv):
    """A do-nothing vector env with given spaces: 24-step episodes, zero reward, fixed obs."""

    def __init__(self, like: VecEnv) -> None:
        super().__init__(like.num_envs, like.observation_space, like.action_space)
        shape = tuple(like.observation_space.shape or ())
        self._obs = np.zeros((like.num_envs, *shape), dtype=np.float32)
        self._t = 0
        self.render_mode = None

    def reset(self) -> npt.NDArray[np.float32]:  # noqa: D102
        self._t = 0
        return self._obs.copy()

    def step_async(self, actions: npt.NDArray[Any]) -> None:  # noqa: D102
        pass

    def step_wait(self) -> VecEnvStepReturn:  # noqa: D102
        self._t += 1
        done = self._t % 24 == 0
        dones = np.full(self.num_envs, done)
        infos: list[dict[str, Any]] = [
            {"terminal_observation": self._obs[0]} if done else {} for _ in range(self.num_envs)
        ]
        return self._obs.copy(), np.zeros(self.num_envs, dtype=np.float32), dones, infos

    def close(self) -> None:  # noqa: D102
        pass

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:  # noqa: D102
        return [None for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:  # noqa: D102
        pass

    def env_method(self, method_name: str, *args: Any, indices: VecEnvIndices = None,
                   **kwargs: Any) -> list[Any]:  # fmt: skip
        """One ``None`` per env (nothing to call)."""
        return [None for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]],
                       indices: VecEnvIndices = None) -> list[bool]:  # fmt: skip
        """No env is wrapped."""
        return [False for _ in self._get_indices(indices)]


def bench_train(cfg: TrainConfig, *, learner_only: bool = True) -> dict[str, Any]:
    """Train ``cfg`` for ``cfg.total_steps`` and time it.

    Args:
        cfg: the training config (case, scenario, vec env, n_envs, rollout and epochs).
        learner_only: also time the same PPO on :class:`NullVecEnv`.

    Returns:
        ``{"case", "scenario", "algo", "vec_env", "n_envs", "n_steps", "batch_size",
        "n_epochs", "total_steps", "steps_per_s", "wall_s", "learner_steps_per_s",
        "load_average"}``.
    """
    with tempfile.TemporaryDirectory() as out:
        res = train(cfg, out, progress=False)
    learner = None
    if learner_only:
        torch.set_num_threads(cfg.torch_threads)
        env = NullVecEnv(make_vec_env(cfg, None))
        model = make_model(cfg, env)
        t0 = time.perf_counter()
        with unchecked_distributions():  # as train() runs it
            model.learn(total_timesteps=cfg.total_steps)
        learner = model.num_timesteps / (time.perf_counter() - t0)
    keys = ("case", "scenario", "algo", "vec_env", "n_envs", "n_steps", "batch_size", "n_epochs",
            "total_steps")  # fmt: skip
    conf = dataclasses.asdict(cfg)
    return {
        **{k: conf[k] for k in keys},
        "steps_per_s": res.steps_per_s,
        "wall_s": res.wall_time_s,
        "learner_steps_per_s": learner,
        "load_average": os.getloadavg()[0],
    }
