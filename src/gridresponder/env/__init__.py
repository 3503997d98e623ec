"""GridResponder env layer: the Volt-Var cyber-physical Gymnasium environment.

``gymnasium.make("gridresponder/VoltVar-v0", case="wscc9", scenario="dos-battery1")`` works
after ``import gridresponder`` (which registers the id without importing this package's
modules) or ``import gridresponder.env``.
"""

from gridresponder.env.registration import ENV_ID, register_envs

register_envs()

__all__ = ["ENV_ID", "register_envs"]
