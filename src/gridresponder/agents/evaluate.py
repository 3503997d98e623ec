"""Shared per-day metrics: run policies on the same days, scenarios and seeds; average them.

Metric keys (per-day averages), used wherever policies are compared:

==================  ============================================================
``mean_reward``     episode reward (sum of the 24 hourly rewards)
``violations``      bus-hours with a voltage outside the band
``violation_hours`` hours with at least one violation
``max_dev_pu``      largest abs(V - 1) of the day, p.u.
``loss_ratio``      day's losses / day's total injected power
``switches``        capacitor status changes + OLTC tap steps
``score``           normalised reward (below); None without both ``noop`` and ``mpc``
==================  ============================================================

Rewards are negative and near 0, so policies are compared by the **score**
``(R_P - R_noop) / (R_mpc - R_noop)`` (``noop``: every device at neutral; ``mpc``: the
day-ahead yardstick of :mod:`gridresponder.agents.yardsticks`): 0 is no control, 1 is mpc,
above 1 beats it.

**Families** (:data:`EVAL_FAMILIES`): the scenario families of
:mod:`gridresponder.env.families` (drawn from their ``eval`` split: any device, any onset;
``held-out`` only the choices training never saw) and ``perturbed-load`` (no events; each
day's load perturbed as :class:`~gridresponder.cases.profiles.LoadPerturbation`'s ranges).
A family's evaluation pairs day ``i`` of the day list with scenario ``i`` of
``generate(case, family, len(days), seed, split="eval")``; every policy sees the same pairs,
seeds and channel (the DoS channel, which carries every family).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from gridresponder.agents.baselines import Policy
from gridresponder.agents.yardsticks import make_yardstick
from gridresponder.cases import load_case
from gridresponder.cases.profiles import LoadPerturbation
from gridresponder.cases.scenarios import Scenario
from gridresponder.env.day import evaluation_days
from gridresponder.env.families import family_names, generate
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

METRICS = ("mean_reward", "violations", "violation_hours", "max_dev_pu", "loss_ratio", "switches")
#: The load family (no events, perturbed loads) beside the scenario families.
PERTURBED_LOAD = "perturbed-load"
#: The channel every family evaluation uses by default (it carries DoS and no-DoS days alike).
FAMILY_COMMS = "dos"
#: The env modes an evaluation may run in: the DoS channel, or the plant behind its SCADA
#: network (:mod:`gridresponder.env.plant_link`: noisy RTU telemetry, DoS as a flood).
EVAL_COMMS = (FAMILY_COMMS, "plant")


def check_eval_comms(comms: str) -> None:
    """Raise InputError unless ``comms`` is one of :data:`EVAL_COMMS`."""
    if comms not in EVAL_COMMS:
        raise InputError(f"comms must be one of {', '.join(EVAL_COMMS)}, got {comms!r}")


def eval_families(case: str) -> tuple[str, ...]:
    """The families ``evaluate --family`` knows for ``case`` (scenario families, then load)."""
    return (*family_names(load_case(case)), PERTURBED_LOAD)


def run_day(
    env: VoltVarEnv,
    policy: Policy,
    day: int,
    seed: int,
    scenario: str | Scenario | None = None,
    plant_seed: int | None = None,
) -> dict[str, float]:
    """One episode of ``policy`` on ``day`` (per-load variation seeded by ``seed``).

    Args:
        env: the env (its scenario is used unless ``scenario`` is given).
        policy: the policy.
        day: day of the year.
        seed: the episode's reset seed.
        scenario: this day's scenario (a name, a file path or a :class:`Scenario`).
        plant_seed: plant mode only: the plant's seed (the env's ``reset`` option), e.g. the
            ``--seed`` of the engine's ``run`` on the same day.

    Returns:
        The metrics of that day (keys :data:`METRICS`; ``mean_reward`` is the day's total).
    """
    options: dict[str, Any] = {"day": day}
    if scenario is not None:
        options["scenario"] = scenario
    if plant_seed is not None:
        options["plant_seed"] = plant_seed
    obs, _ = env.reset(seed=seed, options=options)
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


#: ``mpc`` must beat ``noop`` by at least this fraction of ``|R_noop|`` for a score: a
#: smaller (or negative) gap would inflate or flip every score.
SCORE_MIN_GAP = 1e-3


def normalised_score(r: float, r_noop: float | None, r_mpc: float | None) -> float | None:
    """``(r - r_noop) / (r_mpc - r_noop)``, the module docstring's score.

    None without ``r_noop`` or ``r_mpc``, or when mpc does not beat noop by
    :data:`SCORE_MIN_GAP` of noop's reward.
    """
    if r_noop is None or r_mpc is None:
        return None
    gap = r_mpc - r_noop
    if not gap > max(1e-9, SCORE_MIN_GAP * abs(r_noop)):
        return None
    return (r - r_noop) / gap


def with_scores(policies: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """``policies`` with each entry's ``score``.

    :func:`normalised_score` against the entries ``noop`` and ``mpc``.
    """
    noop, mpc = policies.get("noop"), policies.get("mpc")
    r0 = None if noop is None else float(noop["mean_reward"])
    r_mpc = None if mpc is None else float(mpc["mean_reward"])
    for m in policies.values():
        m["score"] = normalised_score(float(m["mean_reward"]), r0, r_mpc)
    return policies


def evaluate_policies(
    case: str,
    scenario: str | Scenario | Sequence[str | Scenario],
    policies: Mapping[str, Policy] | Sequence[str],
    days: int | Sequence[int],
    seed: int = 0,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    policy_env_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
    progress: Callable[[int], None] | None = None,
    label: str | None = None,
) -> dict[str, Any]:
    """Run every policy on the same days, scenarios and seeds; average the per-day metrics.

    Args:
        case: case name.
        scenario: one scenario for every day, or one per day (paired with ``days``).
        policies: name → policy, or yardstick names
            (:data:`~gridresponder.agents.yardsticks.YARDSTICK_NAMES`).
        days: days of the year, or a count of test days spread over the year
            (:func:`~gridresponder.env.day.evaluation_days`).
        seed: day ``i`` is reset with ``seed + i`` (same for every policy).
        env_kwargs: extra :class:`VoltVarEnv` arguments for every policy (``comms``, ...).
        policy_env_kwargs: per policy name, arguments over ``env_kwargs`` (e.g. the
            agent's observation blocks).
        progress: called with 1 after every policy-day.
        label: the result's ``"scenario"`` entry (default the scenario's name).

    Returns:
        ``{"case", "scenario", "days", "seed", "policies": {name: {metric: mean, "score"}}}``.

    Raises:
        InputError: unknown case, scenario, policy, bad days, or a scenario list whose
            length is not the number of days.
    """
    day_list = list(evaluation_days(days) if isinstance(days, int) else days)
    per_day: list[str | Scenario] | None = None
    if isinstance(scenario, str | Scenario):
        first = scenario
    else:
        per_day = list(scenario)
        if len(per_day) != len(day_list):
            msg = f"{len(per_day)} scenarios for {len(day_list)} days: give one per day"
            raise InputError(msg)
        first = per_day[0]
    pols = (
        dict(policies)
        if isinstance(policies, Mapping)
        else {name: make_yardstick(name) for name in policies}
    )
    out: dict[str, dict[str, Any]] = {}
    for name, policy in pols.items():
        kwargs = {**dict(env_kwargs or {}), **dict((policy_env_kwargs or {}).get(name, {}))}
        env = VoltVarEnv(case, first, days=day_list, **kwargs)  # type: ignore[arg-type]
        rows = []
        for i, day in enumerate(day_list):
            scen = None if per_day is None else per_day[i]
            rows.append(run_day(env, policy, day, seed + i, scen))
            if progress is not None:
                progress(1)
        out[name] = {k: float(np.mean([r[k] for r in rows])) for k in METRICS}
        env.close()
    if label is None:
        label = first if isinstance(first, str) else first.name
    return {
        "case": case,
        "scenario": label,
        "days": day_list,
        "seed": seed,
        "policies": with_scores(out),
    }


def family_scenarios(case: str, family: str, n: int, seed: int) -> tuple[Scenario, ...] | str:
    """The per-day scenarios of ``family`` (``"normal"`` for the load family).

    Raises:
        InputError: an unknown family.
    """
    if family == PERTURBED_LOAD:
        return "normal"
    known = eval_families(case)
    if family not in known:
        raise InputError(f"unknown family {family!r} for {case} (known: {', '.join(known)})")
    return generate(load_case(case), family, n, seed, split="eval")


def evaluate_family(
    case: str,
    family: str,
    policies: Mapping[str, Policy],
    days: Sequence[int],
    seed: int = 0,
    *,
    policy_env_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
    progress: Callable[[int], None] | None = None,
    comms: str = FAMILY_COMMS,
) -> dict[str, Any]:
    """Every policy on one family (module docstring): :func:`evaluate_policies`' result.

    ``comms``: one of :data:`EVAL_COMMS`, the env mode every policy runs in.

    Raises:
        InputError: an unknown family, policy or comms, bad days.
    """
    check_eval_comms(comms)
    scen = family_scenarios(case, family, len(days), seed)
    env_kwargs: dict[str, Any] = {"comms": comms}
    if family == PERTURBED_LOAD:
        env_kwargs["load_perturbation"] = LoadPerturbation()
    return evaluate_policies(case, scen, policies, list(days), seed, env_kwargs=env_kwargs,
                             policy_env_kwargs=policy_env_kwargs, progress=progress,
                             label=family)  # fmt: skip
