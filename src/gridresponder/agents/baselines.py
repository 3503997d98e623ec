"""Baseline policies for :class:`~gridresponder.env.voltvar.VoltVarEnv`.

A policy maps ``(observation, env) -> action`` (:class:`Policy`); an RL agent joins as one
more policy (e.g. a wrapper calling ``model.predict(obs, action_masks=env.action_masks())``).

* :class:`NoOpPolicy` — every device at neutral: capacitors off, taps 0, batteries idle.
* :class:`RulePolicy` — local voltage rules with deadbands, like OpenDSS CapControl (voltage
  mode), RegControl (band around a target on the regulated bus) and a voltage-triggered
  storage controller. It reads the observed voltages; its commands go through the channel
  like any other (a DoS'd device does not get them).
* :class:`GreedyPolicy` (``greedy``) — a myopic one-hour yardstick: each hour, the action
  maximizing the env's own one-step reward
  (:meth:`VoltVarEnv.simulate`, no state change): exhaustive over small action spaces,
  coordinate search (one device at a time, all its choices, repeated sweeps) over large ones.
  Devices under DoS this hour are held (their commands would be lost).
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.env.spaces import N_BATTERY_LEVELS
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow, Setpoints

POLICY_NAMES = ("noop", "rule", "greedy")
_IDLE = (N_BATTERY_LEVELS - 1) // 2


class Policy(Protocol):
    """What :func:`~gridresponder.agents.evaluate.evaluate_policies` runs."""

    name: str

    def reset(self, env: VoltVarEnv) -> None:
        """Called after every ``env.reset``."""
        ...

    def act(self, obs: npt.NDArray[np.float32], env: VoltVarEnv) -> npt.NDArray[Any]:
        """The action for this hour (an element of ``env.action_space``)."""
        ...


def to_env_action(env: VoltVarEnv, discrete: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """A ``MultiDiscrete`` action in the env's own action space (Box when continuous)."""
    if not env.layout.continuous:
        return discrete
    d = env.discrete_layout.decode(discrete)
    return env.layout.encode(d.cap_on, d.tap_pos, d.battery_frac)


class NoOpPolicy:
    """Every device at neutral, every hour."""

    name = "noop"

    def reset(self, env: VoltVarEnv) -> None:  # noqa: D102
        pass

    def act(self, obs: npt.NDArray[np.float32], env: VoltVarEnv) -> npt.NDArray[Any]:  # noqa: D102
        lay = env.discrete_layout
        taps = [min(max(0, lo), hi) for lo, hi in zip(lay.tap_min, lay.tap_max, strict=True)]
        return to_env_action(env, lay.encode([0] * lay.n_cap, taps, [0.0] * lay.n_bat))


@functools.lru_cache(maxsize=8)
def _oltc_regulation(case: Case) -> tuple[tuple[int, float], ...]:
    """Per OLTC, ``(bus position, dV/dtap p.u. per step)`` of the side the tap moves most.

    The commissioning step of a RegControl (which bus it regulates, which way a step moves
    it), measured once with two power flows at neutral per OLTC.
    """
    pf = PowerFlow(case, validate=False)
    base = Setpoints.neutral(case)
    v0 = pf.solve(base).vm_pu
    pos = {int(b): k for k, b in enumerate(case.bus_numbers)}
    out = []
    for k, o in enumerate(case.oltcs):
        tap = base.tap_pos.copy()
        tap[k] = 2
        v1 = pf.solve(base.with_(tap_pos=tap)).vm_pu
        dv = {b: (v1[pos[b]] - v0[pos[b]]) / 2.0 for b in (o.hv_bus, o.lv_bus)}
        bus = max(dv, key=lambda b: abs(dv[b]))
        out.append((pos[bus], float(dv[bus]) if abs(dv[bus]) > 1e-6 else 0.0))
    return tuple(out)


