"""The RID page: a RID report as tables and a small matrix picture, never raw dicts.

:func:`rid_tables` turns the latest ``rid`` event (the report of
:func:`gridresponder.rid.case_report.case_rid_report`) into labelled rows of words;
:func:`rid_matrix_svg` draws devices × control-support groups, each cell coloured and lettered
by the device's role.
"""

from __future__ import annotations

from html import escape
from typing import Any

from markupsafe import Markup
from pydantic import BaseModel

from gridresponder.hmi.plan_words import ROLE_WORDS
from gridresponder.hmi.svg import FONT as _FONT

ROLES = ("critical", "essential", "redundant", "ineffective")
_ROLE_COLOR = {
    "critical": "#c62828",
    "essential": "#ef6c00",
    "redundant": "#9aa3ad",
    "ineffective": "#d8dde3",
}
_LABELS = {
    "rank": "controllability rank",
    "fully_controllable": "fully controllable",
    "acting": "acting devices (the reduced action space)",
    "states": "monitored states",
    "action_space_reduction_percent": "action space reduction, %",
    "state_space_reduction_percent": "state space reduction, %",
    "mode": "mode",
    "scenario": "situation",
    "hour": "hour",
    "case": "case",
    "severity_by_hour_pu": "severity by hour, pu",
    "unreachable": "unreachable devices",
    "lost": "devices lost to the DoS",
    "lost_channels": "channels lost",
    "rank_before": "rank before",
    "rank_after": "rank after",
    "controllability_lost": "controllability lost",
    "before": "roles before",
    "redundant_to_essential": "redundant → essential",
    "essential_to_critical": "essential → critical",
    "newly_critical": "newly critical",
    "essential": "essential",
    "critical": "critical",
    "ineffective": "ineffective",
    "substitutes": "substitutes",
    "pivot_states": "pivot states",
}


class Row(BaseModel):
    """A labelled value in words."""

    label: str
    text: str


class RoleRow(BaseModel):
    """A device's RID role."""

    device: str
    role: str
    words: str
    groups: list[int]


class RidTables(BaseModel):
    """A RID report in words."""

    roles: list[RoleRow] = []
    groups: list[list[str]] = []
    facts: list[Row] = []
    dos: list[Row] = []
    channels: list[Row] = []
    settings: list[Row] = []
    dimensions: list[Row] = []


def words(value: Any) -> str:
    """A payload value in words: lists joined, mappings as ``key: value`` pairs, no JSON."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list | tuple):
        shown = [words(v) for v in value if v is not None]
        return ", ".join(shown) if shown else "none"
    if isinstance(value, dict):
        parts = [
            f"{_LABELS.get(str(k), str(k).replace('_', ' '))}: {words(v)}" for k, v in value.items()
        ]
        return "; ".join(parts) if parts else "none"
    return str(value)


def _rows(block: Any) -> list[Row]:
    if not isinstance(block, dict):
        return []
    return [Row(label=_LABELS.get(k, k.replace("_", " ")), text=words(v)) for k, v in block.items()]


def rid_tables(payload: dict[str, Any]) -> RidTables:
    """The tables of a ``rid`` event's payload (see the module docstring)."""
    out = RidTables()
    groups = payload.get("groups")
    out.groups = (
        [[str(d) for d in g] for g in groups if isinstance(g, list)]
        if isinstance(groups, list)
        else []
    )
    seen: set[str] = set()
    for role in ROLES:  # a device takes its strongest role (critical ⊆ essential)
        names = payload.get(role)
        for d in names if isinstance(names, list) else []:
            d = str(d)
            if d in seen:
                continue
            seen.add(d)
            member = [k + 1 for k, g in enumerate(out.groups) if d in g]
            out.roles.append(RoleRow(device=d, role=role, words=ROLE_WORDS[role], groups=member))
    skip = {
        *ROLES,
        "groups",
        "dos",
        "channels",
        "settings",
        "dimensions",
        "severity_by_hour_pu",
        "sensitivity",
    }  # fmt: skip  (the heat map draws it)
    out.facts = [
        Row(label=_LABELS.get(k, k.replace("_", " ")), text=words(v))
        for k, v in payload.items()
        if k not in skip
    ]
    sev = payload.get("severity_by_hour_pu")
    if isinstance(sev, list):
        known = [f"hour {h}: {v:.4f}" for h, v in enumerate(sev) if isinstance(v, int | float)]
        out.facts.append(Row(label="severity by hour, pu", text=", ".join(known) or "none"))
    out.dos, out.channels = _rows(payload.get("dos")), _rows(payload.get("channels"))
    out.settings, out.dimensions = _rows(payload.get("settings")), _rows(payload.get("dimensions"))
    return out


def rid_matrix_svg(t: RidTables) -> Markup | None:
    """Devices × control-support groups (None without devices)."""
    if not t.roles:
        return None
    left, top, cell = 150.0, 40.0, 28.0
    n_g = max(1, len(t.groups))
    width = left + (n_g + 1) * cell + 190
    height = top + len(t.roles) * cell + 20
    out = [
        f'<text x="{left + n_g * cell / 2:.1f}" y="16" text-anchor="middle" font-size="11" '
        f'font-weight="bold" {_FONT}>control-support groups</text>'
    ]
    for k in range(n_g):
        out.append(
            f'<text x="{left + (k + 0.5) * cell:.1f}" y="{top - 6:.1f}" text-anchor="middle" '
            f'font-size="11" {_FONT}>G{k + 1}</text>'
        )
    for i, r in enumerate(t.roles):
        y = top + i * cell
        color = _ROLE_COLOR[r.role]
        out.append(
            f'<text x="{left - 8:.1f}" y="{y + cell / 2 + 4:.1f}" text-anchor="end" '
            f'font-size="11" {_FONT}>{escape(r.device)}</text>'
        )
        for k in range(n_g):
            inside = k + 1 in r.groups
            title = escape(f"{r.device}: {'in' if inside else 'not in'} group G{k + 1} ({r.role})")
            out.append(
                f'<g data-device="{escape(r.device)}" data-group="{k + 1}"><title>{title}</title>'
                f'<rect x="{left + k * cell + 1:.1f}" y="{y + 1:.1f}" width="{cell - 2:g}" '
                f'height="{cell - 2:g}" fill="{color if inside else "#f6f7f9"}" stroke="#d8dde3"/>'
                + (
                    f'<text x="{left + (k + 0.5) * cell:.1f}" y="{y + cell / 2 + 4:.1f}" '
                    f'text-anchor="middle" font-size="11" font-weight="bold" fill="#fff" {_FONT}>'
                    f"{r.role[0].upper()}</text>"
                    if inside
                    else ""
                )
                + "</g>"
            )
        out.append(
            f'<text x="{left + n_g * cell + 10:.1f}" y="{y + cell / 2 + 4:.1f}" '
            f'font-size="11" fill="{color if r.role != "ineffective" else "#6b7480"}" '
            f'font-weight="bold" {_FONT}>{r.role}</text>'
        )
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width:g} {height:g}" '
        f'width="{width:g}" role="img" aria-label="RID devices by group" class="rid-matrix">'
    )
    return Markup(head + "".join(out) + "</svg>")  # noqa: S704 - every piece is escaped
