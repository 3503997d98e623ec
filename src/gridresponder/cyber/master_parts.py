"""Helpers of :mod:`gridresponder.cyber.master`: the expected class-0 response layout."""

from __future__ import annotations

import struct

from gridresponder.cyber.points import OutstationMap


def _class0_layout(
    omap: OutstationMap,
) -> tuple[bytes, int, bytes, struct.Struct, list[tuple[str, str]]]:
    n_bi, n_ai = len(omap.bi), len(omap.ai)
    bi_head = bytes((1, 2, 0, 0, n_bi - 1)) if 0 < n_bi <= 256 else b""
    ai_head = bytes((30, 5, 0, 0, n_ai - 1)) if 0 < n_ai <= 256 else b""
    if (n_bi and not bi_head) or (n_ai and not ai_head):
        bi_head, ai_head = b"\xff", b"\xff"  # > 256 points: never matches; generic decode
    names = [(p.device, p.point) for p in omap.bi] + [(p.device, p.point) for p in omap.ai]
    return bi_head, n_bi, ai_head, struct.Struct("<" + "Bf" * n_ai), names


_BIT = [1.0 if b & 0x80 else 0.0 for b in range(256)]


class _GroupedLayout:
    """Expected class-0 response layout of a map, and which flat value goes to which point."""

    __slots__ = (
        "ai_head",
        "ai_struct",
        "ai_values_at",
        "bi_at",
        "bi_head",
        "groups",
        "n_bi",
        "single",
        "single_points",
        "size",
    )

    def __init__(self, omap: OutstationMap) -> None:
        bi_head, n_bi, ai_head, ai_struct, names = _class0_layout(omap)
        self.bi_head, self.n_bi, self.ai_head, self.ai_struct = bi_head, n_bi, ai_head, ai_struct
        self.bi_at = 4 + len(bi_head)
        self.ai_values_at = self.bi_at + n_bi + len(ai_head)
        self.size = self.ai_values_at + ai_struct.size
        self.groups: list[tuple[str, list[tuple[str, int]]]] = []
        for d in omap.devices:
            pts = [(pt, k) for k, (dev, pt) in enumerate(names) if dev == d.name]
            if pts:
                self.groups.append((d.name, pts))
        one = len(self.groups) == 1 and len(self.groups[0][1]) == len(names)
        self.single = self.groups[0][0] if one else None
        self.single_points = tuple(pt for pt, _ in self.groups[0][1]) if one else ()
