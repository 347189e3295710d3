"""``sma-rig``: the rig's command line.

``sma-rig campaign --config FILE --out DIR`` runs the paper's experiment
offline and writes ``DIR/results.json``; ``sma-rig sweep --config FILE --out DIR``
repeats campaigns over a grid of campaign keys (detection power);
``sma-rig pod --config FILE --out DIR`` measures each loop's POD curve and a90/95;
``sma-rig layout --config FILE`` says what the config's sensor and actuator layout lets the
identification find and the SMA loop assign; ``sma-rig bag repair DIR`` mends a bag whose
recording was killed;
``sma-rig view`` serves every rig on the domain to the Foxglove app (the ``live_view`` node);
``sma-rig check-plant`` checks a running plant against the plant contract.
"""

import argparse
import sys
import time
from pathlib import Path

from .campaign.run import guarded, run_and_report, write_json
from .core.experiment.config import CampaignConfig, load_config
from .core.experiment.offline_campaign import check_campaign_layout, default_jobs
from .core.support.environment import limit_blas_threads
from .core.support.errors import SmaError
from .report.table import results_table

__all__ = ["main"]

PAPER_CONFIG = "sma_nodes/sma_nodes/config/paper.yaml"
CAMPAIGN_DESCRIPTION = """\
Run the paper's experiment: design trials, the SMA gain designed from them, then
healthy and damaged trials for each control case, each identified (OKID, ERA,
CBSI) and the populations compared with the pooled t test. Writes
OUT/results.json and OUT/report/.

Offline (the default) the trials are simulated in worker processes. With --graph
the campaign starts the plant, controller and identifier nodes (with --attach it
drives nodes already running), runs each trial over DDS, records bags into
OUT/bags/ and resumes from the trials stored in OUT/trials/ when run again."""
CAMPAIGN_EXAMPLES = f"""examples:
  offline, in seconds:
    sma-rig campaign --config {PAPER_CONFIG} --out out/offline
  through the node graph, three rigs sharing the trials (make demo):
    sma-rig campaign --graph --rigs 3 --config {PAPER_CONFIG} --out out/paper
  driving nodes already running here or on other hosts:
    sma-rig campaign --graph --attach --config {PAPER_CONFIG} --out out/attached
"""


def _campaign(args) -> int:
    config = load_config(args.config)
    overrides = {
        k: v
        for k, v in (("samples", args.samples), ("trials", args.trials), ("seed", args.seed))
        if v is not None
    }
    if overrides:
        config = config.replace(trial=overrides)
    if args.attach and not args.graph:
        raise SmaError("--attach drives a running node graph: give --graph too")
    if args.view is not None and not args.graph:
        raise SmaError("--view watches the node graph: give --graph too")
    if args.wait_s <= 0:
        raise SmaError(f"--wait-s must be positive, got {args.wait_s:g}")
    check_campaign_layout(config)
    rigs = _rigs(args)
    out = _output_directory(args.out)
    how = (
        ("through running nodes (attached)" if args.attach else "through the node graph")
        if args.graph
        else f"offline, {args.jobs} worker(s)"
    )
    print(f"layout: {config.layout.describe()}", file=sys.stderr)
    print(config.identifiability.statement(), file=sys.stderr)
    print(
        f"campaign: {config.trial.trials} trials x {config.trial.samples} samples per population, "
        f"cases {', '.join(config.control.cases)}, {how}",
        file=sys.stderr,
    )
    return run_and_report(
        config,
        out,
        graph=args.graph,
        jobs=args.jobs,
        domain_id=args.domain_id,
        start_nodes=not args.attach,
        wait_s=args.wait_s,
        rigs=rigs,
        view=args.view,
    )


def _layout(args) -> int:
    from .core.control.layout_design import assignable_statement
    from .core.experiment.trial_setup import nominal_structure

    config = load_config(args.config)
    verdict = config.identifiability
    print(f"layout: {config.layout.describe()}")
    print(verdict.statement())
    for line in assignable_statement(config.layout, nominal_structure(config)):
        print(line)
    return 0 if verdict.level == "full" else 2


