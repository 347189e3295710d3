"""The Foxglove / Lichtblick layout for the rigs that run: what a person reads at a glance.

:func:`layout` builds it for a list of rig ids; ``docs/foxglove/sma_rig.json``
is ``layout([DEFAULT_RIG])`` (tests/test_layout.py keeps the two equal), and
``sma-rig campaign --graph --view`` writes the one of its own rigs.

- Per rig, two plots: the masses' displacements and the actuator commands,
  each series in a colour of its own (:data:`SERIES_COLOURS`), the legend
  beside the plot, never over the traces; a rig with accelerometers has a third, the
  accelerations z'' of ``/rig/accelerations`` (``docs/foxglove/sma_rig_accelerometers.json`` is
  ``layout([DEFAULT_RIG], accelerations=True)``). A mass without such a sensor has no point in
  its series (the message holds NaN there).
- Three tables, each fed by a user script of the layout (the app compiles and
  runs it in the browser; it reads only rig topics, as a bag records them too):
  the trial each rig runs (label, population, trial index, state), the
  damage report of every rig (every stiffness element with its verdict), and
  the last identified M, D and K as matrices, side by side.
"""

import json

from sma_msgs_py import topics

__all__ = [
    "layout",
    "layout_text",
    "SERIES_COLOURS",
    "SCRIPT_TOPICS",
    "SHIPPED",
    "SHIPPED_ACCELEROMETERS",
]

#: Where the one-rig layout is shipped, relative to the repository.
SHIPPED = "docs/foxglove/sma_rig.json"
#: Where the one-rig layout of a rig with accelerometers is shipped.
SHIPPED_ACCELEROMETERS = "docs/foxglove/sma_rig_accelerometers.json"
#: The colour of mass i's series (i from 0) in both plots of a rig.
SERIES_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")
#: The topic each user script publishes (the viewer's own, never ROS's); a table panel shows it
#: under this name.
SCRIPT_TOPICS = {
    "trials": "/studio_script/trial_now",
    "damage": "/studio_script/damage_report",
    "identified": "/studio_script/identified_M_D_K",
}
_TABLE_CHROME = 4  # a table's title, header and page bar, in rows
_LEGEND_WIDTH = 96  # px left of each plot: the series' short labels

# Each script takes ``inputs`` (substituted per layout) and keeps the latest message of each.
_SCRIPT_HEAD = """\
export const inputs = {inputs};
export const output = "{output}";
// the topic's rig: "/rig1/trial" -> "rig1"
function rigOf(topic: string): string {{
  return topic.split("/")[1];
}}
function valuesOf(status: any): {{ [key: string]: string }} {{
  const values: {{ [key: string]: string }} = {{}};
  for (const kv of status.values) {{
    values[kv.key] = kv.value;
  }}
  return values;
}}
"""

_TRIALS_SCRIPT = """\
// The trial each rig runs now, from its trial announcements.
type Trial = { rig: string; label: string; population: string; trial: string; samples: string; state: string };
type Output = { rigs: Trial[] };
const latest: { [rig: string]: Trial } = {};

export default function script(event: any): Output {
  for (const status of event.message.status) {
    const v = valuesOf(status);
    latest[rigOf(event.topic)] = {
      rig: rigOf(event.topic),
      label: v["label"],
      population: v["population"],
      trial: v["index"],
      samples: v["samples"],
      state: status.message,
    };
  }
  return { rigs: inputs.map(rigOf).filter((rig) => rig in latest).map((rig) => latest[rig]) };
}
"""

_DAMAGE_SCRIPT = """\
// Every rig's last damage report: one row per stiffness element.
type Element = { rig: string; element: string; verdict: string; T: string; p: string; populations: string };
type Output = { elements: Element[] };
const latest: { [rig: string]: Element[] } = {};

export default function script(event: any): Output {
  latest[rigOf(event.topic)] = event.message.status.map((status: any) => {
    const v = valuesOf(status);
    return {
      rig: rigOf(event.topic),
      element: status.name.slice(status.name.lastIndexOf("/") + 1),
      verdict: v["verdict"],
      T: Number(v["T"]).toFixed(2),
      p: Number(v["p"]).toPrecision(3),
      populations: status.hardware_id,
    };
  });
  let elements: Element[] = [];
  for (const rig of inputs.map(rigOf)) {
    elements = elements.concat(latest[rig] ?? []);
  }
  return { elements };
}
"""

# the matrices' numbers right-aligned in figure spaces, which HTML does not collapse
_IDENTIFIED_SCRIPT = """\
// The last identified M, D, K (Float64MultiArray [identified/<trial>/<label>:M,D,K, rows, cols]).
type Row = { "M (kg)": string; "D (N s/m)": string; "K (N/m)": string; from: string };
type Output = { rows: Row[] };
const FIGURE_SPACE = "\\u2007";

function cell(value: number): string {
  const shown = Math.abs(value) < 0.005 ? 0 : value; // 0.00, never -0.00
  return shown.toFixed(2).padStart(6, FIGURE_SPACE);
}

export default function script(event: any): Output {
  const dims = event.message.layout.dim;
  const [label, names] = dims[0].label.split(":");
  const count = dims[0].size, rows = dims[1].size, cols = dims[2].size;
  const data: number[] = Array.from(event.message.data);
  const matrix = (name: string, row: number): string => {
    const start = (names.split(",").indexOf(name) * rows + row) * cols;
    return data.slice(start, start + cols).map(cell).join(" ");
  };
  // identified/trial/<trial id>/<population label>
  const source = `${rigOf(event.topic)} ${label.split("/").slice(3).join("/")}`;
  const out: Row[] = [];
  for (let row = 0; row < rows && count === 3; row++) {
    out.push({
      "M (kg)": matrix("M", row),
      "D (N s/m)": matrix("D", row),
      "K (N/m)": matrix("K", row),
      from: row === 0 ? source : "",
    });
  }
  return { rows: out };
}
"""


