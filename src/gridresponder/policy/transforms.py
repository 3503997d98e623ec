"""What a trained policy sees and commands, as pure functions on layouts.

The agent's view of the full Volt-Var action and observation, shared by the training
wrappers (``agents.reduction.RidReduction``, ``agents.envs.TapDelta``) and the env-free
:class:`~gridresponder.policy.loaded.LoadedPolicy`:

* :class:`Reduction` (RID): the policy observes the monitored buses' ``vm_pu``, the acting
  devices' ``cap_on`` / ``tap`` / ``soc``, the ``hour`` and, when comms are observed, the
  acting devices' ``reachable`` / ``rtt`` / ``age``; it commands only the acting devices
  (env device order), every other device holds.
* :class:`TapDeltaCoding`: OLTC entries as relative steps ``k - max_steps``
  (``k`` in ``0..2 max_steps``), optionally capacitor entries as 0 = hold / 1 = switch;
  battery entries unchanged (``MultiDiscrete`` only).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gridresponder.cases.layout import ActionLayout, ObservationLayout
from gridresponder.errors import InputError

_BLOCK = {"capacitor": "cap_on", "oltc": "tap", "battery": "soc"}


@dataclass(frozen=True)
class ReducedSpace:
    """What a RID-reduced agent acts on and observes (the sidecar's ``rid`` entry).

    Attributes:
        acting: acting device names (env device order).
        monitored_buses: case bus numbers whose voltages are observed.
        action_space_reduction_percent: of the action vector length.
        state_space_reduction_percent: of the observation vector length.
        taps: how the OLTCs entered: ``"rid"`` (ranked by RID with ``include_taps``),
            ``"all"`` (every OLTC acts: RID with taps failed) or ``"excluded"`` (RID without
            taps; models trained before taps were included).
    """

    acting: tuple[str, ...]
    monitored_buses: tuple[int, ...]
    action_space_reduction_percent: float
    state_space_reduction_percent: float
    taps: str = "excluded"

    def to_dict(self) -> dict[str, object]:
        """JSON-ready."""
        return {
            "acting": list(self.acting),
            "monitored_buses": list(self.monitored_buses),
            "action_space_reduction_percent": self.action_space_reduction_percent,
            "state_space_reduction_percent": self.state_space_reduction_percent,
            "taps": self.taps,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, object]) -> ReducedSpace:
        """Inverse of :meth:`to_dict` (a missing ``taps`` reads ``"excluded"``).

        Raises:
            InputError: a missing or malformed entry.
        """
        try:
            acting, buses = d["acting"], d["monitored_buses"]
            assert isinstance(acting, list | tuple) and isinstance(buses, list | tuple)
            return cls(
                tuple(str(a) for a in acting),
                tuple(int(b) for b in buses),
                float(d["action_space_reduction_percent"]),  # type: ignore[arg-type]
                float(d["state_space_reduction_percent"]),  # type: ignore[arg-type]
                str(d.get("taps", "excluded")),
            )
        except (KeyError, TypeError, ValueError, AssertionError) as exc:
            raise InputError(f"malformed rid spec ({type(exc).__name__}: {exc})") from None


@dataclass(frozen=True)
class Reduction:
    """The RID reduction of one case's layouts (see the module docstring).

    Attributes:
        acting: acting device names, env device order.
        monitored_buses: observed bus numbers, sorted, unique.
        acting_index: (n_acting,) positions of the acting devices in the full action.
        obs_index: (n_kept,) positions of the kept entries in the full observation.
        full_action_size: length of the full action (number of devices).
        full_obs_size: length of the full observation.
    """

    acting: tuple[str, ...]
    monitored_buses: tuple[int, ...]
    acting_index: tuple[int, ...]
    obs_index: tuple[int, ...]
    full_action_size: int
    full_obs_size: int

    @classmethod
    def of(
        cls,
        action: ActionLayout,
        obs: ObservationLayout,
        acting: Sequence[str],
        monitored_buses: Sequence[int],
    ) -> Reduction:
        """The reduction to ``acting`` devices and ``monitored_buses``.

        Raises:
            InputError: an unknown device name or bus number.
        """
        names = action.names
        unknown = sorted(set(acting) - set(names))
        if unknown:
            raise InputError(f"unknown device(s) {', '.join(unknown)}")
        bad = sorted(b for b in monitored_buses if not 1 <= b <= obs.n_bus)
        if bad:
            raise InputError(f"no bus {bad[0]} (the case has buses 1..{obs.n_bus})")
        chosen = set(acting)
        act_idx = [k for k, n in enumerate(names) if n in chosen]
        buses = tuple(sorted(set(monitored_buses)))
        sl = obs.slices()
        idx = [sl["vm_pu"].start + b - 1 for b in buses]
        devs = action.devices
        for k in act_idx:
            block = _BLOCK[devs.kind_of(names[k])]
            idx.append(sl[block].start + devs.index_of(names[k]))
        idx.append(sl["hour"].start)
        if obs.comms:
            for block in ("reachable", "rtt", "age"):
                idx += [sl[block].start + k for k in act_idx]
        acting_names = tuple(names[k] for k in act_idx)
        return cls(acting_names, buses, tuple(act_idx), tuple(idx), action.size, obs.size)

    @classmethod
    def identity(cls, action: ActionLayout, obs: ObservationLayout) -> Reduction:
        """No reduction: every device acts, the whole observation is kept."""
        buses = tuple(range(1, obs.n_bus + 1))
        return cls(
            action.names,
            buses,
            tuple(range(action.size)),
            tuple(range(obs.size)),
            action.size,
            obs.size,
        )

    @property
    def action_space_reduction_percent(self) -> float:
        """``100 (1 − reduced action length / full action length)``."""
        n = self.full_action_size
        return 100.0 * (1.0 - len(self.acting_index) / n) if n else 0.0

    @property
    def state_space_reduction_percent(self) -> float:
        """``100 (1 − reduced observation length / full observation length)``."""
        return 100.0 * (1.0 - len(self.obs_index) / self.full_obs_size)

    def reduce_observation(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """(n_kept,) float32 reduced observation of a (full_obs_size,) full one.

        Raises:
            InputError: ``obs`` is not a full observation.
        """
        o = np.asarray(obs)
        if o.shape != (self.full_obs_size,):
            raise InputError(f"observation has shape {o.shape}, expected ({self.full_obs_size},)")
        return np.asarray(o[list(self.obs_index)], dtype=np.float32)

    def full_action(self, action: npt.ArrayLike, hold: npt.ArrayLike) -> npt.NDArray[np.generic]:
        """(full_action_size,) full action: ``action`` for the acting devices, ``hold`` elsewhere.

        Args:
            action: (n_acting,) the reduced action.
            hold: (full_action_size,) the full action that keeps every device where it is.

        Raises:
            InputError: wrong lengths.
        """
        a = np.asarray(action).ravel()
        if a.shape != (len(self.acting_index),):
            raise InputError(
                f"reduced action has {a.size} entries, {len(self.acting_index)} devices act"
            )
        full = np.array(hold).ravel()
        if full.shape != (self.full_action_size,):
            raise InputError(
                f"hold action has {full.size} entries, {self.full_action_size} devices"
            )
        full[list(self.acting_index)] = a.astype(full.dtype)
        return full

    def reduce_mask(
        self, mask: npt.NDArray[np.bool_], nvec: Sequence[int]
    ) -> npt.NDArray[np.bool_]:
        """A full flat ``MultiDiscrete`` mask restricted to the acting devices' blocks.

        Args:
            mask: (sum(nvec),) the full mask.
            nvec: (full_action_size,) choices per device.
        """
        starts = np.concatenate([[0], np.cumsum(nvec)[:-1]]).astype(int)
        parts = [mask[starts[k] : starts[k] + nvec[k]] for k in self.acting_index]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=bool)


@dataclass(frozen=True)
class TapDeltaCoding:
    """Relative OLTC (and optionally capacitor) entries of a ``MultiDiscrete`` action.

    Attributes:
        max_steps: largest tap move per hour.
        toggle_caps: capacitor entries are 0 = hold / 1 = switch.
        inner_nvec: (n,) choices per entry of the absolute (possibly reduced) action.
        tap_entries: entries that are OLTCs.
        cap_entries: entries that are capacitors coded as hold/switch (empty unless
            ``toggle_caps``).
    """

    max_steps: int
    toggle_caps: bool
    inner_nvec: tuple[int, ...]
    tap_entries: tuple[int, ...]
    cap_entries: tuple[int, ...]

    @classmethod
    def of(
        cls, layout: ActionLayout, devices: Sequence[int], max_steps: int, toggle_caps: bool
    ) -> TapDeltaCoding:
        """The coding of the entries ``devices`` (positions in ``layout``'s full action).

        Raises:
            InputError: a continuous layout or a negative ``max_steps``.
        """
        if layout.continuous:
            raise InputError("relative tap steps need a MultiDiscrete action layout")
        if max_steps < 0:
            raise InputError(f"max_steps must be >= 0, got {max_steps}")
        kinds = [layout.devices.kind_of(layout.names[k]) for k in devices]
        taps = tuple(i for i, kind in enumerate(kinds) if kind == "oltc")
        caps = tuple(i for i, kind in enumerate(kinds) if kind == "capacitor")
        nvec = layout.nvec.tolist()
        return cls(max_steps, toggle_caps, tuple(nvec[k] for k in devices), taps,
                   caps if toggle_caps else ())  # fmt: skip

    @property
    def nvec(self) -> npt.NDArray[np.int64]:
        """(n,) choices per entry of the relative action."""
        nvec = np.array(self.inner_nvec, dtype=np.int64)
        nvec[list(self.tap_entries)] = 2 * self.max_steps + 1
        return nvec

    def absolute(self, action: npt.ArrayLike, hold: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """(n,) absolute action of a relative one.

        Args:
            action: (n,) the relative action.
            hold: (n,) the absolute entries that keep each device where it is.
        """
        a = np.asarray(action, dtype=np.int64).copy()
        h = np.asarray(hold, dtype=np.int64)
        for i in self.cap_entries:
            a[i] = h[i] ^ int(a[i] != 0)
        for i in self.tap_entries:
            a[i] = min(max(h[i] + a[i] - self.max_steps, 0), self.inner_nvec[i] - 1)
        return a

    def absolute_batch(
        self, actions: npt.NDArray[np.int64], hold: npt.NDArray[np.int64]
    ) -> npt.NDArray[np.int64]:
        """(m, n) absolute actions of (m, n) relative ones (:meth:`absolute`, row by row).

        Args:
            actions: (m, n) relative actions.
            hold: (m, n) the absolute entries that keep each device where it is.
        """
        a = np.asarray(actions, dtype=np.int64).copy()
        h = np.asarray(hold, dtype=np.int64)
        if self.cap_entries:
            c = list(self.cap_entries)
            a[:, c] = h[:, c] ^ (a[:, c] != 0)
        if self.tap_entries:
            t = list(self.tap_entries)
            top = np.array([self.inner_nvec[i] - 1 for i in t], dtype=np.int64)
            a[:, t] = np.clip(h[:, t] + a[:, t] - self.max_steps, 0, top)
        return a

    def mask(self, inner: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
        """The flat mask of the relative action from the absolute action's (held: only hold)."""
        parts, pos = [], 0
        width = 2 * self.max_steps + 1
        caps, taps = set(self.cap_entries), set(self.tap_entries)
        for i, n in enumerate(self.inner_nvec):
            block = inner[pos : pos + n]
            pos += n
            if i in caps:
                block = np.array([True, bool(block.all())])
            elif i in taps and not block.all():
                block = np.zeros(width, dtype=bool)
                block[self.max_steps] = True
            elif i in taps:
                block = np.ones(width, dtype=bool)
            parts.append(block)
        return np.concatenate(parts) if parts else np.zeros(0, dtype=bool)
