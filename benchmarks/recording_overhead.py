"""Benchmark of recording and replay through the node graph (prints, asserts nothing).

    .venv/bin/python benchmarks/recording_overhead.py [--samples N] [--trials N] [--rounds N]

1. The lockstep loop (plant, controller and identifier as processes, open
   loop) without and with the identifier recording bags: samples/s from the
   trial's ``running`` to its ``complete`` announcement, the slowdown, and
   each node's CPU time per sample (from ``/proc``).
2. The recorded bag: size per trial and messages per trial.
3. Replay: ``bag_replay`` at ``rate:=0`` into a subscriber in this process,
   messages/s from the first to the last message received.
"""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from provenance import recorded  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from sma_msgs_py import topics  # noqa: E402
from sma_msgs_py.convert import read_trial  # noqa: E402
from sma_nodes.bag import open_bag  # noqa: E402
from sma_nodes.campaign.launcher import start_node, write_params_file  # noqa: E402
from sma_nodes.nodes.rig_client import InProcessGraph, RigClient, wait_until  # noqa: E402

NODES = ("plant_simulator", "sma_controller", "identifier")
PARAMS = (
    Path(__file__).resolve().parents[1] / "sma_nodes" / "sma_nodes" / "config" / "paper_params.yaml"
)


def cpu_seconds(pid):
    """User plus system CPU time of a process and all its threads."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def trial_events(client) -> list:
    """``[(monotonic time, TrialInfo)]`` of the plant's announcements, as ``client`` hears them."""
    events = []
    client.create_subscription(
        DiagnosticArray,
        topics.TRIAL,
        lambda m: events.append((time.monotonic(), read_trial(m))),
        topics.EVENT_QOS,
    )
    return events


def timed_trial(client, events, samples) -> float:
    """Start a trial; its samples/s from its ``running`` to its ``complete`` announcement."""
    trial = int(client.call(topics.NEW_TRIAL).message)
    wait_until(
        lambda: any(i.trial == trial and i.state == "complete" for _, i in events),
        600,
        "the trial",
    )
    start = next(t for t, i in events if i.trial == trial and i.state == "running")
    end = next(t for t, i in events if i.trial == trial and i.state == "complete")
    return samples / (end - start)


def start_rig(samples, domain, work, record_dir=None) -> tuple:
    """The rig's three node processes (open loop, ``samples`` per trial) and an in-process
    client hearing the trial announcements, once connected: ``(processes, graph, client, events)``."""
    overrides = (
        {"identifier": {"record_dir": str(record_dir), "campaign": "bench"}} if record_dir else {}
    )
    params = write_params_file(work / f"p{domain}.yaml", {"trial.samples": samples}, overrides)
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    processes = [
        start_node(n, (PARAMS, params), env=env, log=open(work / f"{n}{domain}.log", "w"))
        for n in NODES
    ]
    graph = InProcessGraph(domain)
    client = graph.add(RigClient)
    events = trial_events(client)
    graph.start()
    try:
        # a recording identifier reads the commands too
        client.wait_connected(
            {
                "plant_simulator": {"sensors": 2, "trial": 2},
                "sma_controller": {"excitation": 1, "commands": 1 + bool(record_dir)},
                "identifier": {},
            }
        )
    except BaseException:
        for p in processes:
            p.stop()
        graph.close()
        raise
    return processes, graph, client, events


def lockstep(samples, trials, record_dir, domain, work):
    """Samples/s of each trial after a warm-up one, and each node's CPU time per sample over them."""
    processes, graph, client, events = start_rig(samples, domain, work, record_dir)
    try:
        rates = []
        for k in range(trials + 1):
            if k == 1:
                cpu = [cpu_seconds(p.pid) for p in processes]
            rate = timed_trial(client, events, samples)
            if k:
                rates.append(rate)
        cpu = {
            p.name: (cpu_seconds(p.pid) - c) / (samples * trials) for p, c in zip(processes, cpu)
        }
        if record_dir:
            # every trial's file is closed once its identification is in
            wait_until(
                lambda: (
                    sum(len(open_bag(p).trials) for p in record_dir.iterdir()) == trials + 1
                    if record_dir.exists()
                    else False
                ),
                60,
                "the bag",
            )
    finally:
        for p in processes:
            p.stop()
        graph.close()
    return rates, cpu


