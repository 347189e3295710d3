"""The rigs a campaign drives: one the driver launched, or one it attached to.

Both kinds answer the driver's questions alike: wait until the rig is ready
(its nodes heard and connected), check its health, recover a lost node. A
launched rig's nodes are processes of the driver, and one that died is
restarted. An attached rig's nodes run elsewhere (on this host or others): a
node is lost when its heartbeat stops, the driver cannot restart it, so it
waits for the node to come back (a supervisor on its host restarts it); a rig
whose node does not come back leaves the campaign.
"""

import os
import time
from functools import partial
from pathlib import Path

from sma_msgs_py import topics

from ..core.support.errors import SmaError
from ..nodes.rig_client import RigClient, wait_until
from .launcher import dead_report, start_node, write_params_file

__all__ = [
    "NODES",
    "LOST_AFTER_S",
    "UNIQUE_AFTER_S",
    "IDENTIFIER_STORAGE",
    "NodeDied",
    "RigLost",
    "Rig",
    "LaunchedRig",
    "AttachedRig",
    "rig_directory",
    "find_rigs",
]

NODES = ("plant_simulator", "sma_controller", "identifier")
#: An attached node whose heartbeat (1 Hz) is this much older is taken as lost.
LOST_AFTER_S = 5.0
#: Attached: how long the driver listens to the heartbeats for two nodes of one name before it starts.
UNIQUE_AFTER_S = 3.5
#: The identifier's own settings on its own host: an attaching driver never pushes them.
IDENTIFIER_STORAGE = ("record_dir", "results_dir", "campaign")
#: The writers a rig's nodes wait for: node -> {output: (topic, readers in the rig)}. The
#: controller's commands have one more reader when the identifier records (:attr:`Rig.command_readers`).
WRITERS = {
    # the truth is optional to the identifier, but an emulated trial must not start before
    # the identifier can hear its truth
    "plant_simulator": {
        "sensors": (topics.SENSORS, 2),
        "trial": (topics.TRIAL, 2),
        "truth": (topics.TRUTH, 1),
    },
    "sma_controller": {"excitation": (topics.EXCITATION, 1), "commands": (topics.ACTUATOR, 1)},
}
#: How long a launched rig's nodes may take to be heard and connected.
LAUNCH_WAIT_S = 60.0


class NodeDied(Exception):
    """A node of a rig died or was lost (its message says which): its trial is lost, not the campaign."""


class RigLost(Exception):
    """An attached rig's node did not come back within the wait: the rig leaves the campaign."""


def rig_directory(out: Path, rig: str) -> Path:
    """Where a rig started by the driver keeps its bags, store and logs: ``DIR``, or ``DIR/<rig>``
    for a rig other than the default one."""
    return Path(out) if rig == topics.DEFAULT_RIG else Path(out) / rig


def _missing(what: str, names, heard, domain_id: int, wait_s: float) -> SmaError:
    """Nodes not heard (or not ``what``) on the domain within the wait: what to do about it."""
    return SmaError(
        f"no {what + ' ' if what else ''}{' or '.join(names)} on ROS_DOMAIN_ID "
        f"{domain_id} after {wait_s:g} s "
        f"(heard from: {', '.join(sorted(heard)) or 'no node'}): start it on its host "
        "(ros2 run sma_nodes NAME), or check ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_STATIC_PEERS"
    )


