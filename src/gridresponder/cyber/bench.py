"""Benchmark of the cyber layer: simulated µs per env step and live loopback poll RTT.

The simulated figures loop the channel over a fixed command list (the channel alone; what an
env stepping random actions pays is :mod:`gridresponder.env.bench_comms`), on the codec path
and on the fast path (``Dnp3ChannelConfig(fast=True)``).
"""

from __future__ import annotations

import asyncio
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gridresponder.cyber.live import LiveMaster, OutstationServer
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import (
    KIND_POINTS,
    WSCC9_DEMO_DEVICES,
    DeviceSpec,
    as_specs,
    build_point_map,
)
from gridresponder.cyber.sim_channel import Dnp3Channel, Dnp3ChannelConfig

#: ~20 devices over 5 substations, like the augmented IEEE-24 case.
IEEE24_LIKE_DEVICES: tuple[tuple[str, str, str], ...] = tuple(
    [(f"OLTC {a}", "oltc", s) for a, s in (("3-24", "A"), ("9-11", "B"), ("9-12", "B"))]
    + [(f"OLTC {a}", "oltc", s) for a, s in (("10-11", "C"), ("10-12", "C"))]
    + [(f"Battery {i}", "battery", s) for i, s in ((1, "A"), (2, "C"), (3, "E"))]
    + [(f"Capacitor {i}", "capacitor", "ABCDE"[i % 5]) for i in range(1, 7)]
    + [(f"Generator {i}", "generator", "ABCDE"[i % 5]) for i in range(1, 5)]
    + [("Breaker 1", "breaker", "D"), ("Breaker 2", "breaker", "E")]
)


@dataclass(frozen=True, slots=True)
class CommsBenchResult:
    """Benchmark figures.

    Attributes:
        us_per_step_wscc9: µs of wall time per env step (send all commands + poll all),
            wscc9-like device list (best of the repeats).
        us_per_step_ieee24: the same for the ieee24-like list.
        n_steps: steps per repeat.
        live_rtt_median_ms: median class-0 poll RTT over asyncio TCP on loopback, ms.
        live_rtt_p95_ms: 95th percentile of that RTT, ms.
        n_live_polls: live polls measured.
        sim_rtt_median_ms: median simulated poll RTT (normal network), ms.
        us_per_step_wscc9_fast: ``us_per_step_wscc9`` on the channel's fast path.
        us_per_step_ieee24_fast: ``us_per_step_ieee24`` on the channel's fast path.
    """

    us_per_step_wscc9: float
    us_per_step_ieee24: float
    n_steps: int
    live_rtt_median_ms: float
    live_rtt_p95_ms: float
    n_live_polls: int
    sim_rtt_median_ms: float
    us_per_step_wscc9_fast: float = float("nan")
    us_per_step_ieee24_fast: float = float("nan")


def _truth(specs: Sequence[DeviceSpec], rng: np.random.Generator) -> dict[str, dict[str, float]]:
    out = {}
    for s in specs:
        ai, bi, _, _ = KIND_POINTS[s.kind]
        out[s.name] = {p: float(rng.normal()) for p in ai} | {p: 1.0 for p in bi}
    return out


def _commands(specs: Sequence[DeviceSpec]) -> dict[str, float]:
    return {s.name: 1.0 for s in specs if s.kind != "bus"}


def _us_per_step(
    devices: Sequence[object], n_steps: int, repeats: int, seed: int, *, fast: bool = False
) -> float:
    specs = as_specs(devices)  # type: ignore[arg-type]
    rng = np.random.default_rng(seed)
    ch = Dnp3Channel.for_devices(specs, rng, Dnp3ChannelConfig(fast=fast))
    ch.reset([s.name for s in specs], np.random.default_rng(seed))
    truths = [_truth(specs, rng) for _ in range(16)]
    cmds = _commands(specs)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(n_steps):
            ch.send(cmds)
            ch.poll(truths[i & 15], 1.0)
        best = min(best, (time.perf_counter() - t0) / n_steps * 1e6)
    return best


async def _live_rtts(n_polls: int) -> list[float]:
    pmap = build_point_map(WSCC9_DEMO_DEVICES)
    server = OutstationServer([Outstation(m) for m in pmap.outstations], port=0)
    await server.start()
    try:
        om = pmap.outstations[-1]
        master = LiveMaster(om, server.port)
        await master.connect(reset_link=True)
        for _ in range(20):  # warm-up
            await master.poll()
        master.rtt_ms.clear()
        for _ in range(n_polls):
            await master.poll()
        await master.close()
        return list(master.rtt_ms)
    finally:
        await server.stop()


def bench_comms(
    wscc9_devices: Sequence[object] = WSCC9_DEMO_DEVICES,
    ieee24_devices: Sequence[object] = IEEE24_LIKE_DEVICES,
    *,
    n_steps: int = 2000,
    repeats: int = 3,
    n_live_polls: int = 500,
    seed: int = 0,
) -> CommsBenchResult:
    """Measure the simulated DNP3 layer per env step and live loopback RTT.

    Args:
        wscc9_devices: ``(name, kind, outstation)`` list for the small case.
        ieee24_devices: the same for the larger case.
        n_steps: env steps per timing repeat.
        repeats: timing repeats (the best is reported: least disturbed by other load).
        n_live_polls: live polls (0 skips the live part; figures then NaN).
        seed: RNG seed.

    Returns:
        A :class:`CommsBenchResult`.
    """
    us9 = _us_per_step(wscc9_devices, n_steps, repeats, seed)
    us24 = _us_per_step(ieee24_devices, n_steps, repeats, seed)
    us9_fast = _us_per_step(wscc9_devices, n_steps, repeats, seed, fast=True)
    us24_fast = _us_per_step(ieee24_devices, n_steps, repeats, seed, fast=True)
    ch = Dnp3Channel.for_devices(as_specs(wscc9_devices), seed)  # type: ignore[arg-type]
    ch.reset([d.name for d in ch.point_map.devices], np.random.default_rng(seed))
    truth = _truth(ch.point_map.devices, np.random.default_rng(seed))
    sim = [next(iter(ch.poll(truth, 1.0).values())).rtt_ms for _ in range(200)]
    med = p95 = float("nan")
    if n_live_polls > 0:
        rtts = asyncio.run(_live_rtts(n_live_polls))
        med = statistics.median(rtts)
        p95 = float(np.percentile(rtts, 95))
    return CommsBenchResult(
        us9,
        us24,
        n_steps,
        med,
        p95,
        n_live_polls,
        float(statistics.median(sim)),
        us9_fast,
        us24_fast,
    )
