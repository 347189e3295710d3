"""The paper's campaign through the node graph: ``sma-rig campaign --graph``.

It starts one or more rigs (``plant_simulator``, ``sma_controller`` and
``identifier`` as separate processes, each rig in its namespace ``/<rig id>``)
on a private DDS domain, or drives rigs already running, and walks them
through the experiment with their own services and parameters:

1. the ``design`` population (healthy, open loop);
2. for each closed-loop case, the SMA gain designed here from every rig's
   identified design trials (:func:`sma_nodes.core.campaign.design_case`,
   the offline campaign's design step), given to each controller as its
   ``gain`` parameter;
3. each case's healthy and damaged populations, the damage injected through
   the plant's ``damage.fraction`` parameter.

The trials of a population are farmed out to whichever rig is free; a trial
a rig loses (a node died, the plant aborted it, it has a gap) goes back to
the queue, for any rig. The random streams are keyed by (seed, population,
index), never by rig, so the numbers equal ``sma-rig campaign`` (offline)
for the same config, whatever the number of rigs and whichever ran what.

Each rig's identifier records its bags and stores every trial's result; it
publishes each stored record, and the driver keeps a copy of every rig's in
``DIR/trials`` (the two may live on different hosts). A trial whose result
is stored is never run again, so an interrupted campaign resumes where it
stopped.

With ``start_nodes=False`` (``--attach``) the driver drives rigs that run
already, on this host or others, on the current ``ROS_DOMAIN_ID`` and with
the user's discovery settings. It pushes the campaign's settings to them
through their parameters; a node it loses (no heartbeat) cannot be restarted
from here, so it waits for the node to come back, then runs the lost trial
again. A rig that does not come back leaves the campaign, and the others
finish it.
"""

import os
import sys
import threading
import time
from collections import deque
from pathlib import Path

from std_msgs.msg import String

from sma_msgs_py import topics
from sma_msgs_py.convert import MessageError, read_record

from ..core.campaign import design_case
from ..core.config import CampaignConfig
from ..core.errors import SmaError
from ..core.results import build_document, case_entry
from ..core.trial import campaign_damage, noise_levels
from ..identifier.store import ResultStore
from ..nodes.common import StopSignals
from .client import InProcessGraph, RigClient, wait_until
from .launcher import dead_report, start_node, write_params_file

__all__ = ["GraphCampaign", "node_parameters", "rig_ids", "rig_directory"]


class _NodeDied(Exception):
    """A node process of a rig died (its message says which)."""


class _RigLost(Exception):
    """An attached rig's node did not come back within the wait: the rig leaves the campaign."""


NODES = ("plant_simulator", "sma_controller", "identifier")
#: An attached node whose heartbeat (1 Hz) is this much older is taken as lost.
LOST_AFTER_S = 5.0
#: Attached: how long the driver listens to the heartbeats for two nodes of one name before it starts.
UNIQUE_AFTER_S = 3.5
#: The identifier's own settings on its own host: an attaching driver never pushes them.
IDENTIFIER_STORAGE = ("record_dir", "results_dir", "campaign")


def rig_ids(rigs=None, names=None) -> list:
    """The ids of the rigs a campaign starts: ``names``, else ``rig`` for one rig, ``rig1``... for more.

    ``names`` is a sequence of ids or one comma-separated string of them (``rig1,rig2``).

    Raises
    ------
    SmaError
        For fewer than one rig, a bad or repeated id, or ``rigs`` that disagrees with ``names``.
    """
    if names is not None:
        names = [n.strip() for n in names.split(",")] if isinstance(names, str) else list(names)
        if not names:
            raise SmaError("no rig id given")
        for name in names:
            try:
                topics.check_rig_id(name)
            except ValueError as exc:
                raise SmaError(str(exc)) from None
        twice = sorted({name for name in names if names.count(name) > 1})
        if twice:
            raise SmaError(f"rig id {', '.join(twice)} given twice: every rig needs its own")
        if rigs is not None and rigs != len(names):
            raise SmaError(f"--rigs {rigs} but {len(names)} rig id(s): give one or the other")
        return names
    rigs = 1 if rigs is None else rigs
    if rigs < 1:
        raise SmaError(f"--rigs must be at least 1, got {rigs}")
    return [topics.DEFAULT_RIG] if rigs == 1 else [f"rig{i}" for i in range(1, rigs + 1)]


