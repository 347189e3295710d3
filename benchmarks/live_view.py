"""Benchmark of what watching the rig live costs it (prints, asserts nothing).

    .venv/bin/python benchmarks/live_view.py [--samples N] [--trials N] [--rounds N]

One lockstep rig (plant, controller and identifier as processes, open loop)
runs ``--trials`` trials of ``--samples`` samples after a warm-up trial in
each of these phases, in turn, ``--rounds`` times (the machine is shared:
rounds spread its drift over every phase):

1. no ``live_view`` (the baseline);
2. ``live_view`` running, no viewer connected (it subscribes to the time topic only);
3. one viewer (the tests' websockets client, tests/graph/viewer.py) subscribed
   to every channel, ``max_rate_hz`` at its default (samples thinned by index);
4. the same with ``max_rate_hz:=0`` (every sample forwarded).

Samples/s from each trial's ``running`` to its ``complete`` announcement (the
median per phase and its ratio to the baseline's), ``live_view``'s CPU time
per rig sample (from ``/proc``) and the messages the viewer received per trial.
"""

import os
import sys
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
_REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(_REPO))  # the tests' independent Foxglove client

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402

from provenance import recorded  # noqa: E402
from recording_overhead import cpu_seconds, start_rig, timed_trial  # noqa: E402

from sma_msgs_py import topics  # noqa: E402
from sma_nodes.campaign.launcher import start_live_view  # noqa: E402
from sma_nodes.nodes.rig_client import wait_until  # noqa: E402
from tests.graph.viewer import Viewer  # noqa: E402

SERVED = [*topics.TOPIC_TYPES, topics.DIAGNOSTICS]


def phase(client, events, samples, trials, view=None, viewer=None) -> dict:
    """A warm-up trial, then ``trials`` timed ones: rates, live_view CPU/sample, viewer messages/trial."""
    timed_trial(client, events, samples)
    cpu = cpu_seconds(view.pid) if view else 0.0
    received = sum(map(len, viewer.received.values())) if viewer else 0
    rates = [timed_trial(client, events, samples) for _ in range(trials)]
    return {
        "rates": rates,
        "cpu_us": 1e6 * (cpu_seconds(view.pid) - cpu) / (samples * trials) if view else None,
        "messages": (sum(map(len, viewer.received.values())) - received) / trials
        if viewer
        else None,
    }


#: (label, live_view parameters; None: no live_view; "viewer" in them: a viewer on every channel)
PHASES = (
    ("no live_view", None),
    ("live_view, no viewer", {}),
    ("viewer on every topic, max_rate_hz 50", {"viewer": True}),
    ("viewer on every topic, max_rate_hz 0", {"viewer": True, "max_rate_hz": 0.0}),
)


def run_phase(client, events, args, env, work, parameters) -> dict:
    """One phase: its live_view and viewer (if any) started, measured, stopped."""
    if parameters is None:
        return phase(client, events, args.samples, args.trials)
    parameters = dict(parameters)
    watched = parameters.pop("viewer", False)
    view, port = start_live_view(0, env, open(work / "live_view.log", "w"), **parameters)
    viewer = None
    try:
        if watched:
            viewer = Viewer(port)
            viewer.subscribe(*SERVED)
            wait_until(
                lambda: client.count_subscribers(topics.SENSORS) >= 3,
                30,
                "live_view's sensor reader",
            )
        return phase(client, events, args.samples, args.trials, view, viewer)
    finally:
        if viewer is not None:
            viewer.close()
        view.stop()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=4000)
    parser.add_argument("--trials", type=int, default=2, help="timed trials per phase")
    parser.add_argument("--rounds", type=int, default=2, help="rounds of the phases in turn")
    args = parser.parse_args(argv)
    domain = 190 + os.getpid() % 40
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        processes, graph, client, events = start_rig(args.samples, domain, work)
        try:
            for _ in range(args.rounds):
                for label, parameters in PHASES:
                    results.setdefault(label, []).append(
                        run_phase(client, events, args, env, work, parameters)
                    )
        finally:
            for p in processes:
                p.stop()
            graph.close()
    baseline = statistics.median(r for run in results[PHASES[0][0]] for r in run["rates"])
    print(
        f"lockstep rig, 3 processes, open loop; {args.rounds} rounds of the phases in turn, "
        f"each {args.trials} trials x {args.samples} samples after a warm-up trial"
    )
    for label, runs in results.items():
        rates = [r for run in runs for r in run["rates"]]
        rate = statistics.median(rates)
        extra = ""
        if runs[0]["cpu_us"] is not None:
            extra += f"; live_view CPU {statistics.mean(r['cpu_us'] for r in runs):.0f} us/sample"
        if runs[0]["messages"] is not None:
            extra += f"; viewer got {statistics.mean(r['messages'] for r in runs):.0f} msgs/trial"
        print(
            f"  {label:<38} median {rate:5.0f} samples/s, {rate / baseline:.2f} of the first "
            f"(trials {min(rates):.0f}..{max(rates):.0f}){extra}"
        )


if __name__ == "__main__":
    with recorded():
        main()
