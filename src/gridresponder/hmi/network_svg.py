"""The SCADA network as server-side SVG: control centre, WAN, substation LANs, outstations.

The control centre (SCADA master, its switch, the WAN router) sits on top; one WAN link runs
to each substation's LAN (router, firewall, switch) and a LAN hop from its switch to each
outstation. Outstations and links are coloured by state and say it in words too
(``reachable 18 ms``, ``slow``, ``timed out``, ``attacked``); IDS alerts are pinned to the
outstation they targeted (a red badge with their count); every mark has a ``<title>`` with
the RTT. Hooks: ``data-outstation`` + ``data-state`` (+ ``data-poll-state``), ``data-node``,
``data-link`` + ``data-state`` (+ ``data-attacked``).
"""

from __future__ import annotations

import math
from html import escape

from markupsafe import Markup

from gridresponder.hmi.diagram_models import NetLink, NetNode, NetworkView, OutstationState
from gridresponder.hmi.svg import svg_text as _text

WIDTH = 1000.0
STATE_COLOR: dict[str, str] = {
    "reachable": "#2e7d32",
    "slow": "#ef6c00",
    "timed-out": "#c62828",
    "attacked": "#6a1b9a",
    "unknown": "#9aa3ad",
}
STATE_WORDS: dict[str, str] = {
    "reachable": "reachable",
    "slow": "slow",
    "timed-out": "timed out",
    "attacked": "under attack",
    "unknown": "no poll record",
}
_BOX_W, _BOX_H, _GAP = 132.0, 46.0, 10.0


def _rtt(rtt_ms: float | None) -> str:
    return "" if rtt_ms is None else f"{rtt_ms:.0f} ms"


def _station_words(n: NetNode) -> str:
    state = n.state or "unknown"
    words = STATE_WORDS[state]
    if state == "attacked" and n.poll_state not in (None, "attacked"):
        words += ", " + STATE_WORDS[n.poll_state or "unknown"]
    return words


def _node(n: NetNode, x: float, y: float) -> str:
    label = {
        "master": "SCADA master",
        "switch": "switch",
        "router": "router",
        "firewall": "firewall",
    }.get(n.role, n.role)
    if n.name == "wan-router":
        label = "WAN router"
    title = escape(f"{n.name} ({n.ip}): {n.role}")
    return (
        f'<g class="node {n.role}" data-node="{escape(n.name)}"><title>{title}</title>'
        f'<rect x="{x - 38:.1f}" y="{y - 12:.1f}" width="76" height="24" rx="4" fill="#eef1f4" '
        f'stroke="#56636f"/>' + _text(x, y + 4, escape(label), 10) + "</g>"
    )


def _station(n: NetNode, x: float, y: float) -> str:
    state: OutstationState = n.state or "unknown"
    color = STATE_COLOR[state]
    short = n.outstation.split("/", 1)[-1]
    words = _station_words(n)
    rtt = _rtt(n.rtt_ms)
    detail = f"{words}{' · ' + rtt if rtt and state in ('reachable', 'slow') else ''}"
    serves = ", ".join(n.devices[:6]) + (
        f" and {len(n.devices) - 6} more" if len(n.devices) > 6 else ""
    )
    title = f"{n.outstation} ({n.ip}): {words}" + (f", RTT {rtt}" if rtt else ", no RTT")
    title += f"; serves {serves}"
    title += "".join(f"; IDS {a}" for a in n.alerts)
    dash = ' stroke-dasharray="5 3"' if state == "unknown" else ""
    out = [
        f'<g class="outstation {state}" data-outstation="{escape(n.outstation)}" '
        f'data-state="{state}" data-poll-state="{n.poll_state or "unknown"}" tabindex="0">'
        f"<title>{escape(title)}</title>",
        f'<rect x="{x:.1f}" y="{y:.1f}" width="{_BOX_W:g}" height="{_BOX_H:g}" rx="5" fill="#fff" '
        f'stroke="{color}" stroke-width="{3 if state != "reachable" else 1.8}"'
        f"{dash}/>",
        f'<rect x="{x:.1f}" y="{y:.1f}" width="6" height="{_BOX_H:g}" fill="{color}"/>',
        _text(x + 12, y + 17, escape(short), 11, "start", weight="bold"),
        _text(x + 12, y + 34, escape(detail), 10, "start", fill=color),
    ]
    if n.alerts:
        out.append(
            f'<circle cx="{x + _BOX_W - 4:.1f}" cy="{y + 4:.1f}" r="9" fill="#c62828"/>'
            + _text(x + _BOX_W - 4, y + 8, f"!{len(n.alerts)}", 9, fill="#fff", weight="bold")
        )
    out.append("</g>")
    return "".join(out)


