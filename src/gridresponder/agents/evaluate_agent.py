"""Evaluate a trained agent against the yardsticks on days it never trained on.

Two shapes (metrics of :mod:`gridresponder.agents.evaluate`, with ``score``):

* one scenario: ``{"case", "scenario", "days", "seed", "split", "policies": {P: {...}},
  "model"}``;
* families: ``{"case", "days", "seed", "split", "families": {F: {"policies": {P: {...}}}},
  "model"}``.

``P`` is ``agent`` (when a model is given) and the yardsticks asked for (default all of
:data:`~gridresponder.agents.yardsticks.YARDSTICK_NAMES`). Days are ``n`` days spread over a
split of :mod:`gridresponder.cases.calendar` (``validation`` for choosing, ``test`` for
reporting); a day the model trained on is refused.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gridresponder.agents.config import make_config
from gridresponder.agents.evaluate import (
    FAMILY_COMMS,
    check_eval_comms,
    evaluate_family,
    evaluate_policies,
)
from gridresponder.agents.policy import AgentPolicy, load_agent, load_pretrained
from gridresponder.agents.yardsticks import YARDSTICK_NAMES, make_yardstick
from gridresponder.cases.calendar import days_of, spread_days
from gridresponder.errors import InputError

logger = logging.getLogger(__name__)

#: Splits a figure may be measured on (never ``train``).
EVAL_SPLITS = ("validation", "test")


def resolve_agent(model: str | Path | AgentPolicy, case: str, scenario: str | None) -> AgentPolicy:
    """``model`` as a policy: ``"pretrained"`` (the shipped one for the case) or a path.

    ``"pretrained"`` is the case's one policy (``agents/pretrained/<case>.zip``).

    Raises:
        InputError: no such model, or a model of another case.
    """
    if isinstance(model, AgentPolicy):
        agent = model
    elif str(model) == "pretrained":
        agent = load_pretrained(case)
    else:
        agent = load_agent(model)
    if agent.case != case:
        raise InputError(f"the model was trained on case {agent.case}, not {case}")
    if scenario is not None and agent.scenario not in (scenario, "mixture"):
        logger.warning("model trained on %s, evaluated on %s", agent.scenario, scenario)
    return agent


def evaluation_days(
    split: str, n: int | Sequence[int], agent: AgentPolicy | None
) -> tuple[int, ...]:
    """The evaluation days: ``n`` spread over ``split``, or the days ``n`` lists.

    Every day must belong to ``split`` and none may be a day ``agent`` trained on.

    Raises:
        InputError: a split other than validation/test, a bad ``n``, a listed day outside the
            split, or a training day.
    """
    if split not in EVAL_SPLITS:
        raise InputError(f"--days-split must be one of {', '.join(EVAL_SPLITS)}, got {split!r}")
    if isinstance(n, int):
        days = spread_days(split, n)
    else:
        days = tuple(n)
        outside = sorted(set(days) - set(days_of(split)))
        if outside:
            raise InputError(f"day {outside[0]} is not a {split} day")
    if agent is not None:
        trained_on = set(make_config(dict(agent.meta.get("config", {}))).train_days)
        leaked = sorted(set(days) & trained_on)
        if leaked:
            raise InputError(f"day {leaked[0]} was a training day of this model")
    return days


def evaluate_agent(
    model: str | Path | AgentPolicy | None,
    case: str,
    *,
    scenario: str | None = None,
    families: Sequence[str] = (),
    days: int | Sequence[int] = 20,
    split: str = "test",
    seed: int = 0,
    yardsticks: Sequence[str] = YARDSTICK_NAMES,
    progress: Callable[[int], None] | None = None,
    comms: str = FAMILY_COMMS,
) -> dict[str, Any]:
    """The agent (if any) and the yardsticks on the same days (module docstring).

    Args:
        model: a model path (``.zip`` or run folder), ``"pretrained"``, a loaded policy or
            None (yardsticks only).
        case: case name (must be the model's).
        scenario: a scenario name or file (exclusive with ``families``).
        families: family names (:func:`~gridresponder.agents.evaluate.eval_families`).
        days: a count of days spread over ``split``, or explicit days.
        split: ``validation`` or ``test``.
        seed: day ``i`` is reset with ``seed + i`` (and draws family scenario ``i``).
        yardsticks: yardstick names to run beside the agent.
        progress: called with 1 after every policy-day.
        comms: the env mode every policy runs in (:data:`~gridresponder.agents.evaluate.EVAL_COMMS`:
            ``dos``, or ``plant``, where the agent observes the RTUs' noisy telemetry).

    Raises:
        InputError: a bad model, case, scenario, family, split, day count or yardstick;
            both or neither of ``scenario`` and ``families``; a training day among ``days``.
    """
    if (scenario is None) == (not families):
        raise InputError("give a scenario or families (not both)")
    check_eval_comms(comms)
    unknown = [y for y in yardsticks if y not in YARDSTICK_NAMES]
    if unknown:
        msg = f"unknown yardstick {unknown[0]!r} (known: {', '.join(YARDSTICK_NAMES)})"
        raise InputError(msg)
    agent = None if model is None else resolve_agent(model, case, scenario)
    day_list = list(evaluation_days(split, days, agent))
    pols: dict[str, Any] = {} if agent is None else {"agent": agent}
    pols.update({y: make_yardstick(y) for y in yardsticks})
    agent_kwargs = {} if agent is None else {"agent": agent.observation_kwargs()}
    result: dict[str, Any]
    if scenario is not None:
        kw = {"comms": comms}
        result = evaluate_policies(case, scenario, pols, day_list, seed, env_kwargs=kw,
                                   policy_env_kwargs=agent_kwargs, progress=progress)  # fmt: skip
    else:
        fams = {}
        for fam in families:
            r = evaluate_family(case, fam, pols, day_list, seed, policy_env_kwargs=agent_kwargs,
                                progress=progress, comms=comms)  # fmt: skip
            fams[fam] = {"policies": r["policies"]}
        result = {"case": case, "days": day_list, "seed": seed, "families": fams}
    result["split"] = split
    result["comms"] = comms
    if agent is not None:
        result["model"] = {
            k: agent.meta.get(k) for k in ("algo", "case", "scenario", "comms", "num_timesteps")
        }
        result["model"]["rid"] = agent.rid is not None
    return result
