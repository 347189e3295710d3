"""The rig's own BLAS thread limit, read by threadpoolctl inside the processes that compute.

Every process runs from a caller's environment without ``OMP_NUM_THREADS`` or
``OPENBLAS_NUM_THREADS`` (a new user's shell), where OpenBLAS alone would start
one thread per core; and once with the caller's choice, which the rig keeps.
"""

import json
import os
import re
import subprocess
import sys

import pytest

from sma_nodes.campaign.launcher import start_node
from sma_nodes.core.support.environment import THREAD_VARIABLES
from sma_nodes.nodes.rig_client import wait_until

pytestmark = pytest.mark.skipif(
    len(os.sched_getaffinity(0)) < 2, reason="one core: OpenBLAS starts one thread anyway"
)

WORKERS = """
import json, sys
from sma_nodes.core.experiment.offline_campaign import worker_pool
from sma_nodes.core.support.environment import blas_threads
import sma_nodes.campaign.sweep as sweep


def stand_in_campaign(config):
    return {"blas_threads": blas_threads()}


# a sweep's campaign, as its pool runs it: the workers import this file as their main module
# (the fork server's way), so the stand-in reads the threads in each of them
sweep.run_campaign = stand_in_campaign

if __name__ == "__main__":
    with worker_pool(2) as pool:
        campaign = pool.submit(blas_threads).result()
    records, _ = sweep.run_campaigns(
        [({}, {"settings": {}, "repeat": r}) for r in range(2)], sys.argv[1], 2, None
    )
    print(json.dumps({
        "parent": blas_threads(),
        "campaign": campaign,
        "sweep": [r["document"]["blas_threads"] for r in records],
    }))
"""


def _callers_environment(**chosen) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    return {**env, **chosen}


def _worker_threads(tmp_path, env) -> dict:
    script = tmp_path / "workers.py"
    script.write_text(WORKERS)
    run = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "campaigns")],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def test_campaign_and_sweep_workers_run_blas_on_one_thread(tmp_path):
    threads = _worker_threads(tmp_path, _callers_environment())
    # the parent never limited itself: OpenBLAS's own default, one thread per core
    assert all(n > 1 for n in threads["parent"]), threads
    assert threads["campaign"] == [1, 1], threads
    assert threads["sweep"] == [[1, 1], [1, 1]], threads


def test_workers_keep_the_callers_thread_choice(tmp_path):
    threads = _worker_threads(tmp_path, _callers_environment(OPENBLAS_NUM_THREADS="2"))
    assert threads["campaign"] == [2, 2], threads
    assert threads["sweep"] == [[2, 2], [2, 2]], threads


def _node_threads(tmp_path, env) -> list:
    log_path = tmp_path / "plant.log"
    with open(log_path, "w") as log:
        plant = start_node("plant_simulator", env=env, log=log)
        try:
            wait_until(
                lambda: "BLAS threads" in log_path.read_text() or not plant.alive(),
                60,
                "the plant's thread line",
            )
        finally:
            code = plant.stop()
    text = log_path.read_text()
    assert code == 0, text
    return json.loads(re.search(r"BLAS threads (\[[\d, ]*\])", text).group(1))


def test_a_node_runs_blas_on_one_thread(tmp_path):
    assert _node_threads(tmp_path, _callers_environment()) == [1, 1]


def test_a_node_keeps_the_callers_thread_choice(tmp_path):
    assert _node_threads(tmp_path, _callers_environment(OMP_NUM_THREADS="2")) == [2, 2]
