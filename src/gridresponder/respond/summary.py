"""The day's summary and report (HTML + PNG heatmap of bus voltages with and without the engine)."""

from __future__ import annotations

import html
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True, slots=True)
class DaySummary:
    """What ``gridresponder run --json`` prints.

    Attributes:
        run_id: the run's id in the event store.
        case, scenario, day: what was run.
        violations_with_engine: bus-hours outside the voltage band with the engine in control.
        violations_without_engine: the same day with no control (devices at neutral).
        loss_ratio_with_engine, loss_ratio_without_engine: mean hourly losses / total power.
        commands_sent: commands sent through DNP3 (approved recommendations).
        commands_delivered: of those, acknowledged by the device.
        detection_delay_hours: hours from the scenario's first event to the first assessment
            that sees it (a cyber disturbance for a cyber event, a physical one for a physical
            event); None when the scenario has no event or it was never detected.
        alerts: alerts raised (IDS and state evaluation).
        recommendations: recommendations made; held_back: of those, held back.
        rejected: recommendations an operator rejected.
        decision_ms_median: median per-hour decision time (data in → recommendation out), ms.
    """

    run_id: int
    case: str
    scenario: str
    day: int
    violations_with_engine: int
    violations_without_engine: int
    loss_ratio_with_engine: float
    loss_ratio_without_engine: float
    commands_sent: int
    commands_delivered: int
    detection_delay_hours: int | None
    alerts: int
    recommendations: int
    held_back: int
    rejected: int
    decision_ms_median: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


def write_report(
    out_dir: Path,
    summary: DaySummary,
    bus_numbers: npt.NDArray[np.int64],
    vm_with: npt.NDArray[np.float64],
    vm_without: npt.NDArray[np.float64],
    vm_band: tuple[float, float],
    timeline: list[dict[str, Any]],
) -> Path:
    """Write ``report.html`` and ``voltages.png`` into ``out_dir``; returns the HTML path.

    Args:
        out_dir: folder (created).
        summary: the day's summary.
        bus_numbers: (n_bus,) bus numbers.
        vm_with: (24, n_bus) voltages with the engine, p.u. (NaN for a diverged hour).
        vm_without: (24, n_bus) voltages with no control.
        vm_band: (vm_min_pu, vm_max_pu).
        timeline: one dict per hour (hour, status, disturbance, commands, alerts).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    lo, hi = vm_band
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
        bad = (vm < lo - 1e-6) | (vm > hi + 1e-6)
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
        for k, v in summary.to_dict().items()
    )
    page = f"""<!doctype html><html><head><meta charset="utf-8">
<title>GridResponder report: {html.escape(summary.case)} / {html.escape(summary.scenario)}</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:2px 8px;text-align:left}}</style></head><body>
<h1>GridResponder: {html.escape(summary.case)}, scenario {html.escape(summary.scenario)},
day {summary.day}</h1>
<table>{facts}</table>
<h2>Bus voltages over the day</h2><img src="voltages.png" alt="bus voltage heatmaps">
<h2>Timeline</h2><table><tr><th>hour</th><th>state</th><th>disturbance</th><th>alerts</th>
<th>commands</th></tr>{rows}</table></body></html>"""
    path = out_dir / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
