"""Step throughput of the env against a reference env with identical semantics.

The reference is the same :class:`VoltVarEnv` with ``solver="pandapower"`` (every hour solved
by ``pandapower.runpp`` through :func:`~gridresponder.grid.reference.solve_reference`), fed the
same seeds and actions; the run also checks that both give the same rewards.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError


def _run(
    env: VoltVarEnv, actions: npt.NDArray[np.int64], seed: int
) -> tuple[float, list[float], list[npt.NDArray[np.float32]]]:
    """Step through ``actions`` (resetting at the end of each day); (seconds, rewards, obs)."""
    rewards: list[float] = []
    obs_l: list[npt.NDArray[np.float32]] = []
    episode = 0
    t0 = time.perf_counter()
    env.reset(seed=seed)
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        rewards.append(float(r))
        obs_l.append(obs)
        if term or trunc:
            episode += 1
            env.reset(seed=seed + episode)
    return time.perf_counter() - t0, rewards, obs_l


def bench_env(
    case: str = "ieee24",
    n_steps: int = 20_000,
    seed: int = 0,
    *,
    n_reference_steps: int = 48,
    repeats: int = 3,
) -> dict[str, Any]:
    """Random-action steps per second, ideal channel, one process (resets included).

    Each env runs ``repeats`` times over the same actions and the fastest run counts (as
    ``timeit`` does: slower runs measure other processes on the machine, not the env).

    Args:
        case: case name.
        n_steps: steps through the fast env.
        seed: seeds the actions and the episodes.
        n_reference_steps: steps through the pandapower reference env (~20 ms each).
        repeats: timed runs of each env; the best counts.

    Returns:
        ``{"case", "n_steps", "repeats", "steps_per_s", "reference_steps", "reference_steps_per_s",
        "ratio", "max_reward_diff", "max_obs_diff"}``; the diffs compare both envs on the
        reference's steps.

    Raises:
        InputError: non-positive step counts, unknown case.
    """
    if n_steps < 1 or n_reference_steps < 1 or repeats < 1:
        got = f"{n_steps}, {n_reference_steps}, {repeats}"
        msg = f"need n_steps, n_reference_steps, repeats >= 1, got {got}"
        raise InputError(msg)
    env = VoltVarEnv(case, "normal", comms="ideal")
    nvec = env.layout.nvec
    actions = np.random.default_rng(seed).integers(0, nvec, size=(n_steps, len(nvec)))
    _run(env, actions[: min(n_steps, 48)], seed)  # warm-up (imports, caches)
    runs = [_run(env, actions, seed) for _ in range(repeats)]
    dt, rewards, obs = min(runs, key=lambda run: run[0])
    ref = VoltVarEnv(case, "normal", comms="ideal", solver="pandapower")
    n_ref = min(n_reference_steps, n_steps)
    runs_ref = [_run(ref, actions[:n_ref], seed) for _ in range(repeats)]
    dt_ref, rewards_ref, obs_ref = min(runs_ref, key=lambda run: run[0])
    steps_per_s = n_steps / dt
    ref_per_s = n_ref / dt_ref
    return {
        "case": case,
        "n_steps": n_steps,
        "repeats": repeats,
        "steps_per_s": steps_per_s,
        "reference_steps": n_ref,
        "reference_steps_per_s": ref_per_s,
        "ratio": steps_per_s / ref_per_s,
        "max_reward_diff": float(np.max(np.abs(np.subtract(rewards[:n_ref], rewards_ref)))),
        "max_obs_diff": float(np.max(np.abs(np.subtract(obs[:n_ref], obs_ref)))),
    }
