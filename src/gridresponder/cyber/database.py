"""The point database of an outstation: measured values and their class-0 encoding."""

from __future__ import annotations

import struct
from collections.abc import Mapping

from gridresponder.cyber.outstation_parts import _range_head
from gridresponder.cyber.points import OutstationMap

#: bool → g1v2 octet (ONLINE flag, state in bit 7).
_BI_OCTET = bytes([0x01, 0x81] + [0x01] * 254)


class PointDatabase:
    """Analog inputs (g30v5, float32 + flags), binary inputs (g1v2) and output readbacks.

    Args:
        omap: the outstation's points.
    """

    def __init__(self, omap: OutstationMap) -> None:
        self.map = omap
        self._ai_flat: list[float] = [0x01, 0.0] * len(omap.ai)  # flags, value, flags, ...
        self._bi = [False] * len(omap.bi)
        self._ao = [0.0] * len(omap.ao)
        self._ai_index = {(p.device, p.point): p.index for p in omap.ai}
        self._bi_index = {(p.device, p.point): p.index for p in omap.bi}
        self._ao_index = {(p.device, p.point): p.index for p in omap.ao}
        n_ai, n_bi = len(omap.ai), len(omap.bi)
        # device → point → slot: ≥ 0 index into _ai_flat, < 0 binary input -1 - index
        self._dev_slots: dict[str, dict[str, int]] = {}
        for p in omap.bi:
            self._dev_slots.setdefault(p.device, {})[p.point] = -1 - p.index
        for p in omap.ai:
            self._dev_slots.setdefault(p.device, {})[p.point] = 2 * p.index + 1
        self._ai_struct = struct.Struct("<" + "Bf" * n_ai)
        self._ai_head = _range_head(30, 5, n_ai)
        self._bi_head = _range_head(1, 2, n_bi)

    def update(self, device: str, point: str, value: float) -> bool:
        """Set one measured value; returns False when the outstation has no such point."""
        i = self._ai_index.get((device, point))
        if i is not None:
            self._ai_flat[2 * i + 1] = float(value)
            hit = True
        else:
            hit = False
        j = self._bi_index.get((device, point))
        if j is not None:
            self._bi[j] = bool(value >= 0.5)
            hit = True
        return hit

    def update_many(self, truth: Mapping[str, Mapping[str, float]]) -> None:
        """Set many measured values: device → point → value (unknown points are skipped)."""
        ai_index, bi_index, ai, bi = self._ai_index, self._bi_index, self._ai_flat, self._bi
        for device, points in truth.items():
            for point, value in points.items():
                key = (device, point)
                i = ai_index.get(key)
                if i is not None:
                    ai[2 * i + 1] = value
                j = bi_index.get(key)
                if j is not None:
                    bi[j] = value >= 0.5

    def update_device(self, device: str, points: Mapping[str, float]) -> None:
        """Set one device's measured values (unknown points are skipped)."""
        slots = self._dev_slots.get(device)
        if slots is None:
            return
        ai, bi = self._ai_flat, self._bi
        for point, value in points.items():
            k = slots.get(point)
            if k is not None:
                if k >= 0:
                    ai[k] = value
                else:
                    bi[-1 - k] = value >= 0.5

    def values(self) -> dict[str, dict[str, float]]:
        """The database as device → point → value (analog and binary inputs)."""
        out: dict[str, dict[str, float]] = {}
        for p in self.map.ai:
            out.setdefault(p.device, {})[p.point] = self._ai_flat[2 * p.index + 1]
        for p in self.map.bi:
            out.setdefault(p.device, {})[p.point] = float(self._bi[p.index])
        return out

    def static_objects(self) -> bytes:
        """Class-0 object data: all binary inputs (g1v2) and analog inputs (g30v5)."""
        out = self._bi_head + bytes(self._bi).translate(_BI_OCTET) if self._bi else b""
        if self._ai_flat:
            out += self._ai_head + self._ai_struct.pack(*self._ai_flat)
        return out
