"""Benchmark of rig bags (prints, asserts nothing).

    .venv/bin/python benchmarks/bag_throughput.py [--trials N] [--samples N]

Each trial is one ``.mcap`` file of ``--samples`` samples (default 10,000, the
paper's trial length); a sample is 3 messages: a 3-joint ``JointState`` on
``/rig/sensors``, a ``Clock`` on ``/clock`` and a 3-value ``Float64MultiArray``
on ``/rig/command``. Messages are serialized once, beforehand, with
``rclpy.serialization.serialize_message``, so the figures are the bag's own
cost:

1. record: ``BagWriter.write`` messages/s (with and without the CDR trim),
   and the time of ``end_trial`` (summary, fsync, metadata.yaml rewrite);
2. size: bytes per trial file, per sample and per message;
3. read: ``open_bag`` (footers, summaries, every chunk CRC), ``Bag.messages``
   messages/s, rclpy ``decode`` messages/s, and rosbags' ``AnyReader`` for
   comparison.
"""

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from provenance import recorded  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from sma_nodes.bag import BagWriter, TopicInfo, open_bag  # noqa: E402

TOPICS = [
    TopicInfo(
        "/rig/sensors", "sensor_msgs/msg/JointState", {"reliability": "reliable", "depth": 100}
    ),
    TopicInfo("/clock", "rosgraph_msgs/msg/Clock", {"reliability": "best_effort", "depth": 1}),
    TopicInfo(
        "/rig/command", "std_msgs/msg/Float64MultiArray", {"reliability": "reliable", "depth": 10}
    ),
]
PERIOD_NS = 200_000_000  # 5 Hz


def samples(count: int) -> list:
    out = []
    for k in range(count):
        t = 1_700_000_000_000_000_000 + k * PERIOD_NS
        joint = JointState(
            name=["m1", "m2", "m3"],
            position=[0.1 * k, 0.2, 0.3],
            velocity=[1.0, 2.0, 3.0],
            effort=[],
        )
        joint.header.stamp.sec, joint.header.stamp.nanosec = divmod(t, 1_000_000_000)
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(t, 1_000_000_000)
        command = Float64MultiArray(data=[0.5 * k, -0.5 * k, 1.0])
        out.append(
            (t, serialize_message(joint), serialize_message(clock), serialize_message(command))
        )
    return out


def record(directory: Path, data: list, trials: int, trim: bool) -> tuple:
    write_times, end_times = [], []
    with BagWriter(directory, "bench", TOPICS, {"campaign": "bench"}, trim_cdr=trim) as writer:
        for trial in range(trials):
            writer.start_trial(trial)
            start = time.perf_counter()
            for t, joint, clock, command in data:
                writer.write("/rig/sensors", joint, t)
                writer.write("/clock", clock, t)
                writer.write("/rig/command", command, t)
            mid = time.perf_counter()
            writer.end_trial("ok")
            end_times.append(time.perf_counter() - mid)
            write_times.append(mid - start)
    return write_times, end_times


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--samples", type=int, default=10_000)
    args = parser.parse_args(argv)
    data = samples(args.samples)
    n_msgs = 3 * args.samples
    print(
        f"{args.trials} trials x {args.samples} samples x 3 topics "
        f"({n_msgs} messages per trial; JointState {len(data[0][1])} B as rclpy serializes it)"
    )

    with tempfile.TemporaryDirectory() as tmp:
        for trim in (True, False):
            directory = Path(tmp) / f"bag_trim{int(trim)}"
            writes, ends = record(directory, data, args.trials, trim)
            rate = n_msgs / statistics.median(writes)
            print(
                f"record (trim_cdr={trim!s:5}): {rate:10,.0f} messages/s "
                f"({1e6 / rate:.1f} us/message), end_trial {1e3 * statistics.median(ends):.1f} ms"
            )
        directory = Path(tmp) / "bag_trim1"
        sizes = [p.stat().st_size for p in sorted(directory.glob("*.mcap"))]
        size = statistics.median(sizes)
        print(
            f"size: {size / 1e6:.2f} MB per {args.samples}-sample trial file, "
            f"{size / args.samples:.0f} B per sample, {size / n_msgs:.0f} B per message"
        )

        start = time.perf_counter()
        bag = open_bag(directory)
        opened = time.perf_counter() - start
        start = time.perf_counter()
        count = sum(1 for _ in bag.messages())
        read = time.perf_counter() - start
        print(
            f"open_bag (verify=True): {1e3 * opened:.0f} ms for {len(bag.files)} files; "
            f"messages(): {count / read:,.0f} messages/s"
        )
        start = time.perf_counter()
        for message in bag.messages(trials=[0]):
            bag.decode(message)
        decoded = time.perf_counter() - start
        print(f"messages() + rclpy decode: {n_msgs / decoded:,.0f} messages/s")

        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        start = time.perf_counter()
        with AnyReader([directory], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            raw_count = sum(1 for _ in reader.messages())
        rosbags_read = time.perf_counter() - start
        print(f"rosbags AnyReader (no decode): {raw_count / rosbags_read:,.0f} messages/s")


if __name__ == "__main__":
    with recorded():
        main()
