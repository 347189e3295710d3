"""Record the sample bags shipped in ``bags/`` (``make bags``).

    python -m sma_nodes.campaign.sample_bags --out bags

Runs the rig's three nodes in one process, recording with the identifier:
the ``design`` population (healthy, open loop), then the full-state SMA gain
designed from it, then a healthy and a damaged (1 % loss of spring 3)
full-state closed-loop population, each of ``--trials`` trials of
``--samples`` samples, seed 2004. Last it re-identifies the bags offline and
stores the result as ``expected_results.json``, which a test checks.
"""

import argparse
import json
import shutil
import sys
from pathlib import Path

from sma_msgs_py import labels, topics

from ..core.support.environment import numerics_environment
from ..identifier.offline import identify_bags
from ..nodes.identifier_node import Identifier
from ..nodes.plant_simulator import PlantSimulator
from ..nodes.rig_client import InProcessGraph, RigClient, wait_until
from ..nodes.sma_controller import SmaController

__all__ = ["CAMPAIGN", "record_samples", "main"]

CAMPAIGN = "samples"


def _trigger(client, service: str):
    """Call the Trigger ``service``; a refusal raises RuntimeError with its message."""
    response = client.call(service)
    if not response.success:
        raise RuntimeError(response.message)


def _set_parameters(client, node_name: str, **values):
    """Set parameters of ``node_name``; a refusal raises RuntimeError with its reason."""
    result = client.set_remote(node_name, **values)
    if not result.successful:
        raise RuntimeError(result.reason)


def _population(client, plant, identifier, label, population, trials, damage):
    _set_parameters(
        client,
        "plant_simulator",
        label=label,
        population=population,
        trial_index=0,
        **{"damage.fraction": damage},
    )
    for trial in range(trials):
        _trigger(client, topics.NEW_TRIAL)
        wait_until(
            lambda trial=trial: len(identifier.populations.get(label, [])) == trial + 1,
            120,
            f"{label} trial {trial} identified",
        )
        print(f"  {label}: trial {trial + 1}/{trials} recorded", file=sys.stderr)


def record_samples(out: Path, samples: int = 2000, trials: int = 3) -> dict:
    """Record the sample bags into ``out`` (replacing earlier ones); returns the expected results."""
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob(f"{CAMPAIGN}__*"):
        shutil.rmtree(old)
    common = {"trial.samples": samples, "trial.seed": 2004}
    graph = InProcessGraph()
    # a /clock message per sample, so that a replay's sim time steps with every sample
    plant = graph.add(PlantSimulator, {**common, "clock_every": 1})
    controller = graph.add(SmaController, common)
    identifier = graph.add(Identifier, {"record_dir": str(out), "campaign": CAMPAIGN})
    client = graph.add(RigClient)
    graph.start()
    try:
        _population(client, plant, identifier, "design", "design", trials, 0.0)
        _trigger(client, topics.DESIGN_GAIN)
        wait_until(
            lambda: controller.designed_mode == "full_state",
            30,
            "the controller to receive the gain",
        )
        _set_parameters(client, "sma_controller", mode="full_state", gain_source="topic")
        for population, damage in (("healthy", 0.0), ("damaged", 0.01)):
            label = labels.population_label("full_state", population)
            _population(client, plant, identifier, label, population, trials, damage)
    finally:
        graph.close()
    expected = identify_bags([out])
    expected["bags"] = sorted(Path(p).name for p in expected["bags"])
    # where these numbers were made: another CPU or BLAS matches them only to the documented bounds
    expected["made_with"] = numerics_environment()
    (out / "expected_results.json").write_text(json.dumps(expected, indent=1, allow_nan=False))
    return expected


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bags")
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--trials", type=int, default=3)
    args = parser.parse_args(argv)
    expected = record_samples(Path(args.out), args.samples, args.trials)
    print(
        f"recorded {', '.join(expected['bags'])} into {args.out}; T (full state) = "
        f"{expected['cases']['full_state'].get('T')}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
