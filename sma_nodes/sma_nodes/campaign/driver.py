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

The identifier records the bags (``DIR/bags``) and stores every trial's
result (``DIR/trials``); a trial whose result is stored is never run again,
so an interrupted campaign resumes where it stopped. The random streams are
the offline campaign's, so the numbers equal ``sma-rig campaign`` (offline)
for the same config.
"""

import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from sma_msgs_py import topics

from ..core.results import build_document, case_entry
from ..core.trial import campaign_damage, noise_levels
from ..core.config import CampaignConfig
from ..core.errors import SmaError
from .client import InProcessGraph, RigClient, wait_until
from .launcher import dead_report, start_node, write_params_file
from ..identifier.store import ResultStore

__all__ = ["GraphCampaign", "node_parameters"]


class _NodeDied(Exception):
    """A node process of the campaign died (its message says which)."""


NODES = ("plant_simulator", "sma_controller", "identifier")


def node_parameters(config: CampaignConfig, out: Path, campaign: str):
    """``(common, per_node)`` ROS parameters of the three nodes for a campaign."""
    data = config.to_dict()
    common = {f"{section}.{key}": (0.0 if value is None else value) for section, values in data.items() if section != "damage" for key, value in values.items()}
    per_node = {
        "plant_simulator": {"damage.spring": config.damage.spring, "damage.fraction": 0.0},
        "sma_controller": {"use_sim_time": True},
        "identifier": {"use_sim_time": True, "record_dir": str(out / "bags"), "results_dir": str(out / "trials"), "campaign": campaign},
    }
    return common, per_node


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
        Start the three nodes as processes (else drive nodes already running).
    domain_id : int, optional
        DDS domain of the started nodes and of the driver.
    trial_timeout : float
        Longest wall time one trial may take before the campaign stops.
    node_overrides : dict, optional
        Extra parameters by node name (e.g. ``{"plant_simulator": {"command_timeout_s": 1.0}}``).
    attempts : int
        Runs of a trial that is lost (a node died, the plant aborted it, it
        has a gap) before the campaign stops; dead nodes are restarted.
    """

    def __init__(self, config: CampaignConfig, out, progress=None, start_nodes=True, domain_id=None, trial_timeout=600.0, campaign="paper", attempts=5, node_overrides=None):
        self.config = config
        self.out = Path(out)
        self.progress = progress
        self.start_nodes = start_nodes
        self.domain_id = domain_id if domain_id is not None else int(os.environ.get("ROS_DOMAIN_ID", 100 + os.getpid() % 100))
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
            self.processes[name] = start_node(name, (self._params,), env=self._env, log=self._logs[name])

    def _check_alive(self):
        self._check_interrupted()
        dead = dead_report(self.processes.values())
        if dead is not None:
            raise SmaError(dead)
        return True

    def stop(self) -> dict:
        codes = {name: p.stop() for name, p in self.processes.items()}
        for log in self._logs.values():
            log.close()
        self.processes.clear()
        return codes

    def _wait_for_graph(self, timeout=60.0):
        """Every node connected, as its own heartbeat on ``/diagnostics`` says.

        Readers matched at the plant's and the controller's writers, and no
        node with an unmatched subscription: a sample published now reaches
        every node.
        """
        wanted = {
            "plant_simulator": {"sensors": 2, "trial": 2},
            "sma_controller": {"excitation": 1, "commands": 2},  # the plant, and the identifier recording them
            "identifier": {},
        }
        self.client.wait_connected(wanted, timeout, self._check_alive)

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
        response = self.client.call(topics.DESIGN_GAIN, alive=self._check_alive)
        if not response.success:
            raise SmaError(f"the identifier could not design the {mode} gain: {response.message}")

        def switched():
            return self.client.set_remote("sma_controller", alive=self._check_alive, mode=mode, gain_source="topic").successful

        wait_until(lambda: self._check_alive() and switched(), 30, f"the controller to take the designed {mode} gain")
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
                self._say(f"{label} trial {index} attempt {attempt} lost ({reason}); " + ("retrying" if attempt < self.attempts else "giving up"))
                self._recover()
                # DDS discovery of a restarted node finishes at the writers a little later than at its
                # readers, which is all a heartbeat shows: back off before the next attempt
                time.sleep(min(2.0 ** (attempt - 1), 8.0))
                self._set("plant_simulator", **plant_setup)  # a restarted plant starts from its params file
            else:
                raise SmaError(f"{label} trial {index} failed {self.attempts} times; last: {reason}")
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
        return True

    def _check_interrupted(self):
        """Ctrl-C, raised here: at a known point of a wait, never inside a finalizer that would swallow it."""
        if self._interrupted.is_set():
            raise KeyboardInterrupt

    def _recover(self):
        """Restart the nodes that died, then wait for the graph to be connected again."""
        for name, process in list(self.processes.items()):
            if not process.alive():
                self._say(f"restarting {name} (exit code {process.popen.returncode})")
                restarted = time.monotonic()
                self.processes[name] = start_node(name, (self._params,), env=self._env, log=self._logs[name])
                # a killed node stays in DDS discovery for a while: wait for the new one to speak
                wait_until(lambda: self._check_alive() and self.client.connected(name, since=restarted), 60, f"the restarted {name} to connect")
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
            self.progress(case, label.split("/")[-1], index + 1, trials, rate, eta, self._finished, self._total)

    def run(self) -> dict:
        """Run (or resume) the campaign; returns the ``results.json`` document.

        Ctrl-C raises ``KeyboardInterrupt`` at the next check of a wait (see
        :meth:`_check_interrupted`); what is stored is kept for a resume.
        """
        main_thread = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, lambda *_: self._interrupted.set()) if main_thread else None
        try:
            return self._run()
        finally:
            if main_thread:
                signal.signal(signal.SIGINT, previous)

    def _run(self) -> dict:
        cases = list(self.config.control.cases)
        self._total = self.config.trial.trials * (1 + 2 * len(cases))
        self._finished = self._ran = 0
        self._start = time.monotonic()
        if self.start_nodes:
            self._start_processes()
        self.graph = InProcessGraph(self.domain_id)
        self.client = self.graph.add(RigClient, name="campaign_driver")
        self.graph.start()
        try:
            self._wait_for_graph()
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
            mode: case_entry(self.config, mode, gain, results(f"{mode}/healthy"), results(f"{mode}/damaged"))
            for mode, gain in gains.items()
        }
        document = build_document(self.config, results("design"), designs, cases)
        document["graph"] = {"bags": str(self.out / "bags"), "domain_id": self.domain_id}
        return document