def _output_directory(name: str) -> Path:
    """``--out``, created if missing; one it cannot be (a file on the way, no permission) is a user error."""
    out = Path(name)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SmaError(f"--out {name}: cannot create the directory: {exc.strerror}") from None
    return out


def _rigs(args):
    """The rig ids ``--rigs`` and ``--rig-ids`` ask for; None: the default (attached: those found)."""
    if args.rigs is None and args.rig_ids is None:
        return None
    if not args.graph:
        raise SmaError("--rigs and --rig-ids are rigs of the node graph: give --graph too")
    if args.attach and args.rig_ids is None:
        raise SmaError(
            "--rigs says how many rigs to start; with --attach name the running ones with "
            "--rig-ids (default: every rig found on the domain)"
        )
    from .campaign.driver import rig_ids

    return rig_ids(args.rigs, args.rig_ids)


def _identify(args) -> int:
    from .identifier.offline import identify_bags

    config = load_config(args.config) if args.config else CampaignConfig()
    if not config.layout.is_every_mass:
        raise SmaError(
            f"{args.config}: sensors.channels: a bag's trials are identified with the layout "
            "their announcements declare; give a config without sensors.channels and "
            "actuators.dofs"
        )
    document = identify_bags(args.bags, config)
    out = _output_directory(args.out)
    write_json(out / "results.json", document)
    if any("T" in case for case in document["cases"].values()):
        print(results_table({"cases": {k: v for k, v in document["cases"].items() if "T" in v}}))
    for case, result in document["cases"].items():
        for population in ("healthy", "damaged"):
            if population in result:
                s = result[population]
                print(
                    f"{case}/{population}: {len(s['K_diag'])} trials identified, {s['fallbacks']} "
                    f"fallbacks, {s['failed']} failed"
                )
    print(f"results in {out / 'results.json'}")
    return 0


def _run_study(args, study, summary: str, run, results: str, report) -> int:
    """Run a study of many campaigns (``sma-rig sweep``, ``pod``) and print what it found.

    Parameters
    ----------
    args : argparse.Namespace
        With ``out``, ``jobs`` and ``scheduler``.
    study
        What ``run`` runs, loaded and checked.
    summary : str
        What is run, announced with the engine it runs on.
    run : callable
        ``run(study, out, jobs=, scheduler=, progress=)``: the study's document, with its
        ``run`` counts.
    results : str
        The name of the document's file in ``out``.
    report : callable
        ``report(document, out)`` writes the report, prints its tables and returns its path.
    """
    from .campaign.sweep import SweepProgress

    if args.jobs < 1:
        raise SmaError(f"--jobs: must be >= 1, got {args.jobs}")
    out = _output_directory(args.out)
    engine = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{args.jobs} worker(s)"
    print(f"{summary} on {engine}", file=sys.stderr)
    start = time.monotonic()
    document = run(
        study, out, jobs=args.jobs, scheduler=args.scheduler, progress=SweepProgress(sys.stderr)
    )
    counts = document.pop("run")
    report_path = report(document, out)
    print(
        f"\n{counts['computed']} campaign(s) run, {counts['loaded']} resumed from "
        f"{out / 'campaigns'}; wall time {time.monotonic() - start:.1f} s; results in "
        f"{out / results}; report in {report_path}"
    )
    return 0


def _sweep(args) -> int:
    from .campaign.sweep import run_sweep
    from .core.studies.sweep import load_sweep
    from .report.sweep import sweep_table, verdict_markdown, write_sweep_report

    sweep = load_sweep(args.config, force=args.force)

    def report(document, out):
        path = write_sweep_report(document, out / "report")["report"]
        print(sweep_table(document))
        print("\n" + verdict_markdown(document))
        return path

    summary = (
        f"sweep: {len(sweep.points)} points x {sweep.settings.repeats} repeats = "
        f"{sweep.campaigns} campaigns"
    )
    return _run_study(args, sweep, summary, run_sweep, "sweep.json", report)


