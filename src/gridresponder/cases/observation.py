"""The observation a Volt-Var policy sees, from what the control centre holds.

Blocks, in order (float32, always inside the Box):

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
``closed``            n_branch     the branch's breakers read closed            {0, 1}
====================  ===========  ===========================================  ==========

``reachable``, ``rtt`` and ``age`` are present only when comms are observed (``n_dev`` =
capacitors, then OLTCs, then batteries); ``closed`` only when topology is observed
(``n_branch`` = the case's lines, then its transformers, each in pandapower index order:
:func:`branch_keys`), as the status binaries of the RTUs report it with the voltages.
A diverged power flow reads ``vm_pu = 0.8`` at every bus.
:meth:`ObservationLayout.build` is for the control centre (checked arguments);
:func:`observation_vector` is the same arithmetic unchecked, for the env's hot path.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from gridresponder.cases.calendar import HOURS
from gridresponder.cases.registry import Case
from gridresponder.errors import InputError

VM_OBS_MIN_PU = 0.8
VM_OBS_MAX_PU = 1.2
#: RTT that maps to 1.0 in the observation, ms (a DNP3 master's response timeout is ~5 s).
RTT_OBS_MAX_MS = 10_000.0
_LOG_RTT_MAX = math.log1p(RTT_OBS_MAX_MS)
_LOG_AGE_MAX = math.log1p(float(HOURS))


@dataclass(frozen=True, slots=True)
class ObservationLayout:
    """Where each block sits in the observation vector (see the module docstring).

    Attributes:
        n_bus: number of buses.
        n_cap: number of capacitors.
        n_oltc: number of OLTCs.
        n_bat: number of batteries.
        comms: True when the reachability / RTT / age blocks are present.
        n_branch: size of the ``closed`` (topology) block; 0 when topology is not observed.
    """

    n_bus: int
    n_cap: int
    n_oltc: int
    n_bat: int
    comms: bool
    n_branch: int = 0

    @classmethod
    def of(cls, case: Case, comms: bool, topology: bool = False) -> ObservationLayout:
        """The layout of a case's observation, with or without the comms and topology blocks."""
        n_branch = len(branch_keys(case)) if topology else 0
        return cls(case.n_bus, len(case.capacitors), len(case.oltcs), len(case.batteries),
                   comms, n_branch)  # fmt: skip

    @property
    def topology(self) -> bool:
        """Whether the ``closed`` block is present."""
        return self.n_branch > 0

    @property
    def n_dev(self) -> int:
        """Number of devices."""
        return self.n_cap + self.n_oltc + self.n_bat

    @property
    def size(self) -> int:
        """Observation length."""
        return self.n_bus + self.n_dev + 1 + (3 * self.n_dev if self.comms else 0) + self.n_branch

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
        if self.n_branch:
            sizes.append(("closed", self.n_branch))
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

    def build(
        self,
        vm_pu: npt.ArrayLike | None,
        cap_on: Sequence[int],
        tap_pos: Sequence[int],
        tap_min: Sequence[int],
        tap_max: Sequence[int],
        soc: Sequence[float],
        hour: float,
        reachable: Sequence[float] | None = None,
        rtt_ms: Sequence[float] | None = None,
        age_s: Sequence[float] | None = None,
        open_branches: Collection[tuple[str, int]] | None = None,
        case: Case | None = None,
    ) -> npt.NDArray[np.float32]:
        """The observation vector from what the control centre holds.

        Args:
            vm_pu: (n_bus,) bus voltages, p.u., or None when the power flow diverged.
            cap_on: (n_cap,) capacitor status seen, 0/1.
            tap_pos: (n_oltc,) tap positions seen.
            tap_min: (n_oltc,) lowest tap position of each OLTC.
            tap_max: (n_oltc,) highest tap position.
            soc: (n_bat,) battery SoC seen, fractions.
            hour: hour of the day the next action controls, 0..24.
            reachable: (n_dev,) 1 where the last transaction with the device succeeded.
            rtt_ms: (n_dev,) last round-trip time per device, ms.
            age_s: (n_dev,) telemetry age per device, s (``inf``: never refreshed).
            open_branches: ``(element, pandapower index)`` of the branches whose breakers
                read open (with ``case``: required exactly when :attr:`topology` is true).
            case: the case (for its branch order).

        Returns:
            (size,) float32 observation; ``reachable``, ``rtt_ms`` and ``age_s`` are
            required exactly when :attr:`comms` is true.

        Raises:
            InputError: a block of the wrong length, a non-finite voltage, an hour outside
                0..24, comms blocks given (missing) when the layout has none (has them),
                or the same for the topology block; an unknown open branch.
        """
        blocks = (("cap_on", cap_on, self.n_cap), ("tap_pos", tap_pos, self.n_oltc),
                  ("tap_min", tap_min, self.n_oltc), ("tap_max", tap_max, self.n_oltc),
                  ("soc", soc, self.n_bat))  # fmt: skip
        for what, seq, n in blocks:
            _check_len(what, seq, n)
        vm = None if vm_pu is None else np.asarray(vm_pu, dtype=np.float64).ravel()
        if vm is not None:
            _check_len("vm_pu", vm, self.n_bus)
            if not np.isfinite(vm).all():
                raise InputError("vm_pu has non-finite entries (pass None for a diverged solve)")
        if not 0.0 <= hour <= HOURS:
            raise InputError(f"hour must be in 0..{HOURS}, got {hour}")
        given = [x is not None for x in (reachable, rtt_ms, age_s)]
        comms: tuple[list[float], list[float], list[float]] | None = None
        if self.comms:
            if not all(given) or reachable is None or rtt_ms is None or age_s is None:
                raise InputError("the layout observes comms: pass reachable, rtt_ms and age_s")
            for what, seq in (("reachable", reachable), ("rtt_ms", rtt_ms), ("age_s", age_s)):
                _check_len(what, seq, self.n_dev)
            comms = ([float(r) for r in reachable], list(rtt_ms), list(age_s))
        elif any(given):
            raise InputError("the layout observes no comms: leave reachable, rtt_ms, age_s None")
        closed = None
        if self.topology:
            if open_branches is None or case is None:
                raise InputError("the layout observes topology: pass open_branches and case")
            closed = closed_vector(case, open_branches)
            _check_len("closed", closed, self.n_branch)
        elif open_branches is not None:
            raise InputError("the layout observes no topology: leave open_branches None")
        norm = [(int(lo), int(hi) - int(lo)) for lo, hi in zip(tap_min, tap_max, strict=True)]
        return observation_vector(vm, self.n_bus, [int(c) for c in cap_on],
                                  [int(t) for t in tap_pos], norm, [float(s) for s in soc],
                                  hour / HOURS, comms, closed)  # fmt: skip


