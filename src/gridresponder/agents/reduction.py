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
* **One implementation.** The index arithmetic is
  :class:`~gridresponder.policy.transforms.Reduction`'s, which the env-free policy loader
  (:mod:`gridresponder.policy`) applies too.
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

from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.policy.transforms import Reduction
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
        try:
            self.reduction = Reduction.of(env.layout, env.obs_layout, acting, monitored_buses)
        except InputError as exc:
            raise InputError(f"{exc} in case {env.case.name}") from None
        red = self.reduction
        self.acting_index = np.array(red.acting_index, dtype=np.int64)
        self.acting = red.acting
        self.monitored_buses = red.monitored_buses
        self.obs_index = np.array(red.obs_index, dtype=np.int64)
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
        return self.reduction.action_space_reduction_percent

    @property
    def state_space_reduction_percent(self) -> float:
        """``100 (1 − reduced observation length / full observation length)``."""
        return self.reduction.state_space_reduction_percent

    # -- gymnasium -------------------------------------------------------------------------
    def full_action(self, action: npt.ArrayLike) -> npt.NDArray[Any]:
        """The full env's action: ``action`` for the acting devices, hold for the others."""
        return self.reduction.full_action(action, self.full.hold_action())

    def reduce_observation(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """The reduced observation of a full one."""
        return self.reduction.reduce_observation(obs)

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
        nvec = self.full.layout.nvec.tolist()
        return self.reduction.reduce_mask(self.full.action_masks(), nvec)
