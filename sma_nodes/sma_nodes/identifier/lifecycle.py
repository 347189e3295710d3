"""The lifecycle of one rig's trials, as the plant announces them.

A trial is announced ``running``, then ``complete`` or ``aborted``; its
consumer closes it once it is done with it (identified, discarded, its file
written). The plant runs one trial at a time, so the start of a trial cuts
off every trial still running (a restarted plant). Messages that overtake
their trial's start announcement (they travel on other topics) wait here for
it. The trial book (:mod:`sma_nodes.identifier.assembly`) and the recorder
(:mod:`sma_nodes.identifier.recorder`) both follow their trials through this one class.
"""

from collections import Counter
from dataclasses import dataclass, field

from sma_msgs_py.convert import TrialInfo

__all__ = ["EARLY_LIMIT", "Announcement", "TrialLifecycle"]

#: Messages kept per stream of a trial whose start announcement is late.
EARLY_LIMIT = 1000


@dataclass
class Announcement:
    """What a trial announcement changed.

    ``started``: the trial's first ``running`` announcement; ``early``: the
    items that waited for it, in arrival order; ``superseded``: the trials
    still running that it cut off (closed). ``unannounced``: the trial ended
    here without its start ever being announced, and it had items waiting;
    ``waited``: their count per stream. ``orphaned``: ``{trial id: {stream:
    count}}`` of the items a start dropped, which waited for other trials
    that were never announced.
    """

    info: TrialInfo
    started: bool = False
    early: list = field(default_factory=list)
    superseded: list = field(default_factory=list)
    unannounced: bool = False
    waited: dict = field(default_factory=dict)
    orphaned: dict = field(default_factory=dict)


class TrialLifecycle:
    """Trials of one rig: started and not yet closed (:attr:`open`), and closed ones.

    Parameters
    ----------
    rig_id : str
        Announcements of other rigs are ignored.
    """

    def __init__(self, rig_id: str):
        self.rig_id = rig_id
        self.open = {}  # trial id -> its latest TrialInfo
        self._closed = set()
        self._early = {}  # trial id -> [(stream, item)] in arrival order
        self._early_counts = {}  # trial id -> Counter of streams

    def announce(self, info: TrialInfo):
        """Apply an announcement; None if it is another rig's or a closed trial's."""
        if info.rig != self.rig_id or info.trial in self._closed:
            return None
        if info.trial in self.open:
            self.open[info.trial] = info
            return Announcement(info)
        waited = self._early.pop(info.trial, None)
        counts = self._early_counts.pop(info.trial, Counter())
        if info.state != "running":
            return Announcement(info, unannounced=waited is not None, waited=dict(counts))
        superseded = [other for other in self.open.values() if other.state == "running"]
        for other in superseded:
            self.close(other.trial)
        # one trial runs at a time: what waits for any other trial belongs to none that will start
        orphaned = {trial: dict(c) for trial, c in self._early_counts.items()}
        self._early.clear()
        self._early_counts.clear()
        self.open[info.trial] = info
        return Announcement(
            info, started=True, early=waited or [], superseded=superseded, orphaned=orphaned
        )

    def hold(self, trial_id: int, stream: str, item):
        """Keep ``item`` until its trial starts; returns None if kept, else why not.

        ``"closed"``: its trial is closed already; ``"full"``: its stream holds
        :data:`EARLY_LIMIT` items of the trial already.
        """
        if trial_id in self._closed:
            return "closed"
        counts = self._early_counts.setdefault(trial_id, Counter())
        if counts[stream] >= EARLY_LIMIT:
            return "full"
        counts[stream] += 1
        self._early.setdefault(trial_id, []).append((stream, item))
        return None

    def close(self, trial_id: int) -> None:
        """The trial is done with; later announcements and items of it are refused."""
        self.open.pop(trial_id, None)
        self._closed.add(trial_id)

    def is_closed(self, trial_id: int) -> bool:
        return trial_id in self._closed
