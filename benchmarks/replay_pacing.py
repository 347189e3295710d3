"""Benchmark of ``bag_replay`` pacing on acknowledgements (prints, asserts nothing).

    .venv/bin/python benchmarks/replay_pacing.py [--bag bags/samples__design] [--rounds N]

Replays every topic of a shipped bag at ``rate:=0`` from a ``bag_replay``
process to a subscriber in another process (keep-all, one single-threaded
executor): a fast one and a slow one (1 ms of sleep per message), with
pacing on (``wait_for_all_acked_ms:=0``) and off (``-1``), alternated in one
run. For each: messages/s at the subscriber (messages received over first to
last arrival) and messages lost (the bag's count minus those received).
"""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from provenance import recorded  # noqa: E402

from tests.bag.counting_subscriber import recorded_digests, replay_to_subscriber  # noqa: E402

SUBSCRIBERS = {"fast": 0.0, "slow (1 ms/message)": 1.0}
PACING = {"on": 0, "off": -1}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag", default=str(REPO / "bags" / "samples__design"))
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args(argv)
    expected = sum(len(d) for d in recorded_digests(args.bag).values())
    # one run at a time, so they can share one domain
    domain = int(os.environ.get("ROS_DOMAIN_ID") or 150 + os.getpid() % 40)
    runs = {(s, p): [] for s in SUBSCRIBERS for p in PACING}
    with tempfile.TemporaryDirectory() as work:
        for _ in range(args.rounds):
            for subscriber, sleep_ms in SUBSCRIBERS.items():
                for pacing, ack_ms in PACING.items():
                    record, _ = replay_to_subscriber(
                        args.bag,
                        work,
                        domain,
                        sleep_ms,
                        {"rate": 0.0, "wait_for_all_acked_ms": ack_ms},
                    )
                    received = sum(len(d) for d in record["topics"].values())
                    span = (record["last"] - record["first"]) if received > 1 else float("nan")
                    runs[subscriber, pacing].append((received / span, expected - received))
    print(
        f"bag_replay rate:=0, {Path(args.bag).name} ({expected} messages, every topic), "
        f"subscriber in another process, median of {args.rounds} round(s)"
    )
    print(
        f"{'subscriber':<22}{'pacing on: msg/s':>18}{'lost':>7}{'pacing off: msg/s':>20}"
        f"{'lost':>7}{'on/off rate':>13}"
    )
    for subscriber in SUBSCRIBERS:
        on = [statistics.median(x[i] for x in runs[subscriber, "on"]) for i in (0, 1)]
        off = [statistics.median(x[i] for x in runs[subscriber, "off"]) for i in (0, 1)]
        print(
            f"{subscriber:<22}{on[0]:>18.0f}{on[1]:>7.0f}{off[0]:>20.0f}{off[1]:>7.0f}"
            f"{on[0] / off[0]:>13.2f}"
        )
    for key, values in runs.items():
        runs_text = ", ".join(f"{r:.0f} msg/s, {n} lost" for r, n in values)
        print(f"  {key[0]}, pacing {key[1]}: {runs_text}")


if __name__ == "__main__":
    with recorded():
        main()
