"""Trained agents as :class:`~gridresponder.agents.baselines.Policy` objects.

:class:`AgentPolicy` adapts an env-free :class:`~gridresponder.policy.LoadedPolicy` (an SB3
model and its sidecar) to a full :class:`~gridresponder.env.voltvar.VoltVarEnv`: it acts
like any baseline (a RID-trained model sees the reduced observation and commands the acting
devices; the others hold), and :meth:`AgentPolicy.predict` is SB3's ``predict`` on the
model's own observation. The agent's view (RID reduction, relative tap steps) is the
loaded policy's, the same arithmetic as the training wrappers.

:func:`load_pretrained` returns the policy shipped in ``agents/pretrained/`` for a case and
scenario (``<case>__<scenario>.zip`` + ``.json``).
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
        return {"comms": self.comms}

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
        """The full env's action for this hour (greedy; devices under DoS masked if so trained)."""
        if self._env is not env:
            self.reset(env)
        return self.policy.full_action(obs, env.hold_action(), env.unreachable_now())


def load_agent(path: str | Path, name: str = "agent") -> AgentPolicy:
    """Load ``path`` (an SB3 ``.zip`` or run folder) with its sidecar.

    The sidecar is ``<stem>.json`` or ``model.json`` beside the model.

    Raises:
        InputError: a missing model or sidecar, or an unreadable model.
    """
    return AgentPolicy(load_policy(path), name)


def pretrained_path(case: str, scenario: str) -> Path:
    """Path of the shipped model for ``case`` / ``scenario`` (may not exist)."""
    root = resources.files("gridresponder.agents") / "pretrained"
    return Path(str(root / f"{case}__{scenario}.zip"))


def pretrained_available() -> tuple[tuple[str, str], ...]:
    """``(case, scenario)`` pairs with a shipped policy."""
    root = Path(str(resources.files("gridresponder.agents") / "pretrained"))
    pairs = [tuple(p.stem.split("__", 1)) for p in sorted(root.glob("*__*.zip"))]
    return tuple((a, b) for a, b in pairs)


def load_pretrained(case: str, scenario: str) -> AgentPolicy:
    """The shipped policy for ``case`` / ``scenario``.

    Raises:
        InputError: none is shipped for that pair.
    """
    p = pretrained_path(case, scenario)
    if not p.is_file():
        known = ", ".join(f"{c}/{s}" for c, s in pretrained_available()) or "none"
        raise InputError(f"no pretrained policy for {case}/{scenario} (shipped: {known})")
    return load_agent(p, name="agent")
