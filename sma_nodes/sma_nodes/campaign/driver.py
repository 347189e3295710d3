"""The paper's campaign through the node graph: ``sma-rig campaign --graph``.

It starts one or more rigs (``plant_simulator``, ``sma_controller`` and
``identifier`` as separate processes, each rig in its namespace ``/<rig id>``)
on a private DDS domain, or drives rigs already running, and walks them
through the experiment with their own services and parameters:

1. the ``design`` population (healthy, open loop);
2. for each closed-loop case, the SMA gain designed here from every rig's
   identified design trials (:func:`sma_nodes.core.experiment.offline_campaign.design_case`,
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
from pathlib import Path

from std_msgs.msg import String

from sma_msgs_py import labels, topics
from sma_msgs_py.convert import MessageError, read_record

from ..core.dynamics.controller import feeds_back_accelerometers
from ..core.experiment.config import CampaignConfig
from ..core.experiment.keys import dotted_keys
from ..core.experiment.offline_campaign import design_case, layout_record
from ..core.experiment.results import build_document, case_entry, design_summary
from ..core.experiment.trial_setup import campaign_damage, noise_levels
from ..core.support.errors import SmaError
from ..identifier.store import ResultStore
from ..nodes.common import StopSignals, checked_rig_id
from ..nodes.parameters import ros_value
from ..nodes.rig_client import InProcessGraph, RigClient, wait_until
from .rigs import NODES, AttachedRig, LaunchedRig, NodeDied, RigLost, find_rigs, rig_directory
from .trial_queue import TrialQueue

#: how often a recovered rig's set-up is asked for before its timeout stops the campaign
SETUP_ATTEMPTS = 3

__all__ = ["GraphCampaign", "node_parameters", "rig_ids", "rig_directory"]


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
            checked_rig_id(name)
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


def node_parameters(config: CampaignConfig, out: Path, campaign: str, rig=topics.DEFAULT_RIG):
    """``(common, per_node)`` ROS parameters of one rig's three nodes for a campaign.

    The identifier keeps its own store (``identifier/`` of :func:`rig_directory`);
    the driver's copy of every rig's is ``DIR/trials``.
    """
    data = config.to_dict()
    del data["damage"]  # the plant's own, per node below
    common = {name: ros_value(value, name) for name, value in dotted_keys(data).items()}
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


class GraphCampaign:
    """One campaign run through the node graph, on one rig or several.

    The rigs are :class:`~sma_nodes.campaign.rigs.LaunchedRig` or
    :class:`~sma_nodes.campaign.rigs.AttachedRig`; the driver only sequences
    the populations, the designs and the results, and hands each population's
    trials to the rigs through a :class:`~sma_nodes.campaign.trial_queue.TrialQueue`.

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
        self._rig_kind = LaunchedRig if start_nodes else AttachedRig
        self.wait_s = wait_s
        # None (attached with no ids given): the rigs found on the domain
        self.rig_ids = rig_ids(names=rigs) if rigs is not None else self._rig_kind.default_rig_ids()
        self.domain_id = (
            domain_id
            if domain_id is not None
            else int(os.environ.get("ROS_DOMAIN_ID", self._rig_kind.default_domain()))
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
        self.graph = None  # the driver's nodes, while it runs
        self._interrupted = threading.Event()
        self._progress_lock = threading.Lock()
        cases = len(config.control.cases)
        self._total = config.trial.trials * (1 + 2 * cases)  # trials in the campaign
        self._finished = 0  # of them, stored (run now or before)
        self._ran = 0  # of them, run now
        self._population_done = 0  # of the current population, stored
        self._done_samples = 0
        self._start = None

    @property
    def processes(self) -> dict:
        """Every started node process, by name (``rig2/plant_simulator`` for a rig other than ``rig``)."""
        return {p.name: p for rig in self._every_rig for p in rig.processes.values()}

    def stop(self) -> dict:
        """Stop every started node; returns their exit codes by name."""
        codes = {}
        for rig in self._every_rig:
            codes.update(rig.stop())
        return codes

    # --- rigs -------------------------------------------------------------------
    def _check_alive(self):
        """Raise if a rig cannot go on (a started node died, two attached nodes speak for one)."""
        for rig in self.rigs:
            rig.check_health()
        return True

    def _check_interrupted(self):
        """Ctrl-C, raised here: at a known point of a wait, never inside a finalizer that would swallow it."""
        if self._interrupted.is_set():
            raise KeyboardInterrupt

    def _settings(self, rig) -> tuple:
        """``(common, per_node)``: every campaign setting of ``rig``'s nodes, overrides included."""
        common, per_node = node_parameters(self.config, self.out, self.campaign, rig.id)
        for name, values in self.node_overrides.items():
            per_node.setdefault(name, {}).update(values)
        return common, per_node

    def _add_rig(self, rig_id):
        client = self.graph.add(RigClient, name=f"campaign_driver_{rig_id}", rig=rig_id)
        rig = self._rig_kind(
            rig_id,
            client,
            self.domain_id,
            self.wait_s,
            self.out,
            self._check_interrupted,
            self._say,
        )
        client.create_subscription(
            String,
            rig.name(topics.RESULT_RECORDS),
            lambda msg: self._on_record(rig, msg),
            topics.RECORDS_QOS,
        )
        self.rigs.append(rig)
        self._every_rig.append(rig)
        rig.start(*self._settings(rig))
        return rig

    def _push_settings(self, rig):
        """Every campaign setting to ``rig``'s nodes, through their parameters.

        A read-only parameter that differs from the config stops the campaign
        (the node must be restarted with it); values already equal are not sent,
        nor those the rig keeps on its own host.
        """
        common, per_node = self._settings(rig)
        settings = {}  # node name -> its parameters once pushed
        for name in NODES:
            own = rig.own_settings.get(name, ())
            wanted = {k: v for k, v in {**common, **per_node[name]}.items() if k not in own}
            current = rig.client.get_remote(name, alive=rig.check_health)
            wanted = {
                k: _like(current[k], v)
                for k, v in wanted.items()
                if k in current and not _same(current[k], v)
            }
            read_only = rig.client.read_only_remote(name, list(wanted), alive=rig.check_health)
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
            rig.check_health()
            heard = rig.client.heard.get(rig.node("identifier"), (0.0, {}))[1]
            return "records" in heard and rig.records_received >= int(heard["records"])

        wait_until(caught_up, max(self.wait_s, 30.0), f"rig {rig.id}'s stored records")

    def _set(self, rig, node, alive=None, **values):
        result = rig.client.set_remote(node, alive=alive or rig.check_health, **values)
        if not result.successful:
            raise SmaError(f"{rig.node(node)} refused {values}: {result.reason}")

    def _recover(self, rig):
        """Bring ``rig``'s lost nodes back (:meth:`Rig.recover`), set them up again (a restarted
        node starts from its own parameters), and wait until every writer has matched them."""
        since = rig.recover()
        for attempt in range(1, SETUP_ATTEMPTS + 1):
            try:
                self._push_settings(rig)
                break
            except TimeoutError as exc:
                # right after a link comes back a parameter call can go unanswered although
                # the node's heartbeats are heard again (seen under load): ask again
                if attempt == SETUP_ATTEMPTS:
                    raise
                self._say(f"/{rig.id}: setting it up again after {exc}; asking again")
        rig.wait_connected(since)

    # --- sequencing ---------------------------------------------------------------
    def _design(self, case):
        """The case's gain, designed from every rig's identified design trials; None in open loop."""
        if case == "open_loop":
            return None
        trials = [result for _, result in self.store.load_trials().get("design", [])]
        design = design_case(self.config, trials, case)
        identified = sum(r.ok for r in trials)
        self.store.save_design(case, design, identified)
        self._say(f"{case} gain from {identified} design trials: {design_summary(design)}")
        return design.controller_gain

    def _setups(self, case, gain, population, label) -> dict:
        """What every rig's nodes are set to for one population: node name -> parameters."""
        measurement, process = noise_levels(self.config, case, gain)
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
                "mode": case,
                "gain_source": "parameter",
                **({} if gain is None else {"gain": gain.ravel().tolist()}),
            },
        }

    def _run_population(self, case, gain, population, label):
        """Every trial of a population not stored yet, on whichever rig is free."""
        trials = self.config.trial.trials
        done = self.store.done_indices(label)
        self._population_done = 0
        for _ in sorted(done):
            self._tick(case, label, trials, skipped=True)
        queue = [index for index in range(trials) if index not in done]
        if not queue:
            return
        setups = self._setups(case, gain, population, label)
        # the controller subscribes to the accelerations when its loop comes to feed them back
        reads = feeds_back_accelerometers(case, gain, self.config.layout.channels)
        work = TrialQueue(queue, self.attempts)

        def run_on(rig):
            try:
                self._ready(rig, setups, reads)
                while (index := work.take(self._check_interrupted)) is not None:
                    reason = self._run_trial(rig, label, index)
                    if reason is None:
                        work.done()
                        rig.trials_run += 1
                        self._tick(case, label, trials)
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
                    self._ready(rig, setups, reads)
            except RigLost as exc:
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

    def _ready(self, rig, setups, reads_accelerations=False):
        """Set ``rig``'s nodes up for a population; a node lost meanwhile is recovered, then the
        rig is set up again. A loop that feeds back accelerometers waits until the plant's
        writer has matched the controller's reader of them."""
        for _ in range(self.attempts):
            try:
                since = time.monotonic()
                for name, values in setups.items():
                    self._set(rig, name, alive=rig.check_nodes, **values)
                if reads_accelerations:
                    rig.wait_accelerations_read(since)
                return
            except NodeDied as exc:
                self._say(f"/{rig.id} lost a node while being set up ({exc})")
                self._recover(rig)
        raise SmaError(f"/{rig.id} lost a node every time it was set up ({self.attempts} times)")

    def _run_trial(self, rig, label, index):
        """Run one trial on ``rig``; None when its result is stored, else why it was lost."""
        try:
            self._set(rig, "plant_simulator", alive=rig.check_nodes, trial_index=index)
            response = rig.client.call(rig.name(topics.NEW_TRIAL), alive=rig.check_nodes)
        except NodeDied as exc:
            return str(exc)
        if not response.success:
            raise SmaError(f"{rig.node('plant_simulator')} refused a new trial: {response.message}")
        trial_id = int(response.message)
        outcome = {}

        def settled():
            try:
                rig.check_nodes()
            except NodeDied as exc:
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

    def _run(self) -> dict:
        self._start = time.monotonic()
        self.graph = InProcessGraph(self.domain_id)
        self.graph.start()  # nodes added later join the spinning executor
        try:
            if self.rig_ids is None:
                client = self.graph.add(RigClient, name="campaign_driver")
                self.rig_ids = find_rigs(
                    client, self.domain_id, self.wait_s, self._check_interrupted, self._say
                )
            for rig_id in self.rig_ids:
                self._add_rig(rig_id)
            for rig in self.rigs:
                rig.wait_heard()
            # attached: a few heartbeats each, so that two nodes of one name show as two instances
            listened = time.monotonic() + self._rig_kind.listen_s
            wait_until(
                lambda: self._check_alive() and time.monotonic() >= listened,
                self._rig_kind.listen_s + 5,
                "more heartbeats",
            )
            for rig in self.rigs:
                self._push_settings(rig)
                rig.wait_connected()
                self._wait_for_records(rig)
            self._run_population("open_loop", None, "design", "design")
            gains = {}
            for case in self.config.control.cases:
                gains[case] = self._design(case)
                for population in ("healthy", "damaged"):
                    self._run_population(
                        case, gains[case], population, labels.population_label(case, population)
                    )
            return self.document(gains)
        finally:
            self.graph.close()

    # --- results ----------------------------------------------------------------
    def document(self, gains) -> dict:
        """The campaign's results, in the offline campaign's schema."""
        stored = self.store.load_trials()

        def results(label):
            return [r for _, r in stored.get(label, [])]

        designs = {case: self.store.load_design(case) for case in gains if case != "open_loop"}
        cases = {
            case: case_entry(
                self.config,
                case,
                gain,
                results(labels.population_label(case, "healthy")),
                results(labels.population_label(case, "damaged")),
            )
            for case, gain in gains.items()
        }
        document = build_document(self.config, results("design"), designs, cases)
        document["layout"] = layout_record(self.config)
        document["graph"] = {
            "domain_id": self.domain_id,
            "attached": self._rig_kind.attached,
            "rigs": {rig.id: {"bags": rig.bags, "trials_run": rig.trials_run} for rig in self.rigs},
            "left": dict(self.dropped),
        }
        return document
