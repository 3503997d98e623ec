"""Fine-tuning on operator feedback and the check that it worked (see :mod:`feedback`).

:func:`finetune` continues training a model (a run folder, a ``.zip`` or the pretrained one)
with :class:`~gridresponder.agents.feedback.FeedbackPenalty` in every env copy, the model's
own config otherwise (``total_steps`` = the fine-tuning steps, the learning rate annealed
again from its configured value). :func:`feedback_check` replays a policy greedily on given
days and reports how often it commands a rejected action in a rejected state, beside the
violations, so a fine-tuned model can be compared with its base on the same days and seeds.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gridresponder.agents.config import make_config
from gridresponder.agents.feedback import FeedbackSettings, Rejection, matching, penalty_wrapper
from gridresponder.agents.policy import AgentPolicy
from gridresponder.agents.train import TrainResult, train
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class FeedbackCheck:
    """A policy's behaviour in the rejected states over some days (greedy actions).

    Attributes:
        days: the days replayed.
        near_hours: hours whose state lay in some rejection's neighbourhood (summed over
            rejections).
        commanded_hours: of those, hours the policy commanded the rejected action.
        rate: ``commanded_hours / near_hours`` (0 when nothing was near).
        violations_per_day: bus-hours outside the voltage band, per day.
        violation_hours_per_day: hours with a violation, per day.
        mean_reward: per day (env reward, no penalty).
    """

    days: tuple[int, ...]
    near_hours: int
    commanded_hours: int
    rate: float
    violations_per_day: float
    violation_hours_per_day: float
    mean_reward: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        d = dataclasses.asdict(self)
        d["days"] = list(self.days)
        return d


def feedback_check(
    agent: AgentPolicy,
    rejections: Sequence[Rejection],
    days: Sequence[int],
    settings: FeedbackSettings,
    seed: int = 0,
) -> FeedbackCheck:
    """Replay ``agent`` on ``days`` (day ``i`` reset with ``seed + i``) and count matches."""
    if not days:
        raise InputError("feedback check needs at least one day")
    env = VoltVarEnv(agent.case, agent.scenario, days=tuple(days), **agent.env_kwargs())
    near = hit = 0
    viol = viol_h = total = 0.0
    for i, day in enumerate(days):
        obs, _ = env.reset(seed=seed + i, options={"day": int(day)})
        agent.reset(env)
        done = False
        while not done:
            action = agent.act(obs, env)
            n, h = matching(env, rejections, action, settings)
            near, hit = near + n, hit + h
            obs, r, term, trunc, info = env.step(action)
            total += float(r)
            viol += info["violations"]
            viol_h += info["violations"] > 0
            done = term or trunc
    nd = len(days)
    return FeedbackCheck(tuple(int(d) for d in days), near, hit, hit / near if near else 0.0,
                         viol / nd, viol_h / nd, total / nd)  # fmt: skip


def finetune(
    base: AgentPolicy,
    base_path: str,
    rejections: Sequence[Rejection],
    out_dir: str | Path,
    total_steps: int,
    settings: FeedbackSettings,
    *,
    seed: int | None = None,
    command: str = "",
    progress: bool = False,
) -> TrainResult:
    """Continue training ``base`` for ``total_steps`` with rejected actions penalized.

    Args:
        base: the loaded model to start from.
        base_path: where it came from (a path or ``"pretrained"``; stored in the sidecar).
        rejections: the operator's rejections (:func:`~feedback.read_rejections`).
        out_dir: a fresh run folder (same layout as ``train``'s).
        total_steps: fine-tuning env steps.
        settings: penalty and neighbourhood.
        seed: seed of the fine-tuning run (default: the base model's).
        command: the command line (stored in ``model.json``).
        progress: progress bar on stderr.

    Raises:
        InputError: no rejections, or ``out_dir`` already holds a run.
    """
    if not rejections:
        raise InputError("no rejections to learn from (the feedback table is empty?)")
    values: dict[str, Any] = dict(base.meta.get("config", {}))
    values["total_steps"] = int(total_steps)
    if values.get("vec_env") == "batched":
        values["vec_env"] = "auto"  # the feedback penalty wraps single env copies: dummy
    if seed is not None:
        values["seed"] = int(seed)
    cfg = make_config(values)
    extra = {
        "fine_tuned_from": base_path,
        "base_num_timesteps": base.meta.get("num_timesteps"),
        "feedback": {**dataclasses.asdict(settings), "rejections": len(rejections),
                     "rec_ids": [r.rec_id for r in rejections]},
    }  # fmt: skip
    logger.info("fine-tuning %s on %d rejection(s) for %d steps", base_path, len(rejections),
                total_steps)  # fmt: skip
    return train(cfg, out_dir, progress=progress, command=command, init_model=base.model,
                 rid=base.rid, env_wrapper=penalty_wrapper(rejections, settings),
                 extra_meta=extra)  # fmt: skip


def days_of(agent: AgentPolicy, n: int) -> tuple[int, ...]:
    """``n`` held-out days of ``agent`` spread over the year (as ``evaluate`` picks them)."""
    pool = make_config(dict(agent.meta.get("config", {}))).held_out_days
    idx = np.linspace(0, len(pool) - 1, max(1, min(n, len(pool)))).round().astype(int)
    return tuple(pool[i] for i in idx)
