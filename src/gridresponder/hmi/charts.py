"""The HMI's two charts as server-side SVG (no JavaScript, so the CSP needs no ``eval``).

:func:`heatmap_svg` draws bus voltages (buses × hours) on a fixed diverging scale around
the band's middle; :func:`rtt_svg` draws each outstation's round-trip time over the hours,
with gaps where it timed out. Every cell and marker carries a ``<title>`` (hover text). All
text from the event store is escaped. Sizes are SVG user units (the chart scales to width).
"""

from __future__ import annotations

import math
from html import escape

from markupsafe import Markup

from gridresponder.hmi.models import CyberView, GridView

# red below the band, white at its middle, blue above (the scale is fixed, not data-driven)
_VM_SCALE = ((0.0, "#b2182b"), (0.25, "#f4a582"), (0.5, "#f7f7f7"), (0.75, "#92c5de"),
             (1.0, "#2166ac"))  # fmt: skip
_PALETTE = ("#636efa", "#ef553b", "#00cc96", "#ab63fa", "#ffa15a", "#19d3f3", "#ff6692",
            "#b6e880", "#ff97ff", "#fecb52")  # fmt: skip
_MISSING = "#d9d9d9"
_WIDTH = 900.0
_FONT = 'font-family="system-ui, sans-serif" font-size="12" fill="#1d232b"'


def _hex(c: str) -> tuple[int, int, int]:
    return int(c[1:3], 16), int(c[3:5], 16), int(c[5:7], 16)