class RulePolicy:
    """Local voltage rules with deadbands (OpenDSS CapControl / RegControl-like).

    Args:
        cap_margin_pu: a capacitor switches on below ``vm_min + margin`` and off above
            ``vm_max - margin``; it holds in between (a reactor, ``q_mvar < 0``, the other
            way round).
        reg_target_pu: the OLTC's regulated-bus target voltage.
        reg_band_pu: half-bandwidth around the target inside which the tap holds.
        reg_max_steps: most tap steps per hour.
        bat_margin_pu: a battery discharges at half power below ``vm_min + margin``, charges
            at half power above ``vm_max - margin``, idles in between.
    """

    name = "rule"

    def __init__(
        self,
        cap_margin_pu: float = 0.01,
        reg_target_pu: float = 1.0,
        reg_band_pu: float = 0.02,
        reg_max_steps: int = 4,
        bat_margin_pu: float = 0.01,
    ) -> None:
        self.cap_margin_pu = cap_margin_pu
        self.reg_target_pu = reg_target_pu
        self.reg_band_pu = reg_band_pu
        self.reg_max_steps = reg_max_steps
        self.bat_margin_pu = bat_margin_pu

    def reset(self, env: VoltVarEnv) -> None:  # noqa: D102
        pass

    def act(self, obs: npt.NDArray[np.float32], env: VoltVarEnv) -> npt.NDArray[Any]:  # noqa: D102
        c, lay = env.case, env.discrete_layout
        vm = obs[env.obs_layout.slices()["vm_pu"]].astype(float)
        pos = {int(b): k for k, b in enumerate(c.bus_numbers)}
        band = c.spec.band
        lo, hi = band.vm_min_pu, band.vm_max_pu
        now = env.device_state()
        caps = []
        for cap, on in zip(c.capacitors, now.cap_on, strict=True):
            v = vm[pos[cap.bus]]
            low, high = v < lo + self.cap_margin_pu, v > hi - self.cap_margin_pu
            if cap.q_mvar < 0:  # a reactor: in when the voltage runs high
                low, high = high, low
            caps.append(1 if low else 0 if high else on)
        taps = []
        for (bus, sens), t, t_lo, t_hi in zip(
            _oltc_regulation(c), now.tap_pos, lay.tap_min, lay.tap_max, strict=True
        ):
            err = self.reg_target_pu - vm[bus]
            if abs(err) <= self.reg_band_pu or sens == 0.0:
                taps.append(t)
                continue
            steps = int(np.clip(round(err / sens), -self.reg_max_steps, self.reg_max_steps))
            taps.append(int(np.clip(t + steps, t_lo, t_hi)))
        bats = []
        for b in c.batteries:
            v = vm[pos[b.bus]]
            bats.append(
                0.5 if v < lo + self.bat_margin_pu else -0.5 if v > hi - self.bat_margin_pu else 0.0
            )
        return to_env_action(env, lay.encode(caps, taps, bats))


class GreedyPolicy:
    """Greedy one-hour search of the env's own reward (a myopic yardstick, not an optimum).

    It optimises each hour alone: it may, for instance, charge a battery that a DoS later
    freezes full. :mod:`gridresponder.agents.yardsticks` has the exhaustive neighbourhood
    search of one hour and the day-ahead ``mpc``.

    Args:
        max_exhaustive: enumerate every action when the free devices have at most this many
            joint choices; otherwise coordinate search.
        sweeps: most coordinate-search sweeps over all devices (stops early at a fixed point).
    """

    name = "greedy"

    def __init__(self, max_exhaustive: int = 4096, sweeps: int = 3) -> None:
        if max_exhaustive < 1 or sweeps < 1:
            msg = "GreedyPolicy needs max_exhaustive >= 1 and sweeps >= 1"
            raise InputError(msg)
        self.max_exhaustive = max_exhaustive
        self.sweeps = sweeps
        self._seeds = (NoOpPolicy(), RulePolicy())
        self.n_evals = 0

    def reset(self, env: VoltVarEnv) -> None:  # noqa: D102
        pass

    def _value(self, env: VoltVarEnv, a: npt.NDArray[Any]) -> float:
        self.n_evals += 1
        r = env.simulate(to_env_action(env, a)).terms.reward
        return r if math.isfinite(r) else -math.inf

    def act(self, obs: npt.NDArray[np.float32], env: VoltVarEnv) -> npt.NDArray[Any]:  # noqa: D102
        lay = env.discrete_layout
        nvec = lay.nvec.tolist()
        d = env.device_state()
        hold = lay.encode(d.cap_on, d.tap_pos, d.battery_frac)
        down = {env.case.devices.position(n) for n in env.unreachable_now()}
        free = [k for k in range(len(nvec)) if k not in down]
        if math.prod(nvec[k] for k in free) <= self.max_exhaustive:
            best, best_r = hold, -math.inf
            for choice in itertools.product(*(range(nvec[k]) for k in free)):
                a = hold.copy()
                a[free] = choice
                r = self._value(env, a)
                if r > best_r:
                    best, best_r = a, r
            return to_env_action(env, best)
        # coordinate search from the best of: hold, neutral, the rule's action
        starts = [hold] + [self._discrete(env, p.act(obs, env), hold, down) for p in self._seeds]
        scored = [(self._value(env, a), i) for i, a in enumerate(starts)]
        best_r, i = max(scored)
        best = starts[i].copy()
        for _ in range(self.sweeps):
            improved = False
            for k in free:
                for v in range(nvec[k]):
                    if v == best[k]:
                        continue
                    a = best.copy()
                    a[k] = v
                    r = self._value(env, a)
                    if r > best_r + 1e-12:
                        best, best_r, improved = a, r, True
            if not improved:
                break
        return to_env_action(env, best)

    @staticmethod
    def _discrete(
        env: VoltVarEnv, action: npt.NDArray[Any], hold: npt.NDArray[Any], down: set[int]
    ) -> npt.NDArray[Any]:
        lay = env.discrete_layout
        if env.layout.continuous:
            d = env.layout.decode(action)
            action = lay.encode(d.cap_on, d.tap_pos, d.battery_frac)
        a = np.asarray(action, dtype=np.int64).copy()
        for k in down:
            a[k] = hold[k]
        return a


def make_policy(name: str) -> Policy:
    """A baseline by name (:data:`POLICY_NAMES`).

    Raises:
        InputError: unknown name.
    """
    if name == "noop":
        return NoOpPolicy()
    if name == "rule":
        return RulePolicy()
    if name == "greedy":
        return GreedyPolicy()
    msg = f"unknown policy '{name}' (known: {', '.join(POLICY_NAMES)})"
    raise InputError(msg)
