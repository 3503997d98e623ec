"""The one-line diagram as server-side SVG (no JavaScript; every text escaped).

Buses are bars coloured by voltage against the band, with the value and, outside the band,
the word (``low`` / ``high``); branches are lines (transformers with a two-circle symbol and
an OLTC's tap), coloured by loading (from 80 % amber and thicker, overloaded ones thick and
red with their percentage; the loading in every branch's hover text), drawn dashed and
marked ``open`` when their breaker reports open, dotted when no RTU reports their breaker.
Parallel branches bend apart. Devices hang under their bus: generators (``G``, the slack
``S``), capacitors (``C``, on/off), batteries (``B``, P and SoC). Every element carries a
``<title>`` (hover text) and the stable hooks ``data-bus``, ``data-branch`` + ``data-state``,
``data-device``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from html import escape

from markupsafe import Markup

from gridresponder.hmi.diagram_models import BranchMark, BusMark, DeviceMark, DiagramView
from gridresponder.hmi.svg import svg_text as _text

WIDTH = 1000.0
_BUS_FILL = {"low": "#c62828", "high": "#1565c0", "ok": "#2e7d32", "unknown": "#9aa3ad"}
_BRANCH = {"in-service": "#56636f", "unknown": "#b8c0c8", "open": "#9aa3ad"}
_OVERLOAD = "#d84315"
_HEAVY = "#ef8f00"
#: A branch at or above this loading (% of rating) is drawn heavy (amber, thicker).
_HEAVY_PCT = 80.0
_DEVICE_LETTER = {"slack": "S", "generator": "G", "capacitor": "C", "battery": "B"}
_PARALLEL_PX = 16.0


def _height(n_bus: int) -> float:
    return 560.0 if n_bus <= 12 else 760.0


def _mapper(view: DiagramView) -> tuple[float, Callable[[float, float], tuple[float, float]]]:
    xs = [b.x for b in view.buses] or [0.5]
    ys = [b.y for b in view.buses] or [0.5]
    height = _height(len(view.buses))
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    left, right, top, bottom = 60.0, WIDTH - 150.0, 40.0, height - 70.0

    def at(x: float, y: float) -> tuple[float, float]:
        px = left + (0.5 if x1 == x0 else (x - x0) / (x1 - x0)) * (right - left)
        py = top + (0.5 if y1 == y0 else (y - y0) / (y1 - y0)) * (bottom - top)
        return px, py

    return height, at


def _branch_state_words(b: BranchMark) -> str:
    pct = "" if b.loading_percent is None else f", {b.loading_percent:.0f} % loaded"
    if b.state == "open":
        return "open (its breaker reports open)"
    if b.state == "unknown":
        return f"breaker state unknown (no RTU reports it){pct}"
    if b.overloaded and b.loading_percent is not None:
        return f"in service, overloaded: {b.loading_percent:.0f} %"
    return f"in service{pct}"


def _heavy(b: BranchMark) -> bool:
    """Loaded at 80 % or more of its rating, not yet overloaded."""
    return not b.overloaded and b.loading_percent is not None and b.loading_percent >= _HEAVY_PCT


def _branch(b: BranchMark, p: tuple[float, float], q: tuple[float, float], tap: str) -> str:
    (x1, y1), (x2, y2) = p, q
    dx, dy = x2 - x1, y2 - y1
    length = math.hypot(dx, dy) or 1.0
    nx, ny = -dy / length, dx / length
    off = (b.parallel - (b.n_parallel - 1) / 2) * _PARALLEL_PX
    mx, my = (x1 + x2) / 2 + nx * off, (y1 + y2) / 2 + ny * off
    cx, cy = 2 * mx - (x1 + x2) / 2, 2 * my - (y1 + y2) / 2  # the curve passes through (mx, my)
    heavy = _heavy(b) and b.state != "open"
    color = _OVERLOAD if b.overloaded else _HEAVY if heavy else _BRANCH[b.state]
    width = 4.5 if b.overloaded else 3.4 if heavy else 2.2
    dash = (
        ' stroke-dasharray="7 5"'
        if b.state == "open"
        else (' stroke-dasharray="2 3"' if b.state == "unknown" else "")
    )
    title = escape(f"{b.name} ({b.id}): {_branch_state_words(b)}")
    loading = (
        "overloaded"
        if b.overloaded
        else "heavy"
        if heavy
        else "normal"
        if b.loading_percent is not None or b.state == "in-service"
        else "unknown"
    )
    out = [
        f'<g class="branch {b.state}" data-branch="{escape(b.id)}" data-state="{b.state}" '
        f'data-loading="{loading}"><title>{title}</title>',
        f'<path d="M{x1:.1f},{y1:.1f} Q{cx:.1f},{cy:.1f} {x2:.1f},{y2:.1f}" fill="none" '
        f'stroke="{color}" stroke-width="{width}"{dash}/>',
    ]
    if b.kind == "trafo":
        ux, uy = dx / length * 5, dy / length * 5
        for s in (-1, 1):
            out.append(
                f'<circle cx="{mx + s * ux:.1f}" cy="{my + s * uy:.1f}" r="6" fill="#fff" '
                f'stroke="{color}" stroke-width="1.8"/>'
            )
        if tap:
            out.append(_text(mx + nx * 16, my + ny * 16 + 4, escape(tap), 10, fill="#37474f"))
    if b.state == "open":
        out.append(
            f'<rect x="{mx - 17:.1f}" y="{my - 8:.1f}" width="34" height="15" rx="3" '
            'fill="#fff" stroke="#c62828"/>'
            + _text(mx, my + 3.5, "open", 10, fill="#c62828", weight="bold").replace(
                "<text ", '<text class="state-word" ', 1
            )
        )
    elif b.overloaded and b.loading_percent is not None:
        out.append(
            _text(mx, my - 8, f"{b.loading_percent:.0f} %", 11, fill=_OVERLOAD, weight="bold")
        )
    out.append("</g>")
    return "".join(out)


def _bus(b: BusMark, x: float, y: float) -> str:
    fill = _BUS_FILL[b.state]
    vm = "no data" if b.vm_pu is None else f"{b.vm_pu:.3f}"
    word = {"low": " low", "high": " high", "unknown": " ?"}.get(b.state, "")
    title = escape(
        f"bus {b.bus}: " + ("no estimate" if b.vm_pu is None else f"{b.vm_pu:.4f} pu, {b.state}")
    )
    return (
        f'<g class="bus {b.state}" data-bus="{b.bus}" data-state="{b.state}"><title>{title}</title>'
        f'<rect x="{x - 20:.1f}" y="{y - 5:.1f}" width="40" height="10" rx="2" fill="{fill}"/>'
        + _text(x - 24, y + 4, str(b.bus), 12, "end", weight="bold")
        + _text(
            x + 24,
            y + 4,
            escape(vm + word),
            10,
            "start",
            fill=fill if b.state != "ok" else "#1d232b",
            weight="bold" if b.state in ("low", "high") else "normal",
        )
        + "</g>"
    )


def _device(d: DeviceMark, x: float, y: float, k: int) -> str:
    letter = _DEVICE_LETTER.get(d.kind, "?")
    dy = 22 + 20 * k
    cx, cy = x, y + dy
    off = d.kind == "capacitor" and d.setting is not None and d.setting < 0.5
    lost = d.reachable is False
    stroke = "#c62828" if lost else "#37474f"
    fill = "#eceff1" if off else "#fff"
    shape = (
        f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="8" fill="{fill}" stroke="{stroke}" '
        'stroke-width="1.6"/>'
        if d.kind in ("slack", "generator")
        else f'<rect x="{cx - 8:.1f}" y="{cy - 8:.1f}" width="16" height="16" rx="2" fill="{fill}" '
        f'stroke="{stroke}" stroke-width="1.6"/>'
    )
    text = d.text + (" · no answer" if lost else "")
    title = escape(f"{d.name}: {text or d.kind}")
    return (
        f'<g class="device {d.kind}" data-device="{escape(d.name)}"><title>{title}</title>'
        f'<line x1="{x:.1f}" y1="{y + 5:.1f}" x2="{cx:.1f}" y2="{cy - 8:.1f}" stroke="#90a4ae"/>'
        + shape
        + _text(cx, cy + 4, letter, 10, weight="bold", fill=stroke)
        + (_text(cx + 12, cy + 4, escape(text), 10, "start", fill=stroke) if text else "")
        + "</g>"
    )


def _legend(y: float) -> str:
    items = [
        ("rect", _BUS_FILL["ok"], "bus in band"),
        ("rect", _BUS_FILL["low"], "bus low"),
        ("rect", _BUS_FILL["high"], "bus high"),
        ("line", _BRANCH["in-service"], "in service"),
        ("thick", _OVERLOAD, "overloaded"),
        ("dash", _BRANCH["open"], "open"),
        ("dot", _BRANCH["unknown"], "state unknown"),
    ]
    out, x = [], 20.0
    for kind, color, label in items:
        if kind == "rect":
            out.append(f'<rect x="{x:.0f}" y="{y - 9:.0f}" width="18" height="8" fill="{color}"/>')
        else:
            w = 4.5 if kind == "thick" else 2.2
            dash = {"dash": ' stroke-dasharray="7 5"', "dot": ' stroke-dasharray="2 3"'}.get(
                kind, ""
            )
            out.append(
                f'<line x1="{x:.0f}" x2="{x + 18:.0f}" y1="{y - 5:.0f}" y2="{y - 5:.0f}" '
                f'stroke="{color}" stroke-width="{w}"{dash}/>'
            )
        out.append(_text(x + 22, y, label, 11, "start"))
        x += 30 + 6.5 * len(label)
    out.append(_text(x, y, "G/S generator/slack · C capacitor · B battery", 11, "start"))
    return "".join(out)


def diagram_svg(view: DiagramView) -> Markup:
    """The one-line diagram of ``view`` as an inline SVG."""
    height, at = _mapper(view)
    pos = {b.bus: at(b.x, b.y) for b in view.buses}
    taps = {d.branch: d.text for d in view.devices if d.kind == "oltc" and d.branch}
    body: list[str] = ['<g class="branches">']
    body += [
        _branch(b, pos[b.from_bus], pos[b.to_bus], taps.get(b.id, ""))
        for b in view.branches
        if b.from_bus in pos and b.to_bus in pos
    ]
    body.append('</g><g class="devices">')
    stacked: dict[int, int] = {}
    for d in view.devices:
        if d.kind == "oltc" or d.bus not in pos:
            continue
        k = stacked.get(d.bus, 0)
        stacked[d.bus] = k + 1
        body.append(_device(d, *pos[d.bus], k))
    body.append('</g><g class="buses">')
    body += [_bus(b, *pos[b.bus]) for b in view.buses]
    body.append("</g>")
    body.append(_legend(height - 16))
    hour = "" if view.hour is None else f", hour {view.hour}"
    label = escape(f"one-line diagram of {view.case}{hour}")
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {WIDTH:g} {height:g}" '
        f'width="100%" role="img" aria-label="{label}" class="oneline-diagram">'
    )
    return Markup(head + "".join(body) + "</svg>")  # noqa: S704 - every piece is escaped
