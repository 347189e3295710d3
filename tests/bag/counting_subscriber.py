"""A subscriber process that records a digest of every message of a bag's topics, in arrival order.

    python -m tests.bag.counting_subscriber BAG OUT.json [--sleep-ms 1] [--timeout 300]

:func:`replay_to_subscriber` runs it against a ``bag_replay`` process, for the
pacing test and ``benchmarks/replay_pacing.py``; :func:`recorded_digests`
reads what the bag holds with ``mcap``'s own reader.

It subscribes (raw, reliable, keep-all, volatile) to every topic of ``BAG``
that holds messages, on one single-threaded executor; each callback sleeps
``--sleep-ms``. Keep-all because DDS acknowledges a sample when the reader's
middleware stores it, not when the application takes it: a keep-last reader
whose callbacks lag by more than its depth drops the oldest samples whatever
the writer does. It prints ``ready`` once every subscription has a publisher.
Once every topic has had a publisher and none has one any
more, and nothing arrived for half a second, it writes ``{"topics": {topic:
[blake2b-8 hex digest, ...]}, "first": t, "last": t}`` (monotonic arrival
times) to ``OUT.json`` and exits.
"""

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from sma_nodes.bag import decode, open_bag
from sma_nodes.bag.reader import message_class

REPO = Path(__file__).resolve().parents[2]
KEEP_ALL = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def digest(type_name: str, data) -> str:
    """Digest of a message's fields (not of its CDR bytes, whose padding DDS may rewrite)."""
    return hashlib.blake2b(repr(decode(type_name, data)).encode(), digest_size=8).hexdigest()


def recorded_digests(bag_dir) -> dict:
    """``{topic: [digest, ...]}`` of every message in the bag's files, in log-time order."""
    from mcap.reader import make_reader

    digests = {}
    for summary in sorted(open_bag(bag_dir).files, key=lambda f: f.starting_time_ns):
        with open(summary.path, "rb") as stream:
            for schema, channel, message in make_reader(stream).iter_messages(log_time_order=True):
                digests.setdefault(channel.topic, []).append(digest(schema.name, message.data))
    return digests


def replay_to_subscriber(bag_dir, work, domain, sleep_ms=0.0, parameters=None, timeout=600.0):
    """Replay ``bag_dir`` (a ``bag_replay`` process) to this subscriber (another process).

    The replay starts paused and is resumed once its writers see the
    subscriber (its ``/diagnostics`` heartbeat) and the subscriber sees them.
    Returns the subscriber's record (see the module docstring) and the
    replay's log text.
    """
    from sma_nodes.campaign.launcher import start_node
    from sma_nodes.nodes.rig_client import InProcessGraph, RigClient

    work = Path(work)
    out, log_path = work / f"received{domain}.json", work / f"replay{domain}.log"
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    command = [
        sys.executable,
        "-m",
        "tests.bag.counting_subscriber",
        str(bag_dir),
        str(out),
        "--sleep-ms",
        str(sleep_ms),
        "--timeout",
        str(timeout),
    ]
    subscriber = subprocess.Popen(command, cwd=REPO, env=env, stdout=subprocess.PIPE, text=True)
    with open(log_path, "w") as log:
        parameters = {"bag": str(bag_dir), "start_paused": True, **(parameters or {})}
        replay = start_node("bag_replay", parameters=parameters, env=env, log=log)
        graph = InProcessGraph(domain)
        client = graph.add(RigClient)
        graph.start()
        try:
            bag = open_bag(bag_dir, verify=False)
            readers = {t.name: 1 for t in bag.topics.values() if t.message_count}
            client.wait_connected({"/bag_replay": readers}, 60, alive=lambda: replay.alive())
            assert subscriber.stdout.readline().strip() == "ready"
            assert client.call("/bag_replay/resume", alive=lambda: replay.alive()).success
            replay.popen.wait(timeout)
            subscriber.wait(timeout)
        finally:
            replay.stop()
            if subscriber.poll() is None:
                subscriber.kill()
            graph.close()
    with open(out) as record:
        return json.load(record), log_path.read_text()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag")
    parser.add_argument("out")
    parser.add_argument("--sleep-ms", type=float, default=0.0)
    parser.add_argument("--timeout", type=float, default=300.0)
    args = parser.parse_args(argv)
    bag = open_bag(args.bag, verify=False)
    rclpy.init()
    node = rclpy.create_node("counting_subscriber")
    received = {}
    arrivals = []

    def subscribe(topic, type_name):
        received[topic] = []

        def on_message(data):
            received[topic].append(digest(type_name, data))
            arrivals.append(time.monotonic())
            if args.sleep_ms:
                time.sleep(args.sleep_ms / 1000)

        return node.create_subscription(
            message_class(type_name), topic, on_message, KEEP_ALL, raw=True
        )

    subscriptions = [subscribe(t.name, t.type) for t in bag.topics.values() if t.message_count]
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + args.timeout
    matched = set()
    try:
        while time.monotonic() < deadline:
            before = len(arrivals)
            executor.spin_once(timeout_sec=0.5)
            counts = [s.get_publisher_count() for s in subscriptions]
            if len(matched) < len(subscriptions):
                matched |= {i for i, n in enumerate(counts) if n}
                if len(matched) == len(subscriptions):
                    print("ready", flush=True)
            if len(matched) == len(subscriptions) and not any(counts) and len(arrivals) == before:
                break
    finally:
        with open(args.out, "w") as out:
            json.dump(
                {
                    "topics": received,
                    "first": arrivals[0] if arrivals else None,
                    "last": arrivals[-1] if arrivals else None,
                },
                out,
            )
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
