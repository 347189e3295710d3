"""Sweeps and POD studies take the layout as any other campaign key, and refuse what cannot run."""

import pytest

from sma_nodes.core.dynamics.layout import Layout
from sma_nodes.core.studies.pod import pod_from_dict
from sma_nodes.core.studies.sweep import sweep_from_dict
from sma_nodes.core.support.errors import ConfigError

ACCELEROMETERS = [[1, "acceleration"], [2, "acceleration"], [3, "acceleration"]]
OPEN_LOOP = {"control": {"cases": ["open_loop"]}, "trial": {"samples": 2000, "trials": 3}}


def test_a_sweep_over_layouts_runs_each_layout_as_its_campaign():
    sweep = sweep_from_dict(
        {
            **OPEN_LOOP,
            "sweep": {
                "grid": {"sensors.channels": [None, ACCELEROMETERS], "actuators.dofs": [None, [3]]}
            },
        }
    )
    layouts = [sweep.campaign_config(point, 0).layout for point in sweep.points]
    assert layouts[0] == Layout.every_mass(3)
    assert layouts[3] == Layout(3, tuple(map(tuple, ACCELEROMETERS)), (3,))
    assert [layout.inputs for layout in layouts] == [3, 1, 3, 1]


@pytest.mark.parametrize(
    "grid, message",
    [
        (
            {"sensors.channels": [None, ACCELEROMETERS]},
            r"s.yaml: sweep.grid: sensors.channels = \[\[1, 'acceleration'\], .*\]: "
            r"control.cases: full_state feeds back displacement and velocity on every mass",
        ),
        (
            {"sensors.channels": [[[1, "acceleration"], [2, "acceleration"], [2, "velocity"]]]},
            r"s.yaml: sweep.grid: sensors.channels = .*: sensors.channels: identifiable: only "
            r"modal data .*DOF 3 carries no sensor",
        ),
    ],
)
def test_a_sweep_point_whose_layout_cannot_run_is_refused_before_any_work(grid, message):
    data = {"sweep": {"grid": grid}}
    if len(grid["sensors.channels"]) == 1:
        data.update(OPEN_LOOP)
    with pytest.raises(ConfigError, match=message):
        sweep_from_dict(data, source="s.yaml")


def test_a_pod_study_takes_the_layout_of_its_base_config():
    layout = {"sensors": {"channels": ACCELEROMETERS}, "actuators": {"dofs": [3]}}
    pod = pod_from_dict({**OPEN_LOOP, **layout, "pod": {"fractions": [0.0, 0.01]}})
    assert pod.campaign_config(0.01, 0, ["open_loop"]).layout.actuators == (3,)
    with pytest.raises(
        ConfigError,
        match=r"p.yaml: control.cases: full_state feeds back displacement and velocity",
    ):
        pod_from_dict({**layout, "pod": {"fractions": [0.0, 0.01]}}, source="p.yaml")
