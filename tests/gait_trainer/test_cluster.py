"""The studies on a real Dask cluster (``--cluster``): same results as ``--jobs 1`` in the same
order, a worker killed mid-seed has its seed re-run and reported, and bad flags are usage errors.

Every cluster here is real: worker processes on 127.0.0.1, started and shut down by the test
(also when it fails), each study bounded in time. Tiny studies: a few seeds of a short GA or Q run.

Compared: the whole JSON report (study) or every stdout line (q_study), except what is not a
result of the runs: the study's wall-clock fields (``wall_s`` of the report and of each row,
``wall_s_median_max`` of the summary) and its ``command`` (it holds the flags, which differ).
q_study prints no wall-clock field, so its lines are compared as they are.
"""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from gait_trainer.studies import ga_study, q_study, runner as runner_mod
from gait_trainer.studies.runner import TOPIC_PREFIX, parse_cluster


#: a short GA whose seeds do not walk, so each runs all its generations (about 1 s here)
pytestmark = pytest.mark.slow

GA = ["--generations", "150", "--quiet", "--seeds", "2-3"]
#: the walking Q configuration of test_q_learning, short runs (4 legs seed 1 walks and freezes)
Q = ["--legs-list", "4", "6", "--seeds", "1-2", "--steps", "700", "--q-view", "robot",
     "--q-update", "distributed", "--exploration", "shared", "--epsilon", "0.2", "--alpha", "1",
     "--freeze", "true", "--after-walk", "100"]
#: Q runs long enough (about 1 s) to be killed mid-run
Q_LONG = ["--legs-list", "4", "6", "--seeds", "1", "--steps", "3000"]
#: fields that are wall-clock time or the command line, not results of the runs
NOT_RESULTS = "command, wall_s, rows[].wall_s, summary.wall_s_median_max"


def results(report):
    """The report without the fields named in NOT_RESULTS."""
    report = {k: v for k, v in report.items() if k not in ("command", "wall_s")}
    report["summary"] = {k: v for k, v in report["summary"].items()
                         if k != "wall_s_median_max"}
    report["rows"] = [{k: v for k, v in r.items() if k != "wall_s"} for r in report["rows"]]
    return report


def ga_report(tmp_path, name, *args):
    out = tmp_path / f"{name}.json"
    assert ga_study.main([*GA, *args, "--json", str(out)]) == 0
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def ga_jobs_1(tmp_path_factory):
    """The GA study's report with --jobs 1: what every other engine must give."""
    return ga_report(tmp_path_factory.mktemp("ga"), "one", "--jobs", "1")


def test_cluster_addresses():
    assert parse_cluster("local:3") == ("local", 3)
    assert parse_cluster("tcp://127.0.0.1:8786") == ("address", "tcp://127.0.0.1:8786")
    assert parse_cluster("sched.lan:8786") == ("address", "tcp://sched.lan:8786")
    assert parse_cluster("tls://[::1]:8786") == ("address", "tls://[::1]:8786")
    for bad in ("local:0", "local:", "local:x", "local:-1", "local:65", "tcp://host",
                "http://host:8786", "host:0", "host:70000", "", "tcp://:8786"):
        with pytest.raises(ValueError):
            parse_cluster(bad)


