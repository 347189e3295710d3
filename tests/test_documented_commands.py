"""Every command line the docs give a user, run as written in a plain shell after ``make venv``.

The commands are collected, not listed: every line of a shell block in
``README.md`` and ``docs/**/*.md`` and every inline code span that starts
with one of :data:`PROGRAMS`, and every example line of ``sma-rig --help`` and
its subcommands' ``--help``. Each runs in :func:`plain_environment`: no
``AMENT_PREFIX_PATH``, no ``OMP_NUM_THREADS``, nothing sourced, only this
session's ROS domain (so graphs of parallel sessions do not mix).

What the test changes in a command is declared once, below:

* :data:`SUBSTITUTIONS` - placeholders (``...``, ``[PORT]``, ``FILE``), relative
  config names, ``ros2 run`` (no ``ros2`` CLI here: the installed executable it
  starts), and every output under a directory of this session;
* :data:`REDUCED` - the long commands at a reduced size;
* :data:`TREATMENTS` - commands not run to completion: servers (started, seen
  serving, stopped with SIGINT: exit 0), and commands that need something this
  machine lacks, each with its reason;
* :data:`MADE` - the files the docs say a command writes.

A command that none of them names runs by default and must exit 0, so a new
command in the docs is tested without editing this file. No documented command
needs root (the multi-host tests make their own namespaces, tests/graph/hosts.py);
``--attach`` and ``start_nodes:=false`` drive nodes on another host and are skipped.
"""

import functools
import hashlib
import os
import re
import shlex
import signal
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from tests.conftest import session_domain_id

REPO = Path(__file__).resolve().parent.parent
DOCS = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]

#: The first words of a command line; a code line or span starting otherwise is not a command.
PROGRAMS = ("make", "sma-rig", ".venv/bin/sma-rig", ".venv/bin/python", "ros2", "export")
_SHELL_FENCES = ("", "bash", "sh", "shell", "console")
_FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
_SPAN = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")

PAPER = "sma_nodes/sma_nodes/config/paper.yaml"
INSTALLED = "ros2_ws/install/sma_nodes/lib/sma_nodes"

#: (pattern, replacement), in order, on every command's text.
SUBSTITUTIONS = [
    # the docs write sma-rig for the venv's (README, Quick start)
    (r"^sma-rig\b", ".venv/bin/sma-rig"),
    # no ros2 CLI on a pip install: run the executable `ros2 run` starts
    (r"^ros2 run sma_nodes (\w+)", INSTALLED + r"/\1"),
    # placeholders
    (r"--config \.\.\.", f"--config {PAPER}"),
    (r"--out \.\.\.", "--out out/placeholder"),
    (r"--address \.\.\.", "--address 127.0.0.1"),
    (r"\bPOD\.yaml\b", "docs/pod/fixed_grid.yaml"),
    (r"\bSWEEP\.yaml\b", "sma_nodes/sma_nodes/config/sweep_example.yaml"),
    (r"--config FILE\b", f"--config {PAPER}"),
    (r"--out DIR\b", "--out out/placeholder"),
    (r"--view \[PORT\]", "--view 0"),
    (r"\s\[--[^\]]*\]", ""),  # optional arguments of a synopsis
    # other sessions' viewers hold 8765: a free port
    (r"\b8765\b", "0"),
    (r"(sma-rig view)(?!.*--port)", r"\1 --port 0"),
    # relative config names: the shipped files
    (
        r"(?<![\w/])(paper_params|paper|pod_example|sweep_example)\.yaml",
        r"sma_nodes/sma_nodes/config/\1.yaml",
    ),
    # absolute data folders of a rig host, and bare output folders: under out/
    (r"(?<=:=)/data/", "out/data/"),
    (r"record_dir:=(?!out/)", "record_dir:=out/"),
]

