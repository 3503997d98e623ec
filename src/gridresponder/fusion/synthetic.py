"""A synthetic feature table with a known structure (tests, benchmarks, CLI demos).

It is *not* grid data: stable states scatter around a fixed operating point; unstable states
(the attacked hours of the ``uc*`` scenarios) have a voltage sag on a few buses of size
``physical_shift_pu`` and a DoS-like RTT (about 130 ms, a share timing out at 5 s). With a
small ``physical_shift_pu`` the physical features barely separate the classes and the RTT
does, which is the paper's "fusion helps" situation.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from gridresponder.fusion.features import RTT_COLUMN, TIMEOUT_COLUMN, FeatureSpec

TIMEOUT_MS = 5000.0


def make_synthetic_table(
    *,
    spec: FeatureSpec | None = None,
    n_days: int = 4,
    scenarios: tuple[str, ...] = ("normal", "uc1", "uc2"),
    hours: int = 24,
    physical_shift_pu: float = 0.06,
    timeout_share: float = 0.1,
    seed: int = 0,
) -> pd.DataFrame:
    """Build a feature table of ``len(scenarios) * n_days * hours`` rows.

    Args:
        spec: feature spec; default the RTS-24 shape (24 buses, 38 branches: 87 features).
        n_days: days per scenario (each scenario-day is one ``group``).
        scenarios: scenario names; every name other than ``normal`` is attacked during
            hours 8..19 of each day (label 1 there).
        hours: hours per day (at most 24).
        physical_shift_pu: voltage sag on the first three buses in attacked hours, pu.
        timeout_share: share of attacked hours whose poll times out.
        seed: seeds the generator.

    Returns:
        A table that passes :func:`~gridresponder.fusion.features.validate_table`.
    """
    spec = spec or FeatureSpec.from_counts(24, 38)
    rng = np.random.default_rng(seed)
    n_bus, n_br = len(spec.buses), len(spec.branches)
    va_base = rng.normal(-8.0, 6.0, n_bus)
    i_base = rng.uniform(0.1, 0.6, n_br)
    blocks: list[pd.DataFrame] = []
    for s_idx, scen in enumerate(scenarios):
        uc_level = s_idx if scen != "normal" else 0
        for day in range(n_days):
            h = np.arange(hours)
            n = h.size
            attacked = (scen != "normal") & (h >= 8) & (h < 20)
            load = 0.8 + 0.2 * np.sin(np.pi * h / 24.0)[:, None]
            vm = 1.0 + rng.normal(0.0, 0.008, (n, n_bus)) - 0.01 * (load - 0.8)
            vm[attacked, :3] -= physical_shift_pu * (1.0 + 0.2 * uc_level)
            va = va_base * load + rng.normal(0.0, 0.5, (n, n_bus))
            i_ka = i_base * load + rng.normal(0.0, 0.01, (n, n_br))
            rtt = rng.lognormal(np.log(15.0), 0.2, n)
            rtt[attacked] = rng.normal(135.0, 15.0, int(attacked.sum())).clip(90.0)
            timed_out = attacked & (rng.random(n) < timeout_share)
            rtt[timed_out] = TIMEOUT_MS
            block = pd.DataFrame(
                {
                    "scenario": scen,
                    "day": day,
                    "hour": h,
                    "group": f"{scen}/d{day}",
                    "label": attacked.astype(np.int64),
                }
            )
            feats = np.hstack([vm, va, i_ka, rtt[:, None]])
            fdf = pd.DataFrame(feats, columns=list(spec.cyber_physical_columns))
            fdf[TIMEOUT_COLUMN] = timed_out.astype(np.int64)
            blocks.append(pd.concat([block, fdf], axis=1))
    out = pd.concat(blocks, ignore_index=True)
    out[RTT_COLUMN] = out[RTT_COLUMN].astype(float)
    return out
