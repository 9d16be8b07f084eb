"""Registers ``climber/Climber-v0`` (the joint robot, and its native vector env) with Gymnasium.

:func:`register_envs` is also the package's ``gymnasium.envs`` entry point (``setup.py``), the
plugin hook through which Gymnasium 0.26-0.29 registered installed envs at its own import.
Gymnasium 1.x no longer reads entry points: there ``import climber_sim.envs`` registers, or
``gymnasium.make("climber_sim.envs:climber/Climber-v0")`` imports it by name.
"""
from __future__ import annotations

ENV_ID = "climber/Climber-v0"


def register_envs() -> None:
    """Register the env once (calling it again changes nothing)."""
    from gymnasium.envs.registration import register, registry
    if ENV_ID in registry:
        return
    register(id=ENV_ID, entry_point="climber_sim.envs.gym_env:ClimberEnv",
             vector_entry_point="climber_sim.envs.vector:ClimberVectorEnv",
             disable_env_checker=False)
