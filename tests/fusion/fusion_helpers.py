"""Tables with hand-made structure, built independently of the package's synthetic module."""

from __future__ import annotations

import numpy as np
import pandas as pd

from gridresponder.fusion.features import FeatureSpec
from gridresponder.fusion.paper import PaperConfig

FAST_TSNE = PaperConfig(n_iter=150, early_exaggeration_iter=80)


def blob_table(
    spec: FeatureSpec, *, n_groups: int = 8, rows_per_group: int = 20, seed: int = 0
) -> pd.DataFrame:
    """Balanced two-blob table: unstable groups sit at vm 0.90 pu, stable at 1.00 pu.

    Half the groups are unstable (every row of them). The classes are separated by
    10 pu / 0.005 pu noise = 20 sd on every voltage column: any sane method splits them.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for g in range(n_groups):
        unstable = g % 2
        n = rows_per_group
        vm = rng.normal(0.90 if unstable else 1.00, 0.005, (n, len(spec.buses)))
        va = rng.normal(-5.0, 0.5, (n, len(spec.buses)))
        i_ka = rng.normal(0.3, 0.01, (n, len(spec.branches)))
        rtt = rng.normal(15.0, 1.0, (n, 1))
        block = pd.DataFrame(
            np.hstack([vm, va, i_ka, rtt]), columns=list(spec.cyber_physical_columns)
        )
        block.insert(0, "label", unstable)
        block.insert(0, "group", f"s{g}/d0")
        block.insert(0, "hour", np.arange(n) % 24)
        block.insert(0, "day", 0)
        block.insert(0, "scenario", f"s{g}")
        block["rtt_timed_out"] = 0
        rows.append(block)
    return pd.concat(rows, ignore_index=True)


def fingerprint_table(
    spec: FeatureSpec, *, n_groups: int = 24, rows_per_group: int = 12, seed: int = 0
) -> pd.DataFrame:
    """Leakage bait: each group has a random fingerprint and a random group-level label.

    Features carry no information about the label beyond the group identity, so a model
    can only score well if rows of a test group were seen in training.
    """
    rng = np.random.default_rng(seed)
    labels = rng.permutation(np.arange(n_groups) % 2)
    d = spec.n_features
    rows = []
    for g in range(n_groups):
        centre = rng.normal(0.0, 1.0, d)
        x = centre + rng.normal(0.0, 0.05, (rows_per_group, d))
        x[:, -1] = np.abs(x[:, -1]) * 10.0 + 10.0  # rtt_ms must be >= 0
        block = pd.DataFrame(x, columns=list(spec.cyber_physical_columns))
        block.insert(0, "label", int(labels[g]))
        block.insert(0, "group", f"g{g}")
        block.insert(0, "hour", np.arange(rows_per_group) % 24)
        block.insert(0, "day", g)
        block.insert(0, "scenario", "bait")
        block["rtt_timed_out"] = 0
        rows.append(block)
    return pd.concat(rows, ignore_index=True)
