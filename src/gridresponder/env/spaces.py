"""Action and observation layouts of :class:`~gridresponder.env.voltvar.VoltVarEnv`.

Actions are *absolute* setpoints (capacitor status, tap position, battery power level), so
"hold" is always expressible: it is the device's current setpoint. The default space is
``MultiDiscrete``; ``battery="continuous"`` gives one normalized ``Box(-1, 1)`` with the
decoding documented in :meth:`ActionLayout.decode`.

Observation blocks, in order (float32, always inside the Box):

====================  ===========  ===========================================  ==========
block                 size         value                                        range
====================  ===========  ===========================================  ==========
``vm_pu``             n_bus        bus voltage magnitude, clipped               [0.8, 1.2]
``cap_on``            n_cap        capacitor status seen by the control centre  {0, 1}
``tap``               n_oltc       tap position, (tap - min)/(max - min)*2 - 1  [-1, 1]
``soc``               n_bat        battery SoC seen by the control centre       [0, 1]
``hour``              1            hour the next action controls, h / 24        [0, 1]
``reachable``         n_dev        last transaction with the device succeeded   {0, 1}
``rtt``               n_dev        log1p(RTT ms) / log1p(rtt_max_ms), clipped   [0, 1]
``age``               n_dev        log1p(telemetry age h) / log1p(24), clipped  [0, 1]
====================  ===========  ===========================================  ==========

The last three blocks are present only when comms are observed (``n_dev`` = capacitors, then
OLTCs, then batteries). A diverged power flow reads ``vm_pu = 0.8`` at every bus.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from gridresponder.cases import Case
from gridresponder.errors import InputError

#: Battery power levels of the discrete action: level k is ``(k / 16 - 1) * p_max_mw``.
N_BATTERY_LEVELS = 33
_MID = (N_BATTERY_LEVELS - 1) // 2
VM_OBS_MIN_PU = 0.8
VM_OBS_MAX_PU = 1.2
#: RTT that maps to 1.0 in the observation, ms (a DNP3 master's response timeout is ~5 s).
RTT_OBS_MAX_MS = 10_000.0
_LOG_RTT_MAX = math.log1p(RTT_OBS_MAX_MS)
_LOG_AGE_MAX = math.log1p(24.0)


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
        n_cap: number of capacitors.
        tap_min: (n_oltc,) lowest tap position of each OLTC.
        tap_max: (n_oltc,) highest tap position.
        n_bat: number of batteries.
        continuous: True for the ``Box(-1, 1)`` action, False for ``MultiDiscrete``.
    """

    n_cap: int
    tap_min: tuple[int, ...]
    tap_max: tuple[int, ...]
    n_bat: int
    continuous: bool = False
    _nvec: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        taps = [hi - lo + 1 for lo, hi in zip(self.tap_min, self.tap_max, strict=True)]
        object.__setattr__(
            self, "_nvec", (2,) * self.n_cap + tuple(taps) + (N_BATTERY_LEVELS,) * self.n_bat
        )

    @classmethod
    def of(cls, case: Case, continuous: bool = False) -> ActionLayout:
        """The layout of a case's devices."""
        return cls(
            len(case.capacitors),
            tuple(o.tap_min for o in case.oltcs),
            tuple(o.tap_max for o in case.oltcs),
            len(case.batteries),
            continuous,
        )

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

    def space(self) -> spaces.Space[npt.NDArray[np.generic]]:
        """The Gymnasium action space."""
        if self.continuous:
            return spaces.Box(-1.0, 1.0, shape=(self.size,), dtype=np.float32)
        return spaces.MultiDiscrete(self.nvec)

    def decode(self, action: npt.ArrayLike) -> Decoded:
        """Device setpoints of an action.

        MultiDiscrete: capacitor ``k`` in {0, 1} is the status; OLTC ``k`` is
        ``tap_min + k``; battery level ``k`` in 0..32 is ``k / 16 - 1`` of the rating.
        Box(-1, 1): a capacitor is on iff ``x > 0``; a tap is
        ``tap_min + round((x + 1) / 2 * (positions - 1))``; a battery is ``x`` of its rating
        (values outside [-1, 1] are clipped).

        Raises:
            InputError: wrong length, non-finite or out-of-range discrete entries.
        """
        a = action.ravel().tolist() if isinstance(action, np.ndarray) else np.ravel(action).tolist()
        if len(a) != self.size:
            msg = f"action has {len(a)} entries, the env has {self.size} devices"
            raise InputError(msg)
        nc, no = self.n_cap, self.n_oltc
        if self.continuous:
            if not all(math.isfinite(x) for x in a):
                msg = f"action has non-finite entries: {a}"
                raise InputError(msg)
            x = [min(max(float(v), -1.0), 1.0) for v in a]
            caps = [1 if v > 0.0 else 0 for v in x[:nc]]
            taps = [
                lo + round((v + 1.0) / 2.0 * (hi - lo))
                for v, lo, hi in zip(x[nc : nc + no], self.tap_min, self.tap_max, strict=True)
            ]
            return Decoded(caps, taps, x[nc + no :])
        is_int = isinstance(action, np.ndarray) and action.dtype.kind in "iu"
        ints = a if is_int else list(map(int, a))
        if (
            (not is_int and ints != a)
            or min(ints) < 0
            or not all(map(operator.lt, ints, self._nvec))
        ):
            msg = f"action {a} outside MultiDiscrete({self.nvec.tolist()})"
            raise InputError(msg)
        return Decoded(
            ints[:nc],
            list(map(operator.add, ints[nc : nc + no], self.tap_min)),
            [k / _MID - 1.0 for k in ints[nc + no :]],
        )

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


