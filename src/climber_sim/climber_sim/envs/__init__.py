"""Environment wrappers of the climbing robot: PettingZoo (one agent per leg), Gymnasium (the
joint robot) and a native Gymnasium vector env (P robots in one call of the batched model).

No new physics: every wrapper steps :func:`climber_sim.model.transition` and pays with
:mod:`climber_sim.rewards`, observing through :mod:`leg_agent.observation`. PettingZoo and
Gymnasium are imported only here (the rest of ``climber_sim`` needs neither). Importing this
package registers ``climber/Climber-v0`` with Gymnasium; submodules load on use::

    from climber_sim.envs import climber_v0            # PettingZoo
    import gymnasium, climber_sim.envs                  # Gymnasium
    env = gymnasium.make("climber/Climber-v0", legs=6)
    vec = gymnasium.make_vec("climber/Climber-v0", num_envs=64,
                             vectorization_mode="vector_entry_point")
"""
from .registration import register_envs

register_envs()
