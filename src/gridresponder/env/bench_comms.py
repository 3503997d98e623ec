"""What the simulated DNP3 channel adds to an env step: codec path, fast path, no-op floor.

Each case's :class:`~gridresponder.env.voltvar.VoltVarEnv` steps the same random
``MultiDiscrete`` actions (one seeded generator; a reset, seeded per episode, at each day's
end) on five links, with the comms blocks observed on all of them (the same observation):

* ``"ideal"``: the reference (the env's array path, no channel work);
* ``"dnp3"``: the codec path of :class:`~gridresponder.cyber.sim_channel.Dnp3Channel`;
* ``"dnp3-fast"``: its fast path (the same frames and outcomes);
* ``"noop"``: a channel that does nothing (every command delivered, the truth read back),
  which the env serves through its general channel path: the part of the added cost that
  is the env's own (building per-device telemetry and the observation from it), which no
  channel can remove;
* ``"plant"``: the env on the plant (:mod:`gridresponder.env.plant_link`): every hour's
  commands and poll through the plant's outstations on the simulated network (codec path),
  the bus RTUs' noisy telemetry, and the plant's own power flow and log: what training on the
  one true system costs.

The repeats run the five in turn and the fastest run of each counts (as ``timeit`` does:
slower runs measure other load on the machine). Figures are wall-clock µs per
``VoltVarEnv.step`` (resets included); ``*_added_us`` are the differences to ``"ideal"``.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.cyber.channel import CommandOutcome, CommChannel, Telemetry
from gridresponder.cyber.sim_channel import Dnp3Channel
from gridresponder.env.comms import CommsLink
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

#: The channels timed per case, in the order they run within a repeat.
ENV_COMMS = ("ideal", "dnp3", "dnp3-fast", "noop", "plant")


class NoopChannel:
    """A :class:`~gridresponder.cyber.channel.CommChannel` that does no work.

    Every command is delivered and every poll returns the truth, fresh, at a constant RTT:
    :class:`~gridresponder.cyber.channel.IdealChannel`'s semantics, but not its type, so the
    env takes its general channel path.

    Args:
        rtt_ms: the RTT reported, ms.
    """

    def __init__(self, rtt_ms: float = 15.0) -> None:
        self.rtt_ms = rtt_ms

    def reset(self, devices: Iterable[str], rng: np.random.Generator) -> None:  # noqa: D102
        return None

    def set_attacked(self, devices: Iterable[str]) -> None:  # noqa: D102
        return None

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:  # noqa: D102
        rtt = self.rtt_ms
        return {d: CommandOutcome(d, float(v), True, rtt, False) for d, v in commands.items()}

    def poll(  # noqa: D102
        self, truth: Mapping[str, Mapping[str, float]], dt_s: float
    ) -> dict[str, Telemetry]:
        rtt = self.rtt_ms
        return {d: Telemetry(d, p, 0.0, rtt, False) for d, p in truth.items()}


def _env(case: str, comms: str) -> VoltVarEnv:
    channel: str | CommChannel = NoopChannel() if comms == "noop" else comms
    return VoltVarEnv(case, "normal", comms=channel, observe_comms=True)


def _us_per_step(env: VoltVarEnv, actions: npt.NDArray[np.int64], seed: int) -> float:
    """Wall µs per step through ``actions``, resetting (seed + episode) at each episode end."""
    episode = 0
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            episode += 1
            env.reset(seed=seed + episode)
    return (time.perf_counter() - t0) / len(actions) * 1e6


def env_us_per_step(
    case: str,
    *,
    n_steps: int = 1000,
    repeats: int = 3,
    seed: int = 0,
    comms: Sequence[str] = ENV_COMMS,
) -> dict[str, float | int]:
    """µs per env step of one case on each channel of ``comms`` (see the module docstring).

    Args:
        case: case name (e.g. ``"wscc9"``).
        n_steps: random-action steps per timed run.
        repeats: timed runs per channel (the fastest counts); each channel first steps
            ``min(n_steps, 48)`` untimed steps (imports, caches).
        seed: seeds the actions and the episodes.
        comms: channel names among :data:`ENV_COMMS`.

    Returns:
        µs per step under ``"ideal"``, ``"codec"`` (``"dnp3"``), ``"fast"`` (``"dnp3-fast"``),
        ``"noop"`` and ``"plant"`` (those timed); when ``"ideal"`` is timed, the others' µs
        per step over it as ``"codec_added_us"``, ``"fast_added_us"``, ``"noop_added_us"``,
        ``"plant_added_us"``; and
        ``"outstations"`` (of the DNP3 channel; 0 if none is timed), ``"n_steps"``,
        ``"repeats"``.

    Raises:
        InputError: non-positive counts, or an unknown channel name.
    """
    if n_steps < 1 or repeats < 1:
        msg = f"need n_steps, repeats >= 1, got {n_steps}, {repeats}"
        raise InputError(msg)
    unknown = [c for c in comms if c not in ENV_COMMS]
    if unknown:
        msg = f"unknown channel(s) {unknown}; known: {', '.join(ENV_COMMS)}"
        raise InputError(msg)
    envs = {c: _env(case, c) for c in comms}
    first = envs[comms[0]]
    nvec = first.layout.nvec
    actions = np.random.default_rng(seed).integers(0, nvec, size=(n_steps, len(nvec)))
    for env in envs.values():
        _us_per_step(env, actions[: min(n_steps, 48)], seed)  # warm-up
    best = dict.fromkeys(comms, float("inf"))
    for _ in range(repeats):
        for c, env in envs.items():
            best[c] = min(best[c], _us_per_step(env, actions, seed))
    key = {"ideal": "ideal", "dnp3": "codec", "dnp3-fast": "fast", "noop": "noop", "plant": "plant"}
    out: dict[str, float | int] = {key[c]: us for c, us in best.items()}
    if "ideal" in best:
        for c, us in best.items():
            if c != "ideal":
                out[f"{key[c]}_added_us"] = us - best["ideal"]
    out["outstations"] = _outstations(envs)
    out["n_steps"], out["repeats"] = n_steps, repeats
    return out


def _outstations(envs: Mapping[str, VoltVarEnv]) -> int:
    """Outstations of the DNP3 channel among ``envs`` (0 when none is timed)."""
    for env in envs.values():
        link = env.link
        if isinstance(link, CommsLink) and isinstance(link.channel, Dnp3Channel):
            return len(link.channel.point_map.outstations)
    return 0


def bench_env_comms(
    cases: Sequence[str] = ("wscc9", "ieee24"),
    *,
    n_steps: int = 1000,
    repeats: int = 3,
    seed: int = 0,
) -> dict[str, Any]:
    """:func:`env_us_per_step` of every case: ``{case: {...}}`` (the CLI's ``env_us_per_step``).

    Raises:
        InputError: as :func:`env_us_per_step`.
    """
    return {
        case: env_us_per_step(case, n_steps=n_steps, repeats=repeats, seed=seed) for case in cases
    }
