"""The day's timeline: voltages against the band, assessments, alerts, plans and commands.

:func:`timeline_view` gathers, per hour, what the engine recorded: the estimated voltage
range and its violations (``measurements``), the verdict (``assessment``), the alerts, the
hour's plan with its outcome, and the commands sent with their outcomes. :func:`timeline_svg`
draws it as one picture, hours left to right; every mark has a ``<title>`` and says its
state in text as well as colour.
"""

from __future__ import annotations

from html import escape

from markupsafe import Markup
from pydantic import BaseModel, Field

from gridresponder.hmi.config import HmiSettings
from gridresponder.hmi.models import RunOut
from gridresponder.hmi.svg import svg_text as _text
from gridresponder.hmi.views import measurements_of_hour, run_out, vm_of, vm_state
from gridresponder.respond.events import RunInfo
from gridresponder.respond.store import EventStore

WIDTH = 1000.0
_VM_LO, _VM_HI = 0.90, 1.10
_PLAN_COLOR = {
    "applied": "#2e7d32",
    "approved": "#66bb6a",
    "pending": "#ef6c00",
    "rejected": "#c62828",
    "check_failed": "#c62828",
    "superseded": "#9aa3ad",
    "held": "#6d4c41",
}
_PLAN_LETTER = {
    "applied": "A",
    "approved": "OK",
    "pending": "P",
    "rejected": "R",
    "check_failed": "F",
    "superseded": "S",
    "held": "H",
}
_VERDICT = {"none": "—", "cyber": "cyb", "physical": "phy", "cyber_physical": "c+p"}


class TimelineHour(BaseModel):
    """What happened in one hour."""

    hour: int
    vm_min_pu: float | None = None
    vm_max_pu: float | None = None
    violations: int = 0
    normal: bool | None = None
    disturbance: str = ""
    alerts: list[str] = Field(default=[], description="'source: message', in order")
    worst_priority: int | None = None
    plan_id: int | None = None
    plan_status: str = ""
    plan_commands: list[str] = []
    sent: int = 0
    delivered: int = 0


class TimelineView(BaseModel):
    """The run's day, hour by hour."""

    run: RunOut | None
    hours: list[TimelineHour] = []
    vm_min_pu: float
    vm_max_pu: float


def timeline_view(store: EventStore, run: RunInfo | None, s: HmiSettings) -> TimelineView:
    """Every hour the run recorded something for, ascending."""
    view = TimelineView(run=run_out(run), vm_min_pu=s.vm_min_pu, vm_max_pu=s.vm_max_pu)
    if run is None:
        return view
    rows: dict[int, TimelineHour] = {}

    def row(h: int) -> TimelineHour:
        return rows.setdefault(h, TimelineHour(hour=h))

    for h, ev in measurements_of_hour(store, run.id).items():
        vm = [v for v in vm_of(ev.payload)[1] if v is not None]
        r = row(h)
        if vm:
            r.vm_min_pu, r.vm_max_pu = min(vm), max(vm)
        r.violations = sum(vm_state(v, s) in ("low", "high") for v in vm)
    for ev in store.events(run.id, "assessment"):
        r = row(ev.hour)
        r.normal = bool(ev.payload.get("normal", True))
        r.disturbance = str(ev.payload.get("disturbance", ""))
    for ev in store.events(run.id, "alert"):
        r = row(ev.hour)
        r.alerts.append(f"{ev.payload.get('source', '?')}: {ev.payload.get('msg', '')}")
        prio = ev.payload.get("priority")
        if isinstance(prio, int) and (r.worst_priority is None or prio < r.worst_priority):
            r.worst_priority = prio
    recs: dict[int, list[str]] = {}
    for rec in store.recommendations(run.id):
        recs.setdefault(rec.plan_id, []).append(rec.description)
    for plan in store.plans(run.id):
        if not recs.get(plan.id):
            continue  # an hour with nothing to do (or no estimate) leaves an empty plan
        r = row(plan.hour)
        r.plan_id, r.plan_status, r.plan_commands = plan.id, plan.status, recs[plan.id]
    for c in store.commands(run_id=run.id):
        r = row(c.hour)
        r.sent += 1
        r.delivered += int(c.delivered)
    view.hours = [rows[h] for h in sorted(rows)]
    return view


