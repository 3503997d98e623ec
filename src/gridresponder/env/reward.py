r"""The paper's reward (Sec. III-D), as pure functions of one transition :math:`s \to s'`.

.. math::

    R(s, s') = -F_\mathrm{volt}(s') - F_\mathrm{ctrl}(s, s') - F_\mathrm{power}(s')

    F_\mathrm{volt}(s') = \sum_n (V_n - \bar V)_+ + \sum_n (\underline V - V_n)_+

    F_\mathrm{ctrl}(s, s') = \sum_c W_\mathrm{cap}|\Delta \mathrm{Status}_c|
        + \sum_r W_\mathrm{reg}|\Delta \mathrm{Tap}_r|
        + \sum_b \left(W_\mathrm{dis}\frac{D_b(s')}{\bar D_b}
        + W_\mathrm{SoC}|\mathrm{SoC}_b - \mathrm{SoC}_{b0}|\right)

    F_\mathrm{power}(s') = W_\mathrm{power} \frac{P_\mathrm{loss}(s')}{P_\mathrm{total}(s')}

Conventions the paper leaves open (fixed here, documented in ``VoltVarEnv``):

* voltages in p.u.; the band is the case's ``[vm_min_pu, vm_max_pu]`` (0.95–1.05);
* :math:`D_b = \max(P_b, 0)` is the *delivered* (projected) discharge power, :math:`\bar D_b`
  the inverter rating: charging is not penalized by :math:`W_\mathrm{dis}` (the SoC term
  bounds it);
* the SoC term is charged every step on the SoC *after* the step (``soc_at="next"``): the
  paper writes :math:`\mathrm{SoC}_b(s)`, which lags the action that caused it by one step
  and never charges the final SoC; ``soc_at="current"`` gives the paper's literal form;
* :math:`P_\mathrm{total}` is the active power the sources put into the network,
  :math:`P_\mathrm{load} + P_\mathrm{charge} + P_\mathrm{loss}` (MW);
* :math:`|\Delta\mathrm{Status}|` and :math:`|\Delta\mathrm{Tap}|` count every change of the
  device state, including one forced by a malicious injection.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Literal, NamedTuple

from gridresponder.band import band_excess_pu
from gridresponder.errors import InputError


@dataclass(frozen=True, slots=True)
class RewardWeights:
    r"""Weights of the reward terms (the paper's :math:`W_\ast \in [0, 1]`).

    The defaults make the reward-optimal policy remove voltage violations wherever the
    devices can: a 0.01 p.u. violation at one bus (cost 0.01) outweighs switching a
    capacitor (0.0002) fifty times and a tap step (0.00005; a step is 0.00625 p.u.) two
    hundred times, so even a 0.001 p.u. violation is worth a few operations. An hour of
    full-power discharge (0.0005) or a 0.5 SoC excursion (0.0005 per hour) weigh like a
    0.0005 p.u. violation, and losses (a loss ratio of 2 %: 0.0002 per hour) break ties.
    Measured with the search baseline on held-out days (``tests/agents``): with these weights
    it leaves no violation on ``wscc9``; with weights 10x larger (0.002 per capacitor switch)
    it tolerated ~2 bus-hours a day of sub-0.001 p.u. under-voltage. On ``ieee24`` ``uc2``
    violations remain even with all control weights at 0 (the devices cannot remove them).

    Attributes:
        w_cap: per capacitor status change.
        w_reg: per tap step changed.
        w_dis: per unit of discharge power, :math:`D_b/\bar D_b \in [0, 1]`.
        w_soc: per unit of SoC deviation from the initial SoC, every step.
        w_power: on the loss ratio :math:`P_\mathrm{loss}/P_\mathrm{total}`.
        w_diverge: penalty of a diverged power flow, per bus and per remaining hour of the
            day (0.25: as if every bus sat 0.25 p.u. outside the band for the rest of the
            day, so ending an episode early never pays).
        soc_at: ``"next"`` (SoC after the step, default) or ``"current"`` (the paper's literal
            :math:`\mathrm{SoC}_b(s)`).
    """

    w_cap: float = 0.0002
    w_reg: float = 0.00005
    w_dis: float = 0.0005
    w_soc: float = 0.001
    w_power: float = 0.01
    w_diverge: float = 0.25
    soc_at: Literal["next", "current"] = "next"

    def __post_init__(self) -> None:
        for name in ("w_cap", "w_reg", "w_dis", "w_soc", "w_power"):
            w = getattr(self, name)
            if not 0.0 <= w <= 1.0:
                msg = f"RewardWeights.{name} must be in [0, 1] (the paper's range), got {w}"
                raise InputError(msg)
        if self.w_diverge < 0:
            msg = f"RewardWeights.w_diverge must be >= 0, got {self.w_diverge}"
            raise InputError(msg)
        if self.soc_at not in ("next", "current"):
            msg = f"RewardWeights.soc_at must be 'next' or 'current', got {self.soc_at!r}"
            raise InputError(msg)


class RewardTerms(NamedTuple):
    """One step's reward, term by term (all >= 0; the reward is ``-total``).

    Immutable (a ``NamedTuple``, cheaper to build per step than a frozen dataclass).

    Attributes:
        f_volt: voltage violation, p.u. summed over buses.
        f_ctrl_cap: capacitor switching cost.
        f_ctrl_reg: tap changing cost.
        f_ctrl_dis: battery discharge cost.
        f_ctrl_soc: battery SoC deviation cost.
        f_power: weighted loss ratio.
        f_diverge: divergence penalty (0 when the power flow converged).
    """

    f_volt: float
    f_ctrl_cap: float
    f_ctrl_reg: float
    f_ctrl_dis: float
    f_ctrl_soc: float
    f_power: float
    f_diverge: float = 0.0

    @property
    def f_ctrl(self) -> float:
        """The paper's F_ctrl: the four control terms."""
        return self.f_ctrl_cap + self.f_ctrl_reg + self.f_ctrl_dis + self.f_ctrl_soc

    @property
    def reward(self) -> float:
        """R = -F_volt - F_ctrl - F_power (- the divergence penalty)."""
        return -(self.f_volt + self.f_ctrl + self.f_power + self.f_diverge)


def f_volt(vm_pu: list[float], vm_min_pu: float, vm_max_pu: float) -> float:
    r"""Voltage violation :math:`\sum_n (V_n - \bar V)_+ + (\underline V - V_n)_+`, p.u.

    Args:
        vm_pu: (n_bus,) bus voltage magnitudes, p.u.
        vm_min_pu: lower limit, p.u.
        vm_max_pu: upper limit, p.u.

    The excess is :func:`gridresponder.band.band_excess_pu` (measured from the limits
    themselves, no tolerance; NaN adds nothing), the same as ``VoltageBand.excess_pu``.
    """
    return band_excess_pu(vm_pu, vm_min_pu, vm_max_pu)


def f_ctrl(
    w: RewardWeights,
    cap_prev: list[int],
    cap_next: list[int],
    tap_prev: list[int],
    tap_next: list[int],
    battery_p_mw: list[float],
    battery_p_max_mw: list[float],
    soc: list[float],
    soc_init: list[float],
) -> tuple[float, float, float, float]:
    """The four control terms ``(cap, reg, dis, soc)``.

    Args:
        w: the weights.
        cap_prev: (n_cap,) capacitor status (0/1) before the step.
        cap_next: (n_cap,) capacitor status after the step.
        tap_prev: (n_oltc,) tap positions before the step.
        tap_next: (n_oltc,) tap positions after the step.
        battery_p_mw: (n_bat,) delivered battery power, generator convention, MW.
        battery_p_max_mw: (n_bat,) inverter ratings, MW.
        soc: (n_bat,) SoC the term is charged on (after the step by default), fraction.
        soc_init: (n_bat,) initial SoC, fraction.
    """
    # map over operator functions: the element loops run in C (the env's hot path).
    cap = w.w_cap * sum(map(operator.ne, cap_next, cap_prev))
    reg = w.w_reg * sum(map(abs, map(operator.sub, tap_next, tap_prev)))
    dis = w.w_dis * sum(
        max(p, 0.0) / pm for p, pm in zip(battery_p_mw, battery_p_max_mw, strict=True)
    )
    dsoc = w.w_soc * sum(map(abs, map(operator.sub, soc, soc_init)))
    return float(cap), float(reg), float(dis), float(dsoc)


def f_power(w: RewardWeights, losses_mw: float, total_mw: float) -> float:
    r"""Weighted loss ratio :math:`W_\mathrm{power} P_\mathrm{loss}/P_\mathrm{total}`.

    Args:
        w: the weights.
        losses_mw: total active losses, MW.
        total_mw: total active power put into the network, MW (0 gives 0).
    """
    if total_mw <= 0.0 or not math.isfinite(losses_mw):
        return 0.0
    return w.w_power * losses_mw / total_mw


def f_diverge(w: RewardWeights, n_bus: int, hours_left: int) -> float:
    """Penalty of a diverged power flow: ``w_diverge * n_bus * hours_left`` (this hour included)."""
    return w.w_diverge * n_bus * hours_left