def _link(ln: NetLink, p: tuple[float, float], q: tuple[float, float]) -> str:
    color = STATE_COLOR["attacked"] if ln.attacked else STATE_COLOR[ln.state]
    width = 3.5 if ln.wan else 1.8
    dash = ' stroke-dasharray="6 4"' if ln.state in ("timed-out", "unknown") else ""
    words = STATE_WORDS[ln.state] + (", attack traffic seen" if ln.attacked else "")
    rtt = _rtt(ln.rtt_ms)
    attacked = ' data-attacked="true"' if ln.attacked else ""
    title = escape(
        f"{ln.a} – {ln.b} ({'WAN' if ln.wan else 'LAN'}): {words}"
        + (f", best RTT {rtt}" if rtt else "")
    )
    return (
        f'<g class="link" data-link="{escape(ln.a)}|{escape(ln.b)}" data-state="{ln.state}"'
        f"{attacked}><title>{title}</title>"
        f'<line x1="{p[0]:.1f}" y1="{p[1]:.1f}" x2="{q[0]:.1f}" y2="{q[1]:.1f}" stroke="{color}" '
        f'stroke-width="{width}"{dash}/></g>'
    )


def network_svg(view: NetworkView) -> Markup:
    """The SCADA network of ``view`` as an inline SVG."""
    by_name = {n.name: n for n in view.nodes}
    subs: dict[str, list[NetNode]] = {}
    for n in view.nodes:
        if n.role == "rtu" and n.substation is not None:
            subs.setdefault(n.substation, []).append(n)
    pos: dict[str, tuple[float, float]] = {
        "scada-master": (90.0, 34.0),
        "cc-switch": (200.0, 34.0),
        "wan-router": (WIDTH / 2, 34.0),
    }
    weights = {s: max(1, len(ns)) for s, ns in subs.items()}
    total = sum(weights.values()) or 1
    x, top, lan_top = 10.0, 120.0, 110.0
    boxes: list[str] = []
    stations: list[str] = []
    height = 260.0
    for s, members in subs.items():
        w = max(2 * _BOX_W + 3 * _GAP, (WIDTH - 20) * weights[s] / total)
        cols = max(1, int((w - _GAP) // (_BOX_W + _GAP)))
        rows = math.ceil(len(members) / cols)
        h = 70 + rows * (_BOX_H + _GAP)
        height = max(height, lan_top + h + 40)
        boxes.append(
            f'<g class="lan" data-substation="{escape(s)}"><rect x="{x:.1f}" y="{lan_top:.1f}" '
            f'width="{w - 8:.1f}" height="{h:.1f}" rx="8" fill="#f6f7f9" stroke="#b8c0c8"/>'
            + _text(x + 10, lan_top + 16, escape(f"Substation {s} LAN"), 12, "start", weight="bold")
            + "</g>"
        )
        for j, role in enumerate(("router", "firewall", "switch")):
            pos[f"{s}-{role}"] = (x + 60 + j * 95, top + 22)
        for k, n in enumerate(members):
            bx = x + _GAP + (k % cols) * (_BOX_W + _GAP)
            by = top + 50 + (k // cols) * (_BOX_H + _GAP)
            pos[n.name] = (bx + _BOX_W / 2, by)
            stations.append(_station(n, bx, by))
        x += w
    cc = (
        '<g class="control-centre"><rect x="20" y="10" width="250" height="48" rx="8" '
        'fill="#eef3fb" stroke="#7b93b8"/>'
        + _text(145, 70, "Control centre", 11, weight="bold")
        + "</g>"
        + _text(WIDTH / 2 + 50, 64, "WAN", 11, "start", weight="bold")
    )
    links = [_link(ln, pos[ln.a], pos[ln.b]) for ln in view.links if ln.a in pos and ln.b in pos]
    nodes = [
        _node(by_name[k], *p) for k, p in pos.items() if k in by_name and by_name[k].role != "rtu"
    ]
    legend_y = height - 14
    legend, lx = [], 20.0
    for state in ("reachable", "slow", "timed-out", "attacked", "unknown"):
        legend.append(
            f'<rect x="{lx:.0f}" y="{legend_y - 10:.0f}" width="12" height="12" '
            f'fill="{STATE_COLOR[state]}"/>'
            + _text(lx + 16, legend_y, STATE_WORDS[state], 11, "start")
        )
        lx += 40 + 7 * len(STATE_WORDS[state])
    legend.append(_text(lx, legend_y, "! = IDS alerts pinned to their target", 11, "start"))
    hour = "" if view.hour is None else f", hour {view.hour}"
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {WIDTH:g} {height:g}" '
        f'width="100%" role="img" aria-label="SCADA network{escape(hour)}" class="scada-net">'
    )
    body = [cc, *boxes, *links, *nodes, *stations, *legend]
    return Markup(head + "".join(body) + "</svg>")  # noqa: S704 - every piece is escaped
