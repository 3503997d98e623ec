"""Yardstick policies: how much reward a case leaves on the table, hour by hour or day-ahead.

Both follow the :class:`~gridresponder.agents.baselines.Policy` protocol and score their
candidates with the env's own model, many at once
(:meth:`~gridresponder.env.voltvar.VoltVarEnv.simulate_many`, a
:class:`~gridresponder.env.candidates.CandidateBatch`). They are yardsticks, not controllers:
they read the env's true device states and (``exhaustive-local``) its true DoS set.

:mod:`gridresponder.agents.exhaustive` (``exhaustive-local``)
    Each hour, every joint setting in a neighbourhood of the current settings; the best
    one-hour reward kept (a myopic optimum, exact over that neighbourhood).

:mod:`gridresponder.agents.mpc` (``mpc``)
    Day-ahead model-predictive control: SoC dynamic programming to the end of the day,
    per-hour local search of the other devices, a load forecast without the per-load noise
    and only the reachability the control centre knows.

:func:`make_yardstick` builds any policy of :data:`YARDSTICK_NAMES` by name (the baselines
of :mod:`gridresponder.agents.baselines` too), with its default settings.
"""

from __future__ import annotations

from gridresponder.agents.baselines import POLICY_NAMES, Policy, make_policy
from gridresponder.agents.exhaustive import ExhaustiveLocalPolicy
from gridresponder.agents.mpc import MpcPolicy
from gridresponder.errors import InputError

__all__ = ["YARDSTICK_NAMES", "ExhaustiveLocalPolicy", "MpcPolicy", "make_yardstick"]

#: Every policy :func:`make_yardstick` builds: the baselines, then the two yardsticks.
YARDSTICK_NAMES = (*POLICY_NAMES, "exhaustive-local", "mpc")


def make_yardstick(name: str) -> Policy:
    """A policy by name (:data:`YARDSTICK_NAMES`), with its default settings.

    Raises:
        InputError: unknown name.
    """
    if name == "exhaustive-local":
        return ExhaustiveLocalPolicy()
    if name == "mpc":
        return MpcPolicy()
    if name in POLICY_NAMES:
        return make_policy(name)
    msg = f"unknown policy '{name}' (known: {', '.join(YARDSTICK_NAMES)})"
    raise InputError(msg)