def timeline_svg(view: TimelineView) -> Markup:
    """The timeline picture (see the module docstring)."""
    left, right, top, band_h, row_h = 110.0, 20.0, 14.0, 170.0, 30.0
    n = 24
    col = (WIDTH - left - right) / n
    height = top + band_h + 30 + 4 * row_h + 26

    def x_of(h: int) -> float:
        return left + (h + 0.5) * col

    def y_of(vm: float) -> float:
        vm = min(_VM_HI, max(_VM_LO, vm))
        return top + band_h * (_VM_HI - vm) / (_VM_HI - _VM_LO)

    out = [
        f'<rect x="{left:g}" y="{y_of(view.vm_max_pu):.1f}" width="{WIDTH - left - right:g}" '
        f'height="{y_of(view.vm_min_pu) - y_of(view.vm_max_pu):.1f}" fill="#e6f4e7"/>',
        _text(left - 8, top + band_h / 2, "voltage (pu)", 11, "end", weight="bold"),
    ]
    for v in (0.90, 0.95, 1.0, 1.05, 1.10):
        y = y_of(v)
        out.append(
            f'<line x1="{left:g}" x2="{WIDTH - right:g}" y1="{y:.1f}" y2="{y:.1f}" '
            'stroke="#dde2e7"/>'
        )
        out.append(_text(left - 8, y + 4, f"{v:.2f}", 10, "end"))
    labels = ("state", "alerts", "plan", "commands")
    base = top + band_h + 30
    for k, label in enumerate(labels):
        out.append(_text(left - 8, base + k * row_h + 4, label, 11, "end", weight="bold"))
    for h in range(n):
        out.append(_text(x_of(h), top + band_h + 18, str(h), 10, fill="#6b7480"))
    for r in view.hours:
        if not 0 <= r.hour < n:
            continue
        x = x_of(r.hour)
        parts = [f'<g class="hour" data-hour="{r.hour}">']
        if r.vm_min_pu is not None and r.vm_max_pu is not None:
            bad = r.violations > 0
            color = "#c62828" if bad else "#2e7d32"
            title = escape(
                f"hour {r.hour}: {r.vm_min_pu:.3f}–{r.vm_max_pu:.3f} pu, "
                f"{r.violations} bus(es) outside the band"
            )
            parts.append(
                f'<g data-kind="voltage"><title>{title}</title><line x1="{x:.1f}" x2="{x:.1f}" '
                f'y1="{y_of(r.vm_max_pu):.1f}" y2="{y_of(r.vm_min_pu):.1f}" stroke="{color}" '
                f'stroke-width="6" stroke-linecap="round"/>'
                + (
                    _text(
                        x, y_of(r.vm_min_pu) + 14, str(r.violations), 10, fill=color, weight="bold"
                    )
                    if bad
                    else ""
                )
                + "</g>"
            )
        if r.normal is not None:
            word = "ok" if r.normal else _VERDICT.get(r.disturbance, r.disturbance[:3] or "!")
            fill = "#2e7d32" if r.normal else "#c62828"
            title = escape(
                f"hour {r.hour}: " + ("normal" if r.normal else f"abnormal ({r.disturbance})")
            )
            parts.append(
                f"<g><title>{title}</title>"
                + _text(x, base + 4, word, 10, fill=fill, weight="bold")
                + "</g>"
            )
        if r.alerts:
            fill = "#c62828" if r.worst_priority == 1 else "#ef6c00"
            title = escape(
                f"hour {r.hour}: " + " | ".join(r.alerts[:8]) + (" …" if len(r.alerts) > 8 else "")
            )
            parts.append(
                f'<g data-kind="alerts"><title>{title}</title>'
                f'<circle cx="{x:.1f}" cy="{base + row_h:.1f}" '
                f'r="9" fill="{fill}"/>'
                + _text(x, base + row_h + 4, str(len(r.alerts)), 10, fill="#fff", weight="bold")
                + "</g>"
            )
        if r.plan_status:
            fill = _PLAN_COLOR.get(r.plan_status, "#9aa3ad")
            title = escape(
                f"plan #{r.plan_id}, hour {r.hour}: {r.plan_status.replace('_', ' ')}: "
                + "; ".join(r.plan_commands)
            )
            y = base + 2 * row_h
            parts.append(
                f'<g data-kind="plan" data-status="{escape(r.plan_status)}"><title>{title}</title>'
                f'<rect x="{x - col / 2 + 3:.1f}" y="{y - 9:.1f}" width="{col - 6:.1f}" '
                'height="18" '
                f'rx="3" fill="{fill}"/>'
                + _text(
                    x, y + 4, _PLAN_LETTER.get(r.plan_status, "?"), 10, fill="#fff", weight="bold"
                )
                + "</g>"
            )
        if r.sent:
            lost = r.sent - r.delivered
            title = escape(f"hour {r.hour}: {r.sent} sent, {r.delivered} delivered, {lost} lost")
            text = f"{r.delivered}✓" + (f" {lost}✗" if lost else "")
            fill = "#c62828" if lost else "#2e7d32"
            parts.append(
                f'<g data-kind="commands"><title>{title}</title>'
                + _text(x, base + 3 * row_h + 4, text, 10, fill=fill, weight="bold")
                + "</g>"
            )
        parts.append("</g>")
        out.append("".join(parts))
    legend = (
        "plan: A applied · OK approved · P pending · R rejected · F failed re-check · "
        "S superseded · H held; commands: ✓ delivered ✗ lost"
    )
    out.append(_text(left, height - 6, legend, 10, "start", fill="#6b7480"))
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {WIDTH:g} {height:g}" '
        f'width="100%" role="img" aria-label="timeline of the day" class="timeline">'
    )
    return Markup(head + "".join(out) + "</svg>")  # noqa: S704 - every piece is escaped