@pytest.mark.parametrize("main", [ga_study.main, q_study.main], ids=["study", "q_study"])
@pytest.mark.parametrize("args, says", [
    (["--jobs", "2", "--cluster", "local:2"], "--cluster: give --cluster or --jobs"),
    (["--cluster", "local:0"], "--cluster: 'local:0'"),
    (["--cluster", "nowhere"], "--cluster: 'nowhere' is not a scheduler address"),
    (["--cluster", "tcp://127.0.0.1:1"], "--cluster: cannot reach a scheduler at"),
    (["--jobs", "0"], "--jobs: 0 is out of range"),
])
def test_bad_runner_flags_are_one_line_usage_errors(main, args, says, capsys, monkeypatch):
    monkeypatch.setattr(runner_mod, "CONNECT_TIMEOUT_S", 0.5)  # nothing listens on port 1
    with pytest.raises(SystemExit) as exc:
        main(["--seeds", "1", "--steps", "10", "--generations", "2", *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert says in err[-1], err


def test_ga_study_on_a_local_cluster_gives_the_rows_of_jobs_1(tmp_path, ga_jobs_1):
    two = ga_report(tmp_path, "two", "--jobs", "2")
    dask = ga_report(tmp_path, "dask", "--cluster", "local:2")
    assert [r["seed"] for r in dask["rows"]] == [2, 3]
    assert results(dask) == results(ga_jobs_1) == results(two)
    assert "reruns" not in dask["summary"]


def test_q_study_on_a_local_cluster_prints_the_lines_of_jobs_1(capsys):
    assert q_study.main([*Q, "--jobs", "1"]) == 0
    one = capsys.readouterr().out.splitlines()
    assert q_study.main([*Q, "--cluster", "local:2"]) == 0
    dask = capsys.readouterr().out.splitlines()
    assert dask == one
    assert [json.loads(line).get("summary") for line in one] == [None, None, 4, None, None, 6]
    assert json.loads(one[0])["walked"]


@pytest.fixture
def cluster():
    """A real two-worker cluster on 127.0.0.1 (a scheduler, two nannies each with a worker
    process), and a client of the test's own to watch it; closed also when the test fails."""
    from dask.distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                      scheduler_port=0, dashboard_address=None, timeout=60) as lc:
        with Client(lc, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=60)
            yield lc.scheduler_address, client


def run_and_kill_a_worker(address, client, module, *args):
    """Run ``python -m module args --cluster address`` and SIGKILL the worker process that
    runs the newest started seed as soon as the scheduler has its start event; return the
    start event (label, worker), the study's stdout and stderr."""
    pids = client.run(os.getpid)                   # worker address -> worker process id
    assert len(pids) == 2
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    study = subprocess.Popen([sys.executable, "-m", module, *args, "--cluster", address],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        # the hook: each attempt logs a start event (seed label and worker) on the scheduler
        victim = None
        deadline = time.monotonic() + 60
        while victim is None and time.monotonic() < deadline and study.poll() is None:
            for topic, events in client.get_events().items():
                if topic.startswith(TOPIC_PREFIX) and events:
                    victim = events[-1][1]         # the newest start: that seed is running
                    break
            else:
                time.sleep(0.02)
        assert victim is not None, "no seed started on the cluster"
        os.kill(pids[victim["worker"]], signal.SIGKILL)   # mid-seed: a seed runs about 1 s
        stdout, stderr = study.communicate(timeout=120)
    finally:
        if study.poll() is None:
            study.kill()
            study.communicate()
    assert study.returncode == 0, stderr
    assert f"{victim['label']} re-run after worker {victim['worker']} died" in stderr
    return victim, stdout, stderr


def test_a_worker_killed_mid_seed_has_its_seed_re_run_and_reported(tmp_path, cluster,
                                                                    ga_jobs_1):
    out = tmp_path / "dask.json"
    victim, _, _ = run_and_kill_a_worker(*cluster, "gait_trainer.study", *GA,
                                         "--json", str(out))
    seed = int(victim["label"].split()[1])
    dask = json.loads(out.read_text())
    assert dask["summary"]["reruns"] == [{"seed": seed, "worker": victim["worker"]}]
    del dask["summary"]["reruns"]
    assert results(dask) == results(ga_jobs_1)          # every seed, in order, as with --jobs 1
    assert [r["seed"] for r in dask["rows"]] == [2, 3]


def test_q_study_reports_a_re_run_in_its_leg_count_summary(cluster, capsys):
    victim, stdout, _ = run_and_kill_a_worker(*cluster, "gait_trainer.q_study", *Q_LONG)
    _, legs, _, seed = victim["label"].split()     # "legs 4 seed 1"
    assert q_study.main([*Q_LONG, "--jobs", "1"]) == 0
    one = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    dask = [json.loads(line) for line in stdout.splitlines()]
    reruns = [(line["summary"], line.pop("reruns")) for line in dask if "reruns" in line]
    assert reruns == [(int(legs), [{"legs": int(legs), "seed": int(seed),
                                    "worker": victim["worker"]}])]
    assert dask == one
