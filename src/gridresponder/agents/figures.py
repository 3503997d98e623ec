"""The paper's RL figures as small PNGs (matplotlib, Agg): reward curves, heatmaps, voltages.

* :func:`plot_reward_curves` — Fig. 3 (WSCC-9 PPO vs A2C, normal / DoS) and Fig. 7 (IEEE-24
  UC2 PPO and A2C with and without RID): smoothed episode reward against training steps.
* :func:`rollout_day` + :func:`plot_heatmap` — Figs. 4 and 8: bus voltages × 24 hours of a
  held-out day under the trained agent, with rows for capacitor, battery and tap states.
* :func:`plot_bus_voltages` — Fig. 9: per-bus mean voltage of every training episode.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402

from gridresponder.agents.baselines import Policy  # noqa: E402
from gridresponder.agents.curves import Curve, trailing_mean  # noqa: E402
from gridresponder.env.voltvar import VoltVarEnv  # noqa: E402

_DPI = 90


@dataclass(frozen=True)
class DayTrace:
    """One day under a policy, hour by hour.

    Attributes:
        day: day of the year.
        vm_pu: (24, n_bus) bus voltages after each hour's action (NaN: diverged).
        cap_on: (24, n_cap) capacitor status.
        battery_frac: (24, n_bat) delivered battery power / rating (+ discharge).
        tap_pos: (24, n_oltc) tap positions.
        device_names: capacitor, battery and OLTC names (row labels).
        bus_numbers: case bus numbers.
        reward: the day's reward.
        violations: bus-hours outside the band.
    """

    day: int
    vm_pu: npt.NDArray[np.float64]
    cap_on: npt.NDArray[np.float64]
    battery_frac: npt.NDArray[np.float64]
    tap_pos: npt.NDArray[np.float64]
    device_names: tuple[str, ...]
    bus_numbers: tuple[int, ...]
    reward: float
    violations: float


def rollout_day(env: VoltVarEnv, policy: Policy, day: int, seed: int = 0) -> DayTrace:
    """Run ``policy`` on ``day`` and keep every hour's voltages and device states."""
    obs, _ = env.reset(seed=seed, options={"day": day})
    policy.reset(env)
    vms, caps, bats, taps = [], [], [], []
    total = viol = 0.0
    pmax = np.array([b.p_max_mw for b in env.case.batteries], dtype=float)
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(policy.act(obs, env))
        vms.append(env.last_vm())  # the solved voltages of this hour (NaN: diverged)
        caps.append(np.asarray(info["cap_on"], float))
        bats.append(np.asarray(info["battery_p_mw"], float) / np.maximum(pmax, 1e-9))
        taps.append(np.asarray(info["tap_pos"], float))
        total += float(r)
        viol += info["violations"]
        done = term or trunc
    c = env.case
    names = (
        tuple(x.name for x in c.capacitors)
        + tuple(x.name for x in c.batteries)
        + tuple(x.name for x in c.oltcs)
    )
    return DayTrace(
        day, np.array(vms), np.array(caps), np.array(bats), np.array(taps), names,
        tuple(int(b) for b in c.bus_numbers), total, viol,
    )  # fmt: skip


