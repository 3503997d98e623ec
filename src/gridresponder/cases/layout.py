"""Action and observation layouts of a case's devices (shared by the env and the control centre).

Actions are *absolute* setpoints (capacitor status, tap position, battery power level), so
"hold" is always expressible: it is the device's current setpoint. The default space is
``MultiDiscrete``; ``continuous=True`` gives one normalized ``Box(-1, 1)`` with the decoding
documented in :meth:`ActionLayout.decode`. :meth:`ActionLayout.to_settings` /
:meth:`ActionLayout.from_settings` translate actions to and from *settings*: device name →
capacitor status (0/1), tap position, or battery power (MW, + discharge).

The observation's layout and arithmetic are in :mod:`gridresponder.cases.observation`,
re-exported here: ``ObservationLayout``, ``observation_vector``, ``rtt_feature``,
``age_feature`` and the observation constants.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from gridresponder.cases.augment import Devices
from gridresponder.cases.observation import (
    RTT_OBS_MAX_MS,
    VM_OBS_MAX_PU,
    VM_OBS_MIN_PU,
    ObservationLayout,
    age_feature,
    observation_vector,
    rtt_feature,
)
from gridresponder.cases.registry import Case
from gridresponder.errors import InputError

__all__ = [
    "N_BATTERY_LEVELS",
    "RTT_OBS_MAX_MS",
    "VM_OBS_MAX_PU",
    "VM_OBS_MIN_PU",
    "ActionLayout",
    "Decoded",
    "ObservationLayout",
    "age_feature",
    "hold_mask",
    "observation_vector",
    "rtt_feature",
]

#: Battery power levels of the discrete action: level k is ``(k / 16 - 1) * p_max_mw``.
N_BATTERY_LEVELS = 33
_MID = (N_BATTERY_LEVELS - 1) // 2
#: Slack on a battery setting's ``|p_mw| <= p_max_mw`` check (float round trips), MW.
_P_TOL_MW = 1e-9


class Decoded(NamedTuple):
    """An action as device setpoints.

    Immutable (a ``NamedTuple``, cheaper to build per step than a frozen dataclass).

    Attributes:
        cap_on: (n_cap,) 0/1 capacitor status.
        tap_pos: (n_oltc,) absolute tap positions.
        battery_frac: (n_bat,) battery power as a fraction of its rating, -1 full charge,
            +1 full discharge.
    """

    cap_on: list[int]
    tap_pos: list[int]
    battery_frac: list[float]


@dataclass(frozen=True, slots=True)
class ActionLayout:
    """How an action vector maps onto the case's devices: capacitors, OLTCs, batteries.

    Attributes:
        devices: the case's devices (their order is the action's order).
        continuous: True for the ``Box(-1, 1)`` action, False for ``MultiDiscrete``.
        n_cap: number of capacitors (derived).
        tap_min: (n_oltc,) lowest tap position of each OLTC (derived).
        tap_max: (n_oltc,) highest tap position (derived).
        n_bat: number of batteries (derived).
        battery_p_max_mw: (n_bat,) battery ratings, MW (derived).
        names: (size,) device names in action order (derived).
    """

    devices: Devices
    continuous: bool = False
    n_cap: int = field(init=False, compare=False)
    tap_min: tuple[int, ...] = field(init=False, compare=False)
    tap_max: tuple[int, ...] = field(init=False, compare=False)
    n_bat: int = field(init=False, compare=False)
    battery_p_max_mw: tuple[float, ...] = field(init=False, compare=False)
    names: tuple[str, ...] = field(init=False, compare=False)
    _nvec: tuple[int, ...] = field(init=False, repr=False, compare=False)
    _table: npt.NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _cols: npt.NDArray[np.int64] = field(init=False, repr=False, compare=False)
    _nvec_arr: npt.NDArray[np.int64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        d = self.devices
        put = object.__setattr__
        put(self, "n_cap", len(d.capacitors))
        put(self, "tap_min", tuple(o.tap_min for o in d.oltcs))
        put(self, "tap_max", tuple(o.tap_max for o in d.oltcs))
        put(self, "n_bat", len(d.batteries))
        put(self, "battery_p_max_mw", tuple(float(b.p_max_mw) for b in d.batteries))
        put(self, "names", d.names)
        taps = [hi - lo + 1 for lo, hi in zip(self.tap_min, self.tap_max, strict=True)]
        put(self, "_nvec", (2,) * self.n_cap + tuple(taps) + (N_BATTERY_LEVELS,) * self.n_bat)
        # settings_batch's lookup: row k holds device k's setting for each discrete choice
        width = max(self._nvec, default=1)
        table = np.zeros((self.size, width))
        table[: self.n_cap, :2] = [0.0, 1.0]
        for k, (lo, n) in enumerate(zip(self.tap_min, taps, strict=True)):
            table[self.n_cap + k, :n] = lo + np.arange(n)
        levels = np.arange(N_BATTERY_LEVELS) / _MID - 1.0
        for k, pm in enumerate(self.battery_p_max_mw):
            table[self.n_cap + self.n_oltc + k, :N_BATTERY_LEVELS] = levels * pm
        put(self, "_table", table)
        put(self, "_cols", np.arange(self.size))
        put(self, "_nvec_arr", np.array(self._nvec, dtype=np.int64))

    @classmethod
    def of(cls, case: Case, continuous: bool = False) -> ActionLayout:
        """The layout of a case's devices."""
        return cls(case.devices, continuous)

    @property
    def n_oltc(self) -> int:
        """Number of OLTCs."""
        return len(self.tap_min)

    @property
    def size(self) -> int:
        """Number of action components (one per device)."""
        return self.n_cap + self.n_oltc + self.n_bat

    @property
    def nvec(self) -> npt.NDArray[np.int64]:
        """(size,) choices per device: 2 per capacitor, the tap positions, 33 battery levels."""
        return np.array(self._nvec, dtype=np.int64)

    @property
    def choices(self) -> tuple[int, ...]:
        """(size,) choices per device as plain ints (:attr:`nvec` as a tuple)."""
        return self._nvec

    def space(self) -> spaces.Space[npt.NDArray[np.generic]]:
        """The Gymnasium action space."""
        if self.continuous:
            return spaces.Box(-1.0, 1.0, shape=(self.size,), dtype=np.float32)
        return spaces.MultiDiscrete(self.nvec)

    def decode(self, action: npt.ArrayLike) -> Decoded:
        """Device setpoints of an action (:meth:`decode_batch` of one row, as lists).

        Raises:
            InputError: wrong length, non-finite or out-of-range discrete entries.
        """
        a = np.asarray(action)
        if a.ndim != 1 and a.size != self.size:
            msg = f"action has {a.size} entries, the env has {self.size} devices"
            raise InputError(msg)
        cap, tap, frac = self.decode_batch(a.reshape(1, -1))
        return Decoded(cap[0].tolist(), tap[0].tolist(), frac[0].tolist())

    def decode_batch(
        self, actions: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """Device setpoints of (m, size) actions: ``(cap_on, tap_pos, battery_frac)``.

        MultiDiscrete: capacitor ``k`` in {0, 1} is the status; OLTC ``k`` is
        ``tap_min + k``; battery level ``k`` in 0..32 is ``k / 16 - 1`` of the rating.
        Box(-1, 1): a capacitor is on iff ``x > 0``; a tap is
        ``tap_min + round((x + 1) / 2 * (positions - 1))`` (half to even); a battery is ``x``
        of its rating (values outside [-1, 1] are clipped).

        Returns:
            (m, n_cap) 0/1, (m, n_oltc) tap positions, (m, n_bat) fractions of the rating.

        Raises:
            InputError: a row of the wrong length, non-finite or out-of-range discrete
                entries (the message names the first bad row).
        """
        a = np.asarray(actions)
        if a.ndim != 2 or a.shape[1] != self.size:
            n = a.shape[-1] if a.ndim else 0
            msg = f"action has {n} entries, the env has {self.size} devices"
            raise InputError(msg)
        nc, no = self.n_cap, self.n_oltc
        lo = np.array(self.tap_min, dtype=np.int64)
        if self.continuous:
            x = a.astype(np.float64)
            if not np.isfinite(x).all():
                bad = int(np.flatnonzero(~np.isfinite(x).all(axis=1))[0])
                raise InputError(f"action has non-finite entries: {x[bad].tolist()}")
            x = np.clip(x, -1.0, 1.0)
            span = np.array(self.tap_max, dtype=np.int64) - lo
            taps = lo + np.round((x[:, nc : nc + no] + 1.0) / 2.0 * span).astype(np.int64)
            return (x[:, :nc] > 0.0).astype(np.int64), taps, x[:, nc + no :]
        if a.dtype.kind in "iu":
            ints = a.astype(np.int64, copy=False)
        else:
            ints = a.astype(np.int64) if a.dtype.kind in "fb" else np.asarray(a, dtype=object)
            if ints.dtype == object or not np.array_equal(ints, a):
                bad = a.tolist()[0] if len(a) == 1 else a.tolist()
                raise InputError(f"action {bad} outside MultiDiscrete({self.nvec.tolist()})")
        inside = (ints >= 0) & (ints < self.nvec)
        if not inside.all():
            bad = int(np.flatnonzero(~inside.all(axis=1))[0])
            msg = f"action {a[bad].tolist()} outside MultiDiscrete({self.nvec.tolist()})"
            raise InputError(msg)
        return ints[:, :nc], ints[:, nc : nc + no] + lo, ints[:, nc + no :] / _MID - 1.0

    def settings_batch(self, actions: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(m, size) settings of (m, size) actions: capacitor 0/1, tap position, battery MW.

        :meth:`decode_batch` with the battery fractions times their ratings (the currency
        of :meth:`to_settings`), validated the same way.

        Raises:
            InputError: as :meth:`decode_batch`.
        """
        a = np.asarray(actions)
        if not self.continuous and a.dtype.kind in "iu" and a.ndim == 2 and a.shape[1] == self.size:
            if not ((a >= 0) & (a < self._nvec_arr)).all():
                self.decode_batch(a)  # raises, naming the first bad row
            return self._table[self._cols, a]
        cap, tap, frac = self.decode_batch(a)
        return np.hstack([cap, tap, frac * np.array(self.battery_p_max_mw)])

    def encode(
        self, cap_on: list[int], tap_pos: list[int], battery_frac: list[float]
    ) -> npt.NDArray[np.generic]:
        """The action that asks for these setpoints (battery fractions round to a level)."""
        if self.continuous:
            taps = [
                2.0 * (t - lo) / (hi - lo) - 1.0
                for t, lo, hi in zip(tap_pos, self.tap_min, self.tap_max, strict=True)
            ]
            caps = [0.5 if c else -0.5 for c in cap_on]
            return np.array(caps + taps + list(battery_frac), dtype=np.float32)
        levels = [min(max(round((f + 1.0) * _MID), 0), N_BATTERY_LEVELS - 1) for f in battery_frac]
        taps_i = [t - lo for t, lo in zip(tap_pos, self.tap_min, strict=True)]
        return np.array([int(c) for c in cap_on] + taps_i + levels, dtype=np.int64)

    # -- settings: device name -> capacitor 0/1, tap position, battery MW ----------------------
    def to_settings(self, action: npt.ArrayLike) -> dict[str, float]:
        """Device name → setting of an action: capacitor 0/1, tap position, battery MW.

        Args:
            action: (size,) an action of this layout.

        Raises:
            InputError: as :meth:`decode`.
        """
        d = self.decode(action)
        values = [float(x) for x in d.cap_on] + [float(x) for x in d.tap_pos]
        values += [f * p for f, p in zip(d.battery_frac, self.battery_p_max_mw, strict=True)]
        return dict(zip(self.names, values, strict=True))

    def from_settings(
        self, settings: Mapping[str, float], base: npt.ArrayLike
    ) -> npt.NDArray[np.generic]:
        """The action ``base`` with the devices in ``settings`` set to their settings.

        Discrete battery settings round to the nearest of the 33 levels.

        Args:
            settings: device name → capacitor 0/1, tap position (integer in its range),
                battery MW (``|p| <= p_max_mw``); any subset of the devices.
            base: (size,) the action the other devices keep.

        Raises:
            InputError: an unknown device, a value outside its device's range, or a bad ``base``.
        """
        for name in settings:
            self.devices.kind_of(name)  # raises on an unknown device
        merged = self.to_settings(base)
        merged.update(settings)
        return self.encode_settings(merged)

    def encode_settings(self, settings: Mapping[str, float]) -> npt.NDArray[np.generic]:
        """The action that asks for ``settings``, which must name every device.

        Raises:
            InputError: a missing or unknown device, or a value outside its device's range.
        """
        unknown = sorted(set(settings) - set(self.names))
        if unknown:
            self.devices.kind_of(unknown[0])  # raises, naming the known devices
        missing = [n for n in self.names if n not in settings]
        if missing:
            raise InputError(f"settings miss device(s) {', '.join(missing)}")
        cap: list[int] = []
        tap: list[int] = []
        frac: list[float] = []
        for name in self.names:
            v = float(settings[name])
            kind, k = self.devices.kind_of(name), self.devices.index_of(name)
            ok = math.isfinite(v)
            if kind == "capacitor":
                lo, hi, ok = 0.0, 1.0, ok and v in (0.0, 1.0)
                cap.append(int(v) if ok else 0)
            elif kind == "oltc":
                lo, hi = float(self.tap_min[k]), float(self.tap_max[k])
                ok = ok and abs(v - round(v)) <= 1e-6 and lo <= v <= hi
                tap.append(round(v) if ok else 0)
            else:
                lo, hi = -self.battery_p_max_mw[k], self.battery_p_max_mw[k]
                ok = ok and abs(v) <= hi + _P_TOL_MW
                frac.append(min(max(v / hi, -1.0), 1.0) if ok else 0.0)
            if not ok:
                unit = {"capacitor": "0 or 1", "oltc": "an integer", "battery": "MW"}[kind]
                raise InputError(f"{name}: setting must be {unit} in [{lo:g}, {hi:g}], got {v}")
        return self.encode(cap, tap, frac)


def hold_mask(
    layout: ActionLayout, hold: list[int], held_devices: list[int]
) -> npt.NDArray[np.bool_]:
    """Flat ``MultiDiscrete`` mask: all valid, except held devices, for which only ``hold`` is.

    Args:
        layout: a discrete layout.
        hold: (n_dev,) the action entries that keep every device where it is.
        held_devices: indices of the devices that can only hold (e.g. under DoS).

    Returns:
        (sum(nvec),) bool mask.
    """
    nvec = list(layout.choices)
    mask = np.ones(sum(nvec), dtype=bool)
    offsets = [0]
    for n in nvec[:-1]:
        offsets.append(offsets[-1] + n)
    for k in held_devices:
        mask[offsets[k] : offsets[k] + nvec[k]] = False
        mask[offsets[k] + int(hold[k])] = True
    return mask
