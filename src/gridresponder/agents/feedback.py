"""Operator feedback into learning (paper Section III-E): rejected actions are penalized.

Every command an operator refused in the response engine's event store (``feedback`` table,
written by ``EventStore.decide_plan``: one row per command of a rejected plan, and one per
command dropped from an approved plan) holds the state the engine saw (the run's latest
``measurements``: per-bus ``vm_pu``) and the refused command (``device``, ``value``). Each row
becomes a :class:`Rejection`. Its *neighbourhood* is every env state whose bus voltages lie within
``radius_pu`` (L2 norm over all buses, p.u.) of the stored ones at an hour within
``hour_window`` (circular, default ±1) of the rejection's hour.

:class:`FeedbackPenalty` wraps the agent's view of the env (over ``[RidReduction] →
[TapDelta]``, under ``TrainingView``): before each step it expands the agent's action to the
env's absolute setpoints and, for every rejection whose neighbourhood holds the current
state and whose device the action sets to the rejected value (capacitor status, tap
position, battery MW within half a discrete level), subtracts ``penalty`` (env reward units)
from the reward. :func:`finetune` continues training a model for ``total_steps`` with the
wrapper; :func:`feedback_check` replays a policy on given days and counts how often it
commands a rejected action in a rejected neighbourhood, with the day's violations.

The agents layer may not import ``respond``: :func:`read_rejections` reads the store's
SQLite file directly (read-only).
"""

from __future__ import annotations

import functools
import json
import logging
import sqlite3
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from gridresponder.agents.envs import TapDelta
from gridresponder.agents.reduction import RidReduction
from gridresponder.cases.calendar import HOURS
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

logger = logging.getLogger(__name__)

_Obs = npt.NDArray[np.float32]
_Act = npt.NDArray[Any]


@dataclass(frozen=True)
class Rejection:
    """One refused command (its plan rejected, or it was dropped) as training data.

    Attributes:
        device: device name (case device names).
        value: rejected setpoint: capacitor 0/1, tap position, battery MW.
        hour: hour 0-23 of the recommendation.
        vm_pu: bus voltages of the stored state, p.u., in the case's bus order.
        reason: the operator's reason.
        rec_id: the recommendation's id in the store (0 when not from a store).
    """

    device: str
    value: float
    hour: int
    vm_pu: tuple[float, ...]
    reason: str = ""
    rec_id: int = 0


@dataclass(frozen=True)
class FeedbackSettings:
    """How rejections shape the reward.

    Attributes:
        penalty: subtracted from the env reward per matching rejection and hour (env reward
            units; a day's reward is ~ -0.01 on wscc9, ~ -0.3 on ieee24).
        radius_pu: neighbourhood radius, L2 norm of the bus-voltage difference, p.u.
        hour_window: neighbourhood half-width in hours (circular).
    """

    penalty: float = 0.05
    radius_pu: float = 0.05
    hour_window: int = 1

    def __post_init__(self) -> None:
        if not (self.penalty >= 0 and self.radius_pu >= 0 and 0 <= self.hour_window <= 12):
            raise InputError("feedback: need penalty >= 0, radius_pu >= 0, hour_window 0..12")


def rejection_from_row(
    state: Mapping[str, Any], action: Mapping[str, Any], hour: int, bus_numbers: Sequence[int],
    reason: str = "", rec_id: int = 0,
) -> Rejection | None:  # fmt: skip
    """A :class:`Rejection` from a feedback row's JSON, or None without measurements.

    Args:
        state: the row's state (``{"hour", "measurements": {"vm_pu", "bus_numbers"}, ...}``).
        action: the row's action (``{"device", "value", ...}``).
        hour: the row's hour.
        bus_numbers: the case's bus numbers (the order of ``Rejection.vm_pu``).
        reason: the operator's reason.
        rec_id: the recommendation id.
    """
    meas = state.get("measurements") or {}
    vm = meas.get("vm_pu")
    if not vm:
        return None
    order = [int(b) for b in meas.get("bus_numbers") or range(1, len(vm) + 1)]
    by_bus = dict(zip(order, (float(v) for v in vm), strict=True))
    if set(by_bus) != {int(b) for b in bus_numbers}:
        return None
    return Rejection(str(action["device"]), float(action["value"]), int(hour) % HOURS,
                     tuple(by_bus[int(b)] for b in bus_numbers), reason, rec_id)  # fmt: skip


def read_rejections(db_path: str | Path, case: str) -> tuple[Rejection, ...]:
    """Every rejection of ``case``'s runs in the event store at ``db_path`` (read-only).

    Rows without measurements, for another case or naming an unknown device are skipped
    (logged).

    Raises:
        InputError: no such file, or not an event store.
    """
    from gridresponder.cases import load_case

    p = Path(db_path)
    if not p.is_file():
        raise InputError(f"feedback database not found: {p}")
    c = load_case(case)
    names = set(c.devices.names)
    try:
        conn = sqlite3.connect(f"file:{p}?mode=ro", uri=True)
        try:
            rows = conn.execute(
                'SELECT f.rec_id, f.hour, f.state, f.action, f.reason, r."case" FROM feedback f '
                "JOIN runs r ON r.id = f.run_id ORDER BY f.id"
            ).fetchall()
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        raise InputError(f"{p} is not a GridResponder event store ({exc})") from None
    out: list[Rejection] = []
    for rec_id, hour, state, action, reason, run_case in rows:
        act = json.loads(action)
        buses = [int(b) for b in c.bus_numbers]
        rej = rejection_from_row(json.loads(state), act, hour, buses, reason, rec_id)
        if run_case != c.name or rej is None or rej.device not in names:
            logger.warning("feedback row of recommendation %s skipped (case %s)", rec_id, run_case)
            continue
        out.append(rej)
    return tuple(out)