def _pod(args) -> int:
    from .campaign.pod import run_pod
    from .core.studies.pod import load_pod
    from .report.pod import a90_table, excluded_lines, headline, layout_table, write_pod_report

    pod = load_pod(args.config)  # every key checked before any work

    def report(document, out):
        rows = document.pop("rows")
        path = write_pod_report(document, rows, out / "report")["report"]
        if pod.layouts:
            print(layout_table(document))
            print("\n".join(["", *excluded_lines(document)]))
        else:
            print(a90_table(document))
            print("\n" + headline(document))
        return path

    summary = f"pod: {', '.join(pod.cases)}"
    if pod.layouts:
        summary += f" on layouts {', '.join(pod.studied_layouts())}"
        for name, record in pod.excluded().items():
            print(f"layout {name} left out: {record['statement']}", file=sys.stderr)
    return _run_study(args, pod, summary, run_pod, "pod.json", report)


def _view(args) -> int:
    from .campaign.launcher import parameter_arguments
    from .nodes import live_view

    parameters = {
        "address": args.address,
        "port": args.port,
        "max_rate_hz": args.max_rate_hz,
        "clock": args.clock,
        "client_publish": args.client_publish,
    }
    return live_view.main(["live_view", "--ros-args", *parameter_arguments(parameters)])


def _check_plant(args) -> int:
    from .campaign import check_plant

    return check_plant.main(args)


