"""The RID-reduced Volt-Var env: only the acting devices act, only what matters is observed.

:class:`RidReduction` wraps a :class:`~gridresponder.env.voltvar.VoltVarEnv` (the env layer
does not import RID; this agents-layer wrapper joins the two, ARCHITECTURE.md):

* **Actions.** One entry per acting device (the RID essential devices, critical ⊆ essential),
  in the env's device order (capacitors, OLTCs, batteries), with the env's own per-device
  choices (``MultiDiscrete``) or ``Box(-1, 1)`` entries. Every other device is sent its
  current setpoint (:meth:`VoltVarEnv.hold_action`), so it never changes.
* **Observations.** The entries of the env's observation for the monitored buses'
  ``vm_pu``, the acting devices' ``cap_on`` / ``tap`` / ``soc``, the ``hour`` and, when the
  env observes comms, the acting devices' ``reachable`` / ``rtt`` / ``age``. VoltVarEnv
  observes no branch flow, so a monitored flow state keeps the voltages of its two end buses
  (the nearest quantities the env observes).
* **Reductions.** ``action_space_reduction_percent = 100 (1 − n_acting / n_devices)`` (action
  vector length) and ``state_space_reduction_percent = 100 (1 − kept / obs_size)``
  (observation vector length).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from gridresponder.env.spaces import ActionLayout
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.rid.case_rid import CaseRidResult


def monitored_buses_of(rid: CaseRidResult) -> tuple[int, ...]:
    """Bus numbers a reduced observation keeps for ``rid``'s states (sorted, unique)."""
    return tuple(sorted({b for buses in rid.state_buses for b in buses}))


_Obs = npt.NDArray[np.float32]
_Act = npt.NDArray[Any]


class RidReduction(gym.Wrapper[_Obs, _Act, _Obs, _Act]):
    """A VoltVarEnv reduced to the acting devices and the monitored buses (module docstring).

    Args:
        env: the full env (not wrapped further: the wrapper needs its layouts).
        acting: device names that act (e.g. ``rid.acting``).
        monitored_buses: case bus numbers whose voltage stays observed.

    Raises:
        InputError: an unknown device name or bus number.
    """

    def __init__(
        self, env: VoltVarEnv, acting: Sequence[str], monitored_buses: Sequence[int]
    ) -> None:
        super().__init__(env)
        self.full: VoltVarEnv = env
        names = list(env.case.devices.names)
        unknown = sorted(set(acting) - set(names))
        if unknown:
            raise InputError(f"unknown device(s) {', '.join(unknown)} in case {env.case.name}")
        bad = sorted(b for b in monitored_buses if not 1 <= b <= env.case.n_bus)
        if bad:
            raise InputError(f"no bus {bad[0]} in case {env.case.name}")
        self.acting_index = np.array(
            [k for k, n in enumerate(names) if n in set(acting)], dtype=np.int64
        )
        self.acting = tuple(names[k] for k in self.acting_index)
        self.monitored_buses = tuple(sorted(set(monitored_buses)))
        self.obs_index = self._make_obs_index()
        self.action_space = self._make_action_space()
        full_obs = env.observation_space
        self.observation_space = spaces.Box(
            full_obs.low[self.obs_index], full_obs.high[self.obs_index], dtype=np.float32
        )

    @classmethod
    def from_rid(cls, env: VoltVarEnv, rid: CaseRidResult) -> RidReduction:
        """Reduce ``env`` with a case-level RID result (same case)."""
        if rid.case != env.case.name:
            raise InputError(f"RID of case {rid.case} cannot reduce an env of {env.case.name}")
        return cls(env, rid.acting, monitored_buses_of(rid))

    # -- layouts ---------------------------------------------------------------------------
    def _make_obs_index(self) -> npt.NDArray[np.int64]:
        lay = self.full.obs_layout
        sl = lay.slices()
        nc, no = lay.n_cap, lay.n_oltc
        idx: list[int] = [sl["vm_pu"].start + b - 1 for b in self.monitored_buses]
        for k in self.acting_index.tolist():
            block, off = ("cap_on", k) if k < nc else ("tap", k - nc) if k < nc + no else (
                "soc", k - nc - no)  # fmt: skip
            idx.append(sl[block].start + off)
        idx.append(sl["hour"].start)
        if lay.comms:
            for block in ("reachable", "rtt", "age"):
                idx += [sl[block].start + k for k in self.acting_index.tolist()]
        return np.array(idx, dtype=np.int64)

    def _make_action_space(self) -> spaces.Space[Any]:
        full = self.full.action_space
        if isinstance(full, spaces.MultiDiscrete):
            return spaces.MultiDiscrete(full.nvec[self.acting_index])
        assert isinstance(full, spaces.Box)
        n = len(self.acting_index)
        return spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)

    # -- reductions ------------------------------------------------------------------------
    @property
    def action_space_reduction_percent(self) -> float:
        """``100 (1 − reduced action length / full action length)``."""
        n_full = self.full.layout.size
        return 100.0 * (1.0 - len(self.acting_index) / n_full) if n_full else 0.0

    @property
    def state_space_reduction_percent(self) -> float:
        """``100 (1 − reduced observation length / full observation length)``."""
        n_full = self.full.obs_layout.size
        return 100.0 * (1.0 - len(self.obs_index) / n_full)

    # -- gymnasium -------------------------------------------------------------------------
    def full_action(self, action: npt.ArrayLike) -> npt.NDArray[Any]:
        """The full env's action: ``action`` for the acting devices, hold for the others."""
        a = np.asarray(action).ravel()
        if a.shape != (len(self.acting_index),):
            raise InputError(
                f"reduced action has {a.size} entries, {len(self.acting_index)} devices act"
            )
        full = self.full.hold_action().copy()
        full[self.acting_index] = a.astype(full.dtype)
        return full

    def reduce_observation(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """The reduced observation of a full one."""
        return np.asarray(obs[self.obs_index], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Reset the full env and reduce its observation."""
        obs, info = self.env.reset(seed=seed, options=options)
        return self.reduce_observation(obs), info

    def step(
        self, action: npt.NDArray[Any]
    ) -> tuple[npt.NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the full env with the non-acting devices holding; reduce the observation."""
        obs, reward, terminated, truncated, info = self.env.step(self.full_action(action))
        return self.reduce_observation(obs), reward, terminated, truncated, info

    def action_masks(self) -> npt.NDArray[np.bool_]:
        """The full env's flat mask restricted to the acting devices (MaskablePPO)."""
        mask = self.full.action_masks()
        nvec = ActionLayout.of(self.full.case).nvec.tolist()
        starts = np.concatenate([[0], np.cumsum(nvec)[:-1]]).astype(int)
        parts = [mask[starts[k] : starts[k] + nvec[k]] for k in self.acting_index.tolist()]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=bool)