def env_values(env: VoltVarEnv, action: _Act) -> list[float]:
    """Per device (case order): capacitor 0/1, tap position, battery MW of an env action."""
    d = env.layout.decode(action)
    pmax = [b.p_max_mw for b in env.case.batteries]
    return ([float(x) for x in d.cap_on] + [float(x) for x in d.tap_pos]
            + [f * p for f, p in zip(d.battery_frac, pmax, strict=True)])  # fmt: skip


def _tolerance(env: VoltVarEnv, name: str) -> float:
    """Half a discrete level of device ``name`` (0.5 for capacitors and taps)."""
    devs = env.case.devices
    if devs.kind_of(name) != "battery":
        return 0.5
    return devs.batteries[devs.index_of(name)].p_max_mw / 32.0


def in_neighbourhood(rej: Rejection, vm_pu: npt.ArrayLike, hour: int, s: FeedbackSettings) -> bool:
    """Whether the state (bus voltages, hour) lies in ``rej``'s neighbourhood."""
    dh = abs(int(hour) - rej.hour) % HOURS
    if min(dh, HOURS - dh) > s.hour_window:
        return False
    diff = np.asarray(vm_pu, dtype=float) - np.asarray(rej.vm_pu, dtype=float)
    return bool(np.linalg.norm(diff) <= s.radius_pu)


def commands(env: VoltVarEnv, rej: Rejection, action: _Act) -> bool:
    """Whether the env action sets ``rej.device`` to ``rej.value``."""
    k = env.case.devices.position(rej.device)
    return abs(env_values(env, action)[k] - rej.value) <= _tolerance(env, rej.device)


def matching(
    env: VoltVarEnv, rejections: Sequence[Rejection], action: _Act, s: FeedbackSettings
) -> tuple[int, int]:
    """``(in_neighbourhood, commanded)`` counts over ``rejections`` at ``env``'s current state.

    ``action`` is the env's absolute action for the current hour; the state is the env's
    solved voltages (the ones the policy observed) and the current hour.
    """
    vm = env.solved_vm_pu
    if vm is None:
        return 0, 0
    near = [r for r in rejections if in_neighbourhood(r, vm, env.hour, s)]
    return len(near), sum(commands(env, r, action) for r in near)


def to_env_action(view: gym.Env[Any, Any], action: _Act) -> _Act:
    """The VoltVarEnv's action for the agent's ``action`` on ``view`` (before stepping)."""
    a = np.asarray(action)
    env: Any = view
    while not isinstance(env, VoltVarEnv):
        if isinstance(env, TapDelta):
            a = env.action(a)
        elif isinstance(env, RidReduction):
            a = env.full_action(a)
        env = env.env
    return a


class FeedbackPenalty(gym.Wrapper[_Obs, _Act, _Obs, _Act]):
    """Penalize rejected actions in rejected states (module docstring).

    ``info["feedback_near"]`` / ``info["feedback_commanded"]``: rejections whose
    neighbourhood held the state / whose action the agent commanded.

    Args:
        env: the agent's view (a VoltVarEnv, or ``[RidReduction] → [TapDelta]`` over one).
        rejections: the rejections.
        settings: penalty and neighbourhood.
    """

    def __init__(
        self, env: gym.Env[_Obs, _Act], rejections: Sequence[Rejection], settings: FeedbackSettings
    ) -> None:
        super().__init__(env)
        self._base: VoltVarEnv = env.unwrapped  # type: ignore[assignment]
        names = set(self._base.case.devices.names)
        unknown = sorted({r.device for r in rejections} - names)
        if unknown:
            raise InputError(f"feedback: unknown device(s) {', '.join(unknown)}")
        self.rejections = tuple(rejections)
        self.settings = settings

    def step(self, action: _Act) -> tuple[_Obs, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step; the reward loses ``penalty`` per rejected action commanded in its state."""
        near, hit = matching(self._base, self.rejections, to_env_action(self.env, action),
                             self.settings)  # fmt: skip
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["feedback_near"], info["feedback_commanded"] = near, hit
        return obs, float(reward) - self.settings.penalty * hit, terminated, truncated, info

    def action_masks(self) -> npt.NDArray[np.bool_]:
        """The inner view's action mask (MaskablePPO)."""
        mask: npt.NDArray[np.bool_] = self.env.get_wrapper_attr("action_masks")()
        return mask


def penalty_wrapper(
    rejections: Sequence[Rejection], settings: FeedbackSettings
) -> functools.partial[FeedbackPenalty]:
    """A picklable ``view -> FeedbackPenalty(view, ...)`` for the env factory."""
    return functools.partial(FeedbackPenalty, rejections=tuple(rejections), settings=settings)
