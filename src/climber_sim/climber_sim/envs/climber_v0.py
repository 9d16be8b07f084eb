"""The climbing robot as a PettingZoo environment, found as PettingZoo's own are::

    from climber_sim.envs import climber_v0
    env = climber_v0.parallel_env(legs=4)      # ParallelEnv, one agent per live leg
    aec = climber_v0.env(legs=4)               # the same as an AEC env (parallel_to_aec)

Options (keywords, :class:`climber_sim.envs.core.EnvConfig`): ``legs`` (4, 6, 8), ``observe``
(compact, full, robot), ``message`` (state, action), ``reward`` (q, net, ga), ``stroke_credit``
and ``progress`` (of the ga reward), ``stability`` (paper, geometric), ``veto`` (step, leg),
``seal_failure``, ``disable_leg`` and ``at``, ``max_steps``, and ``render_mode``
(ansi, rgb_array).
"""
from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec, parallel_to_aec_wrapper

from .parallel import ClimberParallelEnv


def parallel_env(**options: Any) -> ClimberParallelEnv:
    return ClimberParallelEnv(**options)


def raw_env(**options: Any) -> Any:
    """The AEC env without PettingZoo's order-enforcing wrapper."""
    return parallel_to_aec_wrapper(parallel_env(**options))


def env(**options: Any) -> Any:
    """The AEC env: ``parallel_to_aec`` of the parallel env (order-enforcing)."""
    return parallel_to_aec(parallel_env(**options))
