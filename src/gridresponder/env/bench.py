"""Step throughput of the env against a reference env with identical semantics.

The reference is the same :class:`VoltVarEnv` with ``solver="pandapower"`` (every hour solved
by ``pandapower.runpp`` through :func:`~gridresponder.grid.reference.solve_reference`), fed the
same seeds and actions; the run also checks that both give the same rewards.

The batched figure is :class:`~gridresponder.env.vector.VoltVarVecEnv` with ``n_envs`` grids
stepping random actions (resets included), with the time its grids spent inside
lightsim2grid's Newton-Raphson: the floor no Python around it can beat.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.env.vector import VoltVarVecEnv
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


def _run_batched(
    venv: VoltVarVecEnv, actions: npt.NDArray[np.int64], seed: int
) -> tuple[float, float]:
    """Step ``actions`` (n_vec_steps, n_envs, n_dev); (seconds, seconds inside Newton)."""
    venv.reset(seed=seed)
    newton0 = venv.batch.flow.newton_s
    t0 = time.perf_counter()
    for a in actions:
        venv.step(a)
    return time.perf_counter() - t0, venv.batch.flow.newton_s - newton0


def bench_env(
    case: str = "ieee24",
    n_steps: int = 20_000,
    seed: int = 0,
    *,
    n_reference_steps: int = 48,
    repeats: int = 3,
    n_envs: int = 64,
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
        n_envs: grids of the batched env (its ``n_steps`` are summed over them).

    Returns:
        ``{"case", "n_steps", "repeats", "steps_per_s", "reference_steps", "reference_steps_per_s",
        "ratio", "max_reward_diff", "max_obs_diff", "n_envs", "batched_steps_per_s",
        "batched_newton_us_per_step", "batched_ratio"}``; the diffs compare the single env with
        the reference on the reference's steps; ``batched_newton_us_per_step`` is the time per
        grid-step inside Newton-Raphson in the best batched run; ``batched_ratio`` is batched
        over single steps per second.

    Raises:
        InputError: non-positive step counts, unknown case.
    """
    if n_steps < 1 or n_reference_steps < 1 or repeats < 1 or n_envs < 1:
        got = f"{n_steps}, {n_reference_steps}, {repeats}, {n_envs}"
        msg = f"need n_steps, n_reference_steps, repeats, n_envs >= 1, got {got}"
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
    venv = VoltVarVecEnv(case, "normal", n_envs, comms="ideal")
    n_vec = max(n_steps // n_envs, 1)
    vec_actions = np.random.default_rng(seed).integers(0, nvec, size=(n_vec, n_envs, len(nvec)))
    _run_batched(venv, vec_actions[: min(n_vec, 24)], seed)  # warm-up
    dt_vec, newton_s = min((_run_batched(venv, vec_actions, seed) for _ in range(repeats)),
                           key=lambda run: run[0])  # fmt: skip
    batched_per_s = n_vec * n_envs / dt_vec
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
        "n_envs": n_envs,
        "batched_steps_per_s": batched_per_s,
        "batched_newton_us_per_step": newton_s / (n_vec * n_envs) * 1e6,
        "batched_ratio": batched_per_s / steps_per_s,
    }


def profile_batched(
    case: str = "ieee24", n_envs: int = 64, n_vec_steps: int = 200, seed: int = 0, top: int = 12
) -> list[dict[str, Any]]:
    """Where a batched step's time goes: cProfile over ``n_vec_steps`` random-action steps.

    Returns:
        The ``top`` functions by own time: ``{"function", "calls_per_step", "share",
        "us_per_env_step"}`` (share of the profiled wall time; µs per grid-step of own time).
    """
    import cProfile
    import pstats

    venv = VoltVarVecEnv(case, "normal", n_envs, comms="ideal")
    nvec = venv.layout.nvec
    actions = np.random.default_rng(seed).integers(0, nvec, size=(n_vec_steps, n_envs, len(nvec)))
    _run_batched(venv, actions[:24], seed)  # warm-up
    prof = cProfile.Profile()
    prof.enable()
    _run_batched(venv, actions, seed)
    prof.disable()
    stats = pstats.Stats(prof)
    rows = stats.stats  # type: ignore[attr-defined]
    total = sum(v[2] for v in rows.values())
    ranked = sorted(rows.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    out = []
    for (path, line, name), (_, ncalls, tottime, _, _) in ranked:
        where = name if path == "~" else f"{'/'.join(path.split('/')[-2:])}:{line}({name})"
        out.append({
            "function": where,
            "calls_per_step": ncalls / n_vec_steps,
            "share": tottime / total,
            "us_per_env_step": tottime / (n_vec_steps * n_envs) * 1e6,
        })  # fmt: skip
    return out
