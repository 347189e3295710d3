"""The paper's campaign through the node graph: ``sma-rig campaign --graph``.

It starts ``plant_simulator``, ``sma_controller`` and ``identifier`` as
separate processes on a private DDS domain (or drives nodes already
running) and walks them through the experiment with their own services and
parameters:

1. the ``design`` population (healthy, open loop); the identifier averages it;
2. for each closed-loop case, the identifier's ``design_gain`` service, whose
   gain the controller takes from the topic;
3. each case's healthy and damaged populations, the damage injected through
   the plant's ``damage.fraction`` parameter.

The identifier records the bags and stores every trial's result; it
publishes each stored record, and the driver keeps a copy in ``DIR/trials``
(the two may live on different hosts). A trial whose result is stored is
never run again, so an interrupted campaign resumes where it stopped. The
random streams are the offline campaign's, so the numbers equal
``sma-rig campaign`` (offline) for the same config.

With ``start_nodes=False`` (``--attach``) the driver drives nodes that run
already, on this host or others, on the current ``ROS_DOMAIN_ID`` and with
the user's discovery settings. It pushes the campaign's settings to them
through their parameters; a node it loses (no heartbeat) cannot be restarted
from here, so it waits for the node to come back, then runs the lost trial
again.
"""

import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
from std_msgs.msg import String

from sma_msgs_py import topics
from sma_msgs_py.convert import MessageError, read_record

from ..core.config import CampaignConfig
from ..core.errors import SmaError
from ..core.results import build_document, case_entry
from ..core.trial import campaign_damage, noise_levels
from ..identifier.store import ResultStore
from ..nodes.common import StopSignals
from .client import InProcessGraph, RigClient, wait_until
from .launcher import dead_report, start_node, write_params_file

__all__ = ["GraphCampaign", "node_parameters"]


class _NodeDied(Exception):
    """A node process of the campaign died (its message says which)."""


NODES = ("plant_simulator", "sma_controller", "identifier")
#: An attached node whose heartbeat (1 Hz) is this much older is taken as lost.
LOST_AFTER_S = 5.0
#: Attached: how long the driver listens to the heartbeats for two nodes of one name before it starts.
UNIQUE_AFTER_S = 3.5
#: The identifier's own settings on its own host: an attaching driver never pushes them.
IDENTIFIER_STORAGE = ("record_dir", "results_dir", "campaign")


