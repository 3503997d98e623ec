"""``rgb_array`` rendering: the bus-voltage profile against the limits, with device states."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case


class VoltageRenderer:
    """Draws one frame per call on a reused off-screen matplotlib figure.

    Args:
        case: the case (bus numbers, limits, device names and buses).
        size_px: (width, height) of the image in pixels.
    """

    def __init__(self, case: Case, size_px: tuple[int, int] = (640, 400)) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.case = case
        dpi = 100
        self._fig = Figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi)
        self._canvas = FigureCanvasAgg(self._fig)
        self._ax: Any = self._fig.add_subplot(1, 1, 1)

    def draw(
        self,
        vm_pu: npt.NDArray[np.float64] | None,
        cap_on: list[int],
        tap_pos: list[int],
        soc: list[float],
        hour: int,
    ) -> npt.NDArray[np.uint8]:
        """(height, width, 3) uint8 image of the current state.

        Args:
            vm_pu: (n_bus,) voltages, p.u. (None: diverged).
            cap_on: (n_cap,) capacitor status.
            tap_pos: (n_oltc,) tap positions.
            soc: (n_bat,) battery SoC.
            hour: the hour the next action controls.
        """
        c, ax = self.case, self._ax
        ax.clear()
        buses = c.bus_numbers
        lo, hi = c.spec.vm_min_pu, c.spec.vm_max_pu
        if vm_pu is None:
            ax.text(0.5, 0.5, "power flow diverged", transform=ax.transAxes, ha="center")
        else:
            colors = ["tab:red" if (v < lo or v > hi) else "tab:blue" for v in vm_pu.tolist()]
            ax.bar(buses, vm_pu - 1.0, bottom=1.0, color=colors, width=0.7)
        ax.axhline(lo, color="k", ls="--", lw=1)
        ax.axhline(hi, color="k", ls="--", lw=1)
        for cap, on in zip(c.capacitors, cap_on, strict=True):
            ax.annotate(
                "C" if on else "c",
                (cap.bus, hi + 0.01),
                ha="center",
                color="tab:green" if on else "gray",
            )
        for b, s in zip(c.batteries, soc, strict=True):
            ax.annotate(f"B {s:.0%}", (b.bus, lo - 0.02), ha="center", color="tab:purple")
        ax.set_ylim(0.85, 1.15)
        ax.set_xticks(buses)
        ax.tick_params(axis="x", labelsize=7)
        ax.set_xlabel("bus")
        ax.set_ylabel("|V| (p.u.)")
        taps = ", ".join(
            f"{o.name.removeprefix('OLTC ')}:{t:+d}" for o, t in zip(c.oltcs, tap_pos, strict=True)
        )
        ax.set_title(f"{c.name}  hour {hour:02d}  taps {taps}", fontsize=8)
        self._canvas.draw()
        rgba = np.asarray(self._canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[..., :3])

    def close(self) -> None:
        """Drop the figure."""
        self._fig.clear()
