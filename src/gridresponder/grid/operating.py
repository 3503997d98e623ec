"""The operating point of an hour: a day's profile and a scenario applied to the base case.

Generation follows load: every generator's and static generator's active power is scaled
by the same system multiplier as the loads (the slack balances the rest), so light-load
hours do not push the whole surplus through the slack's lines.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.profiles import DayProfile
from gridresponder.cases.scenarios import ResolvedScenario
from gridresponder.grid.setpoints import Setpoints


@dataclass(frozen=True, slots=True)
class HourConditions:
    """Everything about an hour that the controls do not set.

    Attributes:
        load_p_mw: (n_load,) active demand.
        load_q_mvar: (n_load,) reactive demand (constant power factor per load).
        gen_p_mw: (n_gen,) dispatch of ``net.gen`` rows.
        sgen_p_mw: (n_sgen,) output of ``net.sgen`` rows.
        outages: elements out of service this hour.
        unreachable: devices under DoS this hour.
        injections: device → value forced by a malicious command this hour.
    """

    load_p_mw: npt.NDArray[np.float64]
    load_q_mvar: npt.NDArray[np.float64]
    gen_p_mw: npt.NDArray[np.float64]
    sgen_p_mw: npt.NDArray[np.float64]
    outages: frozenset[tuple[str, int]]
    unreachable: frozenset[str]
    injections: dict[str, float]

    def apply(self, base: Setpoints, load_scale: float = 1.0) -> Setpoints:
        """``base`` with this hour's loads, dispatch and outages (optionally scaled)."""
        s = load_scale
        return base.with_(
            load_p_mw=self.load_p_mw * s,
            load_q_mvar=self.load_q_mvar * s,
            gen_p_mw=self.gen_p_mw * s,
            sgen_p_mw=self.sgen_p_mw * s,
            outages=self.outages,
        )


@dataclass(frozen=True, slots=True)
class DayInjections:
    """The day's loads and dispatch as (24, n) arrays (one formula for every consumer).

    Attributes:
        load_p_mw, load_q_mvar: (24, n_load) demand.
        gen_p_mw: (24, n_gen) dispatch of ``net.gen`` rows.
        sgen_p_mw: (24, n_sgen) output of ``net.sgen`` rows.
    """

    load_p_mw: npt.NDArray[np.float64]
    load_q_mvar: npt.NDArray[np.float64]
    gen_p_mw: npt.NDArray[np.float64]
    sgen_p_mw: npt.NDArray[np.float64]

    @classmethod
    def of(cls, case: Case, profile: DayProfile, scenario: ResolvedScenario) -> DayInjections:
        """The day's injections (:meth:`InjectionBase.day`'s formula)."""
        return InjectionBase.of(case).day(profile, scenario)


@dataclass(frozen=True, slots=True)
class InjectionBase:
    """A case's base injections, read once from its network (for resets in a hot loop).

    Attributes:
        load_p_mw, load_q_mvar: (n_load,) base demand.
        gen_p_mw: (n_gen,) base dispatch of ``net.gen``.
        sgen_p_mw: (n_sgen,) base output of ``net.sgen``.
    """

    load_p_mw: npt.NDArray[np.float64]
    load_q_mvar: npt.NDArray[np.float64]
    gen_p_mw: npt.NDArray[np.float64]
    sgen_p_mw: npt.NDArray[np.float64]

    @classmethod
    def of(cls, case: Case) -> InjectionBase:
        """The base injections of ``case``."""
        net = case.net
        return cls(
            net.load.p_mw.to_numpy(dtype=float),
            net.load.q_mvar.to_numpy(dtype=float),
            net.gen.p_mw.to_numpy(dtype=float),
            net.sgen.p_mw.to_numpy(dtype=float),
        )

    def day(self, profile: DayProfile, scenario: ResolvedScenario) -> DayInjections:
        """Loads: base × profile multiplier × per-load factor × scenario load factor.

        Generation: base × the profile multiplier.
        """
        scale = profile.multiplier[:, None] * profile.bus_factors * scenario.load_factor
        m = profile.multiplier[:, None]
        return DayInjections(self.load_p_mw * scale, self.load_q_mvar * scale,
                             self.gen_p_mw * m, self.sgen_p_mw * m)  # fmt: skip


class DayConditions:
    """All 24 :class:`HourConditions` of one day, precomputed.

    Args:
        case: the case.
        profile: the day's load multipliers.
        scenario: the resolved scenario (outages, load losses, DoS, injections).
    """

    def __init__(self, case: Case, profile: DayProfile, scenario: ResolvedScenario) -> None:
        d = DayInjections.of(case, profile, scenario)
        self.hours: tuple[HourConditions, ...] = tuple(
            HourConditions(
                load_p_mw=d.load_p_mw[h],
                load_q_mvar=d.load_q_mvar[h],
                gen_p_mw=d.gen_p_mw[h],
                sgen_p_mw=d.sgen_p_mw[h],
                outages=scenario.outages[h],
                unreachable=scenario.unreachable[h],
                injections=scenario.injections[h],
            )
            for h in range(24)
        )

    def __getitem__(self, hour: int) -> HourConditions:
        return self.hours[hour]