def rig_directory(out: Path, rig: str) -> Path:
    """Where a rig started by the driver keeps its bags, store and logs: ``DIR``, or ``DIR/<rig>``
    for a rig other than the default one."""
    return Path(out) if rig == topics.DEFAULT_RIG else Path(out) / rig


def node_parameters(config: CampaignConfig, out: Path, campaign: str, rig=topics.DEFAULT_RIG):
    """``(common, per_node)`` ROS parameters of one rig's three nodes for a campaign.

    The identifier keeps its own store (``identifier/`` of :func:`rig_directory`);
    the driver's copy of every rig's is ``DIR/trials``.
    """
    data = config.to_dict()
    common = {
        f"{section}.{key}": (0.0 if value is None else value)
        for section, values in data.items()
        if section != "damage"
        for key, value in values.items()
    }
    home = rig_directory(out, rig)
    per_node = {
        "plant_simulator": {"damage.spring": config.damage.spring, "damage.fraction": 0.0},
        "sma_controller": {"use_sim_time": True},
        "identifier": {
            "use_sim_time": True,
            "record_dir": str(home / "bags"),
            "results_dir": str(home / "identifier"),
            "campaign": campaign,
        },
    }
    return common, per_node


def _same(a, b) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return (
            isinstance(a, (list, tuple))
            and isinstance(b, (list, tuple))
            and len(a) == len(b)
            and all(map(_same, a, b))
        )
    return a == b


def _like(current, wanted):
    """``wanted`` in the ROS type of ``current`` (a double parameter refuses an integer)."""
    if isinstance(current, float) and isinstance(wanted, int) and not isinstance(wanted, bool):
        return float(wanted)
    if (
        isinstance(current, (list, tuple))
        and current
        and isinstance(current[0], float)
        and isinstance(wanted, (list, tuple))
    ):
        return [float(v) for v in wanted]
    return wanted


class _Rig:
    """One rig of the campaign: its id, its client node, and its processes when started here."""

    def __init__(self, rig_id: str, client: RigClient):
        self.id = rig_id
        self.client = client
        self.processes = {}  # node name -> NodeProcess
        self.logs = {}
        self.records_received = 0
        self.command_readers = 1  # readers of the controller's commands: the plant (+ recorder)
        self.params = None  # its params file, when the driver starts its nodes
        self.bags = ""
        self.trials_run = 0

    def node(self, name: str) -> str:
        """``rig2/plant_simulator``: the name its heartbeats and messages give the node."""
        return self.client.qualified(name)

    def name(self, topic: str) -> str:
        return topics.in_rig(topic, self.id)


class _TrialQueue:
    """A population's trials not stored yet, shared by the rigs' workers.

    A worker takes a trial and gives it back if it is lost, for whichever rig is
    free first. :meth:`take` waits while another rig's trial is running (it may
    come back), and returns None once every trial is stored or the campaign fails.
    """

    def __init__(self, indices, attempts: int):
        self._pending = deque(indices)
        self._running = 0
        self._lost = {}  # index -> how many times it was lost
        self._attempts = attempts
        self.failures = []
        self._changed = threading.Condition()

    def take(self, check):
        """The next trial index, or None; ``check()`` is called while waiting and may raise."""
        with self._changed:
            while not self._pending and self._running and not self.failures:
                self._changed.wait(0.2)
                check()
            if self.failures or not self._pending:
                return None
            self._running += 1
            return self._pending.popleft()

    def done(self) -> None:
        with self._changed:
            self._running -= 1
            self._changed.notify_all()

    def lost(self, index) -> int:
        """Give a lost trial back, first in line; returns how often it was lost (once it has been
        lost ``attempts`` times it is not given back)."""
        with self._changed:
            self._running -= 1
            self._lost[index] = self._lost.get(index, 0) + 1
            if self._lost[index] < self._attempts:
                self._pending.appendleft(index)
            self._changed.notify_all()
            return self._lost[index]

    def fail(self, exc) -> None:
        with self._changed:
            self.failures.append(exc)
            self._changed.notify_all()

    @property
    def unfinished(self) -> bool:
        return bool(self._pending)