def plot_heatmap(
    trace: DayTrace, path: Path, title: str, vm_min_pu: float = 0.95, vm_max_pu: float = 1.05
) -> Path:
    """Bus voltages (buses × hours) over device rows: cap (0/1), bat (±1), reg (tap)."""
    n_bus = trace.vm_pu.shape[1]
    dev = np.concatenate([trace.cap_on, trace.battery_frac, trace.tap_pos / 16.0], axis=1).T
    fig, (ax1, ax2) = plt.subplots(
        2, 1, figsize=(7, 2.2 + 0.22 * (n_bus + dev.shape[0])), dpi=_DPI, sharex=True,
        gridspec_kw={"height_ratios": [n_bus, max(dev.shape[0], 1)]},
    )  # fmt: skip
    im = ax1.imshow(trace.vm_pu.T, aspect="auto", cmap="RdBu_r", vmin=vm_min_pu - 0.01,
                    vmax=vm_max_pu + 0.01, interpolation="nearest")  # fmt: skip
    ax1.set_yticks(range(n_bus), [f"bus {b}" for b in trace.bus_numbers], fontsize=6)
    hh, bb = np.nonzero((trace.vm_pu < vm_min_pu) | (trace.vm_pu > vm_max_pu))
    if hh.size:  # mark the violations: the colour scale alone hides 0.949 vs 0.951
        ax1.scatter(hh, bb, marker="x", s=12, lw=0.8, color="k",
                    label=f"outside [{vm_min_pu}, {vm_max_pu}]")  # fmt: skip
        ax1.legend(fontsize=6, loc="upper right", framealpha=0.8)
    ax1.set_title(f"{title} (day {trace.day}, {trace.violations:.0f} violations)", fontsize=9)
    fig.colorbar(im, ax=ax1, label="|V| (p.u.)", pad=0.01)
    im2 = ax2.imshow(dev, aspect="auto", cmap="PuOr", vmin=-1, vmax=1, interpolation="nearest")
    nc, nb = trace.cap_on.shape[1], trace.battery_frac.shape[1]
    labels = [
        ("cap " if i < nc else "bat " if i < nc + nb else "reg ")
        + n.removeprefix("Capacitor ").removeprefix("Battery ").removeprefix("OLTC ")
        for i, n in enumerate(trace.device_names)
    ]
    for edge in (nc, nc + nb):  # separate the cap / bat / reg groups
        if 0 < edge < len(labels):
            ax2.axhline(edge - 0.5, color="k", lw=0.8)
    ax2.set_yticks(range(len(labels)), labels, fontsize=6)
    ax2.set_xticks(range(0, 24, 2))
    ax2.set_xlabel("hour")
    fig.colorbar(im2, ax=ax2, label="on / P/Pmax / tap/16", pad=0.01)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_reward_curves(
    panels: Mapping[str, Mapping[str, Curve]],
    path: Path,
    title: str,
    window: int = 50,
    references: Mapping[str, Mapping[str, float]] | None = None,
) -> Path:
    """One panel per entry of ``panels`` (label → curve), smoothed over ``window`` episodes.

    ``references`` (panel → label → reward) draws dashed horizontal lines (e.g. the search
    baseline's held-out reward).
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(max(4.6 * len(panels), 6.4), 3.6), dpi=_DPI,
                             squeeze=False)  # fmt: skip
    colors = {"PPO": "tab:blue", "A2C": "tab:orange", "MASKABLE-PPO": "tab:green"}
    for ax, (name, curves) in zip(axes[0], panels.items(), strict=True):
        shown: list[float] = []
        for label, c in curves.items():
            y = c.smoothed(window)
            algo = label.removesuffix("-RID")
            ax.plot(c.timesteps, y, label=label, lw=1.3, color=colors.get(algo),
                    ls="--" if label.endswith("-RID") else "-")  # fmt: skip
            shown += list(y[len(y) // 10 :]) if len(y) > 10 else list(y)
        for label, r in ((references or {}).get(name) or {}).items():
            ax.axhline(r, ls=":", lw=1.0, color="k", label=label)
            shown.append(r)
        if shown:  # early episodes (random policy) would squash the interesting part
            lo, hi = float(np.nanmin(shown)), float(np.nanmax(shown))
            pad = 0.08 * max(hi - lo, 1e-4)
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("training steps")
        ax.set_ylabel(f"day reward (mean of {window} episodes)", fontsize=8)
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(3, 3))
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def read_voltages(path: Path) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], list[str]]:
    """``voltages.csv`` as ``(timesteps, (n_episodes, n_bus) vm, bus labels)``."""
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], rows[1:]
    t = np.array([int(r[0]) for r in body], dtype=np.int64)
    vm = np.array([[float(x) for x in r[1:]] for r in body], dtype=np.float64).reshape(
        len(body), -1
    )
    return t, vm, [h.removeprefix("vm_").removesuffix("_pu") for h in head[1:]]


def plot_bus_voltages(
    runs: Mapping[str, Path], path: Path, title: str, window: int = 20,
    limits_pu: Sequence[float] = (0.95, 1.05),
) -> Path:  # fmt: skip
    """Per-bus daily mean voltage over training, one panel per run (label → run folder)."""
    n = len(runs)
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3 * rows), dpi=_DPI, squeeze=False)
    cmap = plt.get_cmap("viridis")
    for ax, (label, run) in zip(axes.flat, runs.items(), strict=False):
        t, vm, buses = read_voltages(run / "voltages.csv")
        nb = vm.shape[1]
        final = [float(trailing_mean(vm[:, j], window)[-1]) for j in range(nb)]
        extremes = set(np.argsort(final)[:2].tolist()) | set(np.argsort(final)[-1:].tolist())
        for j in range(nb):
            y = trailing_mean(vm[:, j], window)
            ax.plot(t, y, lw=1.1 if j in extremes else 0.6, color=cmap(j / max(nb - 1, 1)))
            if j in extremes:  # name the lowest two and the highest bus at the right end
                name = buses[j].removeprefix("bus")
                ax.annotate(f"bus {name}", (t[-1], y[-1]), xytext=(3, 0), fontsize=7,
                            textcoords="offset points", va="center")  # fmt: skip
        for lim in limits_pu:
            ax.axhline(lim, ls="--", lw=0.8, color="k")
        ax.set_xlim(t[0], t[-1] + 0.14 * (t[-1] - t[0] + 1))
        ax.set_title(f"{label} (colour: bus 1 → {buses[-1].removeprefix('bus')})", fontsize=9)
        ax.set_xlabel("training steps")
        ax.set_ylabel(f"daily mean |V| (p.u., {window} ep.)", fontsize=8)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(3, 3))
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
