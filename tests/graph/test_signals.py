"""Ctrl-C and SIGTERM at any moment: every node process exits 0, with no traceback and nothing lost.

A terminal's Ctrl-C reaches every process of its group at once, so the rig
nodes are signalled together while samples flow, at the moment a trial ends
(the identifier is identifying) and while idle.
"""

import os
import signal
import subprocess
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from sma_msgs_py import topics
from sma_nodes.bag import open_bag
from sma_nodes.campaign.launcher import installed_executable, start_node, write_params_file

from .harness import SAMPLE_STREAMS, InProcessGraph, Probe, fresh_domain, wait_until
from .test_processes import NODES, PARAMS, Rig

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
SAMPLE_BAG = REPO / "bags" / "samples__design"
ROUNDS = 5
#: long enough that the plant is still mid-trial when a probe that lags it has seen 1800 samples
TRIAL_SAMPLES = 8000
#: on the identifier's PYTHONPATH, it holds every identification until a file appears: the
#: "identifying" moment's signal lands in that hold whatever the machine's load
HELD_IDENTIFICATION = Path(__file__).resolve().parent / "held_identification"


def assert_clean_exit(name, code, log_path):
    text = Path(log_path).read_text()
    assert code == 0, f"{name} exited {code}:\n{text[-2000:]}"
    for marker in ("Traceback", "FATAL", "context is invalid"):
        assert marker not in text, f"{name} printed {marker!r}:\n{text[-2000:]}"


def signal_all(processes, number, sent=None):
    """Signal every process first, then wait for each: as a terminal's Ctrl-C does.

    ``sent``: called once every signal is sent, before the wait.
    """
    for process in processes.values():
        process.popen.send_signal(number)
    if sent is not None:
        sent()
    return {name: process.popen.wait(20) for name, process in processes.items()}


def sensors_received(rig):
    return len(rig.probe.received[topics.SENSORS])


# (signal, what the rig is doing when it arrives)
MOMENTS = [
    (signal.SIGINT, 50),
    (signal.SIGINT, 700),
    (signal.SIGINT, "identifying"),
    (signal.SIGINT, 1800),
    (signal.SIGINT, "idle"),
    (signal.SIGTERM, 400),
    (signal.SIGTERM, "identifying"),
]


@pytest.mark.parametrize(
    "number,moment", MOMENTS, ids=[f"{signal.Signals(n).name}-{m}" for n, m in MOMENTS]
)
def test_rig_nodes_exit_cleanly_on_a_signal(tmp_path, number, moment):
    bags = tmp_path / "bags"
    identifying = moment == "identifying"
    release = tmp_path / "release_identification"
    held = {
        "PYTHONPATH": os.pathsep.join(
            [str(HELD_IDENTIFICATION), *filter(None, [os.environ.get("PYTHONPATH")])]
        ),
        "SMA_TEST_RELEASE_IDENTIFICATION": str(release),
    }
    rig = Rig(
        tmp_path,
        env_of={"identifier": held} if identifying else None,
        common={"trial.samples": TRIAL_SAMPLES},
        identifier={"record_dir": str(bags), "campaign": "signals"},
    )
    identifier_log = Path(rig.logs["identifier"].name)
    try:
        if moment != "idle":
            response = rig.probe.call(topics.NEW_TRIAL)
            assert response.success, response.message
            if identifying:
                # the identifier has the whole trial and identifies it (on its worker thread)
                wait_until(
                    lambda: "complete: identifying" in identifier_log.read_text(),
                    60,
                    "the identifier to start identifying",
                )
                before = identifier_log.read_text()
            else:
                wait_until(lambda: sensors_received(rig) >= moment, 60, f"{moment} samples")
        codes = signal_all(rig.processes, number, sent=release.touch if identifying else None)
    finally:
        rig.close()
    for name in NODES:
        assert_clean_exit(name, codes[name], rig.logs[name].name)
    if identifying:
        # the moment was hit: signalled while identifying, and the trial was identified on the way out
        assert " identified: " not in before, before[-2000:]
        assert " identified: " in identifier_log.read_text(), identifier_log.read_text()[-2000:]
    if moment == "idle":
        return
    # the bag was closed whole: its metadata written, every trial file readable by rosbags
    bag_dirs = [p for p in bags.iterdir() if (p / "metadata.yaml").is_file()]
    assert bag_dirs, list(bags.iterdir())
    with AnyReader(bag_dirs) as reader:
        assert sum(1 for _ in reader.messages()) > 0
    statuses = [t.status for d in bag_dirs for t in open_bag(d).trials]
    # a trial cut short is aborted, never left open or marked ok with samples missing
    assert statuses and all(s in ("ok", "aborted") for s in statuses), statuses
    if isinstance(moment, int):
        assert "aborted" in statuses, statuses
    if identifying:
        assert statuses == ["ok"], statuses


