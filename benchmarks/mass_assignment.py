"""Mass assignment as identified from trials, beside the exact sampled loop (prints, asserts nothing).

    .venv/bin/python benchmarks/mass_assignment.py [--trials 10] [--samples 4000] [--jobs 2]

For each layout and target of docs/sensor_layouts.md ("Mass assignment, identified from
trials"), the every_channel gain is designed for the exact sampled loop of the paper's chain
(no scatter, so every trial has the same truth), and ``--trials`` healthy closed-loop trials
are simulated with the paper's 0.5 % noise and identified. Per assigned matrix it prints the
target's diagonal on the assigned DOFs, the exact sampled loop's (the displacements' view,
what the design assigns), what a perfect identifier finds through the layout's own sensors
(:func:`~sma_nodes.core.control.layout_loops.sensed_structure`), and the identified trials'
mean and spread; then the largest relative error of the identified M, D and K against the
sensed truth.
"""

import argparse
import time

import numpy as np

from sma_nodes.core.control.layout_design import design_layout_gain
from sma_nodes.core.control.layout_loops import sensed_structure
from sma_nodes.core.experiment.config import CampaignConfig
from sma_nodes.core.experiment.offline_campaign import run_population_trial, worker_pool
from sma_nodes.core.experiment.trial_setup import noise_levels, nominal_structure

ACCELEROMETERS = [[d, "acceleration"] for d in (1, 2, 3)]
EVERY_KIND = [[d, kind] for kind in ("displacement", "velocity", "acceleration") for d in (1, 2, 3)]
TIP_KINDS = [[1, "displacement"], [2, "displacement"], [3, "displacement"], [3, "velocity"]]
#: (layout, channels, actuators, stiffness fraction, mass factor)
CASES = [
    ("z'' on every mass; actuator at 3", ACCELEROMETERS, [3], 1.0, 2.0),
    ("z'' on every mass; 3 actuators", ACCELEROMETERS, None, 1.0, 2.0),
    ("z'' on every mass; 3 actuators", ACCELEROMETERS, None, 1.0, 0.5),
    ("z1, z2, z3, z'3, z''3; actuator at 3", TIP_KINDS + [[3, "acceleration"]], [3], 0.8, 1.1),
    ("z, z', z'' on every mass; 3 actuators", EVERY_KIND, None, 0.8, 2.0),
    ("z, z', z'' on every mass; 3 actuators", EVERY_KIND, None, 0.8, 0.5),
]


def _config(channels, actuators, fraction, mass_factor, samples, trials):
    return CampaignConfig().replace(
        structure={"stiffness_std": 0.0},
        sensors={"channels": channels},
        actuators={"dofs": actuators},
        trial={"samples": samples, "trials": trials},
        control={
            "cases": ["every_channel"],
            "target_stiffness_fraction": fraction,
            "target_mass_factor": mass_factor,
        },
    )


def _diagonal(matrix, dofs):
    return " ".join(f"{matrix[d - 1, d - 1]:.3f}" for d in dofs)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--samples", type=int, default=4000)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    pool = worker_pool(args.jobs)
    print(
        "| layout | matrix (DOFs) | target | exact loop | sensed truth | identified, mean (std) "
        "| identified vs sensed, max rel. M / D / K |"
    )
    print("|---|---|---|---|---|---|---|")
    try:
        for name, channels, actuators, fraction, factor in CASES:
            start = time.perf_counter()
            config = _config(channels, actuators, fraction, factor, args.samples, args.trials)
            model = nominal_structure(config)
            design = design_layout_gain(
                model, config.dt, config.layout, "every_channel", fraction, mass_factor=factor
            )
            gain = design.controller_gain
            sensed = sensed_structure(model, config.dt, config.layout, "every_channel", gain)
            noise = noise_levels(config, "every_channel", gain)
            trial_args = [
                (config, "every_channel", gain, "healthy", i, noise) for i in range(args.trials)
            ]
            results = (
                [pool.submit(run_population_trial, *a).result() for a in trial_args]
                if pool
                else [run_population_trial(*a) for a in trial_args]
            )
            good = [r for r in results if r.ok]
            errors = [
                max(
                    float(
                        np.abs(getattr(r, m) - getattr(sensed, m)).max()
                        / np.abs(getattr(sensed, m)).max()
                    )
                    for r in good
                )
                for m in ("M", "D", "K")
            ]
            for matrix, block in design.blocks.items():
                dofs = block.dofs
                identified = np.array([np.diag(getattr(r, matrix)) for r in good])
                mean, std = identified.mean(axis=0), identified.std(axis=0, ddof=1)
                target = np.diag(design.targets[matrix])
                print(
                    f"| {name} | {matrix}-bar ({', '.join(map(str, dofs))}) "
                    f"| {' '.join(f'{t:.3f}' for t in target)} "
                    f"| {_diagonal(getattr(design.achieved, matrix), dofs)} "
                    f"| {_diagonal(getattr(sensed, matrix), dofs)} "
                    f"| {' '.join(f'{mean[d - 1]:.3f} ({std[d - 1]:.3f})' for d in dofs)} "
                    f"| {' / '.join(f'{e:.1e}' for e in errors)} |"
                )
            print(
                f"<!-- {name}, {len(good)}/{len(results)} identified, spectral radius "
                f"{design.spectral_radius:.4f}, {time.perf_counter() - start:.1f} s -->"
            )
    finally:
        if pool:
            pool.shutdown()


if __name__ == "__main__":
    main()
