"""The exit churn (gait_trainer.bench.churn) in small: real node processes started and stopped
in several of the graph's ways, every exit clean."""
import pytest

from gait_trainer.bench.churn import churn


@pytest.mark.graph
def test_a_small_churn_on_the_events_executor_has_only_clean_exits():
    rep = churn(20, "events", groups=1, scenarios=("sigint", "sigterm", "peer_killed"),
                progress=False)
    assert rep["exits"] >= 20
    assert rep["not_clean"] == [], rep["not_clean"]
    assert {s: sorted(r) for s, r in rep["scenarios"].items()} == \
        {s: ["ok"] for s in ("sigint", "sigterm", "peer_killed")}
