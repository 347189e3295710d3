"""Realtime sensor-period jitter with the rig on one host and split over two (prints, asserts nothing).

    .venv/bin/python benchmarks/realtime_hosts.py [--samples N]

Needs root: the hosts are network namespaces on one switch (``tests/graph/hosts.py``), with
multicast discovery and UDPv4 only. In both placements the plant runs in ``mode:=realtime``
(5 Hz wall clock) and a probe next to the controller and the identifier records the arrival
wall time of every sensor sample:

- ``one host``: plant, controller, identifier and probe on host 0;
- ``two hosts``: the plant on host 0; controller, identifier and probe on host 1.

It prints, side by side, the median sensor period and the median, p99 and largest
``|period - 200 ms|``, and the plant's missed command deadlines.
"""

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(_REPO))

import numpy as np  # noqa: E402
from provenance import recorded  # noqa: E402

from sma_nodes.campaign.launcher import node_command, write_params_file  # noqa: E402
from tests.graph.hosts import TestHosts, discovery_env  # noqa: E402

PARAMS = _REPO / "sma_nodes" / "sma_nodes" / "config" / "paper_params.yaml"


def probe_main(samples: int) -> None:
    """On the probe's host: start a realtime trial, time its sensor samples, print JSON."""
    from sensor_msgs.msg import JointState

    from sma_msgs_py import topics
    from sma_nodes.nodes.rig_client import InProcessGraph, RigClient, wait_until

    graph = InProcessGraph(int(os.environ["ROS_DOMAIN_ID"]))
    client = graph.add(RigClient, name="jitter_probe")
    arrivals = []
    client.create_subscription(
        JointState, topics.SENSORS, lambda _: arrivals.append(time.monotonic()), topics.STREAM_QOS
    )
    graph.start()
    try:
        wanted = {
            "plant_simulator": {"sensors": 3, "trial": 1},
            "sma_controller": {"commands": 1},
            "identifier": {},
        }
        client.wait_connected(wanted, 60)
        result = client.set_remote("plant_simulator", mode="realtime", **{"trial.samples": samples})
        if not result.successful:
            raise SystemExit(f"the plant refused the trial: {result.reason}")
        assert client.call(topics.NEW_TRIAL).success
        wait_until(
            lambda: len(arrivals) >= samples, samples * 0.2 + 30, f"{samples} realtime samples"
        )
        wait_until(
            lambda: "missed_deadlines" in client.heard.get("rig/plant_simulator", (0, {}))[1],
            5,
            "a heartbeat",
        )
        missed = int(client.heard["rig/plant_simulator"][1]["missed_deadlines"])
    finally:
        graph.close()
    print(json.dumps({"arrivals": arrivals, "missed_deadlines": missed}))


def run_placement(hosts_of, samples, workdir):
    """``hosts_of``: node name -> host index (the probe runs with the controller)."""
    with TestHosts(2) as hosts:
        env = {**os.environ, "ROS_DOMAIN_ID": "7", **discovery_env("default")}
        env.pop("ROS_LOCALHOST_ONLY", None)
        own = write_params_file(
            workdir / "own.yaml", per_node={"identifier": {"results_dir": str(workdir / "store")}}
        )
        for name, host in hosts_of.items():
            log = open(workdir / f"{name}.log", "w")
            hosts.popen(
                host,
                node_command(name, (PARAMS, own)),
                env=env,
                stdout=log,
                stderr=log,
            )
        probe = hosts.popen(
            hosts_of["sma_controller"],
            [sys.executable, __file__, "--probe", str(samples)],
            env=env,
            stdout=-1,
            stderr=open(workdir / "probe.log", "w"),
            text=True,
        )
        out, _ = probe.communicate(timeout=samples * 0.2 + 120)
        if probe.returncode != 0:
            raise SystemExit("probe failed:\n" + (workdir / "probe.log").read_text()[-3000:])
        result = json.loads(out.strip().splitlines()[-1])
    periods = np.diff(result["arrivals"])
    deviation = np.abs(periods - 0.2) * 1e3
    return {
        "median_period_ms": np.median(periods) * 1e3,
        "p50": np.median(deviation),
        "p99": np.percentile(deviation, 99),
        "max": deviation.max(),
        "missed": result["missed_deadlines"],
        "samples": len(result["arrivals"]),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--samples",
        type=int,
        default=200,
        help="realtime samples per placement, at least 136 (5 per second)",
    )
    parser.add_argument("--probe", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.probe:
        return probe_main(args.probe)
    placements = {
        "one host": {"plant_simulator": 0, "sma_controller": 0, "identifier": 0},
        "two hosts": {"plant_simulator": 0, "sma_controller": 1, "identifier": 1},
    }
    rows = {}
    for label, hosts_of in placements.items():
        with tempfile.TemporaryDirectory() as workdir:
            rows[label] = run_placement(hosts_of, args.samples, Path(workdir))
    print(
        f"realtime 5 Hz, {args.samples} samples per placement, multicast discovery, UDPv4 (network namespaces)"
    )
    print(
        f"{'placement':<10} {'samples':>7} {'median period':>14} {'|dev| p50':>10} {'p99':>8} {'max':>8} {'missed':>7}"
    )
    for label, r in rows.items():
        print(
            f"{label:<10} {r['samples']:>7} {r['median_period_ms']:>11.2f} ms {r['p50']:>7.2f} ms {r['p99']:>5.2f} ms "
            f"{r['max']:>5.2f} ms {r['missed']:>7}"
        )


if __name__ == "__main__":
    if "--probe" in sys.argv:  # the probe's stdout is the JSON its parent reads
        sys.exit(main())
    with recorded():
        code = main()
    sys.exit(code)