def _bag_repair(args) -> int:
    from .bag import repair_bag

    print(repair_bag(args.directory))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sma-rig", description="SMA damage-identification test rig"
    )
    commands = parser.add_subparsers(dest="command", required=True)
    campaign = commands.add_parser(
        "campaign",
        help="run the paper's experiment offline, or through the ROS node graph (--graph)",
        description=CAMPAIGN_DESCRIPTION,
        epilog=CAMPAIGN_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    campaign.add_argument(
        "--config", required=True, help=f"campaign YAML (the paper's: {PAPER_CONFIG})"
    )
    campaign.add_argument(
        "--out", required=True, help="output directory (results.json, report/; graph: bags/)"
    )
    campaign.add_argument(
        "--graph",
        action="store_true",
        help="run through the ROS node graph (separate processes over DDS), recording bags",
    )
    campaign.add_argument(
        "--attach",
        action="store_true",
        help="with --graph: drive nodes already running (this host or others) instead of starting them",
    )
    campaign.add_argument(
        "--wait-s",
        type=float,
        default=30.0,
        help="with --attach: how long to wait for a missing or lost node (default: %(default)s s)",
    )
    campaign.add_argument(
        "--rigs",
        type=int,
        help="with --graph: rigs to start, the trials farmed out to whichever is free "
        "(default 1, namespace /rig; more: /rig1, /rig2, ...)",
    )
    campaign.add_argument(
        "--rig-ids",
        help="with --graph: comma-separated rig ids, each the namespace of one rig's nodes; "
        "with --attach the running rigs to drive (default: every rig found on the domain)",
    )
    campaign.add_argument(
        "--domain-id",
        type=int,
        help="ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID or one from the pid)",
    )
    _add_jobs(campaign, "offline worker processes")
    campaign.add_argument(
        "--view",
        nargs="?",
        type=int,
        const=8765,
        metavar="PORT",
        help="with --graph: watch it live in Foxglove on ws://localhost:PORT (default 8765)",
    )
    campaign.add_argument("--samples", type=int, help="override trial.samples")
    campaign.add_argument("--trials", type=int, help="override trial.trials")
    campaign.add_argument("--seed", type=int, help="override trial.seed")
    campaign.set_defaults(run=_campaign)
    layout = commands.add_parser(
        "layout",
        help="say what the config's sensor and actuator layout lets the identification find "
        "and the SMA loop assign",
        description="Print the layout of FILE (sensors.channels, actuators.dofs), what it "
        "identifies: M, D and K in full, only modal data, or nothing, with the reason, and, for "
        "K-bar, D-bar and M-bar, how many symmetric entries the loop can assign and the bound "
        "they must keep for a positive-definite loop. Exit 0 when M, D and K can be identified, "
        "2 otherwise.",
    )
    layout.add_argument("--config", required=True, help="campaign YAML")
    layout.set_defaults(run=_layout)
    identify = commands.add_parser("identify", help="re-identify recorded bags offline (no DDS)")
    identify.add_argument("bags", nargs="+", help="bag directories, or folders of bags")
    identify.add_argument("--out", required=True, help="output directory for results.json")
    identify.add_argument(
        "--config", help="campaign YAML whose identification keys to use (default: the paper's)"
    )
    identify.set_defaults(run=_identify)
    sweep = _campaign_runner(
        commands,
        "sweep",
        "detection-power sweep: repeated campaigns over a grid of campaign keys",
        "sweep YAML: a campaign config plus a sweep: section (see "
        "sma_nodes/config/sweep_example.yaml)",
        "sweep directory (sweep.json, campaigns/, report/); rerun to resume",
    )
    sweep.add_argument("--force", action="store_true", help="allow more than 10,000 campaigns")
    sweep.set_defaults(run=_sweep)
    pod = _campaign_runner(
        commands,
        "pod",
        "hit/miss probability of detection: POD curves and a90/95 per loop",
        "POD YAML: a campaign config plus a pod: section (see sma_nodes/config/pod_example.yaml)",
        "POD directory (pod.json, hitmiss.csv, campaigns/, report/); rerun to resume",
    )
    pod.set_defaults(run=_pod)
    view = commands.add_parser(
        "view", help="serve every rig on the domain to the Foxglove app (the live_view node)"
    )
    view.add_argument("--port", type=int, default=8765, help="WebSocket port (default %(default)s)")
    view.add_argument(
        "--address",
        default="127.0.0.1",
        help="address to bind; the protocol has no authentication (default %(default)s)",
    )
    view.add_argument(
        "--max-rate-hz",
        type=float,
        default=50.0,
        help="most samples/s forwarded per sample stream, every k-th index; 0: all "
        "(default %(default)s)",
    )
    view.add_argument(
        "--clock", default="/clock", help="sim-time topic that is the viewer's time (/rig1/clock)"
    )
    view.add_argument("--client-publish", action="store_true", help="let viewers publish into ROS")
    view.set_defaults(run=_view)
    check = commands.add_parser(
        "check-plant", help="check a running plant against the plant contract, clause by clause"
    )
    check.add_argument("--rig", default="rig", help="the plant's rig id (default %(default)s)")
    check.add_argument("--timeout-s", type=float, default=30.0, help="wait per step (default 30)")
    check.add_argument("--hold-s", type=float, default=1.0, help="first command held (default 1)")
    check.set_defaults(run=_check_plant)
    bag = commands.add_parser("bag", help="rig bags (rosbag2 MCAP layout)").add_subparsers(
        dest="bag_command", required=True
    )
    repair = bag.add_parser(
        "repair", help="rewrite the metadata and summary of a bag cut short by a crash"
    )
    repair.add_argument("directory", help="the bag directory (the one holding metadata.yaml)")
    repair.set_defaults(run=_bag_repair)
    return parser


def _add_jobs(command, what: str):
    """The ``--jobs`` option of ``command``: how many ``what`` (default: :func:`default_jobs`)."""
    command.add_argument(
        "--jobs", type=int, default=default_jobs(), help=f"{what} (default: %(default)s)"
    )


def _campaign_runner(commands, name: str, summary: str, config: str, out: str):
    """A command that runs many whole campaigns: --config, --out, --jobs, --scheduler."""
    command = commands.add_parser(name, help=summary)
    command.add_argument("--config", required=True, help=config)
    command.add_argument("--out", required=True, help=out)
    _add_jobs(command, "local worker processes")
    command.add_argument(
        "--scheduler", help="run the campaigns on the Dask distributed scheduler at this address"
    )
    return command


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    limit_blas_threads()
    return guarded(lambda: args.run(args))


if __name__ == "__main__":
    sys.exit(main())