def node_parameters(config: CampaignConfig, out: Path, campaign: str):
    """``(common, per_node)`` ROS parameters of the three nodes for a campaign.

    The identifier keeps its own store (``DIR/identifier``); the driver's copy
    of it is ``DIR/trials``.
    """
    data = config.to_dict()
    common = {
        f"{section}.{key}": (0.0 if value is None else value)
        for section, values in data.items()
        if section != "damage"
        for key, value in values.items()
    }
    per_node = {
        "plant_simulator": {"damage.spring": config.damage.spring, "damage.fraction": 0.0},
        "sma_controller": {"use_sim_time": True},
        "identifier": {
            "use_sim_time": True,
            "record_dir": str(out / "bags"),
            "results_dir": str(out / "identifier"),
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


class GraphCampaign:
    """One campaign run through the node graph.

    Parameters
    ----------
    config : CampaignConfig
    out : path
        Campaign directory: ``bags/``, ``trials/``, ``logs/``, ``results.json``.
    progress : callable, optional
        ``progress(case, population, trial, trials, samples_per_s, eta_s, done, total)``.
    start_nodes : bool
        Start the three nodes as processes (else attach: drive nodes already running).
    domain_id : int, optional
        DDS domain of the started nodes and of the driver (attached: default
        ``$ROS_DOMAIN_ID`` or 0, as every ROS node).
    wait_s : float
        Attached: how long to wait for a node that is missing or lost.
    trial_timeout : float
        Longest wall time one trial may take before the campaign stops.
    node_overrides : dict, optional
        Extra parameters by node name (e.g. ``{"plant_simulator": {"command_timeout_s": 1.0}}``).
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
    ):
        self.config = config
        self.out = Path(out)
        self.progress = progress
        self.start_nodes = start_nodes
        self.wait_s = wait_s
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
        self._interrupted = threading.Event()
        self.processes = {}
        self._logs = {}
        self._done_samples = 0
        self._start = None

    # --- processes --------------------------------------------------------------
    def _start_processes(self):
        (self.out / "logs").mkdir(parents=True, exist_ok=True)
        common, per_node = node_parameters(self.config, self.out, self.campaign)
        for name, values in self.node_overrides.items():
            per_node.setdefault(name, {}).update(values)
        self._params = write_params_file(self.out / "logs" / "params.yaml", common, per_node)
        self._env = {**os.environ, "ROS_DOMAIN_ID": str(self.domain_id)}
        self._env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        for name in NODES:
            self._logs[name] = open(self.out / "logs" / f"{name}.log", "a")
            self.processes[name] = start_node(
                name, (self._params,), env=self._env, log=self._logs[name]
            )

    def _check_alive(self):
        self._check_interrupted()
        if not self.start_nodes:
            self._check_unique()
        dead = dead_report(self.processes.values())
        if dead is not None:
            raise SmaError(dead)
        return True

    def _check_unique(self):
        """Two nodes of one name on the domain (two rigs with one ``rig_id``) stop the campaign."""
        for name in NODES:
            twins = self.client.duplicates(name)
            if twins:
                raise SmaError(
                    f"two {name} nodes speak on ROS_DOMAIN_ID {self.domain_id} ({' and '.join(twins)}): "
                    "stop one, or give each rig its own domain"
                )

    def _lost_nodes(self) -> list:
        """Attached nodes whose last heartbeat is older than :data:`LOST_AFTER_S`."""
        now = time.monotonic()
        return [
            name for name in NODES if now - self.client.heard.get(name, (0.0, {}))[0] > LOST_AFTER_S
        ]

    def stop(self) -> dict:
        codes = {name: p.stop() for name, p in self.processes.items()}
        for log in self._logs.values():
            log.close()
        self.processes.clear()
        return codes

    def _wait_for_graph(self):
        """Every node connected, as its own heartbeat on ``/diagnostics`` says.

        Readers matched at the plant's and the controller's writers, and no
        node with an unmatched subscription: a sample published now reaches
        every node. Attached, a node missing after ``wait_s`` stops the
        campaign with a message that says which.
        """
        commands = (
            2 if self._identifier_records else 1
        )  # the plant, and the identifier recording them
        wanted = {
            "plant_simulator": {"sensors": 2, "trial": 2},
            "sma_controller": {"excitation": 1, "commands": commands},
            "identifier": {},
        }
        if self.start_nodes:
            self.client.wait_connected(wanted, 60.0, self._check_alive)
            return
        try:
            self.client.wait_connected(wanted, self.wait_s, self._check_alive)
        except TimeoutError:
            raise self._missing(
                "connected",
                [
                    name
                    for name, readers in wanted.items()
                    if not self.client.connected(name, **readers)
                ],
            ) from None

    def _wait_for_heartbeats(self):
        """Every node heard from at least once (attached: within ``wait_s``, else a message that says which)."""
        try:
            wait_until(
                lambda: self._check_alive() and all(name in self.client.heard for name in NODES),
                60.0 if self.start_nodes else self.wait_s,
                "the nodes' heartbeats",
            )
        except TimeoutError:
            if self.start_nodes:
                raise
            raise self._missing(
                "", [name for name in NODES if name not in self.client.heard]
            ) from None
        if not self.start_nodes:
            # a few heartbeats each, so that two nodes of one name show as two instances
            listened = time.monotonic() + UNIQUE_AFTER_S
            wait_until(
                lambda: self._check_alive() and time.monotonic() > listened,
                UNIQUE_AFTER_S + 5,
                "more heartbeats",
            )

    def _missing(self, what: str, names) -> SmaError:
        return SmaError(
            f"no {what + ' ' if what else ''}{' or '.join(names)} on ROS_DOMAIN_ID "
            f"{self.domain_id} after {self.wait_s:g} s "
            f"(heard from: {', '.join(sorted(self.client.heard)) or 'no node'}): start it on its host "
            "(ros2 run sma_nodes NAME), or check ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_STATIC_PEERS"
        )

    def _push_settings(self):
        """Every campaign setting to the nodes, through their parameters.

        A read-only parameter that differs from the config stops the campaign
        (the node must be restarted with it); values already equal are not sent.
        """
        common, per_node = node_parameters(self.config, self.out, self.campaign)
        settings = {}  # node name -> its parameters once pushed
        for name in NODES:
            wanted = {**common, **per_node[name], **self.node_overrides.get(name, {})}
            if not self.start_nodes and name == "identifier":
                wanted = {k: v for k, v in wanted.items() if k not in IDENTIFIER_STORAGE}
            current = self.client.get_remote(name, alive=self._check_alive)
            wanted = {
                k: _like(current[k], v)
                for k, v in wanted.items()
                if k in current and not _same(current[k], v)
            }
            read_only = self.client.read_only_remote(name, list(wanted), alive=self._check_alive)
            for key, value in wanted.items():
                if read_only[key]:
                    raise SmaError(
                        f"{name}: read-only parameter {key} is {current[key]!r} there but {value!r} in the config; "
                        f"restart {name} with {key}:={value}"
                    )
            if wanted:
                self._set(name, **wanted)
            settings[name] = {**current, **wanted}
        storage = settings["identifier"]
        if not storage["results_dir"]:
            raise SmaError(
                "identifier: results_dir is empty, so it stores and publishes no results; "
                "set results_dir (and record_dir for bags) on the identifier's host"
            )
        self._bags = storage["record_dir"]
        self._identifier_records = bool(storage["record_dir"])

    def _on_record(self, msg):
        try:
            name, document = read_record(msg)
            self.store.write_record(name, document)
        except (MessageError, ValueError) as exc:
            self._say(f"ignoring a malformed result record: {exc}")
        self._records_received += 1

    def _wait_for_records(self):
        """Until the copy in ``DIR/trials`` holds every record the identifier has published."""

        def caught_up():
            self._check_alive()
            heard = self.client.heard.get("identifier", (0.0, {}))[1]
            return "records" in heard and self._records_received >= int(heard["records"])

        wait_until(caught_up, max(self.wait_s, 30.0), "the identifier's stored records")

    # --- driving ------------------------------------------------------------------
    def _set(self, node, alive=None, **values):
        result = self.client.set_remote(node, alive=alive or self._check_alive, **values)
        if not result.successful:
            raise SmaError(f"{node} refused {values}: {result.reason}")

    def _use_gain(self, mode):
        """Design the case's gain with the identifier and switch the controller to it."""
        if mode == "open_loop":
            self._set("sma_controller", mode="open_loop", gain_source="parameter")
            return None
        self._set("identifier", design_mode=mode)
        self.store.forget_design(mode)
        response = self.client.call(topics.DESIGN_GAIN, alive=self._check_alive)
        if not response.success:
            raise SmaError(f"the identifier could not design the {mode} gain: {response.message}")
        wait_until(
            lambda: self._check_alive() and self.store.load_design(mode) is not None,
            30,
            f"the identifier's {mode} design record",
        )

        def switched():
            return self.client.set_remote(
                "sma_controller", alive=self._check_alive, mode=mode, gain_source="topic"
            ).successful

        wait_until(
            lambda: self._check_alive() and switched(),
            30,
            f"the controller to take the designed {mode} gain",
        )
        return np.asarray(self.store.load_design(mode)["gain"])

    def _run_population(self, mode, gain, population, label):
        trials = self.config.trial.trials
        done = self.store.done_indices(label)
        measurement, process = noise_levels(self.config, mode, gain)
        damage = campaign_damage(self.config, population)
        plant_setup = {
            "label": label,
            "population": population,
            "damage.fraction": damage[1] if damage else 0.0,
            "measurement_noise_std": measurement.tolist(),
            "process_noise_std": process.tolist(),
        }
        self._set("plant_simulator", **plant_setup)
        for index in range(trials):
            if index in done:
                self._tick(mode, label, index, trials, skipped=True)
                continue
            for attempt in range(1, self.attempts + 1):
                reason = self._run_trial(label, index)
                if reason is None:
                    break
                self.retried.append((label, index, reason))
                self._say(
                    f"{label} trial {index} attempt {attempt} lost ({reason}); "
                    + ("retrying" if attempt < self.attempts else "giving up")
                )
                self._recover()
                # DDS discovery of a restarted node finishes at the writers a little later than at its
                # readers, which is all a heartbeat shows: back off before the next attempt
                time.sleep(min(2.0 ** (attempt - 1), 8.0))
                self._set(
                    "plant_simulator", **plant_setup
                )  # a restarted plant starts from its params file
            else:
                raise SmaError(
                    f"{label} trial {index} failed {self.attempts} times; last: {reason}"
                )
            self._tick(mode, label, index, trials)

    def _run_trial(self, label, index):
        """Run one trial; None when its result is stored, else why it was lost."""
        try:
            self._set("plant_simulator", alive=self._none_died, trial_index=index)
            response = self.client.call(topics.NEW_TRIAL, alive=self._none_died)
        except _NodeDied as exc:
            return str(exc)
        if not response.success:
            raise SmaError(f"the plant refused a new trial: {response.message}")
        trial_id = int(response.message)
        outcome = {}

        def settled():
            try:
                self._none_died()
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

        wait_until(settled, self.trial_timeout, f"{label} trial {index}")
        return outcome["reason"]

    def _none_died(self):
        self._check_interrupted()
        dead = [name for name, p in self.processes.items() if not p.alive()]
        if dead:
            raise _NodeDied(f"{', '.join(dead)} died")
        if self.start_nodes:
            return True
        self._check_unique()
        lost = self._lost_nodes()
        if lost:
            raise _NodeDied(f"{', '.join(lost)} lost (no heartbeat for {LOST_AFTER_S:g} s)")
        return True

    def _check_interrupted(self):
        """Ctrl-C, raised here: at a known point of a wait, never inside a finalizer that would swallow it."""
        if self._interrupted.is_set():
            raise KeyboardInterrupt

    def _recover(self):
        """Restart the nodes that died (attached: wait for them), then wait for the graph to be connected again."""
        if not self.start_nodes:
            return self._wait_for_return()
        for name, process in list(self.processes.items()):
            if not process.alive():
                self._say(f"restarting {name} (exit code {process.popen.returncode})")
                restarted = time.monotonic()
                self.processes[name] = start_node(
                    name, (self._params,), env=self._env, log=self._logs[name]
                )
                # a killed node stays in DDS discovery for a while: wait for the new one to speak
                wait_until(
                    lambda: self._check_alive() and self.client.connected(name, since=restarted),
                    60,
                    f"the restarted {name} to connect",
                )
        self._wait_for_graph()

    def _wait_for_return(self):
        """Attached: wait for every lost node to speak again (a supervisor restarts it), then set it up again."""
        lost = {name: self.client.heard.get(name, (0.0, {}))[0] for name in self._lost_nodes()}
        for name, last in lost.items():
            self._say(
                f"{name} is lost; waiting up to {self.wait_s:g} s for it to come back (it cannot "
                "be restarted from here)"
            )
            try:
                wait_until(
                    lambda: self._check_alive() and self.client.connected(name, since=last),
                    self.wait_s,
                    f"{name} to come back",
                )
            except TimeoutError:
                raise SmaError(
                    f"{name} did not come back within {self.wait_s:g} s; the stored trials are kept: "
                    "run the same command again to resume"
                ) from None
        self._push_settings()  # a restarted node starts from its own parameters
        self._wait_for_graph()

    def _say(self, text):
        print(f"campaign: {text}", file=sys.stderr, flush=True)

    def _tick(self, case, label, index, trials, skipped=False):
        self._finished += 1
        if not skipped:
            self._done_samples += self.config.trial.samples
            self._ran += 1
        if self.progress is not None:
            elapsed = max(time.monotonic() - self._start, 1e-9)
            rate = self._done_samples / elapsed
            eta = (self._total - self._finished) * (elapsed / self._ran if self._ran else 0.0)
            self.progress(
                case,
                label.split("/")[-1],
                index + 1,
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

    def _run(self) -> dict:
        cases = list(self.config.control.cases)
        self._total = self.config.trial.trials * (1 + 2 * len(cases))
        self._finished = self._ran = 0
        self._start = time.monotonic()
        if self.start_nodes:
            self._start_processes()
        self.graph = InProcessGraph(self.domain_id)
        self.client = self.graph.add(RigClient, name="campaign_driver")
        self._records_received = 0
        self.client.create_subscription(
            String, topics.RESULT_RECORDS, self._on_record, topics.RECORDS_QOS
        )
        self.graph.start()
        try:
            self._wait_for_heartbeats()
            self._push_settings()
            self._wait_for_graph()
            self._wait_for_records()
            self._run_population("open_loop", None, "design", "design")
            gains = {}
            for mode in cases:
                gains[mode] = self._use_gain(mode)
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
            "bags": self._bags,
            "domain_id": self.domain_id,
            "attached": not self.start_nodes,
        }
        return document
