"""GridResponder: a cyber-physical optimal response engine for power grids.

Layers (one-way imports, see ``docs/architecture.md``): ``cases`` → ``grid`` → ``env`` →
``agents``; ``cyber`` → ``fusion`` → ``assess``; ``rid``; ``respond`` on top; ``hmi`` and
``cli`` at the edge.
"""

import logging

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())


def _register_envs() -> None:
    """Make ``gymnasium.make("gridresponder/VoltVar-v0")`` work after ``import gridresponder``."""
    try:
        from gridresponder.env.registration import register_envs
    except ImportError:  # gymnasium missing: the env layer is unavailable, the rest works
        return
    register_envs()


_register_envs()