def _script(name: str, body: str, inputs: list) -> dict:
    head = _SCRIPT_HEAD.format(inputs=json.dumps(inputs), output=SCRIPT_TOPICS[name])
    return {"name": f"sma_rig {name}", "sourceCode": head + body}


def _title(title: str) -> dict:
    """A panel's title, under the key of each app (Foxglove's, then Lichtblick's)."""
    return {"foxglovePanelTitle": title, "lichtblickPanelTitle": title}


def _plot(title: str, paths: list) -> dict:
    return {
        **_title(title),
        "paths": paths,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "left",
        "showPlotValuesInLegend": False,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": _LEGEND_WIDTH,
    }


def _series(topic: str, field: str, symbol: str, dofs: int) -> list:
    return [
        {
            "value": f"{topic}.{field}[{i}]",
            "enabled": True,
            "timestampMethod": "headerStamp",
            "label": f"{symbol}{i + 1}",
            "color": SERIES_COLOURS[i % len(SERIES_COLOURS)],
        }
        for i in range(dofs)
    ]


def _split(direction: str, panels: list, shares: list | None = None):
    """Panels side by side (``row``) or stacked (``column``); ``shares``: their sizes in %."""
    shares = shares or [100 / len(panels)] * len(panels)
    if len(panels) == 1:
        return panels[0]
    return {
        "direction": direction,
        "first": panels[0],
        "second": _split(direction, panels[1:], [s * 100 / (100 - shares[0]) for s in shares[1:]]),
        "splitPercentage": round(shares[0], 1),
    }


def layout(rigs: list, dofs: int = 3, accelerations: bool = False) -> dict:
    """The layout for the rigs ``rigs`` of ``dofs`` masses each.

    Parameters
    ----------
    rigs : list of str
        Rig ids as the campaign runs them (``["rig"]``, ``["rig1", "rig2"]``).
    dofs : int
        Masses per rig: one series per mass in each plot.
    accelerations : bool
        Whether the rigs have accelerometers: a plot of their readings per rig.

    Returns
    -------
    dict
        The layout as the app exports it: ``configById``, ``userNodes``, ``layout``.
    """
    panels = {}
    plot_rows = []
    for rig in rigs:
        sensors, commands = topics.in_rig(topics.SENSORS, rig), topics.in_rig(topics.ACTUATOR, rig)
        shown = f"Plot!{rig}_displacement", f"Plot!{rig}_command"
        panels[shown[0]] = _plot(
            f"/{rig} displacement z (m)", _series(sensors, "position", "z", dofs)
        )
        panels[shown[1]] = _plot(
            f"/{rig} actuator command u (N)", _series(commands, "effort", "u", dofs)
        )
        if accelerations:
            shown = (shown[0], f"Plot!{rig}_acceleration", shown[1])
            panels[shown[1]] = _plot(
                f"/{rig} acceleration z'' (m/s^2)",
                _series(
                    topics.in_rig(topics.ACCELERATIONS, rig), "points[0].accelerations", "z''", dofs
                ),
            )
        plot_rows.append(_split("row", list(shown)))
    tables = {
        "trials": ("Table!trials", "trial now (each rig)", "rigs", topics.TRIAL, _TRIALS_SCRIPT),
        "damage": (
            "Table!damage",
            "damage report (each stiffness element)",
            "elements",
            topics.DAMAGE_REPORT,
            _DAMAGE_SCRIPT,
        ),
        "identified": (
            "Table!identified",
            "identified M, D, K",
            "rows",
            topics.IDENTIFIED,
            _IDENTIFIED_SCRIPT,
        ),
    }
    scripts = {}
    for name, (panel, title, field, topic, body) in tables.items():
        panels[panel] = {**_title(title), "topicPath": f"{SCRIPT_TOPICS[name]}.{field}"}
        scripts[f"sma_rig_{name}"] = _script(name, body, [topics.in_rig(topic, r) for r in rigs])
    # a row of trials per rig, one of damage per element of every rig, three of matrices
    weights = [_TABLE_CHROME + len(rigs), _TABLE_CHROME + dofs * len(rigs), _TABLE_CHROME + dofs]
    right = _split(
        "column", [entry[0] for entry in tables.values()], [100 * w / sum(weights) for w in weights]
    )
    return {
        "configById": panels,
        "globalVariables": {},
        "userNodes": scripts,
        "playbackConfig": {"speed": 1},
        "layout": {
            "direction": "row",
            "first": _split("column", plot_rows),
            "second": right,
            "splitPercentage": 55,
        },
    }


def layout_text(rigs: list, dofs: int = 3, accelerations: bool = False) -> str:
    """:func:`layout` as the JSON file the app imports."""
    return json.dumps(layout(rigs, dofs, accelerations), indent=2) + "\n"