#: (pattern, what is added), the commands that run at a reduced size.
REDUCED = [
    (r"sma-rig campaign .*--graph", "--samples 500 --trials 3"),
    (r"^make demo\b", "DEMO_SAMPLES=500 DEMO_CONFIG={reduced} DEMO_OUT=out/paper"),
]
#: What a reduced config keeps of the file it replaces (``--config`` of sweep and pod, DEMO_CONFIG):
#: 3 trials, one for each of the demo's rigs, so that every rig records every population's bag.
REDUCED_TRIAL = {"samples": 500, "trials": 3}
REDUCED_REPEATS = 2
REDUCED_LIST = 2  # the first values of each grid, fraction and length list


@dataclass(frozen=True)
class Treatment:
    """How a command is run, if not to completion. ``kind``: ``server``, ``skip`` or ``mention``."""

    kind: str
    reason: str
    ready: str = ""  # server: the log line that says it serves


#: (pattern, treatment), first match wins; a command that none matches runs to exit 0.
TREATMENTS = [
    (r"^ros2 (?!run )", Treatment("skip", "needs the ros2 CLI of a full ROS install")),
    (
        r"--attach|start_nodes:=false",
        Treatment("skip", "drives nodes already running on another host (docs/hosts.md)"),
    ),
    (r"^make test", Treatment("mention", "the suite itself")),
    (r"^make venv PYTHON=", Treatment("skip", "rebuilds this checkout's venv with another Python")),
    (
        r"benchmarks/NAME\.py",
        Treatment("skip", "a pattern for every benchmark (each prints figures for minutes)"),
    ),
    (
        r"^ros2 run sma_nodes \.\.\.",
        Treatment("skip", "a pattern for every node (docs/nodes.md runs each)"),
    ),
    (
        r"sma-rig view\b",
        Treatment("server", "serves until stopped", r"Foxglove live view on ws://"),
    ),
    (r"^ros2 run sma_nodes", Treatment("server", "a node spins until stopped", r"BLAS threads")),
    (r"^sma-rig campaign --graph$", Treatment("mention", "names the mode")),
    (
        r"^sma-rig check-plant \[",
        Treatment("mention", "its usage; tests/graph/test_check_plant.py runs it against plants"),
    ),
]

#: (pattern, files under the command's --out), as the docs say.
MADE = [
    (r"sma-rig campaign", ["results.json", "report/report.md"]),  # README, Quick start
    (r"sma-rig campaign .*--graph", ["**/bags/*/metadata.yaml"]),  # README: bags recorded
    (r"--view", ["live_view.log"]),  # docs/live_view.md: its log in OUT/live_view.log
    (r"^make demo", ["results.json", "rig1/bags/*/metadata.yaml"]),  # README: out/paper/rig1/bags/
    (r"sma-rig identify", ["results.json"]),  # docs/bags.md
    (r"sma-rig pod", ["pod.json", "hitmiss.csv", "report"]),  # sma-rig pod --help
    (r"sma-rig sweep", ["sweep.json", "report"]),  # sma-rig sweep --help
]

#: Outputs that other commands of the docs read, and the command the docs say makes them.
PRODUCERS = {"out/paper": "make demo"}


@dataclass(frozen=True)
class Command:
    text: str  # as the doc writes it (continuations joined, comments dropped)
    source: str  # where: README.md:29, or sma-rig campaign --help
    inline: bool = False  # a code span in prose, not a line of a shell block
    exports: tuple = ()  # the block's `export` lines before it


def _words(line: str) -> list:
    try:
        return shlex.split(line, comments=True)
    except ValueError:  # not shell (a table, an unbalanced quote of prose)
        return []


def _is_command(words) -> bool:
    return bool(words) and words[0] in PROGRAMS


def _from_docs() -> list:
    found = []
    for doc in DOCS:
        text, name = doc.read_text(), str(doc.relative_to(REPO))
        for block in _FENCE.finditer(text):
            if block.group(1) not in _SHELL_FENCES:
                continue
            line_no = text[: block.start()].count("\n") + 2
            exports = []
            for offset, line in enumerate(block.group(2).replace("\\\n", " ").splitlines()):
                words = _words(line)
                if words[:1] == ["export"]:
                    exports += words[1:]
                elif _is_command(words):
                    written = " ".join(re.sub(r"\s#\s.*$", "", line).split())
                    source = f"{name}:{line_no + offset}"
                    found.append(Command(written, source, False, tuple(exports)))
        prose = _FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
        for span in _SPAN.finditer(prose):
            words = _words(span.group(1))
            if _is_command(words) and words[0] != "export":
                line_no = prose[: span.start()].count("\n") + 1
                found.append(Command(span.group(1), f"{name}:{line_no}", True))
    return found


