"""A warm start for the case policy: behaviour cloning of a yardstick on training days.

PPO from scratch on a case's whole scenario distribution learns slowly: on wscc9, 1.2 M
steps (25 min) left 13.5 violation bus-hours a day on 4 normal validation days where the
rule baseline leaves 0.75 (``docs/agents.md``, "The case policies"). So the case policy
first imitates a teacher (``greedy`` or ``rule`` of :mod:`gridresponder.agents.baselines`),
then PPO improves on it from there (:func:`gridresponder.agents.train.train` with
``bc_teacher`` set).

The teacher runs on **training days only** (``cfg.train_days``) and on the config's own
training scenarios (:func:`~gridresponder.agents.envs.training_scenarios`), in the env the
agent trains on (same channel, observation blocks and load perturbation); day ``i`` of round
``r`` is reset with ``cfg.seed + 10_000 + r * cfg.bc_days + i``, its day and scenario drawn
from ``np.random.default_rng(cfg.seed + 10_000)`` (round 0) or
``np.random.default_rng([cfg.seed + 10_000, r])``. Its actions are written in
the agent's coding (OLTC moves as relative steps clipped to ``±tap_delta_steps``; the env is
stepped with that clipped action, so the states are those the agent's coding can reach). The
policy network is then fitted by maximum likelihood on those actions (with the action masks
of the hour) and the value network on the discounted scaled returns.

A clone only ever saw the teacher's states: one wrong tap move leads it where the teacher
never went, and its errors compound (case118, 5 normal validation days: a clone that matched
every device in 68 % of the teacher's hours left 33.2 violation bus-hours a day, the rule
baseline 12.4; two rounds of DAgger brought it to 5.0). ``bc_dagger_rounds`` adds DAgger
(Ross, Gordon & Bagnell, AISTATS 2011): round ``r`` runs the clone itself on ``bc_days`` more
days, handing each hour to the teacher with probability ``0.5 ** r``, labels every hour it
visited with the teacher's action there, and re-fits on all the hours so far.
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
        teacher_reward: mean day reward of whoever acted (unscaled): the teacher, or in a
            DAgger round the clone with the teacher's help.
        teacher_violations: mean violation bus-hours a day of whoever acted.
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


def demonstrate(
    cfg: TrainConfig,
    progress: Callable[[int], None] | None = None,
    *,
    learner: BaseAlgorithm | None = None,
    round_index: int = 0,
) -> Demonstrations:
    """The teacher's actions on ``cfg.bc_days`` training days (module docstring).

    Args:
        cfg: the run's config (teacher, days, env).
        progress: called with 1 after each day.
        learner: round ``round_index >= 1`` of DAgger: this policy acts, except in the hours
            handed to the teacher (probability ``0.5 ** round_index``); the labels stay the
            teacher's. None: the teacher acts in every hour.
        round_index: which round (its days and seeds; 0 = the teacher's own days).

    Returns:
        The hours; ``teacher_reward`` and ``teacher_violations`` are those of whoever acted.
    """
    teacher = make_teacher(cfg.bc_teacher)
    scen = training_scenarios(cfg)
    scens = [scen] if isinstance(scen, str) else list(scen)
    perturb = LoadPerturbation() if cfg.load_perturbation else None
    env = VoltVarEnv(cfg.case, scens[0], days=cfg.train_days, comms=training_comms(cfg),
                     observe_topology=cfg.observe_topology, load_perturbation=perturb)  # fmt: skip
    coding = TapDeltaCoding.of(env.layout, list(range(env.layout.size)), cfg.tap_delta_steps,
                               cfg.toggle_caps)  # fmt: skip
    base = cfg.seed + _SEED_OFFSET
    rng = np.random.default_rng(base if round_index == 0 else [base, round_index])
    hand_over = np.random.default_rng([base, round_index, 1])
    p_teacher = 0.5**round_index
    obs_rows: list[npt.NDArray[np.float32]] = []
    act_rows: list[npt.NDArray[np.int64]] = []
    mask_rows: list[npt.NDArray[np.bool_]] = []
    ret_rows: list[float] = []
    day_rewards, day_viol = [], []
    for i in range(cfg.bc_days):
        seed = base + round_index * cfg.bc_days + i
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
            mask = coding.mask(env.action_masks())
            obs_rows.append(obs)
            act_rows.append(rel)
            mask_rows.append(mask)
            acted = rel
            if learner is not None and hand_over.random() >= p_teacher:
                acted = predict(learner, obs, mask)
            obs, r, term, trunc, info = env.step(coding.absolute(acted, hold))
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


def predict(
    model: BaseAlgorithm, obs: npt.NDArray[np.float32], mask: npt.NDArray[np.bool_]
) -> npt.NDArray[np.int64]:
    """``model``'s deterministic action(s) (masked where it takes masks).

    Args:
        model: the policy.
        obs: (obs size,) one observation, or (n, obs size).
        mask: the matching (sum(nvec),) or (n, sum(nvec)) action masks.
    """
    kw = {"action_masks": mask} if _masked(model) else {}
    action, _ = model.predict(obs, deterministic=True, **kw)  # type: ignore[arg-type]
    return np.asarray(action, dtype=np.int64)


def accuracy(model: BaseAlgorithm, demos: Demonstrations) -> float:
    """Share of the demonstrated hours where ``model`` picks the teacher's action everywhere."""
    pred = predict(model, demos.obs, demos.masks)
    return float(np.mean(np.all(pred == demos.actions, axis=1)))


def _masked(model: BaseAlgorithm) -> bool:
    policy: Any = model.policy
    return hasattr(policy, "action_dist") and "Maskable" in type(policy).__name__


def imitate(
    cfg: TrainConfig, model: BaseAlgorithm, progress: Callable[[int], None] | None = None
) -> dict[str, float]:
    """Clone the teacher into ``model``, then ``cfg.bc_dagger_rounds`` rounds of DAgger.

    Returns:
        :func:`clone`'s figures after the last fit, the teacher's own day reward and
        violations (round 0), and per DAgger round ``r`` the violations a day of the hours
        as acted (``dagger_violations_r``: the clone with the teacher's help) and the
        accuracy on that round's hours before re-fitting (``dagger_accuracy_r``).
    """
    demos = demonstrate(cfg, progress)
    out = clone(model, demos, cfg.bc_epochs, cfg.seed)
    rounds = {
        "teacher_reward": demos.teacher_reward,
        "teacher_violations": demos.teacher_violations,
    }
    for r in range(1, cfg.bc_dagger_rounds + 1):
        new = demonstrate(cfg, progress, learner=model, round_index=r)
        before = accuracy(model, new)
        demos = Demonstrations(
            np.concatenate([demos.obs, new.obs]),
            np.concatenate([demos.actions, new.actions]),
            np.concatenate([demos.masks, new.masks]),
            np.concatenate([demos.returns, new.returns]),
            demos.teacher_reward,
            demos.teacher_violations,
        )
        out = clone(model, demos, cfg.bc_epochs, cfg.seed + r)
        rounds[f"dagger_violations_{r}"] = new.teacher_violations
        rounds[f"dagger_accuracy_{r}"] = before
        logger.info("DAgger round %d: %.1f violations a day as acted, accuracy %.3f before "
                    "re-fitting", r, new.teacher_violations, before)  # fmt: skip
    return {**out, **rounds}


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
    masked = _masked(model)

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
        acc = accuracy(model, demos)
    out = {
        "bc_nll": float(-log_prob.mean()),
        "bc_accuracy": acc,
        "bc_value_mse": float(((values - ret) ** 2).mean()),
        "bc_samples": float(n),
    }
    logger.info("behaviour cloning: %s", out)
    return out