def branch_keys(case: Case) -> tuple[tuple[str, int], ...]:
    """The ``closed`` block's order: ``("line", i)`` for every line, then ``("trafo", i)``."""
    net = case.net
    return tuple(("line", int(i)) for i in net.line.index) + tuple(
        ("trafo", int(i)) for i in net.trafo.index
    )


def closed_vector(
    case: Case, open_branches: Collection[tuple[str, int]]
) -> npt.NDArray[np.float64]:
    """(n_branch,) 1.0 per branch of :func:`branch_keys` not in ``open_branches``, else 0.0.

    Raises:
        InputError: an open branch the case does not have.
    """
    keys = branch_keys(case)
    unknown = set(open_branches) - set(keys)
    if unknown:
        raise InputError(f"open branch {sorted(unknown)[0]} is not a line or trafo of {case.name}")
    return np.array([0.0 if k in open_branches else 1.0 for k in keys])


def _check_len(what: str, seq: Sequence[float] | npt.NDArray[np.float64], n: int) -> None:
    if len(seq) != n:
        raise InputError(f"{what} has {len(seq)} entries, the layout has {n}")


def observation_vector(
    vm_pu: npt.NDArray[np.float64] | None,
    n_bus: int,
    cap: list[int],
    tap: list[int],
    tap_norm: Sequence[tuple[int, int]],
    soc: list[float],
    hour_frac: float,
    comms: tuple[Sequence[float], Sequence[float], Sequence[float]] | None,
    closed: npt.NDArray[np.float64] | None = None,
) -> npt.NDArray[np.float32]:
    """The observation's arithmetic for one grid, unchecked (:func:`observation_batch`).

    :meth:`ObservationLayout.build` checks its arguments and calls this.

    Args:
        vm_pu: (n_bus,) voltages, p.u., or None when diverged (reads 0.8 everywhere).
        n_bus: number of buses.
        cap: (n_cap,) capacitor status seen.
        tap: (n_oltc,) tap positions seen.
        tap_norm: (n_oltc,) ``(tap_min, tap_max - tap_min)`` per OLTC.
        soc: (n_bat,) SoC seen.
        hour_frac: hour the next action controls / 24.
        comms: ``(reachable, rtt_ms, age_s)``, each (n_dev,), when observed, else None.
        closed: (n_branch,) the topology block when observed, else None.

    Returns:
        The (size,) float32 observation.
    """
    n_dev = len(cap) + len(tap) + len(soc)
    n_top = 0 if closed is None else len(closed)
    size = n_bus + n_dev + 1 + (3 * n_dev if comms is not None else 0) + n_top
    out = np.empty((1, size), np.float32)
    vm = np.full((1, n_bus), np.nan) if vm_pu is None else np.asarray(vm_pu, np.float64)[None]
    norm = np.array(tap_norm, dtype=np.float64).reshape(-1, 2)
    row = None
    if comms is not None:
        reach, rtt, age = (np.asarray(c, np.float64)[None] for c in comms)
        row = (reach, rtt, age)
    observation_batch(out, vm, np.array([vm_pu is not None]), np.array([cap]),
                      np.array([tap]), norm[:, 0], norm[:, 1], np.array([soc], np.float64),
                      np.array([hour_frac]), row,
                      None if closed is None else closed[None])  # fmt: skip
    return out[0]


