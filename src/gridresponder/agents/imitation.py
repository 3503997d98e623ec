"""A warm start for the case policy: behaviour cloning of a yardstick on training days.

PPO from scratch on a case's whole scenario distribution learns slowly: on wscc9, 1.2 M
steps (25 min) left 13.5 violation bus-hours a day on 4 normal validation days where the
rule baseline leaves 0.75 (``docs/agents.md``, "The case policies"). So the case policy
first imitates a teacher (``greedy`` or ``rule`` of :mod:`gridresponder.agents.baselines`),
then PPO improves on it from there (:func:`gridresponder.agents.train.train` with
``bc_teacher`` set).

The teacher runs on **training days only** (``cfg.train_days``) and on the config's own
training scenarios (:func:`~gridresponder.agents.envs.training_scenarios`), in the env the
agent trains on (same channel, observation blocks and load perturbation); day ``i`` is reset
with ``cfg.seed + 10_000 + i``. Its actions are written in the agent's coding (OLTC moves as
relative steps clipped to ``±tap_delta_steps``; the env is stepped with that clipped action,
so the states are those the agent's coding can reach). The policy network is then fitted by
maximum likelihood on those actions (with the action masks of the hour) and the value
network on the teacher's discounted scaled returns.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from stable_baselines3.common.base_class import BaseAlgorithm

from gridresponder.agents.baselines import GreedyPolicy, Policy, RulePolicy
from gridresponder.agents.config import TrainConfig
from gridresponder.agents.envs import training_comms, training_scenarios
from gridresponder.cases.profiles import LoadPerturbation
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.policy.transforms import TapDeltaCoding

logger = logging.getLogger(__name__)

#: Teachers ``bc_teacher`` may name.
TEACHERS = ("greedy", "rule")
_SEED_OFFSET = 10_000


@dataclass(frozen=True)
class Demonstrations:
    """The teacher's hours.

    Attributes:
        obs: (n, obs size) float32 observations.
        actions: (n, n_entries) int64 actions in the agent's coding.
        masks: (n, sum(agent nvec)) bool action masks of the hour.
        returns: (n,) discounted returns-to-go of the scaled reward (the value target).
        teacher_reward: mean day reward of the teacher (unscaled).
        teacher_violations: mean violation bus-hours a day of the teacher.
    """

    obs: npt.NDArray[np.float32]
    actions: npt.NDArray[np.int64]
    masks: npt.NDArray[np.bool_]
    returns: npt.NDArray[np.float32]
    teacher_reward: float
    teacher_violations: float


def make_teacher(name: str) -> Policy:
    """The teacher ``name`` (:data:`TEACHERS`).

    Raises:
        InputError: an unknown teacher.
    """
    if name == "greedy":
        return GreedyPolicy()
    if name == "rule":
        return RulePolicy()
    raise InputError(f"config: bc_teacher must be one of {', '.join(TEACHERS)} or empty")


def demonstrate(cfg: TrainConfig, progress: Callable[[int], None] | None = None) -> Demonstrations:
    """Run the config's teacher on ``cfg.bc_days`` training days (module docstring)."""
    teacher = make_teacher(cfg.bc_teacher)
    scen = training_scenarios(cfg)
    scens = [scen] if isinstance(scen, str) else list(scen)
    perturb = LoadPerturbation() if cfg.load_perturbation else None
    env = VoltVarEnv(cfg.case, scens[0], days=cfg.train_days, comms=training_comms(cfg),
                     observe_topology=cfg.observe_topology, load_perturbation=perturb)  # fmt: skip
    coding = TapDeltaCoding.of(env.layout, list(range(env.layout.size)), cfg.tap_delta_steps,
                               cfg.toggle_caps)  # fmt: skip
    rng = np.random.default_rng(cfg.seed + _SEED_OFFSET)
    obs_rows: list[npt.NDArray[np.float32]] = []
    act_rows: list[npt.NDArray[np.int64]] = []
    mask_rows: list[npt.NDArray[np.bool_]] = []
    ret_rows: list[float] = []
    day_rewards, day_viol = [], []
    for i in range(cfg.bc_days):
        seed = cfg.seed + _SEED_OFFSET + i
        day = cfg.train_days[int(rng.integers(len(cfg.train_days)))]
        s = scens[int(rng.integers(len(scens)))]
        obs, _ = env.reset(seed=seed, options={"day": day, "scenario": s})
        teacher.reset(env)
        rewards: list[float] = []
        done, viol = False, 0
        while not done:
            hold = env.hold_action()
            want = np.asarray(teacher.act(obs, env), dtype=np.int64)
            rel = relative_action(coding, want, hold)
            obs_rows.append(obs)
            act_rows.append(rel)
            mask_rows.append(coding.mask(env.action_masks()))
            obs, r, term, trunc, info = env.step(coding.absolute(rel, hold))
            rewards.append(float(r))
            viol += int(info["violations"])
            done = term or trunc
        g, back = 0.0, []
        for r in reversed(rewards):
            g = r * cfg.reward_scale + cfg.gamma * g
            back.append(g)
        ret_rows.extend(reversed(back))
        day_rewards.append(sum(rewards))
        day_viol.append(viol)
        if progress is not None:
            progress(1)
    env.close()
    return Demonstrations(
        np.asarray(obs_rows, dtype=np.float32),
        np.asarray(act_rows, dtype=np.int64),
        np.asarray(mask_rows, dtype=bool),
        np.asarray(ret_rows, dtype=np.float32),
        float(np.mean(day_rewards)),
        float(np.mean(day_viol)),
    )


