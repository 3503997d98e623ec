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

The functions work on Python floats (the plant and the planner, one battery at a time);
:class:`BatteryBank` is the same arithmetic on arrays, for one grid or a batch of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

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
    """Every battery of a case at once, for one grid or N (the env's hot path).

    :func:`project_power_mw` and :func:`next_soc` as array arithmetic over precomputed
    constants: same formulas, shapes ``(..., n_bat)`` (one grid: ``(n_bat,)``; N grids:
    ``(N, n_bat)``).

    Args:
        limits: one :class:`BatteryLimits` per battery.
        dt_h: step length, hours.
    """

    def __init__(self, limits: list[BatteryLimits], dt_h: float = 1.0) -> None:
        self.limits = limits
        self.dt_h = dt_h
        col = lambda f: np.array([f(b) for b in limits], dtype=np.float64)  # noqa: E731
        self.soc_min, self.soc_max = col(lambda b: b.soc_min), col(lambda b: b.soc_max)
        self.p_max_mw = col(lambda b: b.p_max_mw)
        self.soc_init = col(lambda b: b.soc_init)
        eta, e = col(lambda b: b.efficiency), col(lambda b: b.e_max_mwh)
        self._k_dis = e * eta / dt_h  # MW per unit of SoC above soc_min (feasible_range_mw)
        self._k_chg = e / (eta * dt_h)  # MW per unit of SoC below soc_max
        self._dsoc_dis = dt_h / (eta * e)  # SoC per MW discharged for dt_h (next_soc)
        self._dsoc_chg = eta * dt_h / e  # SoC per MW charged

    def project(
        self, soc: npt.NDArray[np.float64], p_cmd_mw: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.float64]:
        """(..., n_bat) delivered power for each command, MW (see :func:`project_power_mw`)."""
        # min/max ufuncs, not np.clip: its Python wrapper costs more than the arithmetic here
        hi = np.minimum(np.maximum((soc - self.soc_min) * self._k_dis, 0.0), self.p_max_mw)
        lo = np.maximum(np.minimum((soc - self.soc_max) * self._k_chg, 0.0), -self.p_max_mw)
        return np.minimum(np.maximum(p_cmd_mw, lo), hi)

    def advance(
        self, soc: npt.NDArray[np.float64], p_mw: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.float64]:
        """(..., n_bat) SoC after delivering ``p_mw`` for one step (see :func:`next_soc`)."""
        new = soc - p_mw * np.where(p_mw >= 0.0, self._dsoc_dis, self._dsoc_chg)
        return np.minimum(np.maximum(new, self.soc_min), self.soc_max)