class Rig:
    """One rig of the campaign: its id, its client node, and what the driver counts of it.

    A subclass says how the rig came to be (:class:`LaunchedRig`, :class:`AttachedRig`).

    Parameters
    ----------
    rig_id : str
    client : RigClient
        The driver's node that speaks to this rig.
    domain_id : int
        The DDS domain of the rig's nodes.
    wait_s : float
        Attached: how long to wait for a node that is missing or lost.
    out : path
        The campaign directory (a launched rig keeps its files in :func:`rig_directory`).
    check_interrupted : callable
        Called in every wait; raises ``KeyboardInterrupt`` on Ctrl-C.
    say : callable
        ``say(text)`` tells the user what the rig is doing.
    """

    #: Whether the driver attached to the rig (else it launched its nodes).
    attached = False
    #: How long the driver listens to the heartbeats before it starts (two nodes of one name).
    listen_s = 0.0
    #: Node name -> parameters the rig keeps on its own host: the driver never pushes them.
    own_settings = {}

    def __init__(
        self, rig_id: str, client: RigClient, domain_id, wait_s, out, check_interrupted, say
    ):
        self.id = rig_id
        self.client = client
        self.domain_id = domain_id
        self.wait_s = wait_s
        self._check_interrupted = check_interrupted
        self._say = say
        self.processes = {}  # node name -> NodeProcess, for the nodes started here
        self.records_received = 0
        self.command_readers = 1  # readers of the controller's commands: the plant (+ recorder)
        self.bags = ""
        self.trials_run = 0

    @staticmethod
    def default_domain() -> int:
        """The DDS domain when neither the caller nor ``$ROS_DOMAIN_ID`` gives one."""
        raise NotImplementedError

    @staticmethod
    def default_rig_ids():
        """The rig ids when none are given; None: the rigs heard on the domain (:func:`find_rigs`)."""
        raise NotImplementedError

    def node(self, name: str) -> str:
        """``rig2/plant_simulator``: the name its heartbeats and messages give the node."""
        return self.client.qualified(name)

    def name(self, topic: str) -> str:
        return topics.in_rig(topic, self.id)

    # --- the interface ------------------------------------------------------------
    def start(self, common: dict, per_node: dict) -> None:
        """Bring the rig's nodes up with these parameters (an attached rig's run already)."""

    def check_health(self) -> bool:
        """True, or raise :class:`SmaError` when the rig cannot go on (or ``KeyboardInterrupt``)."""
        self._check_interrupted()
        return True

    def check_nodes(self) -> bool:
        """True, or raise :class:`NodeDied` for a node gone (the trial under way is lost)."""
        self._check_interrupted()
        return True

    def recover(self) -> float:
        """Bring back the nodes that died or were lost; returns the monotonic time they were all
        heard back, after which every heartbeat shows the graph as it is now."""
        raise NotImplementedError

    def wait_heard(self) -> None:
        """Until every node of the rig has been heard from."""
        self._wait(
            lambda: all(self.node(name) in self.client.heard for name in NODES),
            f"rig {self.id}'s heartbeats",
            lambda: ("", [self.node(n) for n in NODES if self.node(n) not in self.client.heard]),
        )

    def wait_connected(self, since: float = 0.0) -> None:
        """Until every node of the rig is connected, as its own heartbeat on ``/diagnostics`` says.

        Readers matched at the plant's and the controller's writers, and no
        node with an unmatched subscription: a sample published now reaches
        every node. After a recovery (``since``: :meth:`recover`'s time) only
        newer heartbeats count, and each writer must have matched as many
        readers as this driver sees on its topic: a killed reader stays in
        DDS discovery until its lease ends (20 s), so the usual counts would
        hold before the writers have matched the restarted node's readers.
        """
        nodes = {**WRITERS, "identifier": {}}

        def connected(name):
            return self.client.connected(name, since, **self._readers(nodes[name], since))

        for name in nodes:
            self._wait(
                partial(connected, name),
                f"{name} to connect (its /diagnostics heartbeat)",
                lambda: ("connected", [self.node(n) for n in nodes if not connected(n)]),
            )

    def wait_accelerations_read(self, since: float) -> None:
        """Until the plant's accelerometer writer has matched the controller's reader too (made
        when its loop came to feed them back), as heartbeats newer than ``since`` say."""
        self._wait(
            lambda: (
                self.client.connected("sma_controller", since)
                and self.client.connected("plant_simulator", since, accelerations=2)
            ),
            f"the controller to read {self.name(topics.ACCELERATIONS)}",
            lambda: ("connected", [self.node("sma_controller"), self.node("plant_simulator")]),
        )

    def _readers(self, outputs: dict, since: float) -> dict:
        """The readers each writer must have matched (see :meth:`wait_connected`)."""
        return {
            output: max(
                self.command_readers if output == "commands" else count,
                self.client.count_subscribers(self.name(topic)) if since else 0,
            )
            for output, (topic, count) in outputs.items()
        }

    def stop(self) -> dict:
        """Stop the nodes started here; their exit codes by qualified name."""
        return {}

    # --- for the subclasses -------------------------------------------------------
    def _wait(self, ready, what: str, missing) -> None:
        """Until ``ready()``, checking the rig's health; ``missing()`` -> (what, names) on a timeout."""
        try:
            wait_until(lambda: self.check_health() and ready(), self.wait_s, what)
        except TimeoutError as exc:
            raise self._not_ready(exc, *missing()) from None

    def _not_ready(self, timeout: TimeoutError, what: str, names) -> Exception:
        return timeout

    def _wait_back(self, name: str, since: float, what: str) -> None:
        """Until node ``name`` is connected in a heartbeat after ``since``, checking the rig's health.

        After the rig's wait a TimeoutError names ``what``.
        """
        wait_until(
            lambda: self.check_health() and self.client.connected(name, since=since),
            self.wait_s,
            what,
        )