def scale_color(t: float) -> str:
    """Colour of the voltage scale at ``t`` in [0, 1] (clipped), as ``#rrggbb``."""
    t = min(1.0, max(0.0, t))
    for (t0, c0), (t1, c1) in zip(_VM_SCALE, _VM_SCALE[1:], strict=False):
        if t <= t1:
            w = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
            rgb = (round(a + w * (b - a)) for a, b in zip(_hex(c0), _hex(c1), strict=True))
            return "#{:02x}{:02x}{:02x}".format(*rgb)
    return _VM_SCALE[-1][1]


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """About ``n`` round tick values covering [lo, hi] (steps of 1, 2 or 5 × 10^k)."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(1, n)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    count = int(math.floor((hi - first) / step + 1e-9)) + 1
    return [round(first + i * step, 12) for i in range(count)]


def _svg(height: float, label: str, body: list[str]) -> Markup:
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {_WIDTH:g} {height:g}" '
        f'width="100%" role="img" aria-label="{escape(label)}">'
    )
    return Markup(head + "".join(body) + "</svg>")  # noqa: S704 - every piece is escaped


def _text(x: float, y: float, text: str, anchor: str = "start", extra: str = "") -> str:
    """A text label (``text`` must be escaped already)."""
    return f'<text x="{x:.2f}" y="{y:.2f}" text-anchor="{anchor}" {extra}{_FONT}>{text}</text>'


def _label_step(n: int, room: int = 24) -> int:
    return max(1, math.ceil(n / room))


def heatmap_svg(view: GridView) -> Markup:
    """Bus voltage heatmap: one row per bus, one column per hour, hover text per cell."""
    n_bus, n_hour = len(view.bus_numbers), len(view.hours)
    mid = 0.5 * (view.vm_min_pu + view.vm_max_pu)
    half = 2.0 * (view.vm_max_pu - mid) or 0.1
    left, top, bar_w = 64.0, 10.0, 90.0
    plot_w = _WIDTH - left - bar_w
    cell_h = max(12.0, min(36.0, 360.0 / max(1, n_bus)))
    cell_w = plot_w / max(1, n_hour)
    height = top + n_bus * cell_h + 44.0
    out: list[str] = []
    for i, bus in enumerate(view.bus_numbers):
        row = view.vm[i] if i < len(view.vm) else []
        y = top + i * cell_h
        for j, hour in enumerate(view.hours):
            vm = row[j] if j < len(row) else None
            fill = _MISSING if vm is None else scale_color((vm - mid + half) / (2 * half))
            text = "no data" if vm is None else f"{vm:.4f} pu"
            out.append(
                f'<rect x="{left + j * cell_w:.2f}" y="{y:.2f}" width="{cell_w:.2f}" '
                f'height="{cell_h:.2f}" fill="{fill}" data-bus="{bus}" data-hour="{hour}">'
                f"<title>bus {bus}, hour {hour}: {text}</title></rect>"
            )
        if i % _label_step(n_bus, 30) == 0:
            out.append(_text(left - 6, y + cell_h / 2 + 4, f"bus {bus}", "end"))
    base = top + n_bus * cell_h
    for j, hour in enumerate(view.hours):
        if j % _label_step(n_hour) == 0:
            out.append(_text(left + (j + 0.5) * cell_w, base + 16, str(hour), "middle"))
    out.append(_text(left + plot_w / 2, base + 36, "hour", "middle"))
    out.extend(_colorbar(left + plot_w + 20, top, n_bus * cell_h, mid - half, mid + half))
    return _svg(height, "bus voltage heatmap, buses by hours", out)


def _colorbar(x: float, y: float, h: float, lo: float, hi: float) -> list[str]:
    stops = "".join(f'<stop offset="{1 - t:g}" stop-color="{c}"/>' for t, c in reversed(_VM_SCALE))
    out = [
        f'<defs><linearGradient id="vm-scale" x1="0" y1="0" x2="0" y2="1">{stops}'
        "</linearGradient></defs>",
        f'<rect x="{x:g}" y="{y:g}" width="16" height="{h:.2f}" fill="url(#vm-scale)" '
        'stroke="#888"/>',
        _text(x, y + h + 16, "vm (pu)"),
    ]
    for v in nice_ticks(lo, hi, 4):
        out.append(_text(x + 20, y + (hi - v) / (hi - lo) * h + 4, f"{v:.2f}"))
    return out


def rtt_svg(view: CyberView) -> Markup:
    """RTT per outstation over the hours: a line per outstation, gaps where it timed out."""
    left, top, right, plot_h = 64.0, 10.0, 150.0, 250.0
    plot_w = _WIDTH - left - right
    height = top + plot_h + 44.0
    hours = view.hours
    values = [v for s in view.rtt_history.values() for v in s if v is not None]
    y_max = max(values, default=1.0) * 1.1 or 1.0
    h0, h1 = (hours[0], hours[-1]) if hours else (0, 1)

    def px(hour: int) -> float:
        return left + (0.5 if h1 == h0 else (hour - h0) / (h1 - h0)) * plot_w

    def py(rtt_ms: float) -> float:
        return top + plot_h * (1 - rtt_ms / y_max)

    out = [
        f'<rect x="{left:g}" y="{top:g}" width="{plot_w:g}" height="{plot_h:g}" fill="#fff" '
        'stroke="#d8dde3"/>'
    ]
    for v in nice_ticks(0.0, y_max, 5):
        y = py(v)
        out.append(
            f'<line x1="{left:g}" x2="{left + plot_w:g}" y1="{y:.2f}" y2="{y:.2f}" '
            'stroke="#eef1f4"/>'
        )
        out.append(_text(left - 6, y + 4, f"{v:g}", "end"))
    for j, hour in enumerate(hours):
        if j % _label_step(len(hours)) == 0:
            out.append(_text(px(hour), top + plot_h + 16, str(hour), "middle"))
    out.append(_text(left + plot_w / 2, top + plot_h + 36, "hour", "middle"))
    mid_y = top + plot_h / 2
    out.append(_text(14, mid_y, "RTT (ms)", "middle", f'transform="rotate(-90 14 {mid_y:g})" '))
    for k, (name, series) in enumerate(view.rtt_history.items()):
        color, label = _PALETTE[k % len(_PALETTE)], escape(name)
        out.append(f'<g class="series" data-series="{label}">')
        segments: list[list[str]] = [[]]
        markers: list[str] = []
        for hour, rtt in zip(hours, series, strict=False):
            if rtt is None:
                segments.append([])
                continue
            x, y = px(hour), py(rtt)
            segments[-1].append(f"{x:.2f},{y:.2f}")
            markers.append(
                f'<circle cx="{x:.2f}" cy="{y:.2f}" r="3.5" fill="{color}">'
                f"<title>{label}, hour {hour}: {rtt:.1f} ms</title></circle>"
            )
        out.extend(_polyline(seg, color) for seg in segments if len(seg) > 1)
        out.extend(markers)
        ly = top + 14 + 18 * k
        out.append(
            f'<line x1="{_WIDTH - right + 16:g}" x2="{_WIDTH - right + 36:g}" y1="{ly - 4:g}" '
            f'y2="{ly - 4:g}" stroke="{color}" stroke-width="2"/>'
            + _text(_WIDTH - right + 42, ly, label)
            + "</g>"
        )
    return _svg(height, "RTT per outstation over the hours", out)


def _polyline(points: list[str], color: str) -> str:
    return f'<polyline points="{" ".join(points)}" fill="none" stroke="{color}" stroke-width="2"/>'
