"""Starting and stopping the rig's nodes as separate processes, without ``ros2 launch``.

The executables are the colcon-installed ones
(``ros2_ws/install/sma_nodes/lib/sma_nodes/<name>``), the very files
``ros2 run sma_nodes <name>`` starts on a full ROS 2 installation. They are
looked up in the prefixes of ``AMENT_PREFIX_PATH`` (a sourced ROS set-up), then
in the colcon workspace of the checkout this package is imported from, so that
a plain shell after ``make venv`` needs nothing set.
"""

import os
import re
import signal
import subprocess
from pathlib import Path

from sma_msgs_py import topics

from ..core.experiment.keys import nested_keys
from ..core.support.errors import SmaError

__all__ = [
    "checkout_install",
    "installed_executable",
    "NodeProcess",
    "write_params_file",
    "node_command",
    "parameter_arguments",
    "start_live_view",
    "start_node",
    "dead_report",
]

#: The colcon workspace of a checkout, beside the ``sma_nodes`` package folder.
WORKSPACE = "ros2_ws"


def checkout_install() -> Path | None:
    """The colcon install prefix of ``sma_nodes`` in the checkout this module is imported from.

    The checkout is the nearest folder above this file that holds :data:`WORKSPACE`
    (found by that marker rather than by a fixed depth, which broke when this
    module moved). None outside a checkout (an installed wheel).
    """
    for folder in Path(__file__).resolve().parents:
        if (folder / WORKSPACE).is_dir():
            return folder / WORKSPACE / "install" / "sma_nodes"
    return None


def installed_executable(name: str) -> Path:
    """Path of a colcon-installed executable of ``sma_nodes``.

    Raises
    ------
    SmaError
        If no prefix holds it (the workspace is not built: run ``make venv``).
    """
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    own = checkout_install()
    candidates = [Path(p) / "lib" / "sma_nodes" / name for p in prefixes]
    if own is not None:
        candidates.append(own / "lib" / "sma_nodes" / name)
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    raise SmaError(
        f"node executable {name!r} is not installed (looked in "
        f"{', '.join(str(c.parent) for c in candidates) or 'no prefix'}): run `make venv`"
    )


class NodeProcess:
    """One node process; :meth:`stop` sends SIGINT and waits for a clean exit."""

    def __init__(self, name: str, popen: subprocess.Popen, log=None):
        self.name = name  # qualified for a rig other than the default: rig2/plant_simulator
        self.popen = popen
        self.log = log  # the file its output goes to, if any

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, then wait; SIGKILL only if it does not exit in ``timeout`` s. Returns the exit code."""
        if self.alive():
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        return self.popen.returncode

    def exit_report(self, tail_chars: int = 1500) -> str:
        """Its exit code and the end of its log, for an error message."""
        text = f"{self.name} exited with code {self.popen.returncode}"
        if self.log is None:
            return text
        self.log.flush()
        return f"{text}; its log ends:\n{Path(self.log.name).read_text()[-tail_chars:]}"

    def last_words(self) -> str:
        """Its exit code and the last line of its log (a node's one-line error), for a one-line message."""
        lines = Path(self.log.name).read_text().strip().splitlines() if self.log else []
        said = f": {lines[-1]}" if lines else ""
        return f"{self.name} exited with code {self.popen.returncode}{said}"

    def kill(self) -> None:
        """SIGKILL, for fault injection."""
        self.popen.kill()
        self.popen.wait()


def write_params_file(path, common=None, per_node=None) -> Path:
    """A ROS params file: ``common`` for every node (``/**``), ``per_node`` by node name.

    A node name applies in every namespace (``/**/plant_simulator``: every rig's plant)
    unless it is a fully qualified one (``/rig2/plant_simulator``).

    Dotted keys (``trial.samples``) are nested as ROS expects. Give it after
    the shipped params file: a later file overrides an earlier one, while
    ``-p`` cannot override a node-specific entry of a file.
    """
    import yaml

    document = {"/**": {"ros__parameters": nested_keys(common or {})}}
    for node, values in (per_node or {}).items():
        key = node if node.startswith("/") else f"/**/{node}"
        document[key] = {"ros__parameters": nested_keys(values)}
    path = Path(path)
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def node_command(name: str, params_files=(), parameters=None, rig=None) -> list:
    """The command line of node ``name``: what ``ros2 run sma_nodes <name> --ros-args ...`` runs.

    Parameters
    ----------
    name : str
        ``plant_simulator``, ``sma_controller``, ``identifier``, ``bag_replay`` or ``campaign``.
    params_files : sequence of paths
        Later files override earlier ones.
    parameters : dict, optional
        ``-p key:=value`` pairs, written in ROS's YAML syntax (lists as ``[a, b]``).
    rig : str, optional
        The rig the node belongs to (:func:`sma_msgs_py.topics.rig_arguments`); default: the
        node's own default, ``rig``.
    """
    args = [str(installed_executable(name)), "--ros-args"]
    if rig is not None:
        args += topics.rig_arguments(rig)
    for params_file in params_files:
        args += ["--params-file", str(params_file)]
    return args + parameter_arguments(parameters or {})


def _list_item(value) -> str:
    # a string quoted: an unquoted ``/a:=/b`` in a YAML flow list is a parse error for rcl
    return "'" + value.replace("'", "''") + "'" if isinstance(value, str) else str(value)


def parameter_arguments(parameters: dict) -> list:
    """``-p key:=value`` for each of ``parameters``, in ROS's YAML syntax (lists as ``[a, 'b']``)."""
    args = []
    for key, value in parameters.items():
        text = (
            "[" + ", ".join(map(_list_item, value)) + "]"
            if isinstance(value, (list, tuple))
            else str(value).lower()
            if isinstance(value, bool)
            else str(value)
        )
        args += ["-p", f"{key}:={text}"]
    return args


def start_node(
    name: str, params_files=(), parameters=None, env=None, log=None, rig=None
) -> NodeProcess:
    """Start node ``name`` (:func:`node_command`) as a process.

    Parameters
    ----------
    rig : str, optional
        The rig the node belongs to (default: ``rig``).
    env : dict, optional
        The environment (``ROS_DOMAIN_ID`` and so on); default this process's.
    log : file, optional
        Where the node's stdout and stderr go (default: inherited).
    """
    popen = subprocess.Popen(
        node_command(name, params_files, parameters, rig),
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT if log is not None else None,
        stdin=subprocess.DEVNULL,
    )
    return NodeProcess(name if rig in (None, topics.DEFAULT_RIG) else f"{rig}/{name}", popen, log)


def dead_report(processes):
    """:meth:`NodeProcess.exit_report` of the first process that has exited, or None if all run."""
    for process in processes:
        if not process.alive():
            return process.exit_report()
    return None


def start_live_view(port: int, env: dict, log, **parameters) -> tuple:
    """Start ``live_view`` on ``port`` (0: a free one) with ``parameters``; once it serves,
    ``(process, the port it serves on)``.

    Raises
    ------
    SmaError
        If it exits instead (the port in use, say), with the end of its log.
    """
    from ..nodes.rig_client import wait_until

    process = start_node("live_view", parameters={"port": port, **parameters}, env=env, log=log)

    def serving():
        match = re.search(r"Foxglove live view on ws://\S+:(\d+)", Path(log.name).read_text())
        return int(match.group(1)) if match else None

    wait_until(lambda: not process.alive() or serving() is not None, 30, "live_view to serve")
    if not process.alive():
        raise SmaError(f"live view: {process.last_words()}")
    return process, serving()