def plain_environment(**extra) -> dict:
    """A fresh login shell's environment: HOME, the system PATH, this session's ROS domain."""
    return {
        "HOME": os.environ["HOME"],
        "PATH": "/usr/bin:/bin",
        "ROS_DOMAIN_ID": str(session_domain_id()),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        **extra,
    }


def _succeeds(*argv) -> str:
    """The output of a short command run in :func:`plain_environment`, which must exit 0."""
    run = subprocess.run(
        argv, cwd=REPO, env=plain_environment(), capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr
    return run.stdout


def _help(words) -> str:
    return _succeeds(".venv/bin/sma-rig", *words, "--help")


def _from_help(words=()) -> list:
    """Every ``sma-rig ...`` example line of ``sma-rig WORDS --help``, and of its subcommands'."""
    text = _help(list(words))
    name = shlex.join(["sma-rig", *words, "--help"])
    found = [
        Command(match.group(1), name)
        for match in re.finditer(r"^\s+(sma-rig \S.*?)\s*$", text, re.M)
    ]
    usage = text.split("\n\n")[0]
    choices = re.search(r"\{([\w,-]+)\}", usage)
    for sub in choices.group(1).split(",") if choices else ():
        found += _from_help([*words, sub])
    return found


@functools.cache
def documented() -> list:
    return _from_docs() + _from_help()


def _treatment(command: Command) -> Treatment | None:
    words = shlex.split(command.text)
    if command.inline and all(re.fullmatch(r"[a-z][a-z-]*", w) for w in words[1:]):
        return Treatment("mention", "names a command, gives no arguments")
    return next((t for pattern, t in TREATMENTS if re.search(pattern, command.text)), None)


@functools.cache
def _free_port() -> int:
    """One free port for the session's demos (one value, so that the same demo runs once)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _first_of_each(value):
    """The first :data:`REDUCED_LIST` of a list, of every list in a mapping (per case, per layout and
    case); anything else (``auto``) as it is."""
    if isinstance(value, list):
        return value[:REDUCED_LIST]
    if isinstance(value, dict):
        return {k: _first_of_each(v) for k, v in value.items()}
    return value


def _reduced_config(source: Path, directory: Path) -> Path:
    """A copy of config ``source`` at the reduced size (:data:`REDUCED_TRIAL` and the like)."""
    data = yaml.safe_load(source.read_text())
    data["trial"] = {**data.get("trial", {}), **REDUCED_TRIAL}
    for study in ("pod", "sweep"):
        if study not in data:
            continue
        section = data[study]
        section["repeats"] = REDUCED_REPEATS
        for key in ("grid", "lengths"):
            if key in section:
                section[key] = {k: v[:REDUCED_LIST] for k, v in section[key].items()}
        if "fractions" in section:
            section["fractions"] = _first_of_each(section["fractions"])
    path = directory / f"reduced_{source.name}"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@dataclass
class Prepared:
    argv: list
    env: dict
    out: Path  # the command's own output root (its `out/`)
    outputs: list  # the directories it writes (after --out / out:= / DEMO_OUT=)


def prepare(command: Command, root: Path, producer_out=None) -> Prepared:
    """The command as the test runs it: :data:`SUBSTITUTIONS`, :data:`REDUCED`, outputs under ``root``."""
    text = command.text
    for pattern, replacement in SUBSTITUTIONS:
        text = re.sub(pattern, replacement, text)
    for pattern, extra in REDUCED:
        if re.search(pattern, text) and not re.search(r"--samples|DEMO_SAMPLES=", text):
            config = re.search(r"DEMO_CONFIG=(\S+)", text)
            reduced = _reduced_config(REPO / (config.group(1) if config else PAPER), root)
            text = f"{text} {extra.format(reduced=reduced)}"
    if re.search(r"sma-rig (pod|sweep)", text):
        config = re.search(r"--config (\S+)", text)
        text = text.replace(
            config.group(0), f"--config {_reduced_config(REPO / config.group(1), root)}"
        )
    if text.startswith("make demo") and "DEMO_VIEW=" not in text:
        text += f" DEMO_VIEW={_free_port()}"  # its default 8765 may serve another session
    out = root / "own"
    outputs, argv = [], []
    for word in shlex.split(text):
        match = re.match(r"(.*?)\b(out/.*)", word)
        if match:
            head, path = match.groups()
            writes = argv[-1:] == ["--out"] or head.endswith(("out:=", "DEMO_OUT=", "_dir:="))
            top = "/".join(path.split("/")[:2])
            base = producer_out(top) if top in PRODUCERS and not writes and producer_out else out
            word = head + str(base / path)
            if writes:
                outputs.append(base / path)
        argv.append(word)
    env = plain_environment(**dict(e.split("=", 1) for e in command.exports))
    env["ROS_DOMAIN_ID"] = str(session_domain_id())  # a doc's domain would mix with other sessions
    return Prepared(argv, env, out, outputs)


@functools.cache
def _run_once(argv: tuple, env: tuple) -> subprocess.CompletedProcess:
    return subprocess.run(
        argv, cwd=REPO, env=dict(env), capture_output=True, text=True, timeout=1800
    )


def _run(prepared: Prepared) -> subprocess.CompletedProcess:
    """Run it to its end; the same command line twice (README and a --help) runs once."""
    return _run_once(tuple(prepared.argv), tuple(sorted(prepared.env.items())))


@pytest.fixture(scope="session")
def session_root(tmp_path_factory):
    return tmp_path_factory.mktemp("documented")


def _producer_out(session_root: Path):
    def out(top: str) -> Path:
        producer = next(c for c in documented() if c.text == PRODUCERS[top])
        prepared = prepare(producer, _command_root(session_root, producer))
        result = _run(prepared)
        assert result.returncode == 0, f"{producer.text} (makes {top}): {result.stderr[-2000:]}"
        return prepared.out

    return out


def _command_root(session_root: Path, command: Command) -> Path:
    digest = hashlib.sha256(command.text.encode()).hexdigest()[:8]
    slug = re.sub(r"[^\w]+", "_", command.text)[:60] + f"_{digest}"
    root = session_root / slug
    root.mkdir(exist_ok=True)
    return root


def _slow(command: Command) -> bool:
    text = command.text
    return bool(
        re.search(r"--graph|make demo|ros2 run|sma-rig view|sma-rig (pod|sweep)|out/paper/", text)
    )


def _params():
    return [
        pytest.param(
            c, marks=[pytest.mark.slow] if _slow(c) else [], id=f"{c.source}: {c.text}"[:150]
        )
        for c in documented()
    ]


def _serve(prepared: Prepared, ready: str, log: Path) -> int:
    """Start it, wait until its log says ``ready``, SIGINT it: its exit code."""
    with open(log, "w") as sink:
        process = subprocess.Popen(
            prepared.argv,
            cwd=REPO,
            env=prepared.env,
            stdout=sink,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        try:
            deadline = time.monotonic() + 120
            while not re.search(ready, log.read_text()):
                assert process.poll() is None, (
                    f"exited {process.returncode}: {log.read_text()[-2000:]}"
                )
                assert time.monotonic() < deadline, (
                    f"never said {ready!r}: {log.read_text()[-2000:]}"
                )
                time.sleep(0.2)  # polling its log for a condition, not waiting a fixed time
            process.send_signal(signal.SIGINT)
            return process.wait(60)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()


@pytest.mark.parametrize("command", _params())
def test_documented_command_works_as_written(command, session_root):
    treatment = _treatment(command)
    root = _command_root(session_root, command)
    if treatment is not None and treatment.kind == "mention":
        # a command named, not run: it exists (its --help, make's dry run)
        words = shlex.split(command.text)
        if words[0].endswith("sma-rig"):
            _help(words[1:])
        elif words[0] == "make":
            _succeeds("make", "-n", *words[1:])
        else:
            pytest.skip(f"{treatment.reason}; a {words[0]} command needs a full ROS install")
        return
    if treatment is not None and treatment.kind == "skip":
        pytest.skip(treatment.reason)
    prepared = prepare(command, root, _producer_out(session_root))
    if treatment is not None and treatment.kind == "server":
        code = _serve(prepared, treatment.ready, root / "server.log")
        assert code == 0, (root / "server.log").read_text()[-2000:]
        return
    result = _run(prepared)
    assert result.returncode == 0, f"{shlex.join(prepared.argv)}\n{result.stderr[-3000:]}"
    assert "Traceback" not in result.stderr, result.stderr[-3000:]
    for pattern, files in MADE:
        if re.search(pattern, command.text):
            for directory in prepared.outputs:
                for name in files:
                    assert list(directory.glob(name)), f"{command.text}: no {name} in {directory}"


# --- what a user can get wrong on the way: one line, exit 2 -------------------------------

WITHOUT_BUILD = (
    "import sys\n"
    "import sma_nodes.campaign.launcher as launcher\n"
    "launcher.checkout_install = lambda: None  # a checkout whose ros2_ws was never built\n"
    "from sma_nodes.cli import main\n"
    "sys.exit(main(sys.argv[1:]))\n"
)


def _fails_in_one_line(argv, fragment: str) -> None:
    run = subprocess.run(
        argv, cwd=REPO, env=plain_environment(), capture_output=True, text=True, timeout=300
    )
    errors = [line for line in run.stderr.splitlines() if ": error:" in line]
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr, run.stderr
    assert len(errors) == 1 and errors[0] == run.stderr.strip().splitlines()[-1], run.stderr
    assert fragment in errors[0], errors[0]


@pytest.fixture
def port_in_use():
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        yield holder.getsockname()[1]


def test_a_missing_build_is_one_line():
    _fails_in_one_line(
        [".venv/bin/python", "-c", WITHOUT_BUILD, "campaign", "--graph", "--config", PAPER,
         "--out", "/nonexistent-never-written/x", "--samples", "500"],
        "node executable 'plant_simulator' is not installed",
    )  # fmt: skip


def test_the_viewer_on_a_port_in_use_is_one_line(port_in_use):
    _fails_in_one_line(
        [".venv/bin/sma-rig", "view", "--port", str(port_in_use)], "Address already in use"
    )


@pytest.mark.slow
def test_a_campaigns_view_on_a_port_in_use_is_one_line(port_in_use, tmp_path):
    _fails_in_one_line(
        [".venv/bin/sma-rig", "campaign", "--graph", "--config", PAPER, "--out", str(tmp_path),
         "--samples", "500", "--trials", "2", "--view", str(port_in_use)],
        "Address already in use",
    )  # fmt: skip


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["campaign", "--config", "nope.yaml", "--out", "{tmp}"], "nope.yaml: cannot read"),
        (["campaign", "--config", "{bad_yaml}", "--out", "{tmp}"], "not valid YAML"),
        (["campaign", "--config", "{bad_key}", "--out", "{tmp}"], "trial.trails: unknown key"),
        (["campaign", "--config", PAPER, "--out", "README.md/x"], "cannot create the directory"),
        (["pod", "--config", "{bad_yaml}", "--out", "{tmp}"], "not valid YAML"),
        (["sweep", "--config", PAPER, "--out", "{tmp}"], "needs a sweep: section"),
        (["identify", "{tmp}/no-bags", "--out", "{tmp}"], "not a bag"),
        (["bag", "repair", "{tmp}/no-bag"], "no such bag directory"),
    ],
)
def test_a_bad_path_or_config_is_one_line(args, fragment, tmp_path):
    (tmp_path / "bad.yaml").write_text("trial: {samples: 500\n  trials: [\n")
    (tmp_path / "key.yaml").write_text("trial: {samples: 500, trails: 3}\n")
    names = {"tmp": tmp_path, "bad_yaml": tmp_path / "bad.yaml", "bad_key": tmp_path / "key.yaml"}
    argv = [".venv/bin/sma-rig", *(a.format(**names) for a in args)]
    _fails_in_one_line(argv, fragment)
