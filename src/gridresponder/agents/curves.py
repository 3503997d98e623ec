"""Training curves from ``episodes.csv``: smoothing and steps to a fraction of the final reward.

"Steps to 95 % of the final reward" is measured on the improvement, since rewards are
negative: the first training step at which the smoothed episode reward reaches
``r_start + 0.95 (r_final - r_start)``, where ``r_start`` is the smoothed reward of the first
episodes and ``r_final`` the mean over the last ``final_frac`` of the episodes.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from gridresponder.errors import InputError


@dataclass(frozen=True)
class Curve:
    """A run's episode rewards against training steps.

    Attributes:
        timesteps: (n_episodes,) training steps at each episode's end.
        reward: (n_episodes,) episode reward (unscaled).
        violations: (n_episodes,) bus-hours outside the band.
    """

    timesteps: npt.NDArray[np.int64]
    reward: npt.NDArray[np.float64]
    violations: npt.NDArray[np.float64]

    def smoothed(self, window: int) -> npt.NDArray[np.float64]:
        """Trailing mean of the reward over ``window`` episodes (shorter at the start)."""
        return trailing_mean(self.reward, window)


def trailing_mean(x: npt.NDArray[np.float64], window: int) -> npt.NDArray[np.float64]:
    """``y[i] = mean(x[max(0, i-window+1) : i+1])``."""
    if x.size == 0:
        return x.copy()
    c = np.cumsum(np.concatenate([[0.0], x]))
    i = np.arange(1, x.size + 1)
    lo = np.maximum(0, i - window)
    return np.asarray((c[i] - c[lo]) / (i - lo), dtype=np.float64)


def read_curve(path: str | Path) -> Curve:
    """The curve of a run folder (or of its ``episodes.csv``).

    Raises:
        InputError: no episodes logged.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "episodes.csv"
    if not p.is_file():
        raise InputError(f"no episode log at {p}")
    with p.open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise InputError(f"no episodes in {p}")
    return Curve(
        np.array([int(r["timesteps"]) for r in rows], dtype=np.int64),
        np.array([float(r["reward"]) for r in rows], dtype=np.float64),
        np.array([float(r["violations"]) for r in rows], dtype=np.float64),
    )


def steps_to_fraction(
    curve: Curve, fraction: float = 0.95, window: int = 50, final_frac: float = 0.1
) -> int | None:
    """Training steps until the smoothed reward first covers ``fraction`` of the improvement.

    Args:
        curve: the run's curve.
        fraction: share of the improvement from the start to the final reward.
        window: smoothing window, episodes.
        final_frac: share of the last episodes averaged as the final reward.

    Returns:
        The step count, or None when the curve never improved.
    """
    n = curve.reward.size
    if n < 2:
        return None
    sm = curve.smoothed(window)
    r_start = float(sm[min(window, n) - 1 if window < n else 0])
    r_start = float(np.mean(curve.reward[: max(1, min(window, n // 10))]))
    r_final = float(np.mean(curve.reward[-max(1, math.ceil(n * final_frac)) :]))
    if r_final <= r_start:
        return None
    target = r_start + fraction * (r_final - r_start)
    hit = np.nonzero(sm >= target)[0]
    return int(curve.timesteps[hit[0]]) if hit.size else None


def final_reward(curve: Curve, final_frac: float = 0.1) -> float:
    """Mean episode reward over the last ``final_frac`` of the episodes."""
    n = curve.reward.size
    return float(np.mean(curve.reward[-max(1, math.ceil(n * final_frac)) :]))


def steps_to_level(curve: Curve, level: float, window: int = 50) -> int | None:
    """Training steps until the smoothed reward first reaches ``level`` (None: never)."""
    hit = np.nonzero(curve.smoothed(window) >= level)[0]
    return int(curve.timesteps[hit[0]]) if hit.size else None


def target_level(curve: Curve, fraction: float = 0.95, window: int = 50) -> float:
    """The reward level :func:`steps_to_fraction` waits for (start + fraction × improvement)."""
    n = curve.reward.size
    r_start = float(np.mean(curve.reward[: max(1, min(window, n // 10))]))
    return r_start + fraction * (final_reward(curve) - r_start)