def test_bag_replay_exits_cleanly_on_sigint_mid_replay(tmp_path):
    domain = fresh_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    graph = InProcessGraph(domain)
    probe = graph.add(Probe, subscriptions=SAMPLE_STREAMS[:1])
    graph.start()
    try:
        for round_ in range(ROUNDS):
            log_path = tmp_path / f"bag_replay_{round_}.log"
            before = len(probe.received[topics.SENSORS])
            with open(log_path, "w") as log:
                process = start_node(
                    "bag_replay",
                    parameters={
                        "bag": SAMPLE_BAG,
                        "rate": 1.0 + round_,
                        "wait_for_subscribers": 1,
                        "topics": [topics.SENSORS],
                    },
                    env=env,
                    log=log,
                )
                try:
                    wait_until(
                        lambda before=before, enough=10 * (round_ + 1): (
                            len(probe.received[topics.SENSORS]) > before + enough
                        ),
                        60,
                        "replayed samples",
                    )
                    process.popen.send_signal(signal.SIGINT)
                    code = process.popen.wait(20)
                finally:
                    process.stop()
            assert_clean_exit("bag_replay", code, log_path)
    finally:
        graph.close()


def test_campaign_node_exits_cleanly_on_ctrl_c_and_resumes(tmp_path):
    out = tmp_path / "campaign"
    overrides = write_params_file(
        tmp_path / "campaign.yaml",
        {"trial.samples": 300, "trial.trials": 2, "control.cases": ["open_loop"]},
    )
    env = {
        **os.environ,
        "ROS_DOMAIN_ID": str(fresh_domain()),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }
    stored = []
    for round_ in range(ROUNDS):
        log_path = tmp_path / f"campaign_{round_}.log"
        with open(log_path, "w") as log:
            args = [
                str(installed_executable("campaign")),
                "--ros-args",
                "--params-file",
                str(PARAMS),
                "--params-file",
                str(overrides),
                "-p",
                f"out:={out}",
            ]
            # its own process group, as a terminal's foreground job: Ctrl-C reaches the nodes it started too
            popen = subprocess.Popen(
                args,
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )
            before = len(list((out / "trials").rglob("*.json"))) if (out / "trials").is_dir() else 0
            try:
                wait_until(
                    lambda popen=popen, before=before: (
                        popen.poll() is not None
                        or (out / "trials").is_dir()
                        and len(list((out / "trials").rglob("*.json"))) > before
                    ),
                    120,
                    "one more stored trial",
                )
                if popen.poll() is None:
                    os.killpg(popen.pid, signal.SIGINT)
                code = popen.wait(60)
            finally:
                if popen.poll() is None:
                    os.killpg(popen.pid, signal.SIGKILL)
        assert_clean_exit("campaign", code, log_path)
        for node_log in (out / "logs").glob("*.log"):
            assert_clean_exit(node_log.stem, 0, node_log)
        stored.append(len(list((out / "trials").rglob("*.json"))))
    # every interrupted run kept what it stored, and the next one went on from there
    assert stored == sorted(stored) and stored[-1] > stored[0], stored
