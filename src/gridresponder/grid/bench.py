"""Benchmark of the engine against ``pandapower.runpp`` on the same inputs."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from gridresponder.cases import Case
from gridresponder.grid.powerflow import PowerFlow
from gridresponder.grid.reference import solve_reference
from gridresponder.grid.setpoints import Setpoints


@dataclass(frozen=True, slots=True)
class PowerFlowBench:
    """Mean wall time per solve, µs, and the ratio."""

    engine_us: float
    pandapower_us: float
    speedup: float
    n_engine: int
    n_pandapower: int
    max_dvm_pu: float

    def to_dict(self) -> dict[str, float | int]:
        """The JSON of ``gridresponder bench powerflow``."""
        return {
            "engine_us": self.engine_us,
            "pandapower_us": self.pandapower_us,
            "speedup": self.speedup,
            "n_engine": self.n_engine,
            "n_pandapower": self.n_pandapower,
            "max_dvm_pu": self.max_dvm_pu,
        }


def random_setpoints(case: Case, n: int, rng: np.random.Generator) -> list[Setpoints]:
    """``n`` operating points as a control loop sees them, hour to hour.

    A random walk: each OLTC moves by -1, 0 or +1 step, each capacitor toggles with
    probability 0.2, each battery draws a new P and Q within its rating, and every load draws
    a new level within ±20 % of its base value.
    """
    base = Setpoints.neutral(case)
    p_max = np.array([b.p_max_mw for b in case.batteries])
    q_max = np.array([b.q_max_mvar for b in case.batteries])
    lo = np.array([o.tap_min for o in case.oltcs], dtype=np.int64)
    hi = np.array([o.tap_max for o in case.oltcs], dtype=np.int64)
    taps, caps = base.tap_pos.copy(), base.cap_on.copy()
    out = []
    for _ in range(n):
        taps = np.clip(taps + rng.integers(-1, 2, size=len(taps)), lo, hi)
        caps = caps ^ (rng.random(len(caps)) < 0.2)
        scale = rng.uniform(0.8, 1.2, size=len(base.load_p_mw))
        out.append(
            base.with_(
                tap_pos=taps,
                cap_on=caps,
                battery_p_mw=rng.uniform(-1, 1, len(p_max)) * p_max,
                battery_q_mvar=rng.uniform(-1, 1, len(q_max)) * q_max,
                load_p_mw=base.load_p_mw * scale,
                load_q_mvar=base.load_q_mvar * scale,
            )
        )
    return out


def bench_powerflow(
    case: Case, *, n_engine: int = 2000, n_pandapower: int = 40, seed: int = 0
) -> PowerFlowBench:
    """Time ``n_engine`` engine solves and ``n_pandapower`` runpp solves of the same inputs.

    The pandapower solves take the first ``n_pandapower`` of the engine's inputs; both sides
    are timed per solve including applying the setpoints.
    """
    rng = np.random.default_rng(seed)
    sps = random_setpoints(case, n_engine, rng)
    pf = PowerFlow(case, validate=False)
    pf.solve(sps[0])
    t0 = time.perf_counter()
    results = [pf.solve(sp) for sp in sps]
    engine_us = (time.perf_counter() - t0) / n_engine * 1e6
    m = min(n_pandapower, n_engine)
    t0 = time.perf_counter()
    refs = [solve_reference(case, sp) for sp in sps[:m]]
    pandapower_us = (time.perf_counter() - t0) / m * 1e6
    dvm = max(
        float(np.max(np.abs(a.vm_pu - b.vm_pu)))
        for a, b in zip(results[:m], refs, strict=True)
        if a.converged and b.converged
    )
    return PowerFlowBench(engine_us, pandapower_us, pandapower_us / engine_us, n_engine, m, dvm)
