"""``sma-rig identify``: re-identify recorded bags with no DDS at all.

The messages are decoded and fed to the same :class:`sma_nodes.identifier.assembly.TrialBook`
and :func:`sma_nodes.core.experiment.results.evaluate_trial` as the live identifier,
so a bag gives the live result, and the document has the campaign's
``results.json`` schema.
"""

from pathlib import Path

from sma_msgs_py import topics

from ..bag import open_bag
from ..bag.errors import BagError
from ..bag.records import LABEL_KEY
from ..core.dynamics.controller import LOOPS
from ..core.experiment.config import CampaignConfig
from ..core.experiment.offline_campaign import layout_record
from ..core.experiment.results import (
    average_model,
    build_document,
    comparable,
    compare_populations,
    design_record,
    population_summary,
)
from ..core.support.errors import SmaError
from .assembly import TrialBook
from .design import design_from_trials

__all__ = ["find_bags", "identify_bag", "identify_bags"]

_FEEDS = {
    topics.TRIAL: "on_trial",
    topics.TRUTH: "on_truth",
    topics.ACTIVE_GAIN: "on_gain",
}


def find_bags(paths) -> list:
    """Bag directories among ``paths``: each path is a bag or a folder of bags."""
    found = []
    for path in map(Path, paths):
        if (path / "metadata.yaml").is_file():
            found.append(path)
        elif path.is_dir() and any((sub / "metadata.yaml").is_file() for sub in path.iterdir()):
            found.extend(sorted(sub for sub in path.iterdir() if (sub / "metadata.yaml").is_file()))
        else:
            raise BagError(f"{path}: not a bag (no metadata.yaml) nor a folder of bags")
    return found


def identify_bag(path, config: CampaignConfig, rejected=None):
    """Identify every complete trial of one bag; returns ``(label, [(TrialInfo, TrialResult)])``.

    Raises
    ------
    BagError
        For a bag that is not the rig's, truncated or corrupt.
    """
    bag = open_bag(path)
    label = bag.custom_data.get(LABEL_KEY, "")
    counts = {}

    def count(kind, reason, trial=None):
        counts[kind] = counts.get(kind, 0) + 1
        if rejected is not None:
            rejected(kind, reason)

    rig = bag.custom_data.get("rig_id", topics.DEFAULT_RIG)
    book = TrialBook(rig, count)
    # the bag holds its rig's names (/rig2/sensors), the feeds know the default rig's
    names = {
        topics.in_rig(name, rig): name
        for name in (*_FEEDS, topics.SENSORS, topics.EXCITATION, topics.ACCELERATIONS)
        if topics.in_rig(name, rig) in bag.topics or name != topics.ACCELERATIONS
    }  # accelerations only in a bag of a layout with accelerometers
    results = []
    for message in bag.messages(topics=list(names)):
        msg = bag.decode(message)
        topic = names[message.topic]
        if topic == topics.SENSORS:
            ready = book.on_sample("measured", msg)
        elif topic == topics.EXCITATION:
            ready = book.on_sample("excitation", msg)
        elif topic == topics.ACCELERATIONS:
            ready = book.on_sample("accelerations", msg)
        else:
            ready = getattr(book, _FEEDS[topic])(msg) or []
        for trial in ready:
            results.append((trial.info, trial.evaluate(config)))
    return label, results


def identify_bags(paths, config: CampaignConfig = CampaignConfig()) -> dict:
    """The results document of the populations recorded in ``paths``.

    Labels ``<case>/<population>`` fill ``cases``; ``design`` fills
    ``design``, with the gain of every closed-loop case recorded, designed
    from the re-identified design model as the live identifier designs it
    (a refused design has no gain).
    """
    bags = find_bags(paths)
    populations = {}
    for path in bags:
        label, results = identify_bag(path, config)
        populations.setdefault(label, []).extend(results)
    announced = _announced_layout(
        config, [i for entries in populations.values() for i, _ in entries]
    )
    config = announced or config
    cases = {}
    for label, entries in populations.items():
        if label != "design":
            case, _, population = label.partition("/")
            cases.setdefault(case, {})[population or "healthy"] = population_summary(
                [r for _, r in entries]
            )
    for result in cases.values():
        if (
            "healthy" in result
            and "damaged" in result
            and comparable(result["healthy"], result["damaged"])
        ):
            result.update(compare_populations(result["healthy"], result["damaged"]))
    design = populations.get("design")
    designs = _designs(
        design, [case for case in cases if case in LOOPS and case != "open_loop"], config
    )
    document = build_document(
        config, None if design is None else [r for _, r in design], designs, cases
    )
    document["bags"] = [str(p) for p in bags]
    if announced is not None:
        document["layout"] = layout_record(config)
    return document


def _announced_layout(config: CampaignConfig, infos) -> CampaignConfig | None:
    """``config`` with the one layout other than today's that the trials announced (each trial is
    identified with its own), so that the document says which; None for today's, or several."""
    layouts = {(tuple(map(tuple, i.channels)), tuple(i.actuator_dofs)) for i in infos}
    if len(layouts) != 1:
        return None
    ((channels, actuators),) = layouts
    announced = config.replace(
        sensors={"channels": [list(c) for c in channels]}, actuators={"dofs": list(actuators)}
    )
    return None if announced.layout.is_every_mass else announced


def _designs(design, modes, config: CampaignConfig) -> dict:
    """``mode -> design_record`` of the gains designed from the design population ``[(TrialInfo, TrialResult)]``."""
    model = None if design is None else average_model([r for _, r in design])
    if model is None:
        return {}
    first = min(design, key=lambda entry: entry[0].index)[0]
    designs = {}
    for mode in modes:
        try:
            designs[mode] = design_record(design_from_trials(model, first, mode, config.control))
        except SmaError:
            continue
    return designs
