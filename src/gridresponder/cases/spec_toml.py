"""Write a :class:`~gridresponder.cases.spec.CaseSpec` back as the TOML that ``parse_spec`` reads.

``parse_spec(tomllib.loads(spec_to_toml(s)))`` equals ``s`` for any valid spec whose ``[rid]``
table is the default (a generated case has none; the shipped cases' RID studies are written by
hand).
"""

from __future__ import annotations

import json
import math
from dataclasses import fields
from typing import Any

from gridresponder.cases.spec import CaseSpec, RidSpec
from gridresponder.errors import InputError


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise InputError(f"spec value {v!r} is not finite")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string is a JSON string
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise InputError(f"spec value {v!r} has no TOML form")


def _table(obj: Any) -> list[str]:
    return [f"{f.name} = {_value(getattr(obj, f.name))}" for f in fields(obj)]


def spec_to_toml(spec: CaseSpec) -> str:
    """The spec as TOML text (devices as ``[[capacitor]]`` / ``[[oltc]]`` / ``[[battery]]``).

    Raises:
        InputError: a spec with a non-default ``[rid]`` table.
    """
    if spec.rid != RidSpec():
        raise InputError(f"{spec.name}: a [rid] table is not written; add it by hand")
    out = [
        f"name = {_value(spec.name)}",
        f"base = {_value(spec.base)}",
        f"description = {_value(spec.description)}",
        f"provenance = {_value(spec.provenance)}",
        f"vm_min_pu = {_value(spec.vm_min_pu)}",
        f"vm_max_pu = {_value(spec.vm_max_pu)}",
        f"remove_gen_buses = {_value(spec.remove_gen_buses)}",
        "",
        "[vm_setpoints]",
        *(f"{bus} = {_value(vm)}" for bus, vm in spec.vm_setpoints),
        "",
        "[profile]",
        *_table(spec.profile),
        "",
        "[substations]",
        *(f"{_value(name)} = {_value(buses)}" for name, buses in spec.substations),
    ]
    if spec.wan_uplinks:
        out += ["", "[wan_uplinks]",
                *(f"{_value(a)} = {_value(b)}" for a, b in spec.wan_uplinks)]  # fmt: skip
    for key, items in (
        ("capacitor", spec.capacitors),
        ("oltc", spec.oltcs),
        ("battery", spec.batteries),
    ):
        for item in items:
            out += ["", f"[[{key}]]", *_table(item)]
    return "\n".join(out) + "\n"
