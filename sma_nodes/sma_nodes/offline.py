"""``sma-rig identify``: re-identify recorded bags with no DDS at all.

The messages are decoded and fed to the same :class:`sma_nodes.trials.TrialBook`
and :func:`sma_nodes.core.campaign.evaluate_trial` as the live identifier,
so a bag gives the live result, and the document has the campaign's
``results.json`` schema.
"""

from pathlib import Path

import numpy as np

from sma_msgs_py import topics

from .bag import open_bag
from .bag.errors import BagError
from .core.campaign import compare_populations, evaluate_trial, population_summary
from .core.config import CampaignConfig
from .trials import TrialBook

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
    label = bag.custom_data.get("population", "")
    counts = {}

    def count(kind, reason):
        counts[kind] = counts.get(kind, 0) + 1
        if rejected is not None:
            rejected(kind, reason)

    book = TrialBook(bag.custom_data.get("rig_id", "rig"), count)
    results = []
    for message in bag.messages(topics=[topics.TRIAL, topics.TRUTH, topics.ACTIVE_GAIN, topics.SENSORS, topics.EXCITATION]):
        msg = bag.decode(message)
        if message.topic == topics.SENSORS:
            ready = book.on_sample("measured", msg)
        elif message.topic == topics.EXCITATION:
            ready = book.on_sample("excitation", msg)
        else:
            ready = getattr(book, _FEEDS[message.topic])(msg) or []
        for trial in ready:
            trial_config = config.replace(sensors={"rate_hz": trial.info.rate_hz})
            result = evaluate_trial(trial_config, trial.info.index, trial.excitation, trial.displacements, trial.truth, trial.mode, trial.gain)
            results.append((trial.info, result))
    return label, results


def identify_bags(paths, config: CampaignConfig = CampaignConfig()) -> dict:
    """The results document of the populations recorded in ``paths``.

    Labels ``<case>/<population>`` fill ``cases``; ``design`` fills ``design``.
    """
    populations = {}
    for path in find_bags(paths):
        label, results = identify_bag(path, config)
        populations.setdefault(label, []).extend(results)
    document = {"config": config.to_dict(), "bags": [str(p) for p in find_bags(paths)], "cases": {}}
    for label, entries in populations.items():
        summary = population_summary([r for _, r in sorted(entries, key=lambda e: e[0].trial)])
        if label == "design":
            good = [r for _, r in entries if r.ok]
            document["design"] = {name: np.mean([getattr(r, name) for r in good], axis=0).tolist() for name in ("M", "D", "K")} if good else {}
            document["design"]["population"] = summary
            continue
        case, _, population = label.partition("/")
        document["cases"].setdefault(case, {})[population or "healthy"] = summary
    for case, result in document["cases"].items():
        if "healthy" in result and "damaged" in result and min(len(result[p]["K_diag"]) for p in ("healthy", "damaged")) >= 2:
            result.update(compare_populations(result["healthy"], result["damaged"]))
    return document
