"""Trained agents as :class:`~gridresponder.agents.baselines.Policy` objects.

:class:`AgentPolicy` adapts an env-free :class:`~gridresponder.policy.LoadedPolicy` (an SB3
model and its sidecar) to a full :class:`~gridresponder.env.voltvar.VoltVarEnv`: it acts
like any baseline (a RID-trained model sees the reduced observation and commands the acting
devices; the others hold), and :meth:`AgentPolicy.predict` is SB3's ``predict`` on the
model's own observation. The agent's view (RID reduction, relative tap steps) is the
loaded policy's, the same arithmetic as the training wrappers.

:func:`load_pretrained` returns the policy shipped in ``agents/pretrained/`` for a case: the
case's one policy (``<case>.zip`` + ``.json`` + ``.toml``), trained on the case's scenario
families (:mod:`gridresponder.env.families`), not on one scenario.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from stable_baselines3.common.base_class import BaseAlgorithm

from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.policy import LoadedPolicy, ReducedSpace, load_policy
from gridresponder.policy.loaded import case_policy_path


class AgentPolicy:
    """A trained model acting through the Policy interface (``reset`` / ``act``).

    Args:
        policy: the loaded model and sidecar.
        name: the policy's name in evaluation tables.
    """

    def __init__(self, policy: LoadedPolicy, name: str = "agent") -> None:
        self.policy = policy
        self.name = name
        m = policy.meta
        self.algo, self.case, self.scenario, self.comms = m.algo, m.case, m.scenario, m.comms
        self.rid: ReducedSpace | None = m.rid
        self.tap_delta_steps, self.toggle_caps = m.tap_delta_steps, m.toggle_caps
        self._env: VoltVarEnv | None = None

    @property
    def model(self) -> BaseAlgorithm:
        """The SB3 model."""
        return self.policy.model

    @property
    def meta(self) -> dict[str, Any]:
        """The sidecar as read (``algo``, ``case``, ``scenario``, ``comms``, ``rid``, ...)."""
        return dict(self.policy.sidecar)

    def env_kwargs(self) -> dict[str, Any]:
        """The VoltVarEnv arguments the model was trained with (beyond case and scenario)."""
        return {"comms": self.comms, **self.observation_kwargs()}

    def observation_kwargs(self) -> dict[str, Any]:
        """The VoltVarEnv arguments that give the model's observation on any channel."""
        return {
            "observe_comms": self.policy.observes_comms,
            "observe_topology": self.policy.observes_topology,
        }

    def reset(self, env: VoltVarEnv) -> None:
        """Bind to ``env``, checking that its layouts are the ones the model was trained on.

        Raises:
            InputError: the env's devices, buses, action kind or observation differ.
        """
        p = self.policy
        if env.obs_layout != p.obs_layout(env.case) or env.layout != p.action_layout:
            msg = (
                f"model expects observations of shape {p.model.observation_space.shape} "
                f"(full size {p.obs_layout(env.case).size}, continuous="
                f"{p.action_layout.continuous}), env gives {env.obs_layout.size} "
                f"(continuous={env.layout.continuous}; trained on {self.case}/{self.scenario}, "
                f"comms={self.comms})"
            )
            raise InputError(msg)
        self._env = env

    def predict(
        self,
        obs: npt.NDArray[np.float32],
        deterministic: bool = True,
        action_masks: npt.NDArray[np.bool_] | None = None,
    ) -> npt.NDArray[Any]:
        """SB3 ``predict`` on the model's own observation; returns the model's action.

        The model's action is in the agent's view of the env (RID-reduced, taps as deltas
        when so trained): use :meth:`act` for the env's own action.
        """
        if self.policy.masked:
            action, _ = self.model.predict(  # type: ignore[call-arg]
                obs, deterministic=deterministic, action_masks=action_masks
            )
        else:
            action, _ = self.model.predict(obs, deterministic=deterministic)
        return np.asarray(action)

    def act(self, obs: npt.NDArray[np.float32], env: VoltVarEnv) -> npt.NDArray[Any]:
        """The full env's action for this hour (greedy; unreachable devices masked if so trained).

        "Unreachable" is what the observation says (its ``reachable`` block: the devices
        whose last poll timed out); without comms blocks no device is held.
        """
        if self._env is not env:
            self.reset(env)
        return self.policy.full_action(obs, env.hold_action(), held_devices(obs, env))


def held_devices(obs: npt.NDArray[np.float32], env: VoltVarEnv) -> frozenset[str]:
    """Devices the control centre finds unreachable, from what it observed.

    ``reachable`` 0 in ``obs`` when comms are observed; none without the comms blocks (the
    scenario's true DoS set is not the control centre's to know).
    """
    sl = env.obs_layout.slices().get("reachable")
    if sl is None:
        return frozenset()
    return frozenset(n for n, r in zip(env.device_names, obs[sl], strict=True) if r < 0.5)


def load_agent(path: str | Path, name: str = "agent") -> AgentPolicy:
    """Load ``path`` (an SB3 ``.zip`` or run folder) with its sidecar.

    The sidecar is ``<stem>.json`` or ``model.json`` beside the model.

    Raises:
        InputError: a missing model or sidecar, or an unreadable model.
    """
    return AgentPolicy(load_policy(path), name)


def load_pretrained(case: str) -> AgentPolicy:
    """The case's shipped policy (``agents/pretrained/<case>.zip``).

    Raises:
        InputError: none is shipped for the case.
    """
    p = case_policy_path(case)
    if p is None:
        root = Path(str(resources.files("gridresponder.agents") / "pretrained"))
        known = ", ".join(sorted(q.stem for q in root.glob("*.zip"))) or "none"
        raise InputError(f"no pretrained policy for case {case} (shipped: {known})")
    return load_agent(p, name="agent")