def observation_batch(
    out: npt.NDArray[np.float32],
    vm_pu: npt.NDArray[np.float64],
    converged: npt.NDArray[np.bool_],
    cap: npt.NDArray[np.int64],
    tap: npt.NDArray[np.int64],
    tap_min: npt.NDArray[np.float64],
    tap_span: npt.NDArray[np.float64],
    soc: npt.NDArray[np.float64],
    hour_frac: npt.NDArray[np.float64],
    comms: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]] | None,
    closed: npt.NDArray[np.float64] | None = None,
) -> None:
    """Write m observations into ``out`` (the one implementation of the block table above).

    Args:
        out: (m, size) float32, written in place.
        vm_pu: (m, n_bus) voltages, p.u.; rows that did not converge read 0.8 everywhere.
        converged: (m,) the row's voltages are valid.
        cap: (m, n_cap) capacitor status seen.
        tap: (m, n_oltc) tap positions seen.
        tap_min: (n_oltc,) lowest tap position of each OLTC.
        tap_span: (n_oltc,) ``tap_max - tap_min`` of each OLTC.
        soc: (m, n_bat) SoC seen.
        hour_frac: (m,) hour the next action controls / 24.
        comms: ``(reachable, rtt_ms, age_s)``, each (m, n_dev), when observed, else None.
        closed: (m, n_branch) the topology block (1 closed, 0 open) when observed, else None.
    """
    n_bus, nc, no, nb = vm_pu.shape[1], cap.shape[1], tap.shape[1], soc.shape[1]
    k = n_bus
    # min/max ufuncs, not np.clip (its Python wrapper is most of the cost on small arrays)
    np.minimum(np.maximum(vm_pu, VM_OBS_MIN_PU), VM_OBS_MAX_PU, out=out[:, :k], casting="same_kind")
    if not converged.all():
        out[~converged, :k] = VM_OBS_MIN_PU
    out[:, k : k + nc] = cap
    k += nc
    out[:, k : k + no] = np.minimum(np.maximum(2.0 * (tap - tap_min) / tap_span - 1.0, -1.0), 1.0)
    k += no
    out[:, k : k + nb] = np.minimum(np.maximum(soc, 0.0), 1.0)
    k += nb
    out[:, k] = hour_frac
    k += 1
    if closed is not None:
        out[:, out.shape[1] - closed.shape[1] :] = closed
    if comms is None:
        return
    reachable, rtt_ms, age_s = comms
    n_dev = nc + no + nb
    out[:, k : k + n_dev] = reachable
    k += n_dev
    rtt = np.log1p(np.maximum(rtt_ms, 0.0)) / _LOG_RTT_MAX
    out[:, k : k + n_dev] = np.minimum(np.maximum(rtt, 0.0), 1.0)
    k += n_dev
    with np.errstate(invalid="ignore"):
        age = np.log1p(np.maximum(age_s, 0.0) / 3600.0) / _LOG_AGE_MAX
    out[:, k : k + n_dev] = np.where(np.isfinite(age_s), np.minimum(np.maximum(age, 0.0), 1.0), 1.0)


def rtt_feature(rtt_ms: float) -> float:
    """RTT (ms) on the observation's log scale, [0, 1]."""
    return min(max(math.log1p(max(rtt_ms, 0.0)) / _LOG_RTT_MAX, 0.0), 1.0)


def age_feature(age_s: float) -> float:
    """Telemetry age (s) on the observation's log scale, [0, 1] (never refreshed is 1)."""
    if not math.isfinite(age_s):
        return 1.0
    return min(max(math.log1p(max(age_s, 0.0) / 3600.0) / _LOG_AGE_MAX, 0.0), 1.0)
