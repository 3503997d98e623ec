"""Trained agents as :class:`~gridresponder.agents.baselines.Policy` objects.

:class:`AgentPolicy` wraps a saved SB3 model and its sidecar (``model.json``): it acts on a
full :class:`~gridresponder.env.voltvar.VoltVarEnv` like any baseline (a RID-trained model
sees the reduced observation and commands the acting devices; the others hold), and
:meth:`AgentPolicy.predict` is SB3's ``predict`` on the model's own observation.

:func:`load_pretrained` returns the policy shipped in ``agents/pretrained/`` for a case and
scenario (``<case>__<scenario>.zip`` + ``.json``).
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from stable_baselines3.common.base_class import BaseAlgorithm

from gridresponder.agents.envs import RidSpec, TapDelta, agent_view
from gridresponder.agents.reduction import RidReduction
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError


class AgentPolicy:
    """A trained model acting through the Policy interface (``reset`` / ``act``).

    Args:
        model: the SB3 model.
        meta: its sidecar (``algo``, ``case``, ``scenario``, ``comms``, ``rid``, ...).
        name: the policy's name in evaluation tables.
    """

    def __init__(self, model: BaseAlgorithm, meta: dict[str, Any], name: str = "agent") -> None:
        self.model = model
        self.meta = meta
        self.name = name
        self.algo = str(meta["algo"])
        self.case = str(meta["case"])
        self.scenario = str(meta["scenario"])
        self.comms = str(meta.get("comms", "auto"))
        self.rid = RidSpec.from_dict(meta["rid"]) if meta.get("rid") else None
        cfg = dict(meta.get("config", {}))
        self.tap_delta_steps = int(cfg.get("tap_delta_steps", 0))
        self.toggle_caps = bool(cfg.get("toggle_caps", False))
        self._masked = self.algo == "maskable-ppo"
        self._env: VoltVarEnv | None = None
        self._view: gym.Env[Any, Any] | None = None
        self._red: RidReduction | None = None
        self._delta: TapDelta | None = None

    def env_kwargs(self) -> dict[str, Any]:
        """The VoltVarEnv arguments the model was trained with (beyond case and scenario)."""
        return {"comms": self.comms}

    def reset(self, env: VoltVarEnv) -> None:
        """Bind to ``env`` (builds the agent's view of it: RID reduction, tap deltas)."""
        view = agent_view(env, self.rid, self.tap_delta_steps, self.toggle_caps)
        expected = self.model.observation_space.shape
        if view.observation_space.shape != expected:
            msg = (
                f"model expects observations of shape {expected}, env gives "
                f"{view.observation_space.shape} (trained on {self.case}/{self.scenario}, "
                f"comms={self.comms})"
            )
            raise InputError(msg)
        self._env, self._view = env, view
        self._delta = view if isinstance(view, TapDelta) else None
        inner = view.env if isinstance(view, TapDelta) else view
        self._red = inner if isinstance(inner, RidReduction) else None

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
        if self._masked:
            action, _ = self.model.predict(  # type: ignore[call-arg]
                obs, deterministic=deterministic, action_masks=action_masks
            )
        else:
            action, _ = self.model.predict(obs, deterministic=deterministic)
        return np.asarray(action)

    def act(self, obs: npt.NDArray[np.float32], env: VoltVarEnv) -> npt.NDArray[Any]:
        """The full env's action for this hour (greedy)."""
        if self._env is not env or self._view is None:
            self.reset(env)
        assert self._view is not None
        o = self._red.reduce_observation(obs) if self._red is not None else obs
        mask = self._view.get_wrapper_attr("action_masks")() if self._masked else None
        a = self.predict(o, True, mask)
        if self._delta is not None:
            a = self._delta.action(a)
        if self._red is not None:
            a = self._red.full_action(a)
        return a


def load_agent(path: str | Path, name: str = "agent") -> AgentPolicy:
    """Load ``path`` (an SB3 ``.zip``) with its sidecar (``model.json`` or ``<stem>.json``).

    Raises:
        InputError: a missing model or sidecar, or an unreadable model.
    """
    from gridresponder.agents.train import algo_class

    p = Path(path)
    if p.is_dir():
        p = p / "model.zip"
    if not p.is_file():
        raise InputError(f"model file not found: {p}")
    side = [p.with_suffix(".json"), p.parent / "model.json"]
    meta_path = next((s for s in side if s.is_file()), None)
    if meta_path is None:
        raise InputError(f"no sidecar for {p} (expected {side[0].name} or model.json)")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        model = algo_class(str(meta["algo"])).load(p, device="cpu")
    except (ValueError, KeyError, OSError) as exc:
        msg = f"cannot load model {p}: {' '.join(str(exc).split())}"
        raise InputError(msg) from None
    return AgentPolicy(model, meta, name)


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
