"""Registration of the environment ids with Gymnasium (cheap: no env module is imported)."""

from __future__ import annotations

ENV_ID = "gridresponder/VoltVar-v0"


def register_envs() -> None:
    """Register ``gridresponder/VoltVar-v0`` (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="gridresponder.env.voltvar:VoltVarEnv",
            disable_env_checker=False,
        )
