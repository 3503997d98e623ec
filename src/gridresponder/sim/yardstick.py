"""The engine's day against a yardstick on the very same plant day: its normalised score.

``gridresponder run`` scores the engine from the plant's truth, reward included
(:func:`~gridresponder.env.transition.day_return`: ``reward_with_engine``, and
``reward_without_engine`` for the day with every device at neutral). With ``--score`` the
day is also run by the ``mpc`` yardstick (:mod:`gridresponder.agents.yardsticks`), in a
plant-mode env reset to the run's day, scenario and plant seed, so the three returns are of
one day, one load draw and one attack; the score is
:func:`~gridresponder.agents.evaluate.normalised_score` of their per-day means.

The yardstick is an oracle (it plans on the day's true loads): the score says how close the
blind engine comes to it, as the policies issue defines it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gridresponder.agents.evaluate import normalised_score
from gridresponder.agents.evaluate import run_day as run_episode
from gridresponder.agents.yardsticks import make_yardstick
from gridresponder.cases import Case
from gridresponder.cases.scenarios import Scenario
from gridresponder.env.voltvar import VoltVarEnv

#: The yardstick ``run --score`` runs.
SCORE_YARDSTICK = "mpc"


@dataclass(frozen=True, slots=True)
class YardstickDay:
    """The yardstick's figures on one plant day.

    Attributes:
        name: the yardstick.
        reward: the day's return ``R``.
        violations: bus-hours outside the band.
        loss_ratio: the day's losses / total injected power.
    """

    name: str
    reward: float
    violations: float
    loss_ratio: float


def yardstick_days(
    case: Case, scenario: Scenario, days: Sequence[int], seed: int, name: str = SCORE_YARDSTICK
) -> tuple[YardstickDay, ...]:
    """Run yardstick ``name`` on each plant day ``gridresponder run --day d --seed seed`` runs.

    One plant-mode env serves every day (the case is converted once).

    Raises:
        InputError: an unknown yardstick, a bad day.
    """
    policy = make_yardstick(name)
    env = VoltVarEnv(case, scenario, comms="plant", days=list(days))
    out = []
    try:
        for day in days:
            m = run_episode(env, policy, day, seed, plant_seed=seed)
            out.append(YardstickDay(name, m["mean_reward"], m["violations"], m["loss_ratio"]))
    finally:
        env.close()
    return tuple(out)


def with_yardstick(summary: Mapping[str, Any], days: Sequence[YardstickDay]) -> dict[str, Any]:
    """``summary`` (one day's or the mean of several) with the yardstick's means and the score.

    Adds ``reward_<name>``, ``violations_<name>``, ``loss_ratio_<name>`` (means over ``days``)
    and ``score``: :func:`normalised_score` of the engine's mean return against the no-control
    and yardstick means.
    """
    name = days[0].name
    out = dict(summary)
    r_yard = float(np.mean([d.reward for d in days]))
    out[f"reward_{name}"] = r_yard
    out[f"violations_{name}"] = float(np.mean([d.violations for d in days]))
    out[f"loss_ratio_{name}"] = float(np.mean([d.loss_ratio for d in days]))
    r_noop = float(summary["reward_without_engine"])
    out["score"] = normalised_score(float(summary["reward_with_engine"]), r_noop, r_yard)
    return out