@dataclass(frozen=True, slots=True)
class ObservationLayout:
    """Where each block sits in the observation vector (see the module docstring).

    Attributes:
        n_bus: number of buses.
        n_cap: number of capacitors.
        n_oltc: number of OLTCs.
        n_bat: number of batteries.
        comms: True when the reachability / RTT / age blocks are present.
    """

    n_bus: int
    n_cap: int
    n_oltc: int
    n_bat: int
    comms: bool

    @property
    def n_dev(self) -> int:
        """Number of devices."""
        return self.n_cap + self.n_oltc + self.n_bat

    @property
    def size(self) -> int:
        """Observation length."""
        return self.n_bus + self.n_dev + 1 + (3 * self.n_dev if self.comms else 0)

    def slices(self) -> dict[str, slice]:
        """Block name → slice of the observation vector."""
        sizes = [
            ("vm_pu", self.n_bus),
            ("cap_on", self.n_cap),
            ("tap", self.n_oltc),
            ("soc", self.n_bat),
            ("hour", 1),
        ]
        if self.comms:
            sizes += [("reachable", self.n_dev), ("rtt", self.n_dev), ("age", self.n_dev)]
        out, k = {}, 0
        for name, n in sizes:
            out[name] = slice(k, k + n)
            k += n
        return out

    def space(self) -> spaces.Box:
        """The Gymnasium observation space."""
        low = np.zeros(self.size, dtype=np.float32)
        high = np.ones(self.size, dtype=np.float32)
        sl = self.slices()
        low[sl["vm_pu"]], high[sl["vm_pu"]] = VM_OBS_MIN_PU, VM_OBS_MAX_PU
        low[sl["tap"]] = -1.0
        return spaces.Box(low, high, dtype=np.float32)


def hold_mask(
    layout: ActionLayout, hold: list[int], held_devices: list[int]
) -> npt.NDArray[np.bool_]:
    """Flat ``MultiDiscrete`` mask: all valid, except held devices, for which only ``hold`` is.

    Args:
        layout: a discrete layout.
        hold: (n_dev,) the action entries that keep every device where it is.
        held_devices: indices of the devices that can only hold (e.g. under DoS).
    """
    nvec = list(layout._nvec)
    mask = np.ones(sum(nvec), dtype=bool)
    offsets = [0]
    for n in nvec[:-1]:
        offsets.append(offsets[-1] + n)
    for k in held_devices:
        mask[offsets[k] : offsets[k] + nvec[k]] = False
        mask[offsets[k] + int(hold[k])] = True
    return mask


def rtt_feature(rtt_ms: float) -> float:
    """RTT on the observation's log scale, [0, 1]."""
    return min(max(math.log1p(max(rtt_ms, 0.0)) / _LOG_RTT_MAX, 0.0), 1.0)


def age_feature(age_s: float) -> float:
    """Telemetry age on the observation's log scale, [0, 1] (an age never refreshed is 1)."""
    if not math.isfinite(age_s):
        return 1.0
    return min(max(math.log1p(max(age_s, 0.0) / 3600.0) / _LOG_AGE_MAX, 0.0), 1.0)


def check_battery_mode(battery: str) -> bool:
    """``True`` for ``"continuous"``, ``False`` for ``"discrete"``.

    Raises:
        InputError: any other value.
    """
    if battery not in ("discrete", "continuous"):
        msg = f"battery must be 'discrete' or 'continuous', got {battery!r}"
        raise InputError(msg)
    return battery == "continuous"
