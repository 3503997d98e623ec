"""The RID page's sensitivity heat map: Ψ (monitored states × control channels) as SVG.

Each cell is ∂state/∂channel at the estimated operating point, the colour its sign (blue
raises, red lowers) and its size relative to the largest magnitude in its row, the number in
the cell's title (hover or focus) and, for the strongest cells, written in it: colour is never
the only carrier. Rows are the RID report's ``sensitivity.states``, columns its channels
grouped by device.
"""

from __future__ import annotations

import math
from typing import Any

from markupsafe import Markup, escape

from gridresponder.hmi.svg import FONT as _FONT

_CELL = 22.0
_LEFT = 120.0
_TOP = 96.0


def _color(v: float, scale: float) -> str:
    """Diverging fill of ``v`` against its row's largest magnitude."""
    t = 0.0 if scale <= 0 or not math.isfinite(v) else max(-1.0, min(1.0, v / scale))
    r, g, b = (33, 102, 172) if t >= 0 else (178, 24, 43)
    a = abs(t)
    mix = tuple(round(255 - (255 - c) * a) for c in (r, g, b))
    return f"#{mix[0]:02x}{mix[1]:02x}{mix[2]:02x}"


def sensitivity_svg(payload: dict[str, Any]) -> Markup | None:
    """The heat map of a RID payload's ``sensitivity`` block (None when it has none)."""
    block = payload.get("sensitivity")
    if not isinstance(block, dict):
        return None
    states, channels = block.get("states"), block.get("channels")
    values = block.get("values")
    if not (isinstance(states, list) and isinstance(channels, list) and isinstance(values, list)):
        return None
    if not states or not channels or len(values) != len(states):
        return None
    width = _LEFT + len(channels) * _CELL + 20
    height = _TOP + len(states) * _CELL + 30
    out = []
    for j, ch in enumerate(channels):
        x = _LEFT + (j + 0.5) * _CELL
        out.append(
            f'<text transform="translate({x:.1f},{_TOP - 6:.1f}) rotate(-60)" font-size="10" '
            f"{_FONT}>{escape(str(ch))}</text>"
        )
    for i, (state, row) in enumerate(zip(states, values, strict=True)):
        y = _TOP + i * _CELL
        out.append(
            f'<text x="{_LEFT - 6:.1f}" y="{y + _CELL / 2 + 4:.1f}" text-anchor="end" '
            f'font-size="10" {_FONT}>{escape(str(state))}</text>'
        )
        nums = [float(v) if isinstance(v, int | float) else math.nan for v in row]
        scale = max((abs(v) for v in nums if math.isfinite(v)), default=0.0)
        for j, (ch, v) in enumerate(zip(channels, nums, strict=False)):
            x = _LEFT + j * _CELL
            title = escape(f"{state} per {ch}: {v:.4g}")
            strong = scale > 0 and math.isfinite(v) and abs(v) >= 0.5 * scale
            sign = "+" if v > 0 else "−" if v < 0 else ""
            out.append(
                f'<g data-state="{escape(str(state))}" data-channel="{escape(str(ch))}" '
                f'tabindex="0"><title>{title}</title>'
                f'<rect x="{x + 1:.1f}" y="{y + 1:.1f}" width="{_CELL - 2:g}" '
                f'height="{_CELL - 2:g}" fill="{_color(v, scale)}" stroke="#d8dde3"/>'
                + (
                    f'<text x="{x + _CELL / 2:.1f}" y="{y + _CELL / 2 + 4:.1f}" '
                    f'text-anchor="middle" font-size="11" font-weight="bold" fill="#fff" '
                    f"{_FONT}>{sign}</text>"
                    if strong
                    else ""
                )
                + "</g>"
            )
    out.append(
        f'<text x="{_LEFT:.1f}" y="{height - 8:.1f}" font-size="10" {_FONT}>blue +: raises the '
        "state, red −: lowers it; shade = size within the row; hover a cell for ∂state/∂channel"
        "</text>"
    )
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width:g} {height:g}" '
        f'width="{width:g}" role="img" aria-label="RID sensitivities, states by channels" '
        'class="rid-sensitivity">'
    )
    return Markup(head + "".join(out) + "</svg>")  # noqa: S704 - every piece is escaped