def relative_action(
    coding: TapDeltaCoding, absolute: npt.NDArray[np.int64], hold: npt.NDArray[np.int64]
) -> npt.NDArray[np.int64]:
    """``absolute`` (the env's MultiDiscrete action) in the agent's coding (taps clipped).

    The inverse of :meth:`TapDeltaCoding.absolute` where the move fits ``±max_steps``.
    """
    a = absolute.copy()
    k = coding.max_steps
    for i in coding.tap_entries:
        a[i] = int(np.clip(absolute[i] - hold[i], -k, k)) + k
    for i in coding.cap_entries:
        a[i] = int(absolute[i] != hold[i])
    return a


def clone(model: BaseAlgorithm, demos: Demonstrations, epochs: int, seed: int) -> dict[str, float]:
    """Fit ``model``'s policy to the demonstrations (and its value to their returns).

    Returns:
        ``{"bc_nll", "bc_accuracy", "bc_value_mse"}`` on the demonstrations after fitting.
    """
    policy: Any = model.policy
    gen = torch.Generator().manual_seed(seed)
    obs = torch.as_tensor(demos.obs)
    act = torch.as_tensor(demos.actions)
    masks = demos.masks
    ret = torch.as_tensor(demos.returns)
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    n, batch = len(obs), 256
    masked = hasattr(policy, "action_dist") and "Maskable" in type(policy).__name__

    def evaluate(idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        kw = {"action_masks": masks[idx.numpy()]} if masked else {}
        values, log_prob, _ = policy.evaluate_actions(obs[idx], act[idx], **kw)
        return values.flatten(), log_prob

    policy.set_training_mode(True)
    for _ in range(epochs):
        perm = torch.randperm(n, generator=gen)
        for start in range(0, n, batch):
            idx = perm[start : start + batch]
            values, log_prob = evaluate(idx)
            loss = -log_prob.mean() + 1e-4 * ((values - ret[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    policy.set_training_mode(False)
    with torch.no_grad():
        idx = torch.arange(n)
        values, log_prob = evaluate(idx)
        kw = {"action_masks": masks} if masked else {}
        pred, _ = model.predict(demos.obs, deterministic=True, **kw)  # type: ignore[arg-type]
        acc = float(np.mean(np.all(np.asarray(pred) == demos.actions, axis=1)))
    out = {
        "bc_nll": float(-log_prob.mean()),
        "bc_accuracy": acc,
        "bc_value_mse": float(((values - ret) ** 2).mean()),
        "bc_samples": float(n),
    }
    logger.info("behaviour cloning: %s", out)
    return out
