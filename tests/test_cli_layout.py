"""``sma-rig layout`` and a campaign on another layout, as a user runs them: a real process, real files."""

import json

import numpy as np
import pytest

from sma_nodes.cli import PAPER_CONFIG

from .test_cli import _sma_rig

ACCELEROMETERS_ONE_ACTUATOR = """
structure: {scatter: fixed}
sensors: {channels: [[1, acceleration], [2, acceleration], [3, acceleration]]}
actuators: {dofs: [3]}
trial: {samples: 3000, trials: 3, seed: 7}
control: {cases: [open_loop]}
"""
FULL_ONE_ACTUATOR = (
    "identifiable: M, D and K in full: every DOF of 3 is sensed; 1 actuator(s) for 3 DOF "
    "(at DOF 3, collocated with sensors): the symmetry of M and K closes the solve; "
    "accelerometers read before the hold update (Hankel from the 2nd Markov parameter)"
)


def _config(tmp_path, text):
    path = tmp_path / "layout.yaml"
    path.write_text(text)
    return str(path)


NO_MASS_ASSIGNMENT = (
    "M-bar: 0 of 6 symmetric entries assignable (no actuator collocated with an acceleration "
    "sensor)"
)


@pytest.mark.parametrize(
    "text, code, lines",
    [
        (
            None,
            0,
            [
                "layout: sensors z1, z2, z3, z'1, z'2, z'3; actuators at DOF 1, 2, 3",
                "identifiable: M, D and K in full: every DOF of 3 is sensed; an actuator on every DOF",
                "K-bar: 6 of 6 symmetric entries assignable; the assigned matrix must stay "
                "positive definite",
                "D-bar: 6 of 6 symmetric entries assignable; the assigned matrix must stay "
                "positive definite",
                NO_MASS_ASSIGNMENT,
            ],
        ),
        (
            ACCELEROMETERS_ONE_ACTUATOR,
            0,
            [
                "layout: sensors z''1, z''2, z''3; actuators at DOF 3",
                FULL_ONE_ACTUATOR,
                "K-bar: 0 of 6 symmetric entries assignable (no actuator collocated with a "
                "displacement sensor)",
                "D-bar: 0 of 6 symmetric entries assignable (no actuator collocated with a "
                "velocity sensor)",
                # the masses are uncoupled: no Schur bound beyond M33 itself
                "M-bar: 1 of 6 symmetric entries assignable, M33 > 0 kg for a positive-definite "
                "loop",
            ],
        ),
        (
            "actuators: {dofs: [3]}\ncontrol: {cases: [open_loop]}\n",
            0,
            [
                "layout: sensors z1, z2, z3, z'1, z'2, z'3; actuators at DOF 3",
                "identifiable: M, D and K in full: every DOF of 3 is sensed; 1 actuator(s) for 3 "
                "DOF (at DOF 3, collocated with sensors): the symmetry of M and K closes the solve",
                # K33 - [0 -10] [[20 -10] [-10 20]]^-1 [0 -10]^T = K33 - 20/3 > 0; D = 0.05 K
                "K-bar: 1 of 6 symmetric entries assignable, K33 > 6.67 N/m for a positive-definite "
                "loop",
                "D-bar: 1 of 6 symmetric entries assignable, D33 > 0.333 N s/m for a "
                "positive-definite loop",
                NO_MASS_ASSIGNMENT,
            ],
        ),
        (
            "sensors: {channels: [[1, displacement], [3, displacement], [3, acceleration]]}\n",
            2,
            [
                "layout: sensors z1, z3, z''3; actuators at DOF 1, 2, 3",
                "identifiable: only modal data (frequencies, damping, shapes at the sensed DOFs): "
                "DOF 2 carries no sensor: the mode shapes are known at DOF 1, 3 only",
                # DOF 2 is not in the block: its coupling 10^2 / 20 on every entry of it
                "K-bar: 3 of 6 symmetric entries assignable (K11, K13, K33), a positive-definite "
                "loop while their block minus [5 5; 5 5] N/m is positive definite",
                "D-bar: 0 of 6 symmetric entries assignable (no actuator collocated with a "
                "velocity sensor)",
                "M-bar: 1 of 6 symmetric entries assignable, M33 > 0 kg for a positive-definite "
                "loop",
            ],
        ),
    ],
)
def test_layout_says_what_the_config_identifies(tmp_path, repo_root, text, code, lines):
    config = str(repo_root / PAPER_CONFIG) if text is None else _config(tmp_path, text)
    run = _sma_rig("layout", "--config", config, cwd=tmp_path)
    assert run.returncode == code, run.stderr
    assert run.stdout.splitlines() == lines