class LaunchedRig(Rig):
    """A rig whose three nodes the driver starts as processes, and restarts when one dies."""

    def __init__(self, rig_id, client, domain_id, wait_s, out, check_interrupted, say):
        super().__init__(rig_id, client, domain_id, LAUNCH_WAIT_S, out, check_interrupted, say)
        self.home = rig_directory(out, rig_id)
        self.logs = {}
        self.params = None  # its params file
        self._env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id)}
        self._env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

    @staticmethod
    def default_domain() -> int:
        return 100 + os.getpid() % 100

    @staticmethod
    def default_rig_ids():
        return [topics.DEFAULT_RIG]

    def start(self, common, per_node):
        (self.home / "logs").mkdir(parents=True, exist_ok=True)
        self.params = write_params_file(self.home / "logs" / "params.yaml", common, per_node)
        for name in NODES:
            self.logs[name] = open(self.home / "logs" / f"{name}.log", "a")
            self.processes[name] = self._start_node(name)

    def _start_node(self, name):
        return start_node(name, (self.params,), env=self._env, log=self.logs[name], rig=self.id)

    def check_health(self):
        super().check_health()
        dead = dead_report(self.processes.values())
        if dead is not None:
            raise SmaError(dead)
        return True

    def check_nodes(self):
        super().check_nodes()
        dead = [self.node(name) for name, p in self.processes.items() if not p.alive()]
        if dead:
            raise NodeDied(f"{', '.join(dead)} died")
        return True

    def recover(self):
        """Restart the nodes that died; each is waited for until it speaks, connected."""
        heard = time.monotonic()
        for name, process in list(self.processes.items()):
            if not process.alive():
                self._say(f"restarting {self.node(name)} (exit code {process.popen.returncode})")
                restarted = time.monotonic()
                self.processes[name] = self._start_node(name)
                # a killed node stays in DDS discovery for a while: wait for the new one to speak
                self._wait_back(name, restarted, f"the restarted {self.node(name)} to connect")
                heard = time.monotonic()
        return heard

    def stop(self):
        codes = {p.name: p.stop() for p in self.processes.values()}
        for log in self.logs.values():
            log.close()
        self.processes.clear()
        return codes


class AttachedRig(Rig):
    """A rig whose nodes run already, here or on other hosts; a lost node is waited for."""

    attached = True
    listen_s = UNIQUE_AFTER_S
    own_settings = {"identifier": IDENTIFIER_STORAGE}

    @staticmethod
    def default_domain() -> int:
        return 0

    @staticmethod
    def default_rig_ids():
        return None

    def check_health(self):
        """Two nodes of one name on the domain (two rigs with one id) stop the campaign."""
        super().check_health()
        for name in NODES:
            twins = self.client.duplicates(name)
            if twins:
                raise SmaError(
                    f"two {name} nodes speak for rig {self.id} on ROS_DOMAIN_ID {self.domain_id} "
                    f"({' and '.join(twins)}): stop one, or give each rig its own id "
                    f"(--ros-args {' '.join(topics.rig_arguments('rig2'))}, say)"
                )
        return True

    def check_nodes(self):
        self.check_health()
        lost = self._lost_nodes()
        if lost:
            raise NodeDied(
                f"{', '.join(map(self.node, lost))} lost (no heartbeat for {LOST_AFTER_S:g} s)"
            )
        return True

    def _lost_nodes(self) -> list:
        """Nodes whose last heartbeat is older than :data:`LOST_AFTER_S`."""
        now = time.monotonic()
        return [
            name
            for name in NODES
            if now - self.client.heard.get(self.node(name), (0.0, {}))[0] > LOST_AFTER_S
        ]

    def recover(self):
        """Wait for every lost node to speak again; one that does not raises :class:`RigLost`."""
        lost = {
            name: self.client.heard.get(self.node(name), (0.0, {}))[0]
            for name in self._lost_nodes()
        }
        for name, last in lost.items():
            self._say(
                f"{self.node(name)} is lost; waiting up to {self.wait_s:g} s for it to come back "
                "(it cannot be restarted from here)"
            )
            try:
                self._wait_back(name, last, f"{self.node(name)} to come back")
            except TimeoutError:
                raise RigLost(
                    f"{self.node(name)} did not come back within {self.wait_s:g} s"
                ) from None
        return time.monotonic()

    def _not_ready(self, timeout, what, names):
        return _missing(what, names, list(self.client.heard), self.domain_id, self.wait_s)


def _heard_rigs(client) -> dict:
    """Rig id -> the names of its nodes heard on the domain."""
    found = {}
    for qualified in list(client.heard):  # the executor thread adds to it
        rig, _, name = qualified.rpartition("/")
        if name in NODES and "/" not in rig and rig:
            found.setdefault(rig, set()).add(name)
    return found


def find_rigs(client, domain_id, wait_s, check_interrupted, say) -> list:
    """The ids of every rig whose three nodes ``client`` hears within ``wait_s``, sorted.

    Rigs that speak a little later than the first one are still found; an
    incomplete rig is named through ``say(text)`` and ignored.
    """

    def complete():
        check_interrupted()
        return [rig for rig, names in _heard_rigs(client).items() if len(names) == 3]

    try:
        wait_until(complete, wait_s, "a rig's heartbeats")
    except TimeoutError:
        raise _missing("", list(NODES), list(client.heard), domain_id, wait_s) from None
    listened = time.monotonic() + UNIQUE_AFTER_S
    wait_until(lambda: time.monotonic() > listened, UNIQUE_AFTER_S + 5, "more heartbeats")
    for rig, names in sorted(_heard_rigs(client).items()):
        if len(names) < 3:
            say(f"ignoring rig {rig}: no {' or '.join(n for n in NODES if n not in names)} heard")
    found = sorted(complete())
    say(f"found {len(found)} rig(s) on ROS_DOMAIN_ID {domain_id}: {', '.join(found)}")
    return found
