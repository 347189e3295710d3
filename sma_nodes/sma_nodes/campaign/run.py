"""Running a campaign to its results: the one path of ``sma-rig campaign`` and the ``campaign`` node.

:func:`run_and_report` runs the campaign (offline, or through the node
graph), writes ``results.json`` and the report and prints the table;
:func:`guarded` turns a user mistake into one line and exit code 2.
"""

import os
import sys
import time
from pathlib import Path

from ..core.experiment.offline_campaign import run_campaign
from ..core.support.atomic import write_json
from ..core.support.errors import SmaError, report_user_error
from ..report.table import results_table

__all__ = ["run_and_report", "guarded", "write_json"]


def _progress_printer(stream):
    interactive = stream.isatty()
    last = {"line": 0.0}

    def show(case, population, trial, trials, rate, eta, done, total):
        filled = round(20 * done / total)
        text = (
            f"[{'#' * filled}{'.' * (20 - filled)}] {done:>3}/{total} | {case:>10} {population:<8} "
            f"trial {trial:>3}/{trials:<3} | {rate:6.0f} samples/s | ETA {eta // 60:3.0f} min {eta % 60:02.0f} s"
        )
        if interactive:
            stream.write("\r" + text)
            if trial == trials:
                stream.write("\n")
        elif trial == trials or time.monotonic() - last["line"] > 10:
            stream.write(text + "\n")
            last["line"] = time.monotonic()
        stream.flush()

    return show


def run_and_report(
    config,
    out: Path,
    graph: bool,
    jobs: int = 1,
    domain_id=None,
    start_nodes: bool = True,
    wait_s: float = 30.0,
    rigs=None,
    view=None,
) -> int:
    """Run a campaign (offline or through the graph), write results.json and the report, print the table.

    ``view``: a port to watch the graph on live (the ``live_view`` node beside the rigs).
    """
    start = time.monotonic()
    if graph:
        from .driver import GraphCampaign

        driver = GraphCampaign(
            config,
            out,
            progress=_progress_printer(sys.stderr),
            domain_id=domain_id,
            start_nodes=start_nodes,
            wait_s=wait_s,
            rigs=rigs,
        )
        viewer = None
        try:
            if view is not None:
                viewer = _start_view(view, driver.domain_id, driver.rig_ids, config, out)
            document = driver.run()
        finally:
            codes = driver.stop()
            if viewer is not None:
                codes["live_view"] = viewer.stop()
        if any(codes.values()):
            print(f"sma-rig: warning: node exit codes {codes}", file=sys.stderr)
    else:
        document = run_campaign(config, progress=_progress_printer(sys.stderr), jobs=jobs)
    document["wall_time_s"] = time.monotonic() - start
    path = out / "results.json"
    write_json(path, document)
    report = _write_report(document, config, out)
    print(results_table(document))
    print(f"\nwall time {document['wall_time_s']:.1f} s; results in {path}; report in {report}")
    return 0


def _start_view(port: int, domain_id: int, rigs, config, out: Path):
    """``live_view`` on ``port`` (0: a free one), its time the first rig's clock; writes the layout
    of ``rigs`` (None: attached rigs, found later; then the shipped one-rig layout) and says once where."""
    from sma_msgs_py import topics

    from ..nodes.live_view_layout import SHIPPED, layout_text
    from .launcher import start_live_view

    clock = topics.in_rig(topics.CLOCK, rigs[0] if rigs else topics.DEFAULT_RIG)
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id)}
    process, served = start_live_view(port, env, open(out / "live_view.log", "w"), clock=clock)
    layout = SHIPPED
    if rigs is not None:
        layout = out / "live_view_layout.json"
        layout.write_text(layout_text(rigs, config.structure.dofs, config.layout.has_acceleration))
    print(
        f"live view: open ws://localhost:{served} in Foxglove (Open connection > Foxglove WebSocket) "
        f"and import the layout {layout}; its log is {out / 'live_view.log'}",
        file=sys.stderr,
    )
    return process


def _write_report(document, config, out: Path) -> Path:
    from ..core.experiment.era_example import era_example_from_config
    from ..report.markdown import write_report

    files = write_report(document, out / "report", era_example_from_config(config))
    return files["report"]


def guarded(run, prog: str = "sma-rig", interrupted: int = 130) -> int:
    """``run()``'s exit code; a user mistake is one line and exit 2, Ctrl-C exit ``interrupted``."""
    try:
        return run()
    except SmaError as exc:
        return report_user_error(prog, exc)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; run the same command again to resume", file=sys.stderr)
        return interrupted