def test_a_layout_that_identifies_nothing_is_one_line_and_exit_2(tmp_path):
    config = _config(tmp_path, "sensors: {channels: [[3, acceleration]]}\n")
    run = _sma_rig("layout", "--config", config, cwd=tmp_path)
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.strip().splitlines() == [
        f"sma-rig: error: {config}: identification.validation_orders: 16 exceeds the highest "
        "order observer order 10 can identify with 1 outputs (10): the layout identifies nothing"
    ]


def test_a_campaign_on_another_layout_states_it_first_and_identifies_its_truth(tmp_path):
    config = _config(tmp_path, ACCELEROMETERS_ONE_ACTUATOR)
    out = tmp_path / "out"
    run = _sma_rig("campaign", "--config", config, "--out", str(out), "--jobs", "1", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stderr.splitlines()[:2] == [
        "layout: sensors z''1, z''2, z''3; actuators at DOF 3",
        FULL_ONE_ACTUATOR,
    ]
    document = json.loads((out / "results.json").read_text())
    assert document["layout"] == {
        "channels": [[1, "acceleration"], [2, "acceleration"], [3, "acceleration"]],
        "actuators": [3],
        "identifiable": "full",
        "statement": FULL_ONE_ACTUATOR,
    }
    healthy = document["cases"]["open_loop"]["healthy"]
    # a fixed structure: every trial's true K is the nominal chain's
    np.testing.assert_allclose(healthy["K_diag_true"], [[20.0, 20.0, 10.0]] * 3, rtol=1e-12)
    np.testing.assert_allclose(healthy["K_diag"], healthy["K_diag_true"], rtol=5e-3)


@pytest.mark.parametrize(
    "extra, args, message",
    [
        (
            "",
            (),
            "sma-rig: error: control.cases: full_state feeds back displacement and velocity on "
            "every mass; on this layout use open_loop, every_channel or displacement_channels",
        ),
        (
            "control: {cases: [open_loop, position]}\n",
            ("--graph",),
            "sma-rig: error: control.cases: position feeds back displacement and velocity on "
            "every mass; on this layout use open_loop, every_channel or displacement_channels",
        ),
        (
            "control: {cases: [open_loop]}\nactuators: {dofs: [2]}\n"
            "sensors: {channels: [[1, acceleration], [3, acceleration]]}\n"
            "identification: {observer_order: 10}\n",
            (),
            "sma-rig: error: sensors.channels: identifiable: only modal data",
        ),
    ],
)
def test_a_campaign_its_layout_cannot_run_is_refused_before_any_work(
    tmp_path, extra, args, message
):
    base = "sensors: {channels: [[1, acceleration], [2, acceleration], [3, acceleration]]}\n"
    text = extra if "sensors:" in extra else base + extra
    out = tmp_path / "out"
    run = _sma_rig(
        "campaign", "--config", _config(tmp_path, text), "--out", str(out), *args, cwd=tmp_path
    )
    assert run.returncode == 2
    assert len(run.stderr.strip().splitlines()) == 1 and run.stderr.startswith(message)
    assert not out.exists()


def test_bags_are_not_identified_with_another_layout(tmp_path, repo_root):
    config = _config(tmp_path, ACCELEROMETERS_ONE_ACTUATOR)
    bag = repo_root / "bags"
    run = _sma_rig(
        "identify", str(bag), "--config", config, "--out", str(tmp_path / "o"), cwd=tmp_path
    )
    assert run.returncode == 2
    assert run.stderr.splitlines() == [
        f"sma-rig: error: {config}: sensors.channels: a bag's trials are identified with the "
        "layout their announcements declare; give a config without sensors.channels and "
        "actuators.dofs"
    ]