class GraphCampaign:
    """One campaign run through the node graph, on one rig or several.

    Parameters
    ----------
    config : CampaignConfig
    out : path
        Campaign directory: ``trials/``, ``results.json``, and each started rig's
        ``bags/``, ``identifier/`` and ``logs/`` (:func:`rig_directory`).
    progress : callable, optional
        ``progress(case, population, done, trials, samples_per_s, eta_s, finished, total)``.
    start_nodes : bool
        Start each rig's three nodes as processes (else attach: drive rigs already running).
    domain_id : int, optional
        DDS domain of the started nodes and of the driver (attached: default
        ``$ROS_DOMAIN_ID`` or 0, as every ROS node).
    rigs : list of str, optional
        The rig ids (:func:`rig_ids`). Default: one rig, ``rig``; attached,
        every complete rig heard on the domain.
    wait_s : float
        Attached: how long to wait for a rig or node that is missing or lost.
    trial_timeout : float
        Longest wall time one trial may take before the campaign stops.
    node_overrides : dict, optional
        Extra parameters by node name, for every rig
        (e.g. ``{"plant_simulator": {"command_timeout_s": 1.0}}``).
    attempts : int
        Runs of a trial that is lost (a node died, the plant aborted it, it
        has a gap) before the campaign stops; dead nodes are restarted.
    """

    def __init__(
        self,
        config: CampaignConfig,
        out,
        progress=None,
        start_nodes=True,
        domain_id=None,
        trial_timeout=600.0,
        campaign="paper",
        attempts=5,
        node_overrides=None,
        wait_s=30.0,
        rigs=None,
    ):
        self.config = config
        self.out = Path(out)
        self.progress = progress
        self.start_nodes = start_nodes
        self.wait_s = wait_s
        # attached with no ids given: the rigs found on the domain
        self.rig_ids = (
            rig_ids(names=rigs)
            if rigs is not None
            else [topics.DEFAULT_RIG]
            if start_nodes
            else None
        )
        default_domain = 100 + os.getpid() % 100 if start_nodes else 0
        self.domain_id = (
            domain_id
            if domain_id is not None
            else int(os.environ.get("ROS_DOMAIN_ID", default_domain))
        )
        self.trial_timeout = trial_timeout
        self.campaign = campaign
        self.store = ResultStore(self.out / "trials")
        self.attempts = attempts
        self.node_overrides = node_overrides or {}
        self.retried = []  # (label, index, reason) of every lost and retried trial
        self.rigs = []  # the rigs still in the campaign
        self._every_rig = []  # and those that left it
        self.dropped = {}  # rig id -> why it left the campaign
        self._interrupted = threading.Event()
        self._progress_lock = threading.Lock()
        self._done_samples = 0
        self._start = None

    @property
    def processes(self) -> dict:
        """Every started node process, by name (``rig2/plant_simulator`` for a rig other than ``rig``)."""
        return {p.name: p for rig in self._every_rig for p in rig.processes.values()}

    # --- processes --------------------------------------------------------------
    def _start_processes(self, rig):
        home = rig_directory(self.out, rig.id)
        (home / "logs").mkdir(parents=True, exist_ok=True)
        common, per_node = node_parameters(self.config, self.out, self.campaign, rig.id)
        for name, values in self.node_overrides.items():
            per_node.setdefault(name, {}).update(values)
        rig.params = write_params_file(home / "logs" / "params.yaml", common, per_node)
        for name in NODES:
            rig.logs[name] = open(home / "logs" / f"{name}.log", "a")
            rig.processes[name] = self._start_node(rig, name)

    def _start_node(self, rig, name):
        return start_node(name, (rig.params,), env=self._env, log=rig.logs[name], rig=rig.id)

    def _check_alive(self, rig=None):
        """Raise if a started node died or (attached) two nodes speak for one; ``rig``: that rig only."""
        self._check_interrupted()
        for each in [rig] if rig is not None else self.rigs:
            if not self.start_nodes:
                self._check_unique(each)
            dead = dead_report(each.processes.values())
            if dead is not None:
                raise SmaError(dead)
        return True

    def _check_unique(self, rig):
        """Two nodes of one name on the domain (two rigs with one id) stop the campaign."""
        for name in NODES:
            twins = rig.client.duplicates(name)
            if twins:
                raise SmaError(
                    f"two {name} nodes speak for rig {rig.id} on ROS_DOMAIN_ID {self.domain_id} "
                    f"({' and '.join(twins)}): stop one, or give each rig its own id "
                    f"(--ros-args {' '.join(topics.rig_arguments('rig2'))}, say)"
                )

    def _lost_nodes(self, rig) -> list:
        """Attached nodes of ``rig`` whose last heartbeat is older than :data:`LOST_AFTER_S`."""
        now = time.monotonic()
        return [
            name
            for name in NODES
            if now - rig.client.heard.get(rig.node(name), (0.0, {}))[0] > LOST_AFTER_S
        ]

    def stop(self) -> dict:
        """Stop every started node; returns their exit codes by name."""
        codes = {name: p.stop() for name, p in self.processes.items()}
        for rig in self._every_rig:
            for log in rig.logs.values():
                log.close()
            rig.processes.clear()
        return codes

    def _wait_for_graph(self, rig):
        """Every node of ``rig`` connected, as its own heartbeat on ``/diagnostics`` says.

        Readers matched at the plant's and the controller's writers, and no
        node with an unmatched subscription: a sample published now reaches
        every node. Attached, a node missing after ``wait_s`` stops the
        campaign with a message that says which.
        """
        wanted = {
            "plant_simulator": {"sensors": 2, "trial": 2},
            "sma_controller": {"excitation": 1, "commands": rig.command_readers},
            "identifier": {},
        }
        alive = lambda: self._check_alive(rig)  # noqa: E731
        if self.start_nodes:
            rig.client.wait_connected(wanted, 60.0, alive)
            return
        try:
            rig.client.wait_connected(wanted, self.wait_s, alive)
        except TimeoutError:
            raise self._missing(
                "connected",
                [
                    rig.node(name)
                    for name, readers in wanted.items()
                    if not rig.client.connected(name, **readers)
                ],
            ) from None

    def _heard_rigs(self, client) -> dict:
        """Rig id -> the names of its nodes heard on the domain."""
        found = {}
        for qualified in list(client.heard):  # the executor thread adds to it
            rig, _, name = qualified.rpartition("/")
            if name in NODES and "/" not in rig and rig:
                found.setdefault(rig, set()).add(name)
        return found

    def _find_rigs(self, client) -> list:
        """Attached, no ids given: every rig whose three nodes are heard within ``wait_s``."""

        def complete():
            self._check_interrupted()
            return [rig for rig, names in self._heard_rigs(client).items() if len(names) == 3]

        try:
            wait_until(complete, self.wait_s, "a rig's heartbeats")
        except TimeoutError:
            raise self._missing("", list(NODES), client) from None
        # rigs that speak a little later than the first one are still found
        listened = time.monotonic() + UNIQUE_AFTER_S
        wait_until(lambda: time.monotonic() > listened, UNIQUE_AFTER_S + 5, "more heartbeats")
        for rig, names in sorted(self._heard_rigs(client).items()):
            if len(names) < 3:
                self._say(
                    f"ignoring rig {rig}: no {' or '.join(n for n in NODES if n not in names)} heard"
                )
        found = sorted(complete())
        self._say(
            f"found {len(found)} rig(s) on ROS_DOMAIN_ID {self.domain_id}: {', '.join(found)}"
        )
        return found

    def _wait_for_heartbeats(self, rig):
        """Every node of ``rig`` heard from (attached: within ``wait_s``, else a message that says which)."""
        try:
            wait_until(
                lambda: (
                    self._check_alive(rig)
                    and all(rig.node(name) in rig.client.heard for name in NODES)
                ),
                60.0 if self.start_nodes else self.wait_s,
                f"rig {rig.id}'s heartbeats",
            )
        except TimeoutError:
            if self.start_nodes:
                raise
            raise self._missing(
                "", [rig.node(n) for n in NODES if rig.node(n) not in rig.client.heard]
            ) from None

    def _missing(self, what: str, names, client=None) -> SmaError:
        heard = sorted((client or self.rigs[0].client).heard)
        return SmaError(
            f"no {what + ' ' if what else ''}{' or '.join(names)} on ROS_DOMAIN_ID "
            f"{self.domain_id} after {self.wait_s:g} s "
            f"(heard from: {', '.join(heard) or 'no node'}): start it on its host "
            "(ros2 run sma_nodes NAME), or check ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_STATIC_PEERS"
        )

    def _push_settings(self, rig):
        """Every campaign setting to ``rig``'s nodes, through their parameters.

        A read-only parameter that differs from the config stops the campaign
        (the node must be restarted with it); values already equal are not sent.
        """
        common, per_node = node_parameters(self.config, self.out, self.campaign, rig.id)
        settings = {}  # node name -> its parameters once pushed
        alive = lambda: self._check_alive(rig)  # noqa: E731
        for name in NODES:
            wanted = {**common, **per_node[name], **self.node_overrides.get(name, {})}
            if not self.start_nodes and name == "identifier":
                wanted = {k: v for k, v in wanted.items() if k not in IDENTIFIER_STORAGE}
            current = rig.client.get_remote(name, alive=alive)
            wanted = {
                k: _like(current[k], v)
                for k, v in wanted.items()
                if k in current and not _same(current[k], v)
            }
            read_only = rig.client.read_only_remote(name, list(wanted), alive=alive)
            for key, value in wanted.items():
                if read_only[key]:
                    raise SmaError(
                        f"{rig.node(name)}: read-only parameter {key} is {current[key]!r} there "
                        f"but {value!r} in the config; restart {name} with {key}:={value}"
                    )
            if wanted:
                self._set(rig, name, **wanted)
            settings[name] = {**current, **wanted}
        storage = settings["identifier"]
        if not storage["results_dir"]:
            raise SmaError(
                f"{rig.node('identifier')}: results_dir is empty, so it stores and publishes no "
                "results; set results_dir (and record_dir for bags) on the identifier's host"
            )
        rig.bags = storage["record_dir"]
        rig.command_readers = 2 if storage["record_dir"] else 1

    def _on_record(self, rig, msg):
        try:
            name, document = read_record(msg)
            self.store.write_record(name, document)
        except (MessageError, ValueError) as exc:
            self._say(f"ignoring a malformed result record from rig {rig.id}: {exc}")
        rig.records_received += 1

    def _wait_for_records(self, rig):
        """Until the copy in ``DIR/trials`` holds every record ``rig``'s identifier has published."""

        def caught_up():
            self._check_alive(rig)
            heard = rig.client.heard.get(rig.node("identifier"), (0.0, {}))[1]
            return "records" in heard and rig.records_received >= int(heard["records"])

        wait_until(caught_up, max(self.wait_s, 30.0), f"rig {rig.id}'s stored records")

    # --- driving ------------------------------------------------------------------
    def _set(self, rig, node, alive=None, **values):
        result = rig.client.set_remote(
            node, alive=alive or (lambda: self._check_alive(rig)), **values
        )
        if not result.successful:
            raise SmaError(f"{rig.node(node)} refused {values}: {result.reason}")

    def _design(self, mode):
        """The case's gain, designed from every rig's identified design trials; None in open loop."""
        if mode == "open_loop":
            return None
        trials = [result for _, result in self.store.load_trials().get("design", [])]
        design = design_case(self.config, trials, mode)
        identified = sum(r.ok for r in trials)
        self.store.save_design(mode, design, identified)
        self._say(
            f"{mode} gain from {identified} design trials: stiffness error "
            f"{design.stiffness_error():.2e}, spectral radius {design.spectral_radius:.4f}"
        )
        return design.gain

    def _setups(self, mode, gain, population, label) -> dict:
        """What every rig's nodes are set to for one population: node name -> parameters."""
        measurement, process = noise_levels(self.config, mode, gain)
        damage = campaign_damage(self.config, population)
        return {
            "plant_simulator": {
                "label": label,
                "population": population,
                "damage.fraction": damage[1] if damage else 0.0,
                "measurement_noise_std": measurement.tolist(),
                "process_noise_std": process.tolist(),
            },
            "sma_controller": {
                "mode": mode,
                "gain_source": "parameter",
                **({} if gain is None else {"gain": gain.ravel().tolist()}),
            },
        }

    def _run_population(self, mode, gain, population, label):
        """Every trial of a population not stored yet, on whichever rig is free."""
        trials = self.config.trial.trials
        done = self.store.done_indices(label)
        self._population_done = 0
        for _ in sorted(done):
            self._tick(mode, label, trials, skipped=True)
        queue = [index for index in range(trials) if index not in done]
        if not queue:
            return
        setups = self._setups(mode, gain, population, label)
        work = _TrialQueue(queue, self.attempts)

        def run_on(rig):
            try:
                self._ready(rig, setups)
                while (index := work.take(self._check_interrupted)) is not None:
                    reason = self._run_trial(rig, label, index)
                    if reason is None:
                        work.done()
                        rig.trials_run += 1
                        self._tick(mode, label, trials)
                        continue
                    self.retried.append((label, index, reason))
                    lost = work.lost(index)
                    last = lost >= self.attempts
                    self._say(
                        f"{label} trial {index} attempt {lost} lost on /{rig.id} "
                        f"({reason}); " + ("giving up" if last else "retrying")
                    )
                    if last:
                        work.fail(
                            SmaError(f"{label} trial {index} failed {lost} times; last: {reason}")
                        )
                        return
                    self._recover(rig)
                    # DDS discovery of a restarted node finishes at the writers a little later than
                    # at its readers, which is all a heartbeat shows: back off before the next attempt
                    time.sleep(min(2.0 ** (lost - 1), 8.0))
                    self._ready(rig, setups)  # a restarted node starts from its params file
            except _RigLost as exc:
                self.dropped[rig.id] = str(exc)
                self._say(f"rig /{rig.id} leaves the campaign: {exc}")
            except BaseException as exc:  # Ctrl-C included: the main thread raises it
                work.fail(exc)

        workers = [
            threading.Thread(target=run_on, args=(rig,), name=f"rig {rig.id}", daemon=True)
            for rig in self.rigs
        ]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
        self.rigs = [rig for rig in self.rigs if rig.id not in self.dropped]
        if work.failures:
            raise work.failures[0]
        if work.unfinished:
            reasons = "; ".join(self.dropped.values())
            raise SmaError(
                (
                    reasons
                    if len(self._every_rig) == 1
                    else f"every rig left the campaign ({reasons})"
                )
                + "; the stored trials are kept: run the same command again to resume"
            )

    def _ready(self, rig, setups):
        """Set ``rig``'s nodes up for a population; a node lost meanwhile is waited for (attached)
        or restarted, then set up again."""
        for _ in range(self.attempts):
            try:
                for name, values in setups.items():
                    self._set(rig, name, alive=lambda: self._none_died(rig), **values)
                return
            except _NodeDied as exc:
                self._say(f"/{rig.id} lost a node while being set up ({exc})")
                self._recover(rig)
        raise SmaError(f"/{rig.id} lost a node every time it was set up ({self.attempts} times)")

    def _run_trial(self, rig, label, index):
        """Run one trial on ``rig``; None when its result is stored, else why it was lost."""
        alive = lambda: self._none_died(rig)  # noqa: E731
        try:
            self._set(rig, "plant_simulator", alive=alive, trial_index=index)
            response = rig.client.call(rig.name(topics.NEW_TRIAL), alive=alive)
        except _NodeDied as exc:
            return str(exc)
        if not response.success:
            raise SmaError(f"{rig.node('plant_simulator')} refused a new trial: {response.message}")
        trial_id = int(response.message)
        outcome = {}

        def settled():
            try:
                self._none_died(rig)
            except _NodeDied as exc:
                outcome["reason"] = str(exc)
                return True
            if index in self.store.done_indices(label):
                outcome["reason"] = None
            else:
                invalid = self.store.invalid(label, index, trial_id)
                if invalid is not None:
                    outcome["reason"] = invalid
            return "reason" in outcome

        wait_until(settled, self.trial_timeout, f"{label} trial {index} on rig {rig.id}")
        return outcome["reason"]

    def _none_died(self, rig):
        self._check_interrupted()
        dead = [rig.node(name) for name, p in rig.processes.items() if not p.alive()]
        if dead:
            raise _NodeDied(f"{', '.join(dead)} died")
        if self.start_nodes:
            return True
        self._check_unique(rig)
        lost = self._lost_nodes(rig)
        if lost:
            raise _NodeDied(
                f"{', '.join(map(rig.node, lost))} lost (no heartbeat for {LOST_AFTER_S:g} s)"
            )
        return True

    def _check_interrupted(self):
        """Ctrl-C, raised here: at a known point of a wait, never inside a finalizer that would swallow it."""
        if self._interrupted.is_set():
            raise KeyboardInterrupt

    def _recover(self, rig):
        """Restart ``rig``'s nodes that died (attached: wait for them), then wait for it to be connected."""
        if not self.start_nodes:
            return self._wait_for_return(rig)
        for name, process in list(rig.processes.items()):
            if not process.alive():
                self._say(f"restarting {rig.node(name)} (exit code {process.popen.returncode})")
                restarted = time.monotonic()
                rig.processes[name] = self._start_node(rig, name)
                # a killed node stays in DDS discovery for a while: wait for the new one to speak
                wait_until(
                    lambda: self._check_alive(rig) and rig.client.connected(name, since=restarted),
                    60,
                    f"the restarted {rig.node(name)} to connect",
                )
        self._wait_for_graph(rig)

    def _wait_for_return(self, rig):
        """Attached: wait for every lost node of ``rig`` to speak again (a supervisor restarts it),
        then set it up again. One that does not come back raises :class:`_RigLost`."""
        lost = {
            name: rig.client.heard.get(rig.node(name), (0.0, {}))[0]
            for name in self._lost_nodes(rig)
        }
        for name, last in lost.items():
            self._say(
                f"{rig.node(name)} is lost; waiting up to {self.wait_s:g} s for it to come back "
                "(it cannot be restarted from here)"
            )
            try:
                wait_until(
                    lambda: self._check_alive(rig) and rig.client.connected(name, since=last),
                    self.wait_s,
                    f"{rig.node(name)} to come back",
                )
            except TimeoutError:
                raise _RigLost(
                    f"{rig.node(name)} did not come back within {self.wait_s:g} s"
                ) from None
        self._push_settings(rig)  # a restarted node starts from its own parameters
        self._wait_for_graph(rig)

    def _say(self, text):
        print(f"campaign: {text}", file=sys.stderr, flush=True)

    def _tick(self, case, label, trials, skipped=False):
        with self._progress_lock:
            self._finished += 1
            self._population_done += 1
            if not skipped:
                self._done_samples += self.config.trial.samples
                self._ran += 1
            if self.progress is None:
                return
            elapsed = max(time.monotonic() - self._start, 1e-9)
            rate = self._done_samples / elapsed
            eta = (self._total - self._finished) * (elapsed / self._ran if self._ran else 0.0)
            self.progress(
                case,
                label.split("/")[-1],
                self._population_done,
                trials,
                rate,
                eta,
                self._finished,
                self._total,
            )

    def run(self) -> dict:
        """Run (or resume) the campaign; returns the ``results.json`` document.

        Ctrl-C (or SIGTERM) raises ``KeyboardInterrupt`` at the next check of a wait (see
        :meth:`_check_interrupted`); what is stored is kept for a resume.
        """
        if threading.current_thread() is not threading.main_thread():
            return self._run()
        with StopSignals() as signals:
            self._interrupted = signals.stopped
            return self._run()

    def _add_rig(self, rig_id):
        client = self.graph.add(RigClient, name=f"campaign_driver_{rig_id}", rig=rig_id)
        rig = _Rig(rig_id, client)
        client.create_subscription(
            String,
            rig.name(topics.RESULT_RECORDS),
            lambda msg: self._on_record(rig, msg),
            topics.RECORDS_QOS,
        )
        self.rigs.append(rig)
        self._every_rig.append(rig)
        return rig

    def _run(self) -> dict:
        cases = list(self.config.control.cases)
        self._total = self.config.trial.trials * (1 + 2 * len(cases))
        self._finished = self._ran = 0
        self._start = time.monotonic()
        self._env = {**os.environ, "ROS_DOMAIN_ID": str(self.domain_id)}
        self._env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.graph = InProcessGraph(self.domain_id)
        self.graph.start()  # nodes added later join the spinning executor
        try:
            if self.rig_ids is None:
                self.rig_ids = self._find_rigs(self.graph.add(RigClient, name="campaign_driver"))
            for rig_id in self.rig_ids:
                rig = self._add_rig(rig_id)
                if self.start_nodes:
                    self._start_processes(rig)
            for rig in self.rigs:
                self._wait_for_heartbeats(rig)
            if not self.start_nodes:
                # a few heartbeats each, so that two nodes of one name show as two instances
                listened = time.monotonic() + UNIQUE_AFTER_S
                wait_until(
                    lambda: self._check_alive() and time.monotonic() > listened,
                    UNIQUE_AFTER_S + 5,
                    "more heartbeats",
                )
            for rig in self.rigs:
                self._push_settings(rig)
                self._wait_for_graph(rig)
                self._wait_for_records(rig)
            self._run_population("open_loop", None, "design", "design")
            gains = {}
            for mode in cases:
                gains[mode] = self._design(mode)
                for population in ("healthy", "damaged"):
                    self._run_population(mode, gains[mode], population, f"{mode}/{population}")
            return self.document(gains)
        finally:
            self.graph.close()

    # --- results ----------------------------------------------------------------
    def document(self, gains) -> dict:
        """The campaign's results, in the offline campaign's schema."""
        stored = self.store.load_trials()

        def results(label):
            return [r for _, r in stored.get(label, [])]

        designs = {mode: self.store.load_design(mode) for mode in gains if mode != "open_loop"}
        cases = {
            mode: case_entry(
                self.config, mode, gain, results(f"{mode}/healthy"), results(f"{mode}/damaged")
            )
            for mode, gain in gains.items()
        }
        document = build_document(self.config, results("design"), designs, cases)
        document["graph"] = {
            "domain_id": self.domain_id,
            "attached": not self.start_nodes,
            "rigs": {rig.id: {"bags": rig.bags, "trials_run": rig.trials_run} for rig in self.rigs},
            "left": dict(self.dropped),
        }
        return document
