"""The day's report: HTML + PNG heatmap of the true bus voltages with and without the engine."""

from __future__ import annotations

import html
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.band import VoltageBand


def write_report(
    out_dir: Path,
    summary: Mapping[str, object],
    bus_numbers: npt.NDArray[np.int64],
    vm_with: npt.NDArray[np.float64],
    vm_without: npt.NDArray[np.float64],
    band: VoltageBand,
    timeline: list[dict[str, Any]],
) -> Path:
    """Write ``report.html`` and ``voltages.png`` into ``out_dir``; returns the HTML path.

    Args:
        out_dir: folder (created).
        summary: the day's summary (``case``, ``scenario``, ``day`` and every figure).
        bus_numbers: (n_bus,) bus numbers.
        vm_with: (24, n_bus) voltages with the engine, p.u. (NaN for a diverged hour).
        vm_without: (24, n_bus) voltages with no control.
        band: the voltage band (a diverged hour's NaN voltages count as outside it).
        timeline: one dict per hour (hour, status, disturbance, commands, alerts).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    lo, hi = band.vm_min_pu, band.vm_max_pu
    fig, axes = plt.subplots(1, 2, figsize=(11, 0.32 * len(bus_numbers) + 2), sharey=True)
    for ax, vm, title in (
        (axes[0], vm_without, "without engine"),
        (axes[1], vm_with, "with engine"),
    ):
        im = ax.imshow(
            vm.T,
            aspect="auto",
            cmap="coolwarm",
            vmin=lo - 0.05,
            vmax=hi + 0.05,
            origin="lower",
            extent=(-0.5, 23.5, -0.5, len(bus_numbers) - 0.5),
        )
        bad = band.violated(vm, nan_violates=True)
        hs, bs = np.nonzero(bad)
        ax.scatter(hs, bs, marker="x", c="k", s=12, linewidths=0.8)
        ax.set_title(f"{title}\n{int(bad.sum())} bus-hours outside {lo}–{hi} pu", fontsize=10)
        ax.set_xlabel("hour")
    axes[0].set_yticks(range(len(bus_numbers)), [str(b) for b in bus_numbers])
    axes[0].set_ylabel("bus")
    fig.colorbar(im, ax=axes, label="vm_pu")
    png = out_dir / "voltages.png"
    fig.savefig(png, dpi=90)
    plt.close(fig)
    rows = "".join(
        "<tr>"
        + "".join(
            f"<td>{html.escape(str(t.get(k, '')))}</td>"
            for k in ("hour", "status", "disturbance", "alerts", "commands")
        )
        + "</tr>"
        for t in timeline
    )
    facts = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>"
        for k, v in summary.items()
    )
    case, scen = html.escape(str(summary["case"])), html.escape(str(summary["scenario"]))
    page = f"""<!doctype html><html><head><meta charset="utf-8">
<title>GridResponder report: {case} / {scen}</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:2px 8px;text-align:left}}</style></head><body>
<h1>GridResponder: {case}, scenario {scen},
day {summary["day"]}</h1>
<table>{facts}</table>
<h2>Bus voltages over the day</h2><img src="voltages.png" alt="bus voltage heatmaps">
<h2>Timeline</h2><table><tr><th>hour</th><th>state</th><th>disturbance</th><th>alerts</th>
<th>commands</th></tr>{rows}</table></body></html>"""
    path = out_dir / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
