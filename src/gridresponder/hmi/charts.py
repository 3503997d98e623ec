"""Plotly figure specs (plain dicts, drawn in the browser by the bundled plotly.js)."""

from __future__ import annotations

from typing import Any

from gridresponder.hmi.models import CyberView, GridView

# red below the band, white at 1 pu, blue above (zmin/zmax keep the scale fixed)
_VM_SCALE = [[0.0, "#b2182b"], [0.25, "#f4a582"], [0.5, "#f7f7f7"], [0.75, "#92c5de"],
             [1.0, "#2166ac"]]  # fmt: skip
_LAYOUT: dict[str, Any] = {
    "margin": {"l": 60, "r": 20, "t": 30, "b": 40},
    "height": 420,
    "paper_bgcolor": "rgba(0,0,0,0)",
}


def heatmap_figure(view: GridView) -> dict[str, Any]:
    """Bus voltage heatmap: buses (rows) × hours (columns)."""
    mid = 0.5 * (view.vm_min_pu + view.vm_max_pu)
    half = 2.0 * (view.vm_max_pu - mid)
    trace = {
        "type": "heatmap",
        "z": view.vm,
        "x": view.hours,
        "y": [f"bus {b}" for b in view.bus_numbers],
        "zmin": mid - half,
        "zmax": mid + half,
        "colorscale": _VM_SCALE,
        "colorbar": {"title": {"text": "vm (pu)"}},
        "hovertemplate": "%{y}, hour %{x}: %{z:.4f} pu<extra></extra>",
    }
    layout = {**_LAYOUT, "xaxis": {"title": {"text": "hour"}, "dtick": 1},
              "yaxis": {"autorange": "reversed"}}  # fmt: skip
    return {"data": [trace], "layout": layout}


def rtt_figure(view: CyberView) -> dict[str, Any]:
    """RTT per outstation over the hours (gaps where it timed out)."""
    data = [
        {"type": "scatter", "mode": "lines+markers", "name": name, "x": view.hours, "y": series}
        for name, series in view.rtt_history.items()
    ]
    layout = {**_LAYOUT, "height": 320, "xaxis": {"title": {"text": "hour"}, "dtick": 1},
              "yaxis": {"title": {"text": "RTT (ms)"}, "rangemode": "tozero"}}  # fmt: skip
    return {"data": data, "layout": layout}