def replay(bag, domain):
    from sma_nodes.nodes.bag_replay import BagReplay

    graph = InProcessGraph(domain)
    client = graph.add(RigClient)
    arrivals = []
    client.create_subscription(
        JointState, topics.SENSORS, lambda m: arrivals.append(time.monotonic()), topics.STREAM_QOS
    )
    client.create_subscription(
        JointState,
        topics.EXCITATION,
        lambda m: arrivals.append(time.monotonic()),
        topics.STREAM_QOS,
    )
    client.create_subscription(
        JointState, topics.ACTUATOR, lambda m: arrivals.append(time.monotonic()), topics.STREAM_QOS
    )
    replayer = graph.add(
        BagReplay,
        {
            "bag": str(bag),
            "rate": 0.0,
            "wait_for_subscribers": 1,
            "topics": [topics.SENSORS, topics.EXCITATION, topics.ACTUATOR],
        },
    )
    graph.start()
    try:
        wait_until(replayer.done.is_set, 600, "the replay")
        expected = replayer.published
        # a keep-last reader that falls behind by more than its depth loses the oldest samples
        # (docs/bags.md): wait until nothing more arrives, and count what never did
        count = -1
        while count != len(arrivals) < expected:
            count = len(arrivals)
            time.sleep(2.0)
    finally:
        graph.close()
    return len(arrivals) / (max(arrivals) - min(arrivals)), expected - len(arrivals)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=4000)
    parser.add_argument(
        "--trials", type=int, default=4, help="measured trials per graph, after one warm-up trial"
    )
    parser.add_argument(
        "--rounds", type=int, default=2, help="graphs without and with recording, alternated"
    )
    args = parser.parse_args(argv)
    base = 150 + os.getpid() % 40
    runs = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for round_ in range(args.rounds):
            for recording in (False, True):
                domain = base + 2 * round_ + recording
                runs[recording].append(
                    lockstep(
                        args.samples,
                        args.trials,
                        work / f"bags{round_}" if recording else None,
                        domain,
                        work,
                    )
                )
        bag = next((work / "bags0").iterdir())
        opened = open_bag(bag)
        sizes = [f.path.stat().st_size for f in opened.files]
        counts = [t.message_count for t in opened.trials]
        replay_rate, replay_lost = replay(bag, base + 2 * args.rounds)
    rate = {r: statistics.median(x for rates, _ in runs[r] for x in rates) for r in runs}
    print(
        f"lockstep, 3 processes, {args.samples} samples x {args.trials} trials x {args.rounds} "
        "graphs each (after a warm-up trial): "
        f"median {rate[False]:.0f} samples/s without recording, {rate[True]:.0f} with; slowdown "
        f"{100 * (1 - rate[True] / rate[False]):.1f} %"
    )
    for recording in runs:
        rates = ", ".join(f"{x:.0f}" for rates, _ in runs[recording] for x in rates)
        cpu = ", ".join(
            f"{n} {1e6 * statistics.mean(c[n] for _, c in runs[recording]):.0f}" for n in NODES
        )
        print(
            f"  {'with' if recording else 'without'} recording: trials {rates} samples/s; CPU per sample (us): {cpu}"
        )
    print(
        f"bag: {statistics.mean(sizes) / 1e6:.2f} MB and {statistics.mean(counts):.0f} messages "
        f"per {args.samples}-sample trial "
        f"({statistics.mean(sizes) / args.samples:.0f} B per sample)"
    )
    print(
        f"replay (bag_replay rate:=0, 3 sample topics, to a subscriber in another node): "
        f"{replay_rate:.0f} messages/s, {replay_lost} lost (keep-last 5000)"
    )


if __name__ == "__main__":
    with recorded():
        main()
