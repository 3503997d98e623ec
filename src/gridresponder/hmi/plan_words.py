"""Plans in plain words: what a command fixes, and what RID says of its device.

:func:`effect_words` reads a predicted effect (bus voltages before and after, losses) and
says the one thing an operator needs first: the bus it brings back inside the band (``"raises
bus 9 from 0.943 to 0.958 pu, back inside the band"``), else the bus it moves most towards
the band, else its largest voltage change; then any bus it pushes outside the band, and the
change in losses. :func:`role_words` says a RID role as a sentence.
"""

from __future__ import annotations

from gridresponder.band import VoltageBand
from gridresponder.hmi.plan_models import EffectOut

#: Voltage changes below this are "barely moves", pu.
_NEGLIGIBLE_PU = 5e-4
#: Loss changes below this are not mentioned, MW.
_LOSS_MW = 0.01

ROLE_WORDS = {
    "critical": "critical in RID: no other reachable device can do its job",
    "essential": "essential in RID: one of the devices that steer the voltages RID watches",
    "redundant": "redundant in RID: other devices can do the same job",
    "ineffective": "ineffective in RID: it barely moves the voltages RID watches",
}


def role_words(role: str, rid_ran: bool) -> str:
    """A RID role in words; ``rid_ran``: a RID result existed when the plan was made."""
    if role in ROLE_WORDS:
        return ROLE_WORDS[role]
    if not rid_ran:
        return "RID was not run yet: the grid had not been abnormal"
    return "not ranked by RID: its analysis leaves this device out (e.g. tap changers)"


def _outside(v: float, band: VoltageBand) -> float:
    return max(0.0, band.lo_pu - v, v - band.hi_pu)


def _move(bus: int, before: float, after: float) -> str:
    verb = "raises" if after > before else "lowers"
    return f"{verb} bus {bus} from {before:.3f} to {after:.3f} pu"


def effect_words(e: EffectOut, band: VoltageBand) -> str:
    """What the effect ``e`` does, in one line (see the module docstring)."""
    rows = [
        (b, vb, va)
        for b, vb, va in zip(e.bus_numbers, e.vm_before, e.vm_after, strict=False)
        if vb is not None and va is not None
    ]
    if not rows:
        return "its effect could not be predicted (the power flow did not converge)"
    fixed = [r for r in rows if _outside(r[1], band) > 0 and _outside(r[2], band) == 0]
    better = [r for r in rows if _outside(r[2], band) < _outside(r[1], band) - 1e-9]
    broken = [r for r in rows if _outside(r[1], band) == 0 and _outside(r[2], band) > 0]
    parts: list[str] = []
    if fixed:
        b, vb, va = max(fixed, key=lambda r: _outside(r[1], band))
        more = (
            f" (and {len(fixed) - 1} more bus{'es' if len(fixed) > 2 else ''})"
            if len(fixed) > 1
            else ""
        )
        parts.append(f"{_move(b, vb, va)}, back inside the band{more}")
    elif better:
        b, vb, va = max(better, key=lambda r: _outside(r[1], band) - _outside(r[2], band))
        parts.append(f"{_move(b, vb, va)}, towards the band")
    else:
        b, vb, va = max(rows, key=lambda r: abs(r[2] - r[1]))
        if abs(va - vb) < _NEGLIGIBLE_PU:
            parts.append(f"barely moves the voltages (at most {abs(va - vb):.4f} pu)")
        else:
            parts.append(_move(b, vb, va))
    if broken:
        b, vb, va = max(broken, key=lambda r: _outside(r[2], band))
        side = "above" if va > band.hi_pu else "below"
        parts.append(f"but pushes bus {b} to {va:.3f} pu, {side} the band")
    lb, la = e.losses_before_mw, e.losses_after_mw
    if lb is not None and la is not None and abs(la - lb) >= _LOSS_MW:
        parts.append(f"losses {lb:.2f} → {la:.2f} MW")
    return "; ".join(parts)


def plan_words(e: EffectOut) -> str:
    """The whole plan's effect in one line: violations and losses before → after."""
    n_b, n_a = e.violations_before, e.violations_after
    buses = f"{n_b} → {n_a} bus{'es' if n_a != 1 else ''} outside the band"
    lb, la = e.losses_before_mw, e.losses_after_mw
    losses = "" if lb is None or la is None else f", losses {lb:.2f} → {la:.2f} MW"
    return buses + losses
