"""Shared per-day metrics: run policies on the same days and seeds, average what happened.

Metric keys (per-day averages), used wherever policies are compared:

==================  ============================================================
``mean_reward``     episode reward (sum of the 24 hourly rewards)
``violations``      bus-hours with a voltage outside the band
``violation_hours`` hours with at least one violation
``max_dev_pu``      largest abs(V - 1) of the day, p.u.
``loss_ratio``      day's losses / day's total injected power
``switches``        capacitor status changes + OLTC tap steps
==================  ============================================================
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from gridresponder.agents.baselines import Policy, make_policy
from gridresponder.env.day import evaluation_days
from gridresponder.env.voltvar import VoltVarEnv

METRICS = ("mean_reward", "violations", "violation_hours", "max_dev_pu", "loss_ratio", "switches")


def run_day(env: VoltVarEnv, policy: Policy, day: int, seed: int) -> dict[str, float]:
    """One episode of ``policy`` on ``day`` (per-load variation seeded by ``seed``).

    Returns:
        The metrics of that day (keys :data:`METRICS`; ``mean_reward`` is the day's total).
    """
    obs, _ = env.reset(seed=seed, options={"day": day})
    policy.reset(env)
    total = viol = viol_h = switches = 0.0
    dev, losses, power = 0.0, 0.0, 0.0
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(policy.act(obs, env))
        total += float(r)
        viol += info["violations"]
        viol_h += info["violations"] > 0
        switches += info["switches"]
        dev = max(dev, info["max_dev_pu"]) if math.isfinite(info["max_dev_pu"]) else math.inf
        if info["converged"]:
            losses += info["losses_mw"]
            power += info["total_mw"]
        done = term or trunc
    return {
        "mean_reward": total,
        "violations": viol,
        "violation_hours": viol_h,
        "max_dev_pu": dev,
        "loss_ratio": losses / power if power > 0 else math.nan,
        "switches": switches,
    }


def evaluate_policies(
    case: str,
    scenario: str,
    policies: Mapping[str, Policy] | Sequence[str],
    days: int | Sequence[int],
    seed: int = 0,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Run every policy on the same days and seeds; average the per-day metrics.

    Args:
        case: case name.
        scenario: scenario name.
        policies: name → policy, or baseline names (``noop``, ``rule``, ``greedy``).
        days: days of the year, or a count of held-out days spread over the year
            (:func:`~gridresponder.env.day.evaluation_days`).
        seed: day ``i`` is reset with ``seed + i`` (same for every policy).
        env_kwargs: extra :class:`VoltVarEnv` arguments (e.g. ``comms``, ``weights``).
        progress: called with 1 after every policy-day.

    Returns:
        ``{"case", "scenario", "days", "seed", "policies": {name: {metric: mean}}}``.

    Raises:
        InputError: unknown case, scenario, policy or bad days.
    """
    day_list = list(evaluation_days(days) if isinstance(days, int) else days)
    pols = (
        dict(policies)
        if isinstance(policies, Mapping)
        else {name: make_policy(name) for name in policies}
    )
    out: dict[str, dict[str, float]] = {}
    for name, policy in pols.items():
        env = VoltVarEnv(case, scenario, days=day_list, **dict(env_kwargs or {}))
        rows = []
        for i, day in enumerate(day_list):
            rows.append(run_day(env, policy, day, seed + i))
            if progress is not None:
                progress(1)
        out[name] = {k: float(np.mean([r[k] for r in rows])) for k in METRICS}
        env.close()
    return {"case": case, "scenario": scenario, "days": day_list, "seed": seed, "policies": out}
