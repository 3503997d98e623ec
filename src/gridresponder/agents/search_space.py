"""The search spaces of the yardsticks: neighbourhoods of a setting, rows of actions.

Shared by :mod:`gridresponder.agents.exhaustive` and :mod:`gridresponder.agents.mpc`;
actions here are ``MultiDiscrete`` rows of the env's discrete layout (battery level 0 full
charge, 16 idle, 32 full discharge).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.env.spaces import N_BATTERY_LEVELS
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

_I64 = npt.NDArray[np.int64]
#: The idle battery level and the top one (full discharge).
MID_LEVEL = (N_BATTERY_LEVELS - 1) // 2
TOP_LEVEL = N_BATTERY_LEVELS - 1


def battery_level_grid(n: int) -> tuple[int, ...]:
    """``n`` discrete battery levels spread evenly over 0..32 (0 full charge, 32 discharge).

    An odd ``n`` includes idle (16): 3 → (0, 16, 32), 5 → (0, 8, 16, 24, 32), 9 → every 4th.

    Raises:
        InputError: ``n`` outside 1..33.
    """
    if not 1 <= n <= N_BATTERY_LEVELS:
        msg = f"battery levels must be in 1..{N_BATTERY_LEVELS}, got {n}"
        raise InputError(msg)
    if n == 1:
        return (MID_LEVEL,)
    return tuple(sorted({round(x) for x in np.linspace(0, TOP_LEVEL, n)}))


def env_actions(env: VoltVarEnv, discrete: _I64) -> npt.NDArray[Any]:
    """(m, n_dev) ``MultiDiscrete`` rows as rows of the env's action space (Box if continuous)."""
    if not env.layout.continuous:
        return discrete
    lay = env.discrete_layout
    nc, no = lay.n_cap, lay.n_oltc
    span = np.array(lay.tap_max) - np.array(lay.tap_min)
    out = np.empty(discrete.shape, dtype=np.float32)
    out[:, :nc] = np.where(discrete[:, :nc] > 0, 0.5, -0.5)
    out[:, nc : nc + no] = 2.0 * discrete[:, nc : nc + no] / span - 1.0
    out[:, nc + no :] = discrete[:, nc + no :] / MID_LEVEL - 1.0
    return out


def discrete_action(env: VoltVarEnv, action: npt.NDArray[Any]) -> _I64:
    """An env action as a ``MultiDiscrete`` row (battery fractions round to a level)."""
    if not env.layout.continuous:
        return np.asarray(action, dtype=np.int64).copy()
    d = env.layout.decode(action)
    return np.asarray(env.discrete_layout.encode(d.cap_on, d.tap_pos, d.battery_frac), np.int64)


def hold_discrete(env: VoltVarEnv) -> _I64:
    """The ``MultiDiscrete`` row that keeps every device at its true setting."""
    d = env.device_state()
    return np.asarray(env.discrete_layout.encode(d.cap_on, d.tap_pos, d.battery_frac), np.int64)


def product_rows(centre: _I64, factors: Sequence[tuple[list[int], _I64]]) -> _I64:
    """Every combination of the factors' rows (the last factor varies fastest).

    A factor is ``(columns, (n_k, len(columns)) values)``; other columns keep ``centre``.
    """
    sizes = [len(v) for _, v in factors]
    out = np.tile(centre, (math.prod(sizes), 1))
    if not factors:
        return out
    idx = np.indices(sizes).reshape(len(sizes), -1)
    for (cols, vals), ix in zip(factors, idx, strict=True):
        out[:, cols] = vals[ix]
    return out


@dataclass(frozen=True, slots=True)
class Neighbourhood:
    """The settings around a centre (a ``MultiDiscrete`` action) that a search enumerates.

    Attributes:
        tap_radius: each tap within ± this many steps of the centre's (clipped to range).
        battery_levels: each battery on :func:`battery_level_grid` of this many levels, plus
            the centre's level.
        cap_hamming: capacitor patterns within this Hamming distance of the centre's
            (None: every pattern).
    """

    tap_radius: int = 3
    battery_levels: int = 9
    cap_hamming: int | None = None

    def __post_init__(self) -> None:
        """Check the sizes."""
        if self.tap_radius < 0 or (self.cap_hamming is not None and self.cap_hamming < 0):
            msg = "Neighbourhood needs tap_radius >= 0 and cap_hamming >= 0 (or None)"
            raise InputError(msg)
        battery_level_grid(self.battery_levels)

    def cap_factor(self, cols: list[int], centre: _I64) -> tuple[list[int], _I64]:
        """The capacitor patterns of the free capacitors ``cols``, the centre's first."""
        n = len(cols)
        h = n if self.cap_hamming is None else min(self.cap_hamming, n)
        c0 = centre[cols]
        rows = [c0.copy()]
        for d in range(1, h + 1):
            for flip in itertools.combinations(range(n), d):
                r = c0.copy()
                r[list(flip)] = 1 - r[list(flip)]
                rows.append(r)
        return cols, np.array(rows, dtype=np.int64).reshape(len(rows), n)

    def tap_values(self, centre: int, n_positions: int) -> list[int]:
        """Tap indices within the radius of ``centre`` (0..n_positions-1)."""
        lo, hi = max(0, centre - self.tap_radius), min(n_positions - 1, centre + self.tap_radius)
        return list(range(lo, hi + 1))

    def battery_values(self, centre: int) -> list[int]:
        """The level grid plus the centre's level, sorted."""
        return sorted({*battery_level_grid(self.battery_levels), int(centre)})


#: The joint neighbourhood searched when it is small enough (``wscc9``).
JOINT = Neighbourhood(tap_radius=3, battery_levels=9, cap_hamming=None)
#: The neighbourhood of the block search of larger cases (``ieee24``).
BLOCKS = Neighbourhood(tap_radius=1, battery_levels=5, cap_hamming=2)
