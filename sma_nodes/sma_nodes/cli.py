"""``sma-rig``: the rig's command line.

``sma-rig campaign --config FILE --out DIR`` runs the paper's experiment
offline and writes ``DIR/results.json``; ``sma-rig sweep --config FILE --out DIR``
repeats campaigns over a grid of campaign keys (detection power);
``sma-rig bag repair DIR`` mends a bag whose recording was killed.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

from .core.campaign import default_jobs, run_campaign
from .core.config import CampaignConfig, load_config
from .core.errors import SmaError
from .report.table import results_table

__all__ = ["main"]


def _progress_printer(stream):
    interactive = stream.isatty()
    last = {"line": 0.0}

    def show(case, population, trial, trials, rate, eta, done, total):
        filled = round(20 * done / total)
        text = (f"[{'#' * filled}{'.' * (20 - filled)}] {done:>3}/{total} | {case:>10} {population:<8} "
                f"trial {trial:>3}/{trials:<3} | {rate:6.0f} samples/s | ETA {eta // 60:3.0f} min {eta % 60:02.0f} s")
        if interactive:
            stream.write("\r" + text)
            if trial == trials:
                stream.write("\n")
        elif trial == trials or time.monotonic() - last["line"] > 10:
            stream.write(text + "\n")
            last["line"] = time.monotonic()
        stream.flush()

    return show


def _write_json(path: Path, document: dict) -> None:
    partial = path.with_suffix(".json.partial")
    partial.write_text(json.dumps(document, indent=1, allow_nan=False))
    os.replace(partial, path)  # never leave a half-written results.json


def _campaign(args) -> int:
    config = load_config(args.config)
    overrides = {k: v for k, v in (("samples", args.samples), ("trials", args.trials), ("seed", args.seed)) if v is not None}
    if overrides:
        config = config.replace(trial=overrides)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    how = "through the node graph" if args.graph else f"offline, {args.jobs} worker(s)"
    print(f"campaign: {config.trial.trials} trials x {config.trial.samples} samples per population, "
          f"cases {', '.join(config.control.cases)}, {how}", file=sys.stderr)
    return run_and_report(config, out, graph=args.graph, jobs=args.jobs, domain_id=args.domain_id)


def run_and_report(config, out: Path, graph: bool, jobs: int = 1, domain_id=None, start_nodes: bool = True) -> int:
    """Run a campaign (offline or through the graph), write results.json and the report, print the table."""
    start = time.monotonic()
    if graph:
        from .driver import GraphCampaign

        driver = GraphCampaign(config, out, progress=_progress_printer(sys.stderr), domain_id=domain_id, start_nodes=start_nodes)
        try:
            document = driver.run()
        finally:
            codes = driver.stop()
        if any(codes.values()):
            print(f"sma-rig: warning: node exit codes {codes}", file=sys.stderr)
    else:
        document = run_campaign(config, progress=_progress_printer(sys.stderr), jobs=jobs)
    document["wall_time_s"] = time.monotonic() - start
    path = out / "results.json"
    _write_json(path, document)
    report = _write_report(document, config, out)
    print(results_table(document))
    print(f"\nwall time {document['wall_time_s']:.1f} s; results in {path}; report in {report}")
    return 0


def _write_report(document, config, out: Path) -> Path:
    from .report.figures import era_example_from_config
    from .report.markdown import write_report

    files = write_report(document, out / "report", era_example_from_config(config))
    return files["report"]


def _identify(args) -> int:
    from .offline import identify_bags

    config = load_config(args.config) if args.config else CampaignConfig()
    document = identify_bags(args.bags, config)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _write_json(out / "results.json", document)
    if any("T" in case for case in document["cases"].values()):
        print(results_table({"cases": {k: v for k, v in document["cases"].items() if "T" in v}}))
    for case, result in document["cases"].items():
        for population in ("healthy", "damaged"):
            if population in result:
                s = result[population]
                print(f"{case}/{population}: {len(s['K_diag'])} trials identified, {s['fallbacks']} fallbacks, {s['failed']} failed")
    print(f"results in {out / 'results.json'}")
    return 0


def _sweep(args) -> int:
    from .core.sweep import load_sweep
    from .report.sweep import sweep_table, verdict_markdown, write_sweep_report
    from .sweep import SweepProgress, run_sweep

    sweep = load_sweep(args.config, force=args.force)
    if args.jobs < 1:
        raise SmaError(f"--jobs: must be >= 1, got {args.jobs}")
    out = Path(args.out)
    engine = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{args.jobs} worker(s)"
    print(f"sweep: {len(sweep.points)} points x {sweep.settings.repeats} repeats = "
          f"{sweep.campaigns} campaigns on {engine}", file=sys.stderr)
    start = time.monotonic()
    document = run_sweep(sweep, out, jobs=args.jobs, scheduler=args.scheduler,
                         progress=SweepProgress(sys.stderr))
    run = document.pop("run")
    report = write_sweep_report(document, out / "report")["report"]
    print(sweep_table(document))
    print("\n" + verdict_markdown(document))
    print(f"\n{run['computed']} campaign(s) run, {run['loaded']} resumed from {out / 'campaigns'}; "
          f"wall time {time.monotonic() - start:.1f} s; results in {out / 'sweep.json'}; "
          f"report in {report}")
    return 0


def _bag_repair(args) -> int:
    from .bag import repair_bag

    print(repair_bag(args.directory))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sma-rig", description="SMA damage-identification test rig")
    commands = parser.add_subparsers(dest="command", required=True)
    campaign = commands.add_parser("campaign", help="run the paper's experiment offline")
    campaign.add_argument("--config", required=True, help="campaign YAML (see sma_nodes/config/paper.yaml)")
    campaign.add_argument("--out", required=True, help="output directory for results.json")
    campaign.add_argument("--graph", action="store_true", help="run through the ROS node graph (separate processes over DDS), recording bags")
    campaign.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID or one from the pid)")
    campaign.add_argument("--jobs", type=int, default=default_jobs(), help="offline worker processes (default: %(default)s)")
    campaign.add_argument("--samples", type=int, help="override trial.samples")
    campaign.add_argument("--trials", type=int, help="override trial.trials")
    campaign.add_argument("--seed", type=int, help="override trial.seed")
    campaign.set_defaults(run=_campaign)
    identify = commands.add_parser("identify", help="re-identify recorded bags offline (no DDS)")
    identify.add_argument("bags", nargs="+", help="bag directories, or folders of bags")
    identify.add_argument("--out", required=True, help="output directory for results.json")
    identify.add_argument("--config", help="campaign YAML whose identification keys to use (default: the paper's)")
    identify.set_defaults(run=_identify)
    sweep = commands.add_parser(
        "sweep", help="detection-power sweep: repeated campaigns over a grid of campaign keys")
    sweep.add_argument("--config", required=True, help="sweep YAML: a campaign config plus a "
                       "sweep: section (see sma_nodes/config/sweep_example.yaml)")
    sweep.add_argument("--out", required=True,
                       help="sweep directory (sweep.json, campaigns/, report/); rerun to resume")
    sweep.add_argument("--jobs", type=int, default=default_jobs(),
                       help="local worker processes (default: %(default)s)")
    sweep.add_argument("--scheduler",
                       help="run the campaigns on the Dask distributed scheduler at this address")
    sweep.add_argument("--force", action="store_true", help="allow more than 10,000 campaigns")
    sweep.set_defaults(run=_sweep)
    bag = commands.add_parser("bag", help="rig bags (rosbag2 MCAP layout)").add_subparsers(dest="bag_command", required=True)
    repair = bag.add_parser("repair", help="rewrite the metadata and summary of a bag cut short by a crash")
    repair.add_argument("directory")
    repair.set_defaults(run=_bag_repair)
    return parser


def guarded(run, prog: str = "sma-rig") -> int:
    """``run()``'s exit code; a user mistake is one line and exit 2, Ctrl-C exit 130."""
    try:
        return run()
    except SmaError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; run the same command again to resume", file=sys.stderr)
        return 130


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return guarded(lambda: args.run(args))


if __name__ == "__main__":
    sys.exit(main())
