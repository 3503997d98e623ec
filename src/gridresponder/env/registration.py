"""Registration of the environment ids with Gymnasium (cheap: no env module is imported)."""

from __future__ import annotations

ENV_ID = "gridresponder/VoltVar-v0"


def register_envs() -> None:
    """Register ``gridresponder/VoltVar-v0`` (idempotent).

    ``gymnasium.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point",
    case=..., scenario=...)`` gives the batched
    :class:`~gridresponder.env.vector.VoltVarVecEnv`.
    """
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="gridresponder.env.voltvar:VoltVarEnv",
            vector_entry_point="gridresponder.env.vector:make_vector_env",
            disable_env_checker=False,
        )
