r"""Battery state of charge: limits, one-way efficiency and projection of infeasible commands.

Generator convention throughout (``p_mw > 0`` discharges into the grid). With one-way
efficiency :math:`\eta`, energy capacity :math:`E` (MWh) and a step of :math:`\Delta t` hours:

.. math::

    \mathrm{SoC}' = \begin{cases}
        \mathrm{SoC} - \dfrac{P\,\Delta t}{\eta E} & P \ge 0 \text{ (discharge)}\\
        \mathrm{SoC} - \dfrac{\eta P\,\Delta t}{E} & P < 0 \text{ (charge)}
    \end{cases}

On discharge the cells give more than the grid gets; on charge they keep less than the
grid gives. A command that would leave ``[soc_min, soc_max]`` or exceed ``p_max_mw`` is
*projected*: cut to
the largest power of the same sign that stays feasible (PowerGym lowers the discrete level
instead; the continuous cut is exact and never leaves energy unused). The projection is
reported in the step's ``info`` so an agent's infeasible commands are visible, not silent.

The one battery model: the plant integrates its batteries with it, the env's own model
projects commands with it, and the control centre's planner limits its set-points with it.

Pure functions on Python floats: a case has one to four batteries, where numpy costs more
than it saves.
"""

from __future__ import annotations

from dataclasses import dataclass

from gridresponder.cases.augment import Battery


@dataclass(frozen=True, slots=True)
class BatteryLimits:
    """The parameters SoC dynamics need, copied from a case's :class:`~gridresponder.cases.Battery`.

    Attributes:
        p_max_mw: inverter active-power rating (charge and discharge), MW.
        e_max_mwh: energy capacity, MWh.
        soc_min: lowest allowed SoC, fraction of ``e_max_mwh``.
        soc_max: highest allowed SoC, fraction.
        soc_init: SoC at the start of an episode (the paper's SoC_b0), fraction.
        efficiency: one-way efficiency, (0, 1].
    """

    p_max_mw: float
    e_max_mwh: float
    soc_min: float
    soc_max: float
    soc_init: float
    efficiency: float

    @classmethod
    def of(cls, battery: Battery) -> BatteryLimits:
        """The limits of a placed battery."""
        return cls(
            battery.p_max_mw,
            battery.e_max_mwh,
            battery.soc_min,
            battery.soc_max,
            battery.soc_init,
            battery.efficiency,
        )


def feasible_range_mw(lim: BatteryLimits, soc: float, dt_h: float = 1.0) -> tuple[float, float]:
    """``(p_lo_mw, p_hi_mw)``: the most charging (<= 0) and discharging (>= 0) power allowed now.

    Args:
        lim: the battery's limits.
        soc: current state of charge, fraction.
        dt_h: step length, hours.
    """
    e = lim.e_max_mwh
    hi = max(0.0, (soc - lim.soc_min) * e * lim.efficiency / dt_h)
    lo = -max(0.0, (lim.soc_max - soc) * e / (lim.efficiency * dt_h))
    return max(lo, -lim.p_max_mw), min(hi, lim.p_max_mw)


def project_power_mw(lim: BatteryLimits, soc: float, p_cmd_mw: float, dt_h: float = 1.0) -> float:
    """The power actually delivered for a command: ``p_cmd_mw`` clipped to the feasible range.

    Args:
        lim: the battery's limits.
        soc: current state of charge, fraction.
        p_cmd_mw: commanded power, generator convention, MW.
        dt_h: step length, hours.

    Returns:
        The projected power, MW (equal to ``p_cmd_mw`` when the command is feasible).
    """
    lo, hi = feasible_range_mw(lim, soc, dt_h)
    return min(max(p_cmd_mw, lo), hi)


def next_soc(lim: BatteryLimits, soc: float, p_mw: float, dt_h: float = 1.0) -> float:
    """SoC after delivering ``p_mw`` (generator convention) for ``dt_h`` hours.

    The result is clipped to ``[soc_min, soc_max]`` only against rounding; a projected power
    never needs more.
    """
    if p_mw >= 0.0:
        soc_new = soc - p_mw * dt_h / (lim.efficiency * lim.e_max_mwh)
    else:
        soc_new = soc - lim.efficiency * p_mw * dt_h / lim.e_max_mwh
    return min(max(soc_new, lim.soc_min), lim.soc_max)


class BatteryBank:
    """Every battery of a case at once (the env's hot path).

    :func:`project_power_mw` and :func:`next_soc` as loops over precomputed constants: same
    arithmetic, no per-battery function calls.

    Args:
        limits: one :class:`BatteryLimits` per battery.
        dt_h: step length, hours.
    """

    def __init__(self, limits: list[BatteryLimits], dt_h: float = 1.0) -> None:
        self.limits = limits
        self.dt_h = dt_h
        # per battery: (soc_min, soc_max, e*eta/dt, e/(eta*dt), p_max, eta*e, e, eta)
        self._k = [
            (
                b.soc_min,
                b.soc_max,
                b.e_max_mwh * b.efficiency / dt_h,
                b.e_max_mwh / (b.efficiency * dt_h),
                b.p_max_mw,
                b.efficiency,
                b.e_max_mwh,
            )
            for b in limits
        ]

    def project(self, soc: list[float], p_cmd_mw: list[float]) -> list[float]:
        """(n_bat,) delivered power for each command (see :func:`project_power_mw`)."""
        out = []
        for (s_lo, s_hi, kd, kc, pm, _, _), s, p in zip(self._k, soc, p_cmd_mw, strict=True):
            hi = min(max(0.0, (s - s_lo) * kd), pm)
            lo = max(-max(0.0, (s_hi - s) * kc), -pm)
            out.append(min(max(p, lo), hi))
        return out

    def advance(self, soc: list[float], p_mw: list[float]) -> list[float]:
        """(n_bat,) SoC after delivering ``p_mw`` for one step (see :func:`next_soc`)."""
        dt, out = self.dt_h, []
        for (s_lo, s_hi, _, _, _, eta, e), s, p in zip(self._k, soc, p_mw, strict=True):
            s_new = s - p * dt / (eta * e) if p >= 0.0 else s - eta * p * dt / e
            out.append(min(max(s_new, s_lo), s_hi))
        return out
