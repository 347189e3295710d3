"""The Foxglove / Lichtblick layout: every panel placed, every path a rig field, one per rig count.

docs/foxglove/sma_rig.json is the one-rig layout as the product builds it
(sma_nodes.nodes.live_view_layout); tests/graph/test_viewer_browser.py opens
a campaign's own layout in the real app.
"""

import json
import re

import pytest

from sma_msgs_py import topics
from sma_nodes.bag.reader import message_class
from sma_nodes.nodes.live_view_layout import SHIPPED, SHIPPED_ACCELEROMETERS, layout, layout_text

_PATH = re.compile(r"(/[\w/]+?)((?:\.\w+(?:\[\d+\])?)*)\Z")
_RIG_SETS = [[topics.DEFAULT_RIG], ["rig1"], ["rig1", "rig2", "rig3"]]


def _placed(node) -> list:
    if isinstance(node, str):
        return [node]
    return _placed(node["first"]) + _placed(node["second"])


def _walk(type_name: str, fields: str) -> None:
    """Fail unless ``fields`` (``.status[0].message``) are fields of ``type_name``."""
    cls = message_class(type_name)
    for name in re.findall(r"\.(\w+)", fields):
        kinds = cls.get_fields_and_field_types()
        assert name in kinds, f"{type_name} has no field {name}"
        kind = re.sub(r"^sequence<(.+)>$", r"\1", kinds[name])
        if "/" in kind:
            package, base = kind.split("/")
            cls = message_class(f"{package}/msg/{base}")
            type_name = kind


def _rig_field(path: str) -> None:
    """Fail unless ``path`` names a field of a served rig topic."""
    match = _PATH.match(path)
    assert match, path
    topic, fields = match.groups()
    type_name = topics.TOPIC_TYPES[topics.default_name(topic)]
    assert topics.viewer_topic(topic, type_name), path
    _walk(type_name, fields)


def _script_exports(source: str) -> tuple:
    inputs = json.loads(re.search(r"^export const inputs = (\[.*\]);$", source, re.M).group(1))
    output = re.search(r'^export const output = "(/studio_script/\w+)";$', source, re.M).group(1)
    returned = re.search(r"^type Output = \{ (\w+): \w+\[\] \};$", source, re.M).group(1)
    return inputs, output, returned


def test_the_shipped_layout_is_the_one_rig_layout_the_product_builds(repo_root):
    assert (repo_root / SHIPPED).read_text() == layout_text([topics.DEFAULT_RIG]), (
        "regenerate it: python -c 'from sma_nodes.nodes.live_view_layout import layout_text; "
        f'print(layout_text(["rig"]), end="")\' > {SHIPPED}'
    )


@pytest.mark.parametrize("rigs", _RIG_SETS, ids=lambda rigs: f"{len(rigs)} rigs")
def test_every_panel_is_placed_once(rigs):
    built = layout(rigs)
    assert sorted(_placed(built["layout"])) == sorted(built["configById"])


@pytest.mark.parametrize("rigs", _RIG_SETS, ids=lambda rigs: f"{len(rigs)} rigs")
def test_the_plots_show_every_mass_of_each_rig_that_runs_and_no_other(rigs):
    built = layout(rigs, dofs=3)
    plots = {k: v for k, v in built["configById"].items() if k.startswith("Plot!")}
    assert len(plots) == 2 * len(rigs)
    shown = set()
    for config in plots.values():
        assert config["legendDisplay"] != "floating"  # a floating legend covers the traces
        for path in config["paths"]:
            _rig_field(path["value"])
            shown.add(path["value"])
    expected = {
        f"{topics.in_rig(topic, rig)}.{field}[{i}]"
        for rig in rigs
        for topic, field in ((topics.SENSORS, "position"), (topics.ACTUATOR, "effort"))
        for i in range(3)
    }
    assert shown == expected


@pytest.mark.parametrize("rigs", _RIG_SETS, ids=lambda rigs: f"{len(rigs)} rigs")
def test_each_table_shows_a_script_of_the_layout_fed_by_every_rig(rigs):
    built = layout(rigs)
    tables = {k: v for k, v in built["configById"].items() if k.startswith("Table!")}
    assert sorted(tables) == ["Table!damage", "Table!identified", "Table!trials"]
    exports = {}
    for script in built["userNodes"].values():
        inputs, output, returned = _script_exports(script["sourceCode"])
        exports[f"{output}.{returned}"] = inputs
    for name, topic in (
        ("Table!trials", topics.TRIAL),
        ("Table!damage", topics.DAMAGE_REPORT),
        ("Table!identified", topics.IDENTIFIED),
    ):
        inputs = exports[tables[name]["topicPath"]]
        assert inputs == [topics.in_rig(topic, rig) for rig in rigs], name
        for path in inputs:
            _rig_field(path)


def test_the_shipped_accelerometer_layout_is_the_one_the_product_builds(repo_root):
    assert (repo_root / SHIPPED_ACCELEROMETERS).read_text() == layout_text(
        [topics.DEFAULT_RIG], accelerations=True
    ), (
        "regenerate it: python -c 'from sma_nodes.nodes.live_view_layout import layout_text; "
        f'print(layout_text(["rig"], accelerations=True), end="")\' > {SHIPPED_ACCELEROMETERS}'
    )


@pytest.mark.parametrize("rigs", _RIG_SETS, ids=lambda rigs: f"{len(rigs)} rigs")
def test_a_rig_with_accelerometers_has_a_plot_of_every_mass_s_acceleration(rigs):
    built = layout(rigs, dofs=3, accelerations=True)
    assert sorted(_placed(built["layout"])) == sorted(built["configById"])
    plots = {k: v for k, v in built["configById"].items() if k.startswith("Plot!")}
    assert len(plots) == 3 * len(rigs)
    shown = set()
    for config in plots.values():
        for path in config["paths"]:
            _rig_field(path["value"])  # /rig/accelerations.points[0].accelerations[i] is a field
            shown.add(path["value"])
    assert {
        f"{topics.in_rig(topics.ACCELERATIONS, rig)}.points[0].accelerations[{i}]"
        for rig in rigs
        for i in range(3)
    } <= shown
