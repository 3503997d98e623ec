"""Evaluate a trained agent against the baselines on held-out days (same days, same seeds).

The result has the keys of ``gridresponder baseline --json``:
``{"case", "scenario", "days", "seed", "policies": {"agent": {...}, "noop": ..., "rule": ...,
"greedy": ...}}`` (metrics of :mod:`gridresponder.agents.evaluate`), plus ``"model"``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gridresponder.agents.baselines import POLICY_NAMES, Policy, make_policy
from gridresponder.agents.config import make_config
from gridresponder.agents.evaluate import evaluate_policies
from gridresponder.agents.policy import AgentPolicy, load_agent, load_pretrained
from gridresponder.errors import InputError

logger = logging.getLogger(__name__)


def held_out_days(agent: AgentPolicy, n: int) -> tuple[int, ...]:
    """``n`` days spread evenly over the days the agent's config held out of training.

    Raises:
        InputError: ``n`` outside 1..number of held-out days.
    """
    pool = make_config(dict(agent.meta.get("config", {}))).held_out_days
    if not 1 <= n <= len(pool):
        raise InputError(f"--days must be in 1..{len(pool)}, got {n}")
    idx = np.linspace(0, len(pool) - 1, n).round().astype(int)
    return tuple(pool[i] for i in idx)


def resolve_agent(model: str | Path | AgentPolicy, case: str, scenario: str) -> AgentPolicy:
    """``model`` as a policy: ``"pretrained"`` (the shipped one for case/scenario) or a path.

    Raises:
        InputError: no such model, or a model of another case.
    """
    if isinstance(model, AgentPolicy):
        agent = model
    elif str(model) == "pretrained":
        agent = load_pretrained(case, scenario)
    else:
        agent = load_agent(model)
    if agent.case != case:
        raise InputError(f"the model was trained on case {agent.case}, not {case}")
    if agent.scenario != scenario:
        logger.warning("model trained on %s, evaluated on %s", agent.scenario, scenario)
    return agent


def evaluate_agent(
    model: str | Path | AgentPolicy,
    case: str,
    scenario: str,
    days: int | Sequence[int] = 20,
    seed: int = 0,
    *,
    baselines: Sequence[str] = POLICY_NAMES,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """The agent and the baselines on the same held-out days.

    Args:
        model: a model path (``.zip`` or run folder), ``"pretrained"`` or a loaded policy.
        case: case name (must be the model's).
        scenario: scenario name.
        days: a count of held-out days (spread over the year) or explicit days.
        seed: day ``i`` is reset with ``seed + i``.
        baselines: baseline names to run beside the agent.
        progress: called with 1 after every policy-day.

    Returns:
        ``evaluate_policies``' result plus ``"model"`` (the model's sidecar summary).

    Raises:
        InputError: a bad model, case, scenario or day count; a training day among ``days``.
    """
    agent = resolve_agent(model, case, scenario)
    day_list = held_out_days(agent, days) if isinstance(days, int) else tuple(days)
    trained_on = set(make_config(dict(agent.meta.get("config", {}))).train_days)
    leaked = sorted(set(day_list) & trained_on)
    if leaked:
        raise InputError(f"day {leaked[0]} was a training day of this model")
    pols: dict[str, Policy] = {"agent": agent}
    pols.update({b: make_policy(b) for b in baselines})
    result = evaluate_policies(
        case, scenario, pols, list(day_list), seed,
        env_kwargs=agent.env_kwargs(), progress=progress,
    )  # fmt: skip
    result["model"] = {
        k: agent.meta.get(k) for k in ("algo", "case", "scenario", "comms", "num_timesteps")
    }
    result["model"]["rid"] = agent.rid is not None
    return result
