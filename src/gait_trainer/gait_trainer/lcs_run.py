"""The online learning-classifier-system run: :class:`~gait_trainer.q_run.OnlineRun` with an XCS per
leg (:class:`leg_agent.controller.LCSController`), which may stop once it walks
(:data:`climber_sim.criteria.ONLINE_WALK`, ``--lcs-stop``).
"""
from __future__ import annotations

from climber_sim.criteria import ONLINE_WALK

from .q_run import OnlineRun


class LCSRun(OnlineRun):
    algo = "lcs"

    def done(self) -> bool:
        if self.cfg.lcs_stop and self.t >= ONLINE_WALK.window \
                and ONLINE_WALK.walking(self.trace.moved[:self.t]):
            return True
        return super().done()

    def net_per_100(self) -> int:
        return ONLINE_WALK.last(self.trace.moved[:self.t])

    def extra_summary(self) -> dict[str, list[int]]:
        """What an LCS summary adds: each leg's macro-classifiers and restarts."""
        return {"classifiers": [len(lr.macro()) for lr in self.learners],
                "restarts": [lr.restarts for lr in self.learners]}
